"""Calibrate the DEM's particle--particle contact parameters to a torque curve by gradient
(issue 14, item 6): the excavation torque of the DEM sweep made to match a given curve.

This module sits above :mod:`jaxregolith.scenes` (it runs digs) and is imported by the command
line only; neither ``dem/`` nor ``scenes/`` imports it.

**The model.** For parameter values x (default the surface energy alone), each of R pours
(seeds; the *same* pours at every iterate: common random numbers) is dug from its bed at x;
its sample-interval mean torque T_r(theta) is interpolated onto the target's rotation angles
inside the dig's range. The fit is to the pours' mean, T(x) = mean_r T_r.

**The gradient** is the default estimator of :func:`~jaxregolith.scenes.dig_gradient.torque_along`
(forward mode, tangent restarted every :data:`~jaxregolith.scenes.dig_gradient.HORIZON_STEPS`
steps), one run per pour that gives the curve and its Jacobian together. It is biased low
(docs/dem-gradients.md: 1.4-8x below the ensemble-mean derivative over the rest of the dig on
the tiny scene), so the Jacobian's *direction per parameter* is used and its *length* is
corrected from the iterates themselves: after each trial step the change of T the step
produced is compared with the change the Jacobian predicted, and the ratio (a secant estimate,
clipped to [1/10, 100]) rescales the Jacobian. Steps are Levenberg--Marquardt steps in
u = log x (positive parameters, bounds by reparametrisation) within a trust region of
``max_step`` in u; a trial that does not lower the objective is rejected (damping x 4,
region / 2). Each trial costs one forward-mode run per pour, which is also the next
iterate's Jacobian when the trial is accepted.

**Noise and uncertainty.** The objective is 0.5 sum_j (T_j - y_j)^2 / s^2, with s^2 the
pooled variance of one pour's curve about the mean (from the start point's pours, fixed for
the fit, so that objectives of different iterates compare). The parameters' covariance is
the sandwich (J'J)^-1 J' S J (J'J)^-1 in u with S_jj = s_j^2 (1/R + 1): the noise of the R
pours' mean and that of the target taken as one more pour of the same process; neighbouring
samples of a curve are correlated, so S is inflated by (1 + rho) / (1 - rho) with rho the
lag-one correlation of the pours' deviations. The fit stops when an accepted step is smaller
than half a standard error in every parameter (steps below the noise are not meaningful),
after two rejections in a row with a step below that, or at ``max_iterations``.

Every trial is logged (:class:`FitLog`: parameters, objective, gradient, DEM particle-steps,
wall time, accepted) and the fit's state written after each, so a fit stopped at any moment
resumes where it was.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxregolith.errors import InputError
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.dig import Rig, setup_rig
from jaxregolith.scenes.dig_gradient import HORIZON_STEPS, torque_along, with_contact

__all__ = ["FIT_NAMES", "DEFAULT_FIT", "Curve", "Evaluation", "evaluate", "TorqueFit",
           "FitLog", "fit_torque_curve", "fit_curve", "with_seed", "pour_rigs", "start_values",
           "fitted_materials", "validate_fit"]

#: The parameters a torque curve can be fitted in (particle--particle, all positive).
FIT_NAMES = ("surface_energy", "static_friction", "rolling_friction")
#: What is fitted by default: the torque curve of one soil identifies the cohesion best.
DEFAULT_FIT = ("surface_energy",)
#: The secant correction of the Jacobian's length is kept within these bounds.
SCALE_RANGE = (0.1, 100.0)


@dataclass(frozen=True)
class Curve:
    """A target torque curve: ``torque_Nm`` at ``rotation_deg`` (degrees from the vertical,
    as the sweep and the calibration CSV schema give them)."""

    rotation_deg: np.ndarray
    torque_Nm: np.ndarray
    source: str = ""

    def __post_init__(self):
        r = np.asarray(self.rotation_deg, np.float64)
        t = np.asarray(self.torque_Nm, np.float64)
        if r.ndim != 1 or r.shape != t.shape or r.size < 2:
            raise InputError(f"a target curve needs two or more (rotation, torque) rows of "
                             f"equal length, got {r.shape} and {t.shape}", parameter="curve")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise InputError("the target curve has non-finite values", parameter="curve")
        if np.any(np.diff(r) <= 0):
            raise InputError("the target curve's rotation_deg must increase", parameter="curve")
        object.__setattr__(self, "rotation_deg", r)
        object.__setattr__(self, "torque_Nm", t)


@dataclass(frozen=True)
class Evaluation:
    """The pours' curves at ``x``: ``torque`` [R, m] at the fit's ``rotation_deg`` [m] and,
    with the gradient, ``jac`` [R, m, P] = d torque / d log x (the restarted estimator)."""

    x: np.ndarray
    rotation_deg: np.ndarray
    torque: np.ndarray
    jac: np.ndarray | None
    particle_steps: int
    wall_s: float

    @property
    def mean(self) -> np.ndarray:
        return self.torque.mean(axis=0)

    def to_dict(self) -> dict:
        return {"x": self.x.tolist(), "rotation_deg": self.rotation_deg.tolist(),
                "torque": self.torque.tolist(),
                "jac": None if self.jac is None else self.jac.tolist(),
                "particle_steps": self.particle_steps, "wall_s": self.wall_s}

    @staticmethod
    def from_dict(d: dict) -> "Evaluation":
        return Evaluation(np.asarray(d["x"]), np.asarray(d["rotation_deg"]),
                          np.asarray(d["torque"]),
                          None if d["jac"] is None else np.asarray(d["jac"]),
                          int(d["particle_steps"]), float(d["wall_s"]))


def _check_names(names) -> tuple:
    names = tuple(names)
    bad = [n for n in names if n not in FIT_NAMES]
    if not names or bad or len(set(names)) != len(names):
        raise InputError(f"fit = {','.join(names) or '(none)'}: give one or more distinct names "
                         f"of {', '.join(FIT_NAMES)}", parameter="fit")
    return names


def dig_rotation_deg(rig: Rig) -> np.ndarray:
    """The rotation [deg] at the middle of each of the sweep's sample intervals."""
    return np.degrees(rig.theta_mid(rig.n_samples))


