"""The files of a DEM calibration to a shear envelope (:mod:`.dem_shear`):
``calibrated_materials.json`` (readable by ``--materials`` of every DEM command),
``history.csv`` (written by the fit as it goes), ``envelope.csv``, ``calibration.png`` and
``summary.json``; and the whole calibration a command runs."""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.calibrate import dem_shear as ds
from jaxregolith.calibrate.dem_torque import Evaluation, TorqueFit
from jaxregolith.calibrate.dem_torque_files import plot_history
from jaxregolith.io.materials import write_materials
from jaxregolith.scenes.mohr_coulomb import fit_envelope
from jaxregolith.scenes.workflow import git_commit, json_default

__all__ = ["calibrate_to_envelope", "envelope_of", "write_outputs"]

#: Item 4 of issue 14: the calibrated soil's c within max(15 %, two standard errors of the
#: test) and phi within 1.5 deg of the target.
COHESION_TOLERANCE_REL, FRICTION_TOLERANCE_DEG = 0.15, 1.5


def envelope_of(ev: Evaluation) -> dict:
    """The Mohr--Coulomb line through every pour's peaks (``cohesion_Pa``, its standard error,
    ``friction_angle_deg``...), with the spread of each pour's own line (``*_std``)."""
    sig = ev.rotation_deg
    env = fit_envelope(np.tile(sig, ev.torque.shape[0]), ev.torque.ravel()).as_dict()
    own = [fit_envelope(sig, row) for row in ev.torque]
    for key in ("cohesion_Pa", "friction_angle_deg"):
        vals = [getattr(e, key) for e in own]
        env[key + "_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        env[key + "_replicates"] = vals
    return env


def _validation(result) -> dict:
    """The fresh pours' envelope (every point) with the spread of each pour's own line."""
    out = {**result.peak.as_dict()}
    for key in ("cohesion_Pa", "friction_angle_deg"):
        vals = [getattr(pr[0], key) for pr in result.per_replicate]
        out[key + "_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        out[key + "_replicates"] = vals
    bulk = [sp.particle_density * sp.solid_fraction for sp in result.specimens]
    cons = [r.bulk_density_kg_m3 for row in result.runs for r in row]
    out.update(bulk_density_kg_m3=float(np.mean(bulk)),
               bulk_density_kg_m3_std=float(np.std(bulk, ddof=1)) if len(bulk) > 1 else 0.0,
               bulk_density_consolidated_kg_m3=float(np.mean(cons)),
               bulk_density_consolidated_kg_m3_std=float(np.std(cons, ddof=1)),
               peak_shear_stresses_Pa=[[r.peak_Pa for r in row] for row in result.runs],
               particle_steps=int(sum(r.steps for row in result.runs for r in row))
               * int(result.specimens[0].pos.shape[0]))
    return out


def _tolerance(achieved: dict, target: ds.ShearTarget) -> dict:
    c_tol = max(COHESION_TOLERANCE_REL * target.cohesion_Pa, 2 * achieved["cohesion_se_Pa"])
    dc = achieved["cohesion_Pa"] - target.cohesion_Pa
    dphi = achieved["friction_angle_deg"] - target.friction_angle_deg
    return {"cohesion_error_Pa": dc, "cohesion_tolerance_Pa": c_tol,
            "friction_angle_error_deg": dphi, "friction_angle_tolerance_deg": FRICTION_TOLERANCE_DEG,
            "cohesion_within": bool(abs(dc) <= c_tol),
            "friction_angle_within": bool(abs(dphi) <= FRICTION_TOLERANCE_DEG)}


def calibrate_to_envelope(*, spec, target: ds.ShearTarget, names, replicates: int,
                          validation_replicates: int, out, max_iterations: int, command: str,
                          progress=None, workers=1, scheduler=None) -> dict:
    """Pour ``replicates`` specimens (cached in ``out/pours``), fit (state and history in
    ``out``: run again to resume), shear ``validation_replicates`` fresh pours with the
    calibrated materials (``out/validation``), write the files; the summary."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specimens = ds.pour_specimens(spec, replicates, out / "pours")
    fit = ds.fit_shear(spec, specimens, target, names, max_iterations=max_iterations,
                       work=out, progress=progress)
    t_val = time.perf_counter()
    result = ds.validate_shear(spec, fit, validation_replicates, out / "validation",
                               workers=workers, scheduler=scheduler)
    return write_outputs(out, fit, _validation(result), spec=spec, target=target,
                         validation_seeds=[spec.seed + 1000 + k
                                           for k in range(validation_replicates)],
                         validation_wall_s=time.perf_counter() - t_val, command=command,
                         wall_s=time.perf_counter() - t0)


def write_outputs(out: Path, fit: TorqueFit, achieved: dict, *, spec, target, validation_seeds,
                  validation_wall_s: float, command: str, wall_s: float) -> dict:
    """Write the calibration's files into ``out`` (which exists) and return the summary."""
    out = Path(out)
    mats = ds.fitted_spec(spec, fit).mats
    write_materials(out / "calibrated_materials.json", mats)
    sig = np.asarray(spec.normal_stresses, np.float64)
    achieved = {**achieved, **_tolerance(achieved, target)}
    summary = {
        "target": {"kind": "shear", **target.to_dict(), "normal_stresses_Pa": sig.tolist(),
                   "shear_stresses_Pa": target.at(sig).tolist()},
        "fitted": fit.x, "start": {n: float(fit.start.x[k]) for k, n in enumerate(fit.names)},
        "std_errors": fit.std_errors, "correlation": fit.correlation,
        "identifiable": fit.identifiable,
        "achieved": achieved,
        "fit_pours": envelope_of(fit.final), "start_pours": envelope_of(fit.start),
        "seeds": [spec.seed + k for k in range(fit.start.torque.shape[0])],
        "validation_seeds": list(validation_seeds),
        "pour_surface_energy_J_m2": ds.pour_surface_energy(spec),
        "reproduce": ("jaxregolith dem shear --materials calibrated_materials.json "
                      f"--pour-surface-energy {ds.pour_surface_energy(spec):.6g} --bulk-density "
                      f"{spec.bulk_density:g} --scale {spec.scale} --normal-stress "
                      + ",".join(f"{v:g}" for v in spec.normal_stresses)
                      + f" --box-width {spec.width_d:g} --inertial-number "
                      f"{spec.inertial_number:g} --travel {spec.travel_fraction:g} --seed "
                      f"{spec.seed + 1000} --replicates {len(validation_seeds)} "
                      "--out validation_again"),
        "target_reached": bool(achieved["cohesion_within"] and achieved["friction_angle_within"]),
        # a DEM run: one specimen sheared at one normal stress
        "iterations": fit.iterations,
        "dem_runs": (fit.dem_runs + len(validation_seeds)) * sig.size,
        "dem_particle_steps": fit.dem_particle_steps + achieved["particle_steps"],
        "fit_wall_s": fit.wall_s, "validation_wall_s": validation_wall_s, "wall_s": wall_s,
        "converged": fit.converged, "stop_reason": fit.stop_reason,
        "jacobian_scale": fit.jacobian_scale, "estimator": fit.estimator,
        "scale": spec.scale, "box_width_d": spec.width_d, "inertial_number": spec.inertial_number,
        "materials": mats.to_dict(),
        "command": command, "jaxregolith_version": __version__, "commit": git_commit(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    _write_envelope(out / "envelope.csv", fit, achieved, sig, target)
    _plot(out / "calibration.png", fit, achieved, sig, target)
    return summary


def _write_envelope(path: Path, fit: TorqueFit, achieved: dict, sig, target) -> None:
    val = np.asarray(achieved["peak_shear_stresses_Pa"])
    cols = {"normal_stress_Pa": sig, "target_Pa": target.at(sig),
            "start_mean_Pa": fit.start.mean, "fitted_mean_Pa": fit.final.mean,
            "validation_mean_Pa": val.mean(axis=0),
            "validation_std_Pa": val.std(axis=0, ddof=1) if val.shape[0] > 1
            else np.zeros(sig.size)}
    with open(path, "w", newline="") as fh:
        fh.write("# peak shear stress of the pours at each normal stress (synthetic DEM data)\n")
        w = csv.writer(fh)
        w.writerow(cols)
        for row in zip(*cols.values()):
            w.writerow([repr(float(v)) for v in row])


def _plot(path: Path, fit: TorqueFit, achieved: dict, sig, target) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    plot_history(a1, a2, fit, "trial (one shear test per pour and normal stress)")
    s = np.linspace(0.0, 1.05 * float(sig.max()), 50)
    a3.plot(s / 1e3, target.at(s) / 1e3, "k-", lw=2,
            label=f"target: c = {target.cohesion_Pa:.0f} Pa, phi = {target.friction_angle_deg:.1f} deg")
    a3.plot(sig / 1e3, fit.start.mean / 1e3, "s--", label="start (fit pours' mean peaks)")
    val = np.asarray(achieved["peak_shear_stresses_Pa"])
    for k, row in enumerate(val):
        a3.plot(sig / 1e3, row / 1e3, "o", color="C1", alpha=0.6,
                label="calibrated: fresh pours" if k == 0 else None)
    line = achieved["cohesion_Pa"] + s * math.tan(math.radians(achieved["friction_angle_deg"]))
    a3.plot(s / 1e3, line / 1e3, "-", color="C1",
            label=f"their envelope: c = {achieved['cohesion_Pa']:.0f} Pa, "
                  f"phi = {achieved['friction_angle_deg']:.1f} deg")
    a3.set(xlabel="normal stress [kPa]", ylabel="peak shear stress [kPa]",
           title="achieved against target")
    a3.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
