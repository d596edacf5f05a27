"""One excavation case from its inputs to its files: the workflow behind ``dem excavate``.

:func:`run_one` makes the scene (checking every input before anything is written), pours or
reads the cached bed, runs the sweep with checkpoints (an interrupted case resumes from the
last one), and writes into its output folder:

* ``torque.csv`` -- the torque curve in the calibration loader's schema
  (:mod:`jaxregolith.io.torque_csv`), with force components and provenance metadata;
* ``torque.png`` -- torque and force against the rotation angle;
* ``snapshots/*.vtu`` + ``snapshots/series.pvd`` -- particles and the shovel at entry,
  mid-sweep and exit, for ParaView (the series lists every snapshot of every session);
* ``profile.csv`` -- the trench profile across and along the bed;
* ``summary.json`` -- ``peak_torque_Nm``, ``sampled_mass_kg``, ``particles``, ``steps``,
  ``wall_s`` (stepping), ``total_wall_s`` (every session, set-up included), ``sessions``,
  ``snapshots``, work, the scene, the bed and the provenance;
* ``checkpoint/`` -- the run's checkpoint and the settled bed.

The engine's float type is the process's: the command line and study workers switch float64
on where the process starts (``jax_enable_x64``); this module never changes it.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith.errors import InputError
from jaxregolith.io import vtk
from jaxregolith.io.torque_csv import write_torque_csv
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes import shovel as sh
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.shovel_mesh import shovel_triangles
from jaxregolith.scenes.dig import SweepResult, run_sweep
from jaxregolith.scenes.plots import plot_sweep

__all__ = ["run_one", "write_outputs", "git_commit", "json_default", "check_out_dir"]


def json_default(o):
    """``json.dumps`` fallback for NumPy arrays and scalars."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


@functools.cache
def git_commit() -> str:
    """The source checkout's commit (``unknown`` outside a git checkout), read once per process
    (:func:`run_one` reads it at its start: the checkout may move on during a long run)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=Path(__file__).parent, timeout=10,
                              check=True).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def check_out_dir(out) -> Path:
    """``out`` as an output folder: an :class:`InputError` if it is an existing file."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"output folder {out} exists and is not a directory; give a new or "
                         "an existing directory")
    return out


def run_one(entry_angle_deg, bulk_density, gravity, scale, out, *, method="paper",
            cull_margin_d: float | None = ex.DEFAULT_CULL_MARGIN_D, seed=0, progress=True,
            bed_entry_angle_deg=None, command=None, bed_cache=None, snapshots=True,
            checkpoint_every_samples: int = 5, materials=None, scene_overrides=None) -> dict:
    """Run one sweep and write every output into ``out``; returns the summary dict.

    ``cull_margin_d``: culling margin in mean diameters (default
    :data:`~.excavation.DEFAULT_CULL_MARGIN_D`, as :func:`~.excavation.make_scene`; None:
    every particle simulated). ``bed_cache``: folder of cached beds (default
    ``out/checkpoint``). ``materials``: a :class:`~jaxregolith.io.materials.Materials`
    (default: Table 5 at the scale). ``scene_overrides``: more
    :class:`~.excavation.ExcavationScene` fields (``make_scene``'s ``overrides``; a scene
    file's angular speed and time step). Inputs are checked before ``out`` is created.
    """
    t_all = time.perf_counter()
    out = check_out_dir(out)
    git_commit()  # the commit this process's code came from, before the checkout can move
    scene = ex.make_scene(entry_angle_deg, bulk_density, gravity, scale, method=method, seed=seed,
                          bed_entry_angle_deg=bed_entry_angle_deg, cull_margin_d=cull_margin_d,
                          materials=materials, **(scene_overrides or {}))
    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoint"
    bed = prepare_bed(scene, cache_dir=bed_cache or ckpt, progress=progress)
    snap_dir = out / "snapshots"

    def snapshot(tag, pos, theta):
        if snapshots:
            _write_snapshot(snap_dir, scene, bed, tag, pos, theta)

    res = run_sweep(scene, bed, checkpoint_dir=ckpt, progress=progress, snapshot_fn=snapshot,
                    checkpoint_every_samples=checkpoint_every_samples, session_start=t_all)
    t_swept = time.perf_counter()
    if snapshots:
        _write_series(snap_dir, scene, res.info["snapshots"])
    summary = write_outputs(out, scene, bed, res, command=command)
    # every session's time up to the sweep's end, plus this one's writing of the outputs
    summary["total_wall_s"] = res.info["total_wall_s"] + (time.perf_counter() - t_swept)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary


def _write_snapshot(snap_dir: Path, scene, bed, tag, pos, theta) -> None:
    snap_dir.mkdir(exist_ok=True)
    tool = sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                           pivot_xy=(0.5 * bed.length, 0.5 * bed.width))
    vtk.write_particles(snap_dir / f"particles_{tag}.vtu", pos, bed.radius)
    v, t = shovel_triangles(tool, theta=float(theta))
    vtk.write_mesh(snap_dir / f"shovel_{tag}.vtu", v, t)


def _write_series(snap_dir: Path, scene, taken) -> None:
    """``series.pvd`` for every snapshot taken (in any session), in time order."""
    entries = []
    for s in taken:
        time_s = (s["theta_rad"] + scene.entry_angle) / scene.angular_speed
        for part, name in enumerate((f"particles_{s['tag']}.vtu", f"shovel_{s['tag']}.vtu")):
            if (snap_dir / name).is_file():
                entries.append((time_s, snap_dir / name, part))
    if entries:
        vtk.write_series(snap_dir / "series.pvd", sorted(entries, key=lambda e: (e[0], e[2])))


def write_outputs(out, scene, bed, res: SweepResult, command=None) -> dict:
    """torque.csv (calibration schema), profile.csv, torque.png and summary.json in ``out``."""
    out = Path(out)
    tool = sh.paper_dimensions()
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    meta = {"entry_angle_deg": math.degrees(scene.entry_angle), "gravity_m_s2": scene.gravity,
            "angular_speed_deg_s": math.degrees(scene.angular_speed),
            "tool_width_m": tool.width, "tool_length_m": tool.length,
            "tool_radius_m": tool.radius, "density_kg_m3": bed.bulk_density}
    text = {"source": "dem", "model": "jaxregolith DEM virtual test bed (synthetic data)",
            "command": cmd, "jaxregolith_version": __version__, "git_commit": git_commit(),
            "scale": scene.scale,
            "particles": str(res.particles), "particle_density_kg_m3": f"{bed.particle_density:.6g}",
            "solid_fraction": f"{bed.solid_fraction:.6g}",
            "mean_diameter_m": f"{2 * scene.bed.radius_mean:g}",
            "shear_modulus_Pa": f"{scene.materials.particle.shear_modulus_Pa:g}",
            "surface_energy_J_m2": f"{scene.surface_energy:g}",
            "static_friction": f"{scene.materials.particle_particle.static_friction:g}",
            "rolling_friction": f"{scene.materials.particle_particle.rolling_friction:g}",
            "materials": scene.materials.name or "(a materials file)", "rolling": scene.rolling,
            "cull_margin_m": str(scene.cull_margin), "complete": str(res.info["complete"]),
            "torque_sign": "positive opposes the rotation (drive torque)",
            "sampling": f"mean over {scene.sample_deg:g} deg intervals"}
    cols = {"rotation_deg": res.rotation_deg, "depth_m": res.depth_m, "torque_Nm": res.torque_Nm,
            "force_x_N": res.force_N[:, 0], "force_y_N": res.force_N[:, 1],
            "force_z_N": res.force_N[:, 2], "resistance_N": res.resistance_N}
    write_torque_csv(out / "torque.csv", cols, meta, text)
    with open(out / "profile.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        fh.write(f"# trench profile after the sweep; command = {cmd}\n")
        w.writerow(["axis", "coordinate_m", "surface_before_m", "surface_after_m"])
        p = res.profile
        for a, b, c in zip(p["y"], p["across_before"], p["across_after"]):
            w.writerow(["y", repr(float(a)), repr(float(b)), repr(float(c))])
        for a, b, c in zip(p["x"], p["along_before"], p["along_after"]):
            w.writerow(["x", repr(float(a)), repr(float(b)), repr(float(c))])
    plot_sweep(out / "torque.png", res.rotation_deg, res.torque_Nm,
               {"|F|": res.resistance_N, "F_x": res.force_N[:, 0], "F_z": res.force_N[:, 2]},
               title=(f"DEM ({scene.scale}): entry {math.degrees(scene.entry_angle):g} deg, "
                      f"{bed.bulk_density:.0f} kg/m3, g = {scene.gravity:g} m/s2"))
    summary = res.summary()
    summary.update({"command": cmd, "jaxregolith_version": __version__,
                    "git_commit": git_commit(),
                    "materials": scene.materials.to_dict(),
                    "scene": scene.to_dict(), "bed": bed.summary(),
                    "scale_report": ex.scene_report(scene, bed.particle_density)})
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary
