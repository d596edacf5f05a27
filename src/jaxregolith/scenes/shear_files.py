"""The direct shear test's files: shear.csv, envelope.csv, shear.png and summary.json.

* ``shear.csv``: every record of every run -- ``replicate``, ``normal_stress_Pa`` (the target),
  ``displacement_m``, ``shear_stress_Pa``, ``normal_stress_measured_Pa``, ``dilation_m``;
* ``envelope.csv``: one row per run -- replicate, normal stress, peak and residual shear
  stress, the Bond number, the inertial number, the solid fraction and bulk density after
  consolidation, the servo's largest relative error;
* ``shear.png``: the curves and the Mohr--Coulomb lines, with Table 3 beside them;
* ``snapshots/rep<k>_<sigma>Pa.vtu``: each run's particles at the end of the shear, with the
  half of the box each is in (``upper``), for ParaView;
* ``summary.json``: the envelopes (``cohesion_Pa``, ``cohesion_se_Pa``, ``friction_angle_deg``,
  ``friction_angle_se_deg``, ``r2``; ``residual_*``), with ``*_mean`` and ``*_std`` over the
  replicates' own fits when there are several, and the run's provenance and materials.

A test continued with more pours in a folder of its own (``X_s1``, ``X_s2`` made by the same
command with ``--seed 1``, ``--seed 2`` after ``X``) is one test: :func:`group_continuations`
finds them, :func:`pooled_summary` refits the envelopes through every pour's points.
"""

from __future__ import annotations

import csv
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.errors import InputError
from jaxregolith.io import vtk
from jaxregolith.params import read_table
from jaxregolith.scenes.mohr_coulomb import fit_envelope
from jaxregolith.scenes.shear import ShearResult, bond_number
from jaxregolith.scenes.workflow import git_commit, json_default

__all__ = ["write_shear_outputs", "table3"]


def table3() -> list[dict]:
    """Table 3 (JLU-6 direct shear): state, cohesion [Pa], friction angle [deg]."""
    return [{"state": r["state"], "cohesion_Pa": 1e3 * float(r["cohesion_kPa"]),
             "friction_angle_deg": float(r["internal_friction_angle_deg"])}
            for r in read_table("table3_direct_shear")]


def _envelope_stats(result: ShearResult) -> dict:
    out = {}
    out.update(result.peak.as_dict())
    out.update(result.residual.as_dict("residual_"))
    if len(result.per_replicate) > 1:
        # every scalar of one replicate's test, over the replicates' own fits and runs
        per = {}
        for name, idx in (("", 0), ("residual_", 1)):
            for key in ("cohesion_Pa", "cohesion_se_Pa", "friction_angle_deg",
                        "friction_angle_se_deg", "r2"):
                per[f"{name}{key}"] = [getattr(pr[idx], key) for pr in result.per_replicate]
        per["solid_fraction"] = [sp.solid_fraction for sp in result.specimens]
        per["inertial_number_max"] = [max(r.inertial_number for r in row) for row in result.runs]
        per["servo_error_rel_max"] = [max(r.servo_error_rel for r in row) for row in result.runs]
        for key, vals in per.items():
            out[f"{key}_mean"] = float(np.mean(vals))
            out[f"{key}_std"] = float(np.std(vals, ddof=1))
            out[f"{key}_replicates"] = [float(v) for v in vals]
        for key, attr in (("peak_shear_stresses_Pa", "peak_Pa"),
                          ("residual_shear_stresses_Pa", "residual_Pa")):
            table = np.array([[getattr(r, attr) for r in row] for row in result.runs])
            out[f"{key}_mean"] = table.mean(axis=0).tolist()   # one per normal stress
            out[f"{key}_std"] = table.std(axis=0, ddof=1).tolist()
    return out


