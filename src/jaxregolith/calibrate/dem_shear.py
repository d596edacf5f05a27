"""Calibrate the DEM's particle--particle contact parameters to a direct shear envelope by
gradient (issue 14, items 3-4): the virtual shear box's Mohr--Coulomb line made to match
Table 3's cohesion and friction angle for a JLU-6 state, at that state's Table 2 bulk density
(or a user's table in Table 3's schema).

This module sits above :mod:`jaxregolith.scenes` (it runs shear tests) and is imported by the
command line only.

**The model.** R specimens (seeds; poured once at the start materials and the state's bulk
density, then held: common random numbers, as the torque fit holds its beds) are each
consolidated and sheared at every normal stress sigma_j of the test at the trial values x.
The fit compares the pours' mean peak shear stress tau_j(x) with the target line at the same
stresses, y_j = c + sigma_j tan(phi): matching four points on the line is matching its
intercept and slope, with the points' own noise as weights.

**The gradient** is the restarted forward-mode estimator of
:func:`~jaxregolith.scenes.shear_gradient.shear_sensitivity` (the dig's, 100 steps; two
passes, so a trial costs about one plain test per pour and normal stress), with the platen
held as the servo moved it (``constant_stress=True``: the servo's part taken out along the
pours' envelope; benchmarks/shear_gradient_quality.py compares the two against finite
differences of the ensemble mean, docs/dem-shear-calibration.md), and its length corrected
from the steps by the
secant of :func:`~.dem_torque.fit_curve`, whose loop (Levenberg--Marquardt in log x, trust
region, rejected trials, the sandwich covariance, resume) this fit shares.

**What c and phi can separate.** Two numbers: two parameters at most. The default fits the
surface energy (mostly c) and the static friction (mostly phi); the rolling friction moves phi
too, and with all three the fit reports the pair it cannot separate (``identifiable: false``,
the correlation); the angle of repose or the penetration resistance is the third observable
that would separate them (docs/dem-shear-calibration.md).

**Validation.** Fresh pours (seeds ``seed + 1000``..., never used in the fit), poured as the
fit's were (at the start's surface energy: the specimens are held through the fit, and a
stickier pour is a looser one, so the pour's surface energy is part of the calibrated soil's
recipe) and sheared with the calibrated materials, as ``dem shear --materials
calibrated_materials.json --pour-surface-energy G0`` would (the summary gives the command):
their envelope (every point, and each pour's own for the spread) is ``achieved``. Poured at
the calibrated surface energy instead, the tiny box's fresh pours came out looser and weaker
(docs/dem-shear-calibration.md).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from jaxregolith.calibrate.dem_torque import (FIT_NAMES, Evaluation, TorqueFit,  # noqa: F401
                                              _check_names, fit_curve)
from jaxregolith.errors import InputError
from jaxregolith.scenes.mohr_coulomb import fit_envelope
from jaxregolith.scenes.shear import ShearSpec, prepare_specimen, run_shear, shear_once
from jaxregolith.scenes.shear_gradient import HORIZON_STEPS, shear_sensitivity, with_values
from jaxregolith.scenes.shear_files import table3

__all__ = ["FIT_NAMES", "DEFAULT_FIT", "ShearTarget", "table3_target", "read_targets",
           "evaluate_shear", "fit_shear", "validate_shear"]

#: Two numbers (c, phi) identify two parameters: the surface energy and the static friction.
DEFAULT_FIT = ("surface_energy", "static_friction")


@dataclass(frozen=True)
class ShearTarget:
    """A Mohr--Coulomb target: cohesion [Pa], friction angle [deg], the bulk density [kg/m^3]
    the specimens are made to, and where it came from."""

    cohesion_Pa: float
    friction_angle_deg: float
    bulk_density_kg_m3: float
    source: str = ""

    def __post_init__(self):
        for name, v, lo, hi in (("cohesion_Pa", self.cohesion_Pa, 0.0, 1e6),
                                ("friction_angle_deg", self.friction_angle_deg, 1.0, 80.0),
                                ("bulk_density_kg_m3", self.bulk_density_kg_m3, 500.0, 3000.0)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise InputError(f"target {name} = {v!r} ({self.source}): must be a finite "
                                 f"number in [{lo:g}, {hi:g}]", parameter=name)

    def at(self, sigma) -> np.ndarray:
        """The target line's shear stress [Pa] at normal stresses ``sigma`` [Pa]."""
        s = np.asarray(sigma, np.float64)
        return self.cohesion_Pa + s * math.tan(math.radians(self.friction_angle_deg))

    def to_dict(self) -> dict:
        return {"cohesion_Pa": self.cohesion_Pa, "friction_angle_deg": self.friction_angle_deg,
                "bulk_density_kg_m3": self.bulk_density_kg_m3, "source": self.source}