def fit_angles(rigs, curve: Curve) -> np.ndarray:
    """The target's angles that every pour's dig covers (between its first and last sample's
    middles): where the curves are compared."""
    lo = max(float(dig_rotation_deg(r)[0]) for r in rigs)
    hi = min(float(dig_rotation_deg(r)[-1]) for r in rigs)
    keep = (curve.rotation_deg >= lo - 1e-9) & (curve.rotation_deg <= hi + 1e-9)
    if keep.sum() < 2:
        raise InputError(f"the target curve ({curve.rotation_deg[0]:g} to "
                         f"{curve.rotation_deg[-1]:g} deg) has fewer than two points inside "
                         f"the dig's {lo:.3g} to {hi:.3g} deg: give a curve of the same entry "
                         "angle", parameter="curve")
    return curve.rotation_deg[keep]


def evaluate(rigs, names, x, angles_deg, *, gradient: bool = True,
             horizon: int = HORIZON_STEPS) -> Evaluation:
    """Dig every pour of ``rigs`` at parameter values ``x`` (for ``names``) from its bed, as
    far as ``angles_deg`` reach: the sample-interval torques interpolated at ``angles_deg``
    and, with ``gradient``, their
    derivatives with respect to log x (one forward-mode run per pour, restarted every
    ``horizon`` steps)."""
    names = _check_names(names)
    x = np.asarray(x, np.float64)
    t0 = time.perf_counter()
    torque, jac, steps = [], [], 0
    for rig in rigs:
        p = with_contact(rig.params, names, jnp.asarray(x, rig.dtype))
        state = rig.entered(p)
        rot = dig_rotation_deg(rig)
        # dug only as far as the curve is compared: to the first sample at or past its end
        m = min(int(np.searchsorted(rot, float(np.max(angles_deg)) - 1e-9)) + 1, rot.size)
        rot, n = rot[:m], m * rig.seg
        sens = torque_along(rig, state, p, 0, n, names if gradient else None, horizon=horizon)
        per = sens.torque.reshape(m, rig.seg).mean(axis=1)
        torque.append(np.interp(angles_deg, rot, per))
        if gradient:
            d = sens.d_torque.reshape(m, rig.seg, len(names)).mean(axis=1) * x
            jac.append(np.stack([np.interp(angles_deg, rot, d[:, k])
                                 for k in range(len(names))], axis=1))
        steps += int(rig.idx.size) * (rig.n_relax + rig.n_approach + n) \
            * (1 + (len(names) if gradient else 0))
    return Evaluation(x, np.asarray(angles_deg, np.float64), np.stack(torque),
                      np.stack(jac) if gradient else None, steps, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# Noise, objective, uncertainty
# ---------------------------------------------------------------------------------------------


def _noise(ev: Evaluation):
    """(pooled variance of one pour's curve, per-angle variances [m], lag-one correlation);
    two or more pours (:func:`fit_curve` checks)."""
    dev = ev.torque - ev.mean
    var_j = np.var(ev.torque, axis=0, ddof=1)
    pooled = float(np.mean(var_j))
    a, b = dev[:, :-1].ravel(), dev[:, 1:].ravel()
    rho = float(np.dot(a, b) / math.sqrt(np.dot(a, a) * np.dot(b, b))) if a.size and \
        np.dot(a, a) > 0 and np.dot(b, b) > 0 else 0.0
    return max(pooled, 1e-30), var_j, min(max(rho, 0.0), 0.95)


def _objective(ev: Evaluation, target: np.ndarray, var: float) -> float:
    r = ev.mean - target
    return 0.5 * float(np.dot(r, r)) / var


def _covariance(jac: np.ndarray, var_j: np.ndarray, replicates: int, rho: float):
    """The sandwich covariance of log x (see the module docstring); None when J'J is
    singular."""
    a = jac.T @ jac
    if np.linalg.cond(a) > 1e12:
        return None
    ai = np.linalg.inv(a)
    s = var_j * (1.0 / replicates + 1.0) * (1.0 + rho) / (1.0 - rho)
    return ai @ (jac.T * s) @ jac @ ai


@dataclass
class FitLog:
    """Every trial of a fit, one row each (also written as ``history.csv``)."""

    names: tuple
    rows: list = field(default_factory=list)
    unit: str = "Nm"

    def columns(self) -> list[str]:
        return (["trial", "iteration", "accepted", "objective", f"rms_{self.unit}"]
                + [f"{n}" for n in self.names] + [f"grad_{n}" for n in self.names]
                + ["jacobian_scale", "damping", "dem_particle_steps", "wall_s"])

    def write(self, path: Path) -> None:
        tmp = path.with_name(path.name + ".partial")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns())
            for r in self.rows:
                w.writerow([r[c] for c in self.columns()])
        os.replace(tmp, path)