def write_shear_outputs(out, result: ShearResult, command=None, wall_s=None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec = result.spec
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    with open(out / "shear.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith virtual direct shear (synthetic DEM data); command = {cmd}\n")
        w = csv.writer(fh)
        w.writerow(["replicate", "normal_stress_Pa", "displacement_m", "shear_stress_Pa",
                    "normal_stress_measured_Pa", "dilation_m"])
        for rep, row in enumerate(result.runs):
            for run in row:
                for k in range(run.displacement_m.size):
                    w.writerow([rep, repr(run.normal_stress_Pa), repr(float(run.displacement_m[k])),
                                repr(float(run.shear_stress_Pa[k])),
                                repr(float(run.normal_stress_measured_Pa[k])),
                                repr(float(run.dilation_m[k]))])
    runs = [(rep, run) for rep, row in enumerate(result.runs) for run in row]
    with open(out / "envelope.csv", "w", newline="") as fh:
        fh.write("# one row per run: peak and residual shear stress against the normal stress\n")
        w = csv.writer(fh)
        w.writerow(["replicate", "normal_stress_Pa", "peak_shear_stress_Pa",
                    "residual_shear_stress_Pa", "bond_number", "inertial_number",
                    "solid_fraction", "bulk_density_kg_m3", "servo_error_rel", "steps", "wall_s"])
        for rep, run in runs:
            w.writerow([rep, run.normal_stress_Pa, run.peak_Pa, run.residual_Pa,
                        float(bond_number(spec, run.normal_stress_Pa)), run.inertial_number,
                        run.solid_fraction, run.bulk_density_kg_m3, run.servo_error_rel,
                        run.steps, run.wall_s])
    _plot(out / "shear.png", result)
    for rep, row in enumerate(result.runs):
        for run in row:
            if run.final_pos is not None:
                (out / "snapshots").mkdir(exist_ok=True)
                vtk.write_particles(out / "snapshots" / f"rep{rep}_{run.normal_stress_Pa:g}Pa.vtu",
                                    run.final_pos, result.specimens[rep].radius,
                                    upper=run.final_pos[:, 2] > run.info["shear_plane_z_m"])
    sig = list(spec.normal_stresses)
    summary = {
        **_envelope_stats(result),
        "normal_stresses_Pa": sig,
        "peak_shear_stresses_Pa": [[r.peak_Pa for r in row] for row in result.runs],
        "residual_shear_stresses_Pa": [[r.residual_Pa for r in row] for row in result.runs],
        "bulk_density_kg_m3": spec.bulk_density,
        "bulk_density_consolidated_kg_m3": float(np.mean([r.bulk_density_kg_m3 for _, r in runs])),
        "solid_fraction": float(np.mean([s.solid_fraction for s in result.specimens])),
        "solid_fraction_consolidated": float(np.mean([r.solid_fraction for _, r in runs])),
        "particle_density_kg_m3": [s.particle_density for s in result.specimens],
        "inertial_number_max": float(max(r.inertial_number for _, r in runs)),
        "servo_error_rel_max": float(max(r.servo_error_rel for _, r in runs)),
        "bond_numbers": [float(b) for b in bond_number(spec, sig)],
        "particles": int(result.specimens[0].pos.shape[0]),
        "steps": int(sum(r.steps for _, r in runs)),
        "wall_s": float(wall_s if wall_s is not None else sum(r.wall_s for _, r in runs)),
        # a resumed test: this command's time above, every run's own (in whichever session
        # computed it) here
        "runs_wall_s": float(sum(r.wall_s for _, r in runs)),
        "replicates": len(result.runs),
        "seed": spec.seed, "seeds": [spec.seed + k for k in range(len(result.runs))],
        "scale": spec.scale, "box_width_m": runs[0][1].info["box_width_m"],
        "shear_speeds_m_s": [r.speed_m_s for r in result.runs[0]],
        "materials": spec.mats.to_dict(),
        "table3": table3(),
        "command": cmd, "jaxregolith_version": __version__, "commit": git_commit(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary


def _plot(path, result: ShearResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for rep, row in enumerate(result.runs):
        for k, run in enumerate(row):
            a1.plot(1e3 * run.displacement_m, run.shear_stress_Pa, color=colors[k % len(colors)],
                    lw=0.8, alpha=0.9 if rep == 0 else 0.5,
                    label=f"{run.normal_stress_Pa:g} Pa" if rep == 0 else None)
    a1.set_xlabel("horizontal displacement [mm]")
    a1.set_ylabel("shear stress [Pa]")
    a1.legend(title="normal stress", fontsize=8)
    a1.set_title("shear stress against displacement")
    sig = np.array([r.normal_stress_Pa for row in result.runs for r in row])
    a2.plot(sig, [r.peak_Pa for row in result.runs for r in row], "ko", label="peak (DEM)")
    a2.plot(sig, [r.residual_Pa for row in result.runs for r in row], "k^", mfc="none",
            label="residual (DEM)")
    xs = np.linspace(0.0, 1.05 * sig.max(), 50)
    for env, style, name in ((result.peak, "-", "peak"), (result.residual, "--", "residual")):
        a2.plot(xs, env.cohesion_Pa + xs * math.tan(math.radians(env.friction_angle_deg)),
                "k" + style, lw=1,
                label=f"{name}: c = {env.cohesion_Pa:.0f} Pa, phi = {env.friction_angle_deg:.1f} deg")
    for row, color in zip(table3(), ("tab:blue", "tab:orange", "tab:green")):
        a2.plot(xs, row["cohesion_Pa"] + xs * math.tan(math.radians(row["friction_angle_deg"])),
                color=color, lw=1, alpha=0.8,
                label=f"Table 3 {row['state']}: c = {row['cohesion_Pa']:.0f} Pa, "
                      f"phi = {row['friction_angle_deg']:.1f} deg")
    a2.set_xlabel("normal stress [Pa]")
    a2.set_ylabel("shear stress [Pa]")
    a2.set_xlim(left=0)
    a2.set_ylim(bottom=0)
    a2.legend(fontsize=7)
    spec = result.spec
    a2.set_title(f"Mohr-Coulomb envelope ({spec.scale} scale, {spec.bulk_density:g} kg/m3)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Reading tests back: a test continued in folders of its own is one test
# ---------------------------------------------------------------------------------------------


def read_envelope_rows(folder) -> list[dict]:
    """``folder/envelope.csv``'s rows (strings, as csv gives them)."""
    with open(Path(folder) / "envelope.csv") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def group_continuations(folders) -> dict:
    """Folders by test, in their order: ``X``, ``X_s1``, ``X_s2``... are the test ``X``."""
    groups = {}
    for f in folders:
        groups.setdefault(re.sub(r"_s\d+$", "", Path(f).name), []).append(Path(f))
    return groups


def pooled_summary(folders) -> dict:
    """One test's summary from the folders of one command run with seeds that follow each
    other: the envelopes refitted through every pour's points (as ``dem shear --replicates N``
    fits them), ``cohesion_Pa_std`` and ``friction_angle_deg_std`` over every pour's own fit,
    the cost summed. One folder: its own summary."""
    sums = [json.loads((Path(f) / "summary.json").read_text()) for f in folders]
    if len(sums) == 1:
        return sums[0]
    seeds = [s for summ in sums for s in summ["seeds"]]
    if len(set(seeds)) != len(seeds):
        raise InputError(f"{[Path(f).name for f in folders]}: the same seed twice ({seeds}); "
                         "a continuation needs seeds no other folder used", parameter="folders")
    points = {}  # seed -> [(normal stress, peak, residual)]
    for f, summ in zip(folders, sums):
        for row in read_envelope_rows(f):
            points.setdefault(summ["seeds"][int(row["replicate"])], []).append(
                (float(row["normal_stress_Pa"]), float(row["peak_shear_stress_Pa"]),
                 float(row["residual_shear_stress_Pa"])))
    allp = np.array([p for pts in points.values() for p in pts])
    peak, resid = fit_envelope(allp[:, 0], allp[:, 1]), fit_envelope(allp[:, 0], allp[:, 2])
    out = {**peak.as_dict(), **resid.as_dict("residual_")}
    for key in ("cohesion_Pa", "friction_angle_deg"):
        own = [getattr(fit_envelope(np.array(p)[:, 0], np.array(p)[:, 1]), key)
               for p in points.values()]
        out[f"{key}_std"] = float(np.std(own, ddof=1))
    out.update(replicates=len(points), seeds=sorted(points), bond_numbers=sums[0]["bond_numbers"],
               inertial_number_max=max(s["inertial_number_max"] for s in sums),
               particles=sums[0]["particles"], wall_s=sum(s["wall_s"] for s in sums),
               steps=sum(s["steps"] for s in sums))
    return out