def _from_rows(rows, state: str, density: float, source: str) -> ShearTarget:
    for r in rows:
        if r.get("state") == state:
            try:
                c, phi = 1e3 * float(r["cohesion_kPa"]), float(r["internal_friction_angle_deg"])
            except (KeyError, ValueError):
                raise InputError(f"{source}: the row of state {state!r} needs numbers in "
                                 "cohesion_kPa and internal_friction_angle_deg",
                                 parameter="targets") from None
            return ShearTarget(c, phi, density, f"{source}, {state}")
    raise InputError(f"{source} has no row for state {state!r} (have: "
                     f"{', '.join(r.get('state', '?') for r in rows)})", parameter="state")


def table3_target(state: str, bulk_density: float) -> ShearTarget:
    """Table 3's c and phi of ``state`` at ``bulk_density`` (Table 2's for that state)."""
    rows = [{"state": r["state"], "cohesion_kPa": r["cohesion_Pa"] / 1e3,
             "internal_friction_angle_deg": r["friction_angle_deg"]} for r in table3()]
    return _from_rows(rows, state, bulk_density, "Table 3 (Jin et al. 2025)")


def read_targets(path, state: str, bulk_density: float) -> ShearTarget:
    """A user's table in Table 3's schema (``state``, ``cohesion_kPa``,
    ``internal_friction_angle_deg``; lines starting with ``#`` skipped)."""
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(ln for ln in fh if ln.strip() and not ln.startswith("#")))
    except OSError as exc:
        raise InputError(f"--targets {path}: cannot read it ({exc.strerror})",
                         parameter="targets") from None
    return _from_rows(rows, state, bulk_density, str(path))


def evaluate_shear(spec: ShearSpec, specimens, names, x, *, gradient: bool = True,
                   horizon: int = HORIZON_STEPS, constant_stress: bool = False) -> Evaluation:
    """Shear every specimen at every normal stress of ``spec`` at values ``x`` of ``names``:
    the peaks ``torque`` [R, S] (the fit's observable; ``rotation_deg`` holds the normal
    stresses [Pa]) and, with ``gradient``, ``jac`` [R, S, P] = d peak / d log x: the
    estimator's with the platen held (the default), or with ``constant_stress`` at constant
    normal stress along the slope of these pours' envelope (docs/dem-shear-calibration.md
    compares them)."""
    names = _check_names(names)
    x = np.asarray(x, np.float64)
    at = with_values(spec, names, x)
    sig = np.asarray(spec.normal_stresses, np.float64)
    t0 = time.perf_counter()
    peaks, sens, steps = [], [], 0
    for sp in specimens:
        row = []
        for s in sig:
            if gradient:
                se = shear_sensitivity(at, sp, float(s), names, horizon=horizon)
                sens.append(se)
                run = se.run
            else:
                run = shear_once(at, sp, float(s))
            row.append(run.peak_Pa)
            # the plain test, and the restart blocks run again in forward mode (1 + P each)
            again = int(np.isfinite(se.d_tau[:, 0]).sum()) * spec.servo_steps if gradient else 0
            steps += (run.steps + again * (1 + len(names))) * sp.pos.shape[0]
        peaks.append(row)
    peaks = np.asarray(peaks)
    jac = None
    if gradient:
        slope = None if not constant_stress else math.tan(math.radians(
            fit_envelope(np.tile(sig, len(specimens)), peaks.ravel()).friction_angle_deg))
        jac = np.stack([se.peak(slope)[1] * x for se in sens]).reshape(
            len(specimens), sig.size, len(names))
    return Evaluation(x, sig, peaks, jac, steps, time.perf_counter() - t0)


def pour_specimens(spec: ShearSpec, replicates: int, cache_dir=None) -> list:
    """The fit's specimens: pours ``spec.seed`` .. ``+ replicates - 1`` at ``spec``'s
    materials and bulk density (cached in ``cache_dir``)."""
    return [prepare_specimen(spec, k, cache_dir=cache_dir) for k in range(replicates)]


def fit_shear(spec: ShearSpec, specimens, target: ShearTarget, names=DEFAULT_FIT, *,
              max_iterations: int = 8, max_step: float = math.log(2.0),
              horizon: int = HORIZON_STEPS, constant_stress: bool = False, work=None,
              progress=None) -> TorqueFit:
    """Fit ``names`` (from ``spec``'s materials) so that the mean peak shear stress of the
    ``specimens`` at ``spec``'s normal stresses lies on ``target``'s line (module
    docstring); ``work``: the fit's state and ``history.csv`` (resumable)."""
    names = _check_names(names)
    if abs(spec.bulk_density - target.bulk_density_kg_m3) > 1e-9 * target.bulk_density_kg_m3:
        raise InputError(f"the specimens' bulk density {spec.bulk_density:g} kg/m^3 is not the "
                         f"target's {target.bulk_density_kg_m3:g}", parameter="bulk_density")
    x0 = [spec.mats.particle_contact(n) for n in names]
    if any(v <= 0 for v in x0):
        raise InputError(f"start values {x0} of {', '.join(names)} must be positive (the fit "
                         "works in their logarithm)", parameter="x0")
    y = target.at(spec.normal_stresses)
    how = ("at constant normal stress along the pours' envelope" if constant_stress
           else "the platen held")
    return fit_curve(lambda x: evaluate_shear(spec, specimens, names, x, horizon=horizon,
                                              constant_stress=constant_stress), y,
                     x0, names, replicates=len(specimens), max_iterations=max_iterations,
                     max_step=max_step, work=work, progress=progress, unit="Pa",
                     estimator=f"restarted forward-mode tangent through the shear (two "
                               f"passes), horizon {horizon} steps, {how}; Jacobian length "
                               "corrected by the secant of the steps")


def fitted_spec(spec: ShearSpec, fit: TorqueFit) -> ShearSpec:
    """``spec`` with the calibrated particle--particle values."""
    return with_values(spec, fit.names, [fit.x[n] for n in fit.names])


def pour_surface_energy(spec: ShearSpec) -> float:
    """The surface energy [J/m^2] the fit's specimens were poured with (the start's): part of
    the calibrated soil's recipe, because a stickier pour is a looser one."""
    if spec.pour_surface_energy is not None:
        return float(spec.pour_surface_energy)
    return spec.mats.particle_particle.surface_energy_J_m2


def validate_shear(spec: ShearSpec, fit: TorqueFit, replicates: int, out, *, workers=1,
                   scheduler=None, progress=False):
    """Fresh pours (seeds ``spec.seed + 1000``...), poured as the fit's were (at
    :func:`pour_surface_energy`) and sheared with the calibrated materials, as
    ``dem shear --materials calibrated_materials.json --pour-surface-energy G0`` would (runs
    saved in ``out``: resumable): the test's :class:`~jaxregolith.scenes.shear.ShearResult`."""
    val = replace(fitted_spec(spec, fit), seed=spec.seed + 1000,
                  pour_surface_energy=pour_surface_energy(spec))
    return run_shear(val, out, replicates=replicates, workers=workers, scheduler=scheduler,
                     progress=progress)