@dataclass(frozen=True)
class TorqueFit:
    """The fit's result: ``x`` (name -> value), ``std_errors`` and ``correlation`` (from the
    sandwich covariance, None where the Jacobian is singular), the start and final
    evaluations, the log, and the counts."""

    names: tuple
    x: dict
    std_errors: dict | None
    correlation: list | None
    identifiable: bool
    start: Evaluation
    final: Evaluation
    target: np.ndarray
    log: FitLog
    iterations: int
    dem_runs: int
    dem_particle_steps: int
    wall_s: float
    converged: bool
    stop_reason: str
    jacobian_scale: float
    estimator: str


def _state_path(work: Path | None) -> Path | None:
    return None if work is None else Path(work) / "fit_state.json"


def _save_state(work, d: dict) -> None:
    p = _state_path(work)
    if p is None:
        return
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".partial")
    tmp.write_text(json.dumps(d))
    os.replace(tmp, p)


def fit_torque_curve(rigs, curve: Curve, x0, names=DEFAULT_FIT, *, max_iterations: int = 8,
                     max_step: float = math.log(2.0), damping: float = 1e-3,
                     horizon: int = HORIZON_STEPS, work=None, progress=None) -> TorqueFit:
    """Fit ``names`` (start values ``x0``) so that the mean torque curve of the pours ``rigs``
    matches ``curve``; see the module docstring for the method. ``work``: a folder for the
    fit's state and ``history.csv`` (a fit started again with the same folder resumes);
    ``progress``: a callable ``(trial, row)`` told of each trial (a progress bar)."""
    names = _check_names(names)
    if not (isinstance(horizon, int) and horizon >= 1):
        raise InputError(f"horizon = {horizon!r} must be an integer >= 1", parameter="horizon")
    angles = fit_angles(rigs, curve)
    y = np.interp(angles, curve.rotation_deg, curve.torque_Nm)
    return fit_curve(lambda x: evaluate(rigs, names, x, angles, horizon=horizon), y, x0, names,
                     replicates=len(rigs), max_iterations=max_iterations, max_step=max_step,
                     damping=damping, work=work, progress=progress,
                     estimator=f"restarted forward-mode tangent, horizon {horizon} steps; "
                               "Jacobian length corrected by the secant of the steps")


