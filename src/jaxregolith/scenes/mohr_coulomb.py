"""The Mohr--Coulomb envelope of a direct shear test: tau = c + sigma tan(phi), by least squares.

:func:`fit_envelope` fits the line through (normal stress, shear stress) points by ordinary least
squares and reports the cohesion c [Pa] and friction angle phi [deg] with their standard errors
(from the residual variance, n - 2 degrees of freedom; the friction angle's by the delta method,
d phi = d(tan phi) / (1 + tan^2 phi)) and the coefficient of determination R^2. With two points
the line is exact and the standard errors are undefined (NaN, said so in ``dof``).
:func:`peak_window` and :func:`residual_window` say which records of a shear curve the peak
and the residual points are the means of.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from jaxregolith.errors import InputError

__all__ = ["Envelope", "fit_envelope", "peak_window", "residual_window"]


@dataclass(frozen=True)
class Envelope:
    """A fitted Mohr--Coulomb line.

    Attributes:
      cohesion_Pa, cohesion_se_Pa: intercept c and its standard error [Pa].
      friction_angle_deg, friction_angle_se_deg: arctan(slope) and its standard error [deg].
      r2: coefficient of determination [-]. n: points. dof: n - 2.
      rms_Pa: residual RMS [Pa].
    """

    cohesion_Pa: float
    cohesion_se_Pa: float
    friction_angle_deg: float
    friction_angle_se_deg: float
    r2: float
    n: int
    dof: int
    rms_Pa: float

    def as_dict(self, prefix: str = "") -> dict:
        return {f"{prefix}{k}": v for k, v in asdict(self).items()}


def fit_envelope(normal_stress_Pa, shear_stress_Pa) -> Envelope:
    """Least-squares Mohr--Coulomb line through the points (at least two distinct normal
    stresses; finite values)."""
    s = np.asarray(normal_stress_Pa, np.float64).ravel()
    t = np.asarray(shear_stress_Pa, np.float64).ravel()
    if s.shape != t.shape:
        raise InputError(f"normal and shear stresses differ in length ({s.size} and {t.size})")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(t))):
        raise InputError("the stresses of a Mohr-Coulomb fit must be finite numbers")
    if np.unique(s).size < 2:
        raise InputError("a Mohr-Coulomb fit needs at least two distinct normal stresses, got "
                         f"{sorted(set(s.tolist()))} Pa")
    n = s.size
    a = np.stack([np.ones(n), s], axis=1)
    coef, *_ = np.linalg.lstsq(a, t, rcond=None)
    c, slope = float(coef[0]), float(coef[1])
    resid = t - a @ coef
    rss = float(resid @ resid)
    dof = n - 2
    tss = float(np.sum((t - t.mean()) ** 2))
    r2 = 1.0 - rss / tss if tss > 0 else 1.0
    if dof > 0:
        cov = rss / dof * np.linalg.inv(a.T @ a)
        se_c, se_slope = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    else:
        se_c = se_slope = float("nan")
    phi = math.degrees(math.atan(slope))
    se_phi = math.degrees(se_slope / (1.0 + slope * slope))
    return Envelope(c, se_c, phi, se_phi, r2, n, dof, math.sqrt(rss / n))


def peak_window(tau) -> slice:
    """The records the peak is the mean of: the window of 2 % of the travel (at least one
    record) with the largest mean shear stress."""
    win = max(int(round(0.02 * len(tau))), 1)
    start = int(np.argmax(np.convolve(tau, np.ones(win) / win, mode="valid")))
    return slice(start, start + win)


def residual_window(disp) -> np.ndarray:
    """The records the residual is the mean of: the last 20 % of the travel."""
    return disp >= 0.8 * disp[-1]
