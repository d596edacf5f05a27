"""The fitted model's torque curve at another gravity or entry angle, with two bands named for
what they are.

* The **confidence band of the model curve**: torque -+ z se, se = sqrt(g^T Cov g) with
  g = dT/dp (delta method on the parameter covariance). Where the *mean* torque lies.
* The **prediction interval of a new measurement**: torque -+ z sqrt(se^2 + sigma^2), sigma the
  fit's residual standard deviation sqrt(RSS / (n - k)). Where one new, noisy sample would lie,
  if the new measurement is as noisy as the calibration data.

Neither contains the error of the model itself at the new conditions (how the torque scales with
g, or with the entry angle, beyond the calibration curves: Earth curves cannot test it), nor any
error of the parameters held fixed (taken as exact). sigma contains the calibration data's
misfit as well as their noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from statistics import NormalDist
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import params
from jaxregolith.calibrate.problem import soil_of
from jaxregolith.errors import InputError
from jaxregolith.excavation import check_geometry, check_inputs, response, extrapolation_notes

if TYPE_CHECKING:  # type hints only
    from jaxregolith.calibrate.result import FitResult

__all__ = ["Prediction", "predict", "predict_arrays"]


@dataclass
class Prediction:
    """A predicted torque curve with its bands (arrays in library units, theta rad).

    Attributes:
      theta, torque: the curve [rad], [N m].
      se: standard error of the model curve from the parameter covariance [N m].
      lower, upper: the ``level`` confidence band of the model curve, torque -+ z se.
      sigma: the fit's residual standard deviation [N m].
      prediction_lower, prediction_upper: the ``level`` prediction interval of a new measurement,
        torque -+ z sqrt(se^2 + sigma^2).
      entry_angle [rad], gravity [m/s^2]: the conditions predicted for; ``conditions`` says where
        each came from (given, or the calibration curves').
      notes: the model is extrapolated there (outside the paper's tested range), if so.
    """

    theta: np.ndarray
    torque: np.ndarray
    se: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    entry_angle: float
    gravity: float
    sigma: float
    prediction_lower: np.ndarray | None = None
    prediction_upper: np.ndarray | None = None
    level: float = 0.95
    conditions: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@partial(jax.jit, static_argnames=("spec",))
def predict_arrays(spec, problem, p, cov, op, tool, theta):
    """The model torque at ``theta`` for parameters ``p`` and its delta-method standard error
    sqrt(g^T cov g), g = dT/dp (forward mode). Compiled once per spec and shapes."""

    def t_of(q):
        return response(spec.config, soil_of(spec, problem, q), tool, op, theta).torque

    t = t_of(p)
    g = jax.jacfwd(t_of)(p)  # (n, k)
    var = jnp.einsum("ni,ij,nj->n", g, cov, g)
    return t, jnp.sqrt(jnp.maximum(var, 0.0))


def _source(values, what: str, unit: str, curves, option: str) -> str:
    """Where a default condition came from: every calibration curve's, or the first curve's."""
    distinct = sorted({round(v, 9) for v in values})
    if len(distinct) == 1:
        return "the calibration curves'" if len(values) > 1 else "the calibration curve's"
    listed = ", ".join(f"{v:g}" for v in distinct)
    return (
        f"the first curve's ({curves[0].label or 'curve 0'}; the curves have {what} {listed} "
        f"{unit}: choose with {option})"
    )


def predict(
    result: FitResult,
    *,
    gravity: float | str | None = None,
    entry_angle_deg: float | None = None,
    n_points: int = 201,
    level: float = 0.95,
) -> Prediction:
    """The fitted model's torque curve at another gravity (``'moon'``, ``'earth'`` or m/s^2)
    and/or entry angle [deg], with the ``level`` confidence band of the model curve and the
    prediction interval of a new measurement (module docstring).

    Defaults: the calibration curves' gravity and entry angle when they all share one, else the
    first curve's (``Prediction.conditions`` says which). An entry angle that cuts deeper than
    the tool's plate raises (:func:`jaxregolith.excavation.check_geometry`); one outside the
    paper's tested range is predicted with a note.
    """
    if not 0.0 < level < 1.0:
        raise InputError(f"level = {level} is outside the valid range (0, 1)")
    curves = result.source_curves
    ref = curves[0]
    names = result.option_names
    conditions = {}
    if gravity is None:
        g = ref.gravity
        conditions["gravity"] = _source(
            [c.gravity for c in curves], "gravities", "m/s^2", curves,
            names.get("predict_gravity", "gravity="),
        )
    else:
        g, conditions["gravity"] = params.resolve_gravity(gravity), "given"
    if entry_angle_deg is None:
        alpha = ref.entry_angle
        conditions["entry_angle"] = _source(
            [math.degrees(c.entry_angle) for c in curves], "entry angles", "deg", curves,
            names.get("predict_entry_angle", "entry_angle_deg="),
        )
    else:
        alpha, conditions["entry_angle"] = math.radians(entry_angle_deg), "given"
    dt = result.problem.lo.dtype
    op = params.Operation(entry_angle=alpha, angular_speed=ref.angular_speed, gravity=g).astype(dt)
    tool = ref.tool.astype(dt)
    check_inputs(result.spec.config, result.soil, tool, op)
    check_geometry(ref.tool, alpha, name=names.get("predict_entry_angle", "entry_angle_deg ="))
    theta = jnp.linspace(-alpha, alpha, n_points, dtype=dt)
    t, se = predict_arrays(
        result.spec,
        result.problem,
        result.arrays.p,
        result.arrays.uncertainty.covariance,
        op,
        tool,
        theta,
    )
    z = NormalDist().inv_cdf(0.5 + level / 2)
    t, se = np.asarray(t), np.asarray(se)
    sigma = float(np.sqrt(result.arrays.uncertainty.sigma2))
    spread = np.sqrt(se * se + sigma * sigma)
    return Prediction(
        theta=np.asarray(theta),
        torque=t,
        se=se,
        lower=t - z * se,
        upper=t + z * se,
        entry_angle=alpha,
        gravity=g,
        sigma=sigma,
        prediction_lower=t - z * spread,
        prediction_upper=t + z * spread,
        level=level,
        conditions=conditions,
        notes=extrapolation_notes(ref.tool, alpha),
    )