def fit_curve(evaluate_at, y, x0, names, *, replicates: int, max_iterations: int = 8,
              max_step: float = math.log(2.0), damping: float = 1e-3, work=None,
              progress=None, estimator: str = "", unit: str = "Nm") -> TorqueFit:
    """The fit's loop (module docstring) for any ``evaluate_at(x) -> Evaluation`` of
    ``replicates`` pours whose mean is compared with ``y`` (at the evaluation's angles):
    :func:`fit_torque_curve` gives it the DEM digs, :mod:`.dem_shear` the shear tests' peaks
    (``unit``: the observable's, in the log's ``rms_<unit>`` column)."""
    names = tuple(names)
    x0 = np.asarray(x0, np.float64).reshape(-1)
    y = np.asarray(y, np.float64)
    if x0.shape != (len(names),) or not np.all(np.isfinite(x0)) or np.any(x0 <= 0):
        raise InputError(f"x0 = {x0.tolist()}: give one positive start value per fitted "
                         f"parameter ({', '.join(names)})", parameter="x0")
    if replicates < 2:
        raise InputError("replicates = 1: the fit's noise and uncertainty need the spread of "
                         "at least two pours", parameter="replicates")
    if not (isinstance(max_iterations, int) and max_iterations >= 1):
        raise InputError(f"max_iterations = {max_iterations!r} must be an integer >= 1",
                         parameter="max_iterations")
    if not (math.isfinite(max_step) and max_step > 0):
        raise InputError(f"max_step = {max_step!r} must be positive", parameter="max_step")
    log = FitLog(names, unit=unit)
    t_start = time.perf_counter()
    saved = _state_path(work)
    if saved is not None and saved.is_file():
        st = json.loads(saved.read_text())
        if st["names"] != list(names) or not np.allclose(st["target"], y) \
                or len(st["current"]["torque"]) != replicates:
            raise InputError(f"{saved} holds another fit (parameters {st['names']}, "
                             f"{len(st['current']['torque'])} pours, another target): give a "
                             "new folder", parameter="work")
        start, cur = Evaluation.from_dict(st["start"]), Evaluation.from_dict(st["current"])
        log.rows = st["rows"]
        it, lam, region, scale = st["iteration"], st["damping"], st["region"], st["scale"]
        rejected, runs, psteps = st["rejected"], st["dem_runs"], st["dem_particle_steps"]
        done, reason, elapsed = st["done"], st["stop_reason"], st["wall_s"]
    else:
        start = cur = evaluate_at(x0)
        it, lam, region, scale, rejected = 0, damping, max_step, 1.0, 0
        runs, psteps, done, reason, elapsed = replicates, cur.particle_steps, False, "", 0.0
    var, var_j, rho = _noise(start)
    R = replicates

    def cov_of(ev, sc):
        return _covariance(sc * ev.jac.mean(axis=0), var_j, R, rho)

    def record(ev, accepted, sc):
        j = sc * ev.jac.mean(axis=0)
        r = ev.mean - y
        g = j.T @ r / var
        row = {"trial": len(log.rows), "iteration": it, "accepted": int(accepted),
               "objective": _objective(ev, y, var),
               f"rms_{unit}": float(np.sqrt(np.mean(r * r))),
               "jacobian_scale": sc, "damping": lam, "dem_particle_steps": ev.particle_steps,
               "wall_s": ev.wall_s}
        row.update({n: float(ev.x[k]) for k, n in enumerate(names)})
        row.update({f"grad_{n}": float(g[k]) for k, n in enumerate(names)})
        log.rows.append(row)

    def save():
        if work is None:
            return
        _save_state(work, {"names": list(names), "target": y.tolist(), "start": start.to_dict(),
                           "current": cur.to_dict(), "rows": log.rows, "iteration": it,
                           "damping": lam, "region": region, "scale": scale,
                           "rejected": rejected, "dem_runs": runs, "dem_particle_steps": psteps,
                           "done": done, "stop_reason": reason,
                           "wall_s": elapsed + time.perf_counter() - t_start})
        log.write(Path(work) / "history.csv")

    def saved_and_told():  # the trial is on disk before anyone is told of it
        save()
        if progress is not None:
            progress(len(log.rows), log.rows[-1])

    if not log.rows:
        record(cur, True, scale)
        saved_and_told()
    while not done:
        if it >= max_iterations:
            done, reason = True, f"max_iterations = {max_iterations} reached"
            break
        j = scale * cur.jac.mean(axis=0)
        r = cur.mean - y
        a = j.T @ j
        step = -np.linalg.solve(a + lam * np.diag(np.diag(a)) + 1e-30 * np.eye(len(names)),
                                j.T @ r)
        big = float(np.max(np.abs(step)))
        if big > region:
            step *= region / big
        cov = cov_of(cur, scale)
        se = None if cov is None else np.sqrt(np.diag(cov))
        u = np.log(cur.x) + step
        trial = evaluate_at(np.exp(u))
        runs, psteps = runs + R, psteps + trial.particle_steps
        # the secant: how much the step changed the mean curve against what J predicted
        pred = (cur.jac.mean(axis=0)) @ step
        if float(np.dot(pred, pred)) > 0:
            seen = float(np.dot(trial.mean - cur.mean, pred) / np.dot(pred, pred))
            if seen > 0:
                scale = float(np.clip(seen, *SCALE_RANGE))
        small = se is not None and bool(np.all(np.abs(step) < 0.5 * se))
        it += 1
        if _objective(trial, y, var) < _objective(cur, y, var):
            cur, lam, rejected = trial, max(lam / 3.0, 1e-6), 0
            region = min(region * 1.5, max_step)
            record(cur, True, scale)
            if small:
                done, reason = True, "converged: the last step was below half a standard error"
        else:
            lam, region, rejected = lam * 4.0, region / 2.0, rejected + 1
            record(trial, False, scale)
            if small and rejected >= 2:
                done, reason = True, ("converged: two rejected steps in a row, each below half "
                                      "a standard error")
        saved_and_told()
    save()
    cov = cov_of(cur, scale)
    if cov is None:
        se = corr = None
        ident = False
    else:
        sd_u = np.sqrt(np.diag(cov))
        corr = (cov / np.outer(sd_u, sd_u)).tolist()
        se = {n: float(cur.x[k] * sd_u[k]) for k, n in enumerate(names)}
        off = np.abs(np.asarray(corr) - np.eye(len(names)))
        ident = bool(np.all(off < 0.95))
    wall = elapsed + time.perf_counter() - t_start
    return TorqueFit(names, {n: float(cur.x[k]) for k, n in enumerate(names)}, se, corr, ident,
                     start, cur, y, log, it, runs, psteps, wall, reason.startswith("converged"),
                     reason, scale, estimator)


# ---------------------------------------------------------------------------------------------
# Pours
# ---------------------------------------------------------------------------------------------


def with_seed(scene, seed: int):
    """``scene`` with its bed poured from ``seed``."""
    return replace(scene, bed=replace(scene.bed, seed=int(seed)))


def pour_rigs(scene, seeds, cache_dir=None, dtype=jnp.float64) -> list[Rig]:
    """One rig per seed: the scene's bed poured from each (cached in ``cache_dir``)."""
    return [setup_rig(s, prepare_bed(s, cache_dir=cache_dir), dtype)
            for s in (with_seed(scene, k) for k in seeds)]


def start_values(materials, names) -> list[float]:
    """The values of ``names`` in ``materials``' particle--particle contact (a fit's start)."""
    return [materials.particle_contact(n) for n in names]


def fitted_materials(materials, fit: TorqueFit):
    """``materials`` with the fitted particle--particle values (only those: the fit varied the
    particle--particle contact, not the particle--wall one)."""
    return materials.with_particle_contact(fit.x)


def validate_fit(scene, fit: TorqueFit, seeds, cache_dir=None) -> Evaluation:
    """Fresh pours (``seeds``, never used in the fit) of ``scene`` with the fitted materials,
    poured and dug at the fit: their curves at the fit's angles (no gradient)."""
    sc = replace(scene, materials=fitted_materials(scene.materials, fit))
    rigs = pour_rigs(sc, seeds, cache_dir)
    return evaluate(rigs, fit.names, [fit.x[n] for n in fit.names], fit.final.rotation_deg,
                    gradient=False)
