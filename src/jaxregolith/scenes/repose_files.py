"""The angle-of-repose test's files: summary.json, repose.png (the heap and its profile) and
heap.vtu (the heap's particles, for ParaView)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.io import vtk
from jaxregolith.scenes.repose import ReposeResult, ReposeSpec
from jaxregolith.scenes.workflow import git_commit, json_default

__all__ = ["write_repose_outputs"]


def write_repose_outputs(out, spec: ReposeSpec, result: ReposeResult, command=None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    summary = {
        "angle_of_repose_deg": result.angle_of_repose_deg, "stood": result.stood,
        "heap_height_m": result.heap_height_m, "heap_radius_m": result.heap_radius_m,
        "flank_fit_r_m": list(result.fit_r_m), "settled": result.settled,
        "particles": result.particles, "steps": result.steps, "wall_s": result.wall_s,
        "scale": spec.scale, "cylinder_diameters": spec.cylinder_d, "fill_ratio": spec.fill_ratio,
        "lift_speed_m_s": spec.lift_speed, "seed": spec.seed,
        "materials": spec.mats.to_dict(), "command": cmd, "jaxregolith_version": __version__,
        "commit": git_commit(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    _plot(out / "repose.png", result)
    vtk.write_particles(out / "heap.vtu", result.pos, result.radius)
    return summary


def _plot(path, result: ReposeResult):
    import matplotlib  # deferred: heavy, and one figure per run

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    p = result.pos
    a1.scatter(1e3 * p[:, 0], 1e3 * p[:, 2], s=4, c=p[:, 1], cmap="viridis")
    a1.set_aspect("equal")
    a1.set_xlabel("x [mm]")
    a1.set_ylabel("z [mm]")
    a1.set_title("the heap from the side (colour: y)")
    a2.plot(1e3 * result.ring_r_m, 1e3 * result.ring_top_m, "k.-", lw=0.8, label="top in each ring")
    lo, hi = result.fit_r_m
    if np.isfinite(lo):
        a2.axvspan(1e3 * lo, 1e3 * hi, color="0.9", label="fitted flank")
    a2.set_xlabel("distance from the tube's axis [mm]")
    a2.set_ylabel("heap surface [mm]")
    a2.set_title(f"angle of repose {result.angle_of_repose_deg:.1f} deg"
                 + (" (stood)" if result.stood else ""))
    a2.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
