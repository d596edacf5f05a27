"""The files of a DEM torque-curve calibration (:mod:`.dem_torque`): ``calibrated_materials.json``
(readable by ``--materials`` of every DEM command), ``history.csv`` (written by the fit as it
goes), ``curves.csv``, ``calibration.png`` and ``summary.json``."""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.calibrate import dem_torque as dt
from jaxregolith.calibrate.dem_torque import Evaluation, TorqueFit, fitted_materials
from jaxregolith.io.materials import write_materials
from jaxregolith.scenes.workflow import git_commit, json_default

__all__ = ["curve_stats", "write_calibration_outputs", "calibrate_to_curve", "plot_history"]


def curve_stats(ev: Evaluation) -> dict:
    """Peak and mean torque of each pour's curve at the fit's angles, and their mean, std."""
    peak = ev.torque.max(axis=1)
    mean = ev.torque.mean(axis=1)
    out = {}
    for name, v in (("peak_torque_Nm", peak), ("mean_torque_Nm", mean)):
        out[name] = float(np.mean(v))
        out[name + "_std"] = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
    return out


def _gap(ev: Evaluation, target: np.ndarray) -> dict:
    """RMS difference [N m] of each pour's curve and of their mean to the target."""
    per = np.sqrt(np.mean((ev.torque - target) ** 2, axis=1))
    return {"rms_gap_Nm": float(np.sqrt(np.mean((ev.mean - target) ** 2))),
            "rms_gap_per_pour_Nm": per.tolist()}


def calibrate_to_curve(*, scene, curve: dt.Curve, names, seeds, validation_seeds, out,
                       max_iterations: int, command: str, progress=None) -> dict:
    """The whole calibration a command runs: pour ``seeds`` (cached in ``out/beds``), fit
    (state and history in ``out``: run again to resume), dig fresh pours
    ``validation_seeds`` with the calibrated materials, write the files; the summary."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rigs = dt.pour_rigs(scene, seeds, out / "beds")
    x0 = dt.start_values(scene.materials, names)
    fit = dt.fit_torque_curve(rigs, curve, x0, names, max_iterations=max_iterations, work=out,
                              progress=progress)
    validation = dt.validate_fit(scene, fit, validation_seeds, out / "beds")
    return write_calibration_outputs(out, fit, validation, scene=scene, curve_path=curve.source,
                                     seeds=seeds, validation_seeds=validation_seeds,
                                     command=command, wall_s=time.perf_counter() - t0)


def write_calibration_outputs(out: Path, fit: TorqueFit, validation: Evaluation, *, scene,
                              curve_path, seeds, validation_seeds, command: str,
                              wall_s: float) -> dict:
    """Write the calibration's files into ``out`` (which exists) and return the summary."""
    out = Path(out)
    mats = fitted_materials(scene.materials, fit)
    write_materials(out / "calibrated_materials.json", mats)
    y = fit.target
    _write_curves(out / "curves.csv", fit, validation)
    peak_t = float(np.max(y))
    val = curve_stats(validation)
    summary = {
        "target": {"kind": "torque", "curve": str(curve_path),
                   "rotation_deg": fit.final.rotation_deg.tolist(), "torque_Nm": y.tolist(),
                   "peak_torque_Nm": peak_t, "mean_torque_Nm": float(np.mean(y))},
        "fitted": fit.x, "start": {n: float(fit.start.x[k]) for k, n in enumerate(fit.names)},
        "std_errors": fit.std_errors, "correlation": fit.correlation,
        "identifiable": fit.identifiable,
        "achieved": {**val, **_gap(validation, y),
                     "peak_torque_ratio": val["peak_torque_Nm"] / peak_t if peak_t else math.nan},
        "fit_pours": {**curve_stats(fit.final), **_gap(fit.final, y)},
        "start_pours": {**curve_stats(fit.start), **_gap(fit.start, y)},
        "seeds": list(seeds), "validation_seeds": list(validation_seeds),
        "iterations": fit.iterations, "dem_runs": fit.dem_runs + len(validation_seeds),
        "dem_particle_steps": fit.dem_particle_steps + validation.particle_steps,
        "fit_wall_s": fit.wall_s, "validation_wall_s": validation.wall_s, "wall_s": wall_s,
        "converged": fit.converged, "stop_reason": fit.stop_reason,
        "jacobian_scale": fit.jacobian_scale, "estimator": fit.estimator,
        "scene": scene.to_dict(), "materials": mats.to_dict(),
        "command": command, "jaxregolith_version": __version__, "commit": git_commit(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    _plot(out / "calibration.png", fit, validation)
    return summary


def _write_curves(path: Path, fit: TorqueFit, validation: Evaluation) -> None:
    cols = {"rotation_deg": fit.final.rotation_deg, "target_Nm": fit.target,
            "start_mean_Nm": fit.start.mean, "fitted_mean_Nm": fit.final.mean,
            "validation_mean_Nm": validation.mean,
            "validation_std_Nm": (validation.torque.std(axis=0, ddof=1)
                                  if validation.torque.shape[0] > 1
                                  else np.zeros_like(validation.mean))}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in zip(*cols.values()):
            w.writerow([repr(float(v)) for v in row])


def plot_history(a1, a2, fit: TorqueFit, trial_label: str) -> None:
    """A fit's objective per trial (accepted and rejected) on ``a1``, its parameters on
    ``a2`` (the torque and the shear calibrations' first two panels)."""
    rows = fit.log.rows
    trial = [r["trial"] for r in rows]
    ok = [bool(r["accepted"]) for r in rows]
    obj = [r["objective"] for r in rows]
    a1.semilogy(trial, obj, "-", color="0.6")
    a1.semilogy([t for t, k in zip(trial, ok) if k], [o for o, k in zip(obj, ok) if k], "o",
                label="accepted")
    a1.semilogy([t for t, k in zip(trial, ok) if not k], [o for o, k in zip(obj, ok) if not k],
                "x", label="rejected")
    a1.set(xlabel=trial_label, ylabel="objective  0.5 sum r^2 / s^2", title="objective")
    a1.legend()
    for n in fit.names:
        a2.plot(trial, [r[n] for r in rows], "o-", label=n)
    a2.set(xlabel="trial", ylabel="parameter value", yscale="log", title="parameters")
    a2.legend()


def _plot(path: Path, fit: TorqueFit, validation: Evaluation) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    plot_history(a1, a2, fit, "trial (one DEM run per pour)")
    th = fit.final.rotation_deg
    a3.plot(th, fit.target, "k-", lw=2, label="target")
    a3.plot(th, fit.start.mean, "--", label="start (fit pours' mean)")
    m = validation.mean
    sd = (validation.torque.std(axis=0, ddof=1) if validation.torque.shape[0] > 1
          else np.zeros_like(m))
    a3.plot(th, m, "-", label="calibrated: fresh pours' mean")
    a3.fill_between(th, m - sd, m + sd, alpha=0.3, label="+- 1 sd over fresh pours")
    a3.set(xlabel="rotation theta [deg]", ylabel="torque [N m]", title="achieved against target")
    a3.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
