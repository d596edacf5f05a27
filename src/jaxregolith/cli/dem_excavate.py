"""``jaxregolith dem excavate`` and ``jaxregolith dem study``: the virtual test bed.

``excavate`` runs one sweep of the paper's swing-arm shovel through a settled JKR bed and writes,
into ``--out DIR``:

* ``torque.csv`` -- the torque curve in the calibration loader's schema
  (:mod:`jaxregolith.io.torque_csv`), with force components and provenance metadata;
* ``torque.png`` -- torque and force against the rotation angle;
* ``snapshots/*.vtu`` + ``snapshots/series.pvd`` -- particles (and the shovel as triangles) at
  entry, mid-sweep and exit, for ParaView;
* ``profile.csv`` -- the trench profile across and along the bed;
* ``summary.json`` -- ``peak_torque_Nm``, ``sampled_mass_kg``, ``particles``, ``steps``,
  ``wall_s``, ``work_J``, and the scene and bed;
* ``checkpoint/`` -- the run's checkpoints and the settled bed: run the same command again after
  an interruption and it resumes from the last checkpoint.

``study`` runs Table 6's full factorial (digging angles 30/50/70 deg read as the total sweep,
i.e. entry angles 15/25/35 deg; bulk densities 1314/1524/1787 kg/m^3) for the chosen gravities
on one bed (sized for the largest angle, poured once: the paper's constant packing), and writes
``results.csv``, ``results.json`` and Figure 7-like plots.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import sys
import time
from pathlib import Path
from jaxregolith.errors import InputError

__all__ = ["register", "write_outputs", "run_one"]


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "excavate",
        help="DEM virtual test: the shovel digs a JKR bed; torque curve, snapshots, summary",
        description=(
            "Run the paper's swing-arm shovel (w = 0.04 m, l = 0.145 m, L = 0.205 m, 10 deg/s) "
            "through a settled bed in the DEM and write the torque curve (calibration CSV "
            "schema), a plot, VTK snapshots and summary.json. The entry angle alpha is the "
            "angle at which the tip enters; the paper's DEM 'digging angles' 30/50/70 deg are "
            "the total sweep 2 alpha, i.e. --entry-angle 15/25/35. Re-running the same command "
            "resumes an interrupted run."
        ),
    )
    p.add_argument("--entry-angle", type=float, required=True, metavar="DEG",
                   help="entry angle alpha in degrees (1-45; the sweep is -alpha..alpha)")
    p.add_argument("--bulk-density", type=float, required=True, metavar="KG_M3",
                   help="target bulk density of the bed in kg/m^3 (Table 6: 1314, 1524, 1787)")
    p.add_argument("--gravity", default="earth", metavar="earth|moon|M_S2",
                   help="gravity: earth (9.8), moon (1.633) or a value in m/s^2")
    p.add_argument("--scale", default="cpu", choices=("cpu", "paper", "tiny"),
                   help="cpu: coarse-grained bed no larger than needed (minutes on a CPU); "
                        "paper: the paper's 300 x 100 x 75 mm bed of 3 mm spheres (GPU); "
                        "tiny: a test-sized bed")
    p.add_argument("--method", default="paper", choices=("paper", "compaction"),
                   help="how the bulk density is reached: paper = particle density changed at "
                        "constant packing; compaction = Table 6's particle density, bed "
                        "compacted to the solid fraction")
    p.add_argument("--cull-margin", type=float, default=None, metavar="DIAMETERS",
                   help="freeze particles farther than this many mean diameters from the swept "
                        "volume (default: 5, chosen by benchmarks/excavation_culling.py); "
                        "--no-cull simulates every particle")
    p.add_argument("--no-cull", action="store_true", help="simulate every particle")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--seed", type=int, default=0, help="random seed of the bed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_excavate)

    s = dem_subparsers.add_parser(
        "study",
        help="Table 6's full factorial (3 digging angles x 3 bulk densities x gravities)",
        description=(
            "Run the paper's DEM study (Table 6): digging angles 30/50/70 deg (total sweep, "
            "entry angles 15/25/35 deg) x bulk densities 1314/1524/1787 kg/m^3, for each "
            "gravity given, on one bed sized for the largest angle. Writes results.csv, "
            "results.json, one sub-directory per case (as 'dem excavate') and study.png. "
            "Interrupted studies resume: finished cases are kept, the running one resumes "
            "from its checkpoint."
        ),
    )
    s.add_argument("--gravity", action="append", metavar="earth|moon|M_S2",
                   help="gravity (repeatable; default: earth and moon)")
    s.add_argument("--scale", default="cpu", choices=("cpu", "paper", "tiny"))
    s.add_argument("--method", default="paper", choices=("paper", "compaction"))
    s.add_argument("--digging-angles", default="30,50,70", metavar="DEG,...",
                   help="total sweeps 2 alpha in degrees (default 30,50,70)")
    s.add_argument("--bulk-densities", default="1314,1524,1787", metavar="KG_M3,...")
    s.add_argument("--cull-margin", type=float, default=None, metavar="DIAMETERS",
                   help="culling margin in mean diameters (default: 5, as dem excavate)")
    s.add_argument("--out", required=True, metavar="DIR")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run the cases in N worker processes, each pinned to its own CPU(s) "
                        "(default 1; N = the number of cores runs about N cases in the time "
                        "of one, as XLA's threads do little for scenes of this size)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_study)


def _floats(text: str, name: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{name} = {text!r} must be a comma-separated list of numbers") from None
    if not vals:
        raise InputError(f"{name} is empty; give at least one number")
    return vals


def _margin_arg(args):
    from jaxregolith.scenes.excavation import DEFAULT_CULL_MARGIN_D

    if args.no_cull if hasattr(args, "no_cull") else False:
        return None
    if args.cull_margin is None:
        return DEFAULT_CULL_MARGIN_D
    if not (math.isfinite(args.cull_margin) and args.cull_margin >= 0):
        raise InputError(f"--cull-margin = {args.cull_margin} must be a number of diameters >= 0")
    return args.cull_margin


def run_one(entry_angle_deg, bulk_density, gravity, scale, out, *, method="paper",
            cull_margin_d=None, seed=0, progress=True, bed_entry_angle_deg=None, command=None,
            bed_cache=None, snapshots=True):
    """Run one sweep and write every output into ``out``; returns the summary dict."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxregolith.scenes import excavation as ex

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _git_commit()  # the commit this process's code came from, before the checkout can move
    kw = {} if cull_margin_d == "default" else {"cull_margin_d": cull_margin_d}
    scene = ex.make_scene(entry_angle_deg, bulk_density, gravity, scale, method=method, seed=seed,
                          bed_entry_angle_deg=bed_entry_angle_deg, **kw)
    ckpt = out / "checkpoint"
    t_all = time.perf_counter()
    bed = ex.prepare_bed(scene, cache_dir=bed_cache or ckpt, progress=progress)
    snap_dir = out / "snapshots"
    entries = []

    def snapshot(tag, pos, theta):
        if not snapshots:
            return
        from jaxregolith.io import vtk
        from jaxregolith.scenes import shovel as sh

        snap_dir.mkdir(exist_ok=True)
        tool = sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                               pivot_xy=(0.5 * bed.length, 0.5 * bed.width))
        f1 = vtk.write_particles(snap_dir / f"particles_{tag}.vtu", pos, bed.radius)
        v, t = sh.mesh(tool, theta)
        f2 = vtk.write_mesh(snap_dir / f"shovel_{tag}.vtu", v, t)
        time_s = (theta + scene.entry_angle) / scene.angular_speed
        entries.extend([(time_s, f1, 0), (time_s, f2, 1)])
        vtk.write_series(snap_dir / "series.pvd", entries)

    res = ex.run_sweep(scene, bed, checkpoint_dir=ckpt, progress=progress, snapshot_fn=snapshot)
    summary = write_outputs(out, scene, bed, res, command=command)
    summary["total_wall_s"] = time.perf_counter() - t_all
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    return summary


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


@functools.cache
def _git_commit() -> str:
    """The source checkout's commit (``unknown`` outside a git checkout), read once per process
    (``run_one`` reads it at its start: the checkout may move on during a long run)."""
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=Path(__file__).parent, timeout=10,
                              check=True).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def write_outputs(out, scene, bed, res, command=None) -> dict:
    """torque.csv (calibration schema), profile.csv, torque.png and summary.json in ``out``."""
    import numpy as np

    from jaxregolith import __version__
    from jaxregolith.io.torque_csv import write_torque_csv
    from jaxregolith.scenes.plots import plot_sweep

    out = Path(out)
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    meta = {"entry_angle_deg": math.degrees(scene.entry_angle), "gravity_m_s2": scene.gravity,
            "angular_speed_deg_s": math.degrees(scene.angular_speed), "tool_width_m": 0.04,
            "tool_length_m": 0.145, "tool_radius_m": 0.205, "density_kg_m3": bed.bulk_density}
    text = {"source": "dem", "model": "jaxregolith DEM virtual test bed (synthetic data)",
            "command": cmd, "jaxregolith_version": __version__, "git_commit": _git_commit(),
            "scale": scene.scale,
            "particles": str(res.particles), "particle_density_kg_m3": f"{bed.particle_density:.6g}",
            "solid_fraction": f"{bed.solid_fraction:.6g}",
            "mean_diameter_m": f"{2 * scene.bed.radius_mean:g}",
            "shear_modulus_Pa": f"{scene.shear_modulus:g}",
            "surface_energy_J_m2": f"{scene.surface_energy:g}", "rolling": scene.rolling,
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
                    "git_commit": _git_commit(),
                    "scene": scene.to_dict(), "bed": bed.summary(),
                    "scale_report": __import__("jaxregolith.scenes.excavation", fromlist=["x"])
                    .scene_report(scene, bed.particle_density)})
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    return summary


def _excavate(args) -> int:
    margin = _margin_arg(args)
    summary = run_one(args.entry_angle, args.bulk_density, args.gravity, args.scale, args.out,
                      method=args.method, cull_margin_d=margin, seed=args.seed,
                      progress=not args.no_progress)
    print(f"peak torque {summary['peak_torque_Nm']:.4g} N m, sampled mass "
          f"{1e3 * summary['sampled_mass_kg']:.4g} g, {summary['particles']} particles "
          f"({summary['simulated_particles']} simulated), {summary['steps']} steps, "
          f"{summary['wall_s']:.1f} s -> {args.out}")
    return 0


def _study(args) -> int:
    from jaxregolith.scenes.study import run_study

    gravities = args.gravity or ["earth", "moon"]
    angles = _floats(args.digging_angles, "--digging-angles")
    dens = _floats(args.bulk_densities, "--bulk-densities")
    args.no_cull = False
    rows = run_study(args.out, angles, dens, gravities, scale=args.scale, method=args.method,
                     cull_margin_d=_margin_arg(args), seed=args.seed,
                     progress=not args.no_progress, jobs=args.jobs)
    print(f"{len(rows)} cases -> {Path(args.out) / 'results.csv'}")
    return 0
