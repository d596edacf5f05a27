"""The penetration test's files: penetration.csv, penetration.png and summary.json.

* ``penetration.csv``: every record of every replicate -- ``replicate``, ``depth_m`` (the cone
  base below the bed's surface), ``resistance_kPa`` (the cone index), ``shaft_force_N``,
  ``floor_force_N``;
* ``penetration.png``: resistance against depth, each replicate and their mean, with Table 4;
* ``snapshots/rep<k>_<depth>mm.vtu`` and ``snapshots/series.pvd``: the particles (with their
  displacement) at the start and near each of Table 4's depths, for ParaView;
* ``summary.json``: ``resistance_kPa`` at Table 4's depths (the replicates' mean, with
  ``resistance_kPa_std`` and the per-replicate lists when there are several), Table 4's rows,
  the wall and floor effect, the penetrometer, the cost and the materials.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.io import vtk
from jaxregolith.params import read_table
from jaxregolith.scenes.penetration import ASABE_CONE, TABLE4_DEPTHS_M, PenetrationSpec
from jaxregolith.scenes.workflow import git_commit, json_default

__all__ = ["write_penetration_outputs", "table4"]


def table4() -> dict:
    """Table 4 (JLU-6 penetration resistance): depth [m] and resistance [kPa] per state."""
    rows = read_table("table4_penetration_resistance")
    out = {"depth_m": [0.01 * float(r["depth_cm"]) for r in rows]}
    for state in ("loose", "medium", "dense"):
        out[state] = [float(r[f"{state}_kPa"]) for r in rows]
    return out


def write_penetration_outputs(out, spec: PenetrationSpec, runs: list, command=None,
                              wall_s=None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    with open(out / "penetration.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith virtual cone penetration (synthetic DEM data); command = {cmd}\n")
        w = csv.writer(fh)
        w.writerow(["replicate", "depth_m", "resistance_kPa", "shaft_force_N", "floor_force_N"])
        for rep, run in enumerate(runs):
            for k in range(run.depth_m.size):
                w.writerow([rep, repr(float(run.depth_m[k])), repr(float(run.resistance_kPa[k])),
                            repr(float(run.shaft_force_N[k])), repr(float(run.floor_force_N[k]))])
    depths = [d for d in TABLE4_DEPTHS_M if d <= spec.max_depth + 1e-12]
    per = np.array([run.at_depths(depths) for run in runs])
    summary = {
        "depths_m": depths,
        "resistance_kPa": per.mean(axis=0).tolist(),
        "table4": table4(),
        "particles": runs[0].particles,
        "steps": int(sum(r.steps for r in runs)),
        "wall_s": float(wall_s if wall_s is not None else sum(r.wall_s for r in runs)),
        # a resumed test: this command's time above, every run's own (in whichever session
        # computed it) here
        "runs_wall_s": float(sum(r.wall_s for r in runs)),
        "replicates": len(runs),
        "seed": spec.seed, "seeds": [spec.seed + k for k in range(len(runs))],
        "bulk_density_kg_m3": spec.bulk_density,
        "solid_fraction": float(np.mean([r.solid_fraction for r in runs])),
        "particle_density_kg_m3": [r.particle_density for r in runs],
        "penetrometer": {"standard": "ASABE S313.3 (small cone)" if _is_asabe(spec) else "custom",
                         "base_diameter_m": spec.base_diameter,
                         "cone_angle_deg": spec.cone_angle_deg,
                         "shaft_diameter_m": spec.shaft_diameter, "speed_m_s": spec.speed},
        "max_depth_m": spec.max_depth, "cell_width_m": spec.width,
        "cell_width_cones": spec.width_cones, "bed_height_m": spec.bed_height,
        "floor_clearance_m": spec.floor_clearance_d * spec.d_max,
        "floor_displacement_d": [r.floor_displacement_d for r in runs],
        "edge_displacement_d": [r.edge_displacement_d for r in runs],
        "floor_load_share": [r.floor_load_share for r in runs],
        "scale": spec.scale, "gravity_m_s2": spec.gravity,
        "materials": spec.mats.to_dict(),
        "command": cmd, "jaxregolith_version": __version__, "commit": git_commit(),
    }
    if len(runs) > 1:
        summary["resistance_kPa_std"] = per.std(axis=0, ddof=1).tolist()
        summary["resistance_kPa_replicates"] = per.tolist()
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    _plot(out / "penetration.png", spec, runs)
    _snapshots(out / "snapshots", spec, runs)
    return summary


def _snapshots(folder: Path, spec: PenetrationSpec, runs: list) -> None:
    """Each replicate's particles at its snapshot depths, with their displacement since the
    start (periodic images taken back), and one ParaView series (time: the push's, in s)."""
    entries = []
    for rep, run in enumerate(runs):
        if run.snapshot_pos is None:
            continue
        folder.mkdir(parents=True, exist_ok=True)
        p0 = run.snapshot_pos[0]
        cell = np.array([spec.width, spec.width])
        for depth, pos in zip(run.snapshot_depth_m, run.snapshot_pos):
            disp = pos - p0
            disp[:, :2] -= np.round(disp[:, :2] / cell) * cell
            name = f"rep{rep}_{1e3 * depth:+06.1f}mm.vtu"
            vtk.write_particles(folder / name, pos, run.radius, displacement=disp)
            t = (depth - run.snapshot_depth_m[0]) / spec.speed
            entries.append((t, folder / name, rep))
    if entries:
        vtk.write_series(folder / "series.pvd", entries)


def _is_asabe(spec: PenetrationSpec) -> bool:
    return all(abs(getattr(spec, k) - v) <= 1e-12 for k, v in ASABE_CONE.items())


def _plot(path, spec: PenetrationSpec, runs: list):
    import matplotlib  # deferred: heavy, and one figure per run

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
    for rep, run in enumerate(runs):
        ax.plot(run.resistance_kPa, 1e2 * run.depth_m, color="0.6", lw=0.7,
                label="DEM, each pour" if rep == 0 else None)
    if len(runs) > 1:
        grid = np.linspace(0.0, spec.max_depth, 200)
        mean = np.mean([np.interp(grid, r.depth_m, r.resistance_kPa, left=0.0) for r in runs],
                       axis=0)
        ax.plot(mean, 1e2 * grid, "k", lw=1.5, label=f"DEM, mean of {len(runs)}")
    t4 = table4()
    for state, color in (("loose", "tab:blue"), ("medium", "tab:orange"), ("dense", "tab:green")):
        ax.plot(t4[state], [1e2 * d for d in t4["depth_m"]], "o-", color=color, ms=4, lw=1,
                label=f"Table 4 {state}")
    ax.invert_yaxis()
    ax.set_xlabel("penetration resistance (cone index) [kPa]")
    ax.set_ylabel("depth of the cone base [cm]")
    ax.set_xlim(left=0)
    ax.set_title(f"cone penetration, {spec.scale} scale, {spec.bulk_density:g} kg/m3")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
