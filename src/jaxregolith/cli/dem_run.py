"""``jaxregolith dem run SCENE.toml --out DIR``: run a scene file; and what every DEM command
that runs a scene shares: ``--out`` or ``--write-scene FILE``, the run, and its console line.

A command's options and a scene file both become a
:class:`~jaxregolith.scenes.scene_run.SceneSpec`, which :func:`execute` runs through
:func:`~jaxregolith.scenes.scene_run.run_scene` (the one runner) and reports in one line; so
``dem excavate ... --write-scene s.toml`` then ``dem run s.toml --out DIR`` runs exactly what
``dem excavate ... --out DIR`` runs, writes the same files and resumes the same checkpoints.
The file's schema is :mod:`jaxregolith.scenes.scene_file`'s (docs/scene-files.md).
"""

from __future__ import annotations

import math
import sys

from jaxregolith.cli._common import CLIError, check_distinct, check_output_dir, check_output_file
from jaxregolith.scenes.scene_file import read_scene, write_scene
from jaxregolith.scenes.scene_run import SceneSpec, run_scene

__all__ = ["register", "add_out_options", "add_task_options", "task_options", "destination",
           "finish", "execute"]


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "run",
        help="run a scene file (TOML): the files of the command it stands for",
        description=(
            "Run a scene file: one TOML file with every input of a 'dem excavate', 'dem shear', "
            "'dem penetrate' or 'dem repose' run (kind = excavation|shear|penetration|repose; "
            "docs/scene-files.md has the keys), and write the files that command writes; or "
            "kind = tool: your own tool from a mesh file (STL, OBJ) moved through a settled "
            "bed, its torque and force written to tool.csv. "
            "Those commands' --write-scene FILE writes one from their options; scenes/ in the "
            "repository ships Table 6's and the lab tests' scenes. Run again to resume."
        ),
    )
    p.add_argument("scene", metavar="SCENE.toml", help="the scene file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_task_options(p, "an excavation scene's replicates")
    p.set_defaults(func=_run)


def _run(args) -> int:
    scene = read_scene(args.scene)  # every input checked before anything is written
    check_output_dir(args.out)
    return execute(scene, args.out, progress=not args.no_progress, **task_options(args))


def add_task_options(p, what: str) -> None:
    """``--jobs N`` and ``--scheduler ADDRESS``: where independent runs (``what``) go."""
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help=f"run {what} as tasks in N local worker processes (Dask), each pinned "
                        "to its own CPU(s) (default: one per core; 1 runs them here, one after "
                        "another). XLA's threads do little for scenes of this size, so N = the "
                        "number of cores runs about N in the time of one")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help=f"run {what} on an existing Dask cluster instead, e.g. "
                        "tcp://10.0.0.5:8786 (its workers must see this folder; README: "
                        "Dask on SLURM)")


def task_options(args) -> dict:
    """``run_scene``'s ``workers`` and ``scheduler`` from ``--jobs`` / ``--scheduler``."""
    jobs = getattr(args, "jobs", None)
    scheduler = getattr(args, "scheduler", None)
    if jobs is not None and jobs < 1:
        raise CLIError(f"--jobs {jobs}: must be >= 1 worker process")
    if jobs is not None and scheduler is not None:
        raise CLIError("--jobs and --scheduler contradict each other: --jobs starts local "
                       "workers, --scheduler uses a cluster's; give one")
    if scheduler is not None and "://" not in scheduler and ":" not in scheduler:
        raise CLIError(f"--scheduler {scheduler!r}: give the scheduler's address, e.g. "
                       "tcp://10.0.0.5:8786")
    return {"workers": jobs, "scheduler": scheduler}


def add_out_options(p) -> None:
    """``--out DIR`` (required unless ``--write-scene``) and ``--write-scene FILE``."""
    p.add_argument("--out", metavar="DIR", help="output directory (required unless --write-scene)")
    p.add_argument("--write-scene", metavar="FILE.toml",
                   help="write the scene these options describe as a scene file and stop "
                        "(nothing is run; 'jaxregolith dem run FILE --out DIR' runs it)")


def destination(args) -> None:
    """Check ``--out`` / ``--write-scene`` before any work: exactly one of them, and a path
    that can be written."""
    if args.write_scene is not None:
        if args.out is not None:
            raise CLIError("--write-scene writes the scene without running it, so --out has no "
                           "use: give one of them (then: jaxregolith dem run FILE --out DIR)")
        check_output_file(args.write_scene, "--write-scene", formats={"toml"})
        materials = getattr(args, "materials", None)
        check_distinct({"--write-scene": args.write_scene}, inputs=[materials] if materials else [])
        return
    if args.out is None:
        raise CLIError("the following arguments are required: --out (or --write-scene FILE to "
                       "write the scene without running it)")
    check_output_dir(args.out)


def finish(args, scene: SceneSpec) -> int:
    """Write the scene (``--write-scene``) or run it into ``--out``; ``scene`` is checked."""
    if args.write_scene is not None:
        path = write_scene(args.write_scene, scene,
                           command=" ".join(["jaxregolith"] + sys.argv[1:]))
        print(f"wrote {path} ({scene.kind}); run it with: jaxregolith dem run {path} --out DIR")
        return 0
    return execute(scene, args.out, progress=not args.no_progress, **task_options(args))


def execute(scene: SceneSpec, out, progress: bool = True, workers=None, scheduler=None) -> int:
    """Run ``scene`` into ``out`` and print its one-line result (``workers``, ``scheduler``:
    where an excavation's replicates run)."""
    summary = run_scene(scene, out, progress=progress, workers=workers, scheduler=scheduler)
    print(_REPORTS[scene.kind](summary, out))
    return 0


def _excavation(s, out) -> str:
    if "replicates" in s:
        n = s["replicates"]
        return (f"{n} replicates: peak torque {s['peak_torque_Nm_mean']:.4g} +- "
                f"{s['peak_torque_Nm_ci95']:.2g} N m (95 % interval of the mean), work "
                f"{s['work_J_mean']:.4g} +- {s['work_J_ci95']:.2g} J, sampled mass "
                f"{1e3 * s['sampled_mass_kg_mean']:.4g} +- {1e3 * s['sampled_mass_kg_ci95']:.2g}"
                f" g; {s['steps_mean']:.0f} steps and {s['wall_s_mean']:.1f} s each -> {out}")
    return (f"peak torque {s['peak_torque_Nm']:.4g} N m, sampled mass "
            f"{1e3 * s['sampled_mass_kg']:.4g} g, {s['particles']} particles "
            f"({s['simulated_particles']} simulated), {s['steps']} steps, "
            f"{s['wall_s']:.1f} s -> {out}")


def _shear(s, out) -> str:
    c, se_c = s["cohesion_Pa"], s["cohesion_se_Pa"]
    phi, se_phi = s["friction_angle_deg"], s["friction_angle_se_deg"]
    line = (f"peak: c = {c:.0f} +- {se_c:.0f} Pa, phi = {phi:.1f} +- {se_phi:.1f} deg "
            f"(R^2 {s['r2']:.3f}); residual: c = {s['residual_cohesion_Pa']:.0f} Pa, "
            f"phi = {s['residual_friction_angle_deg']:.1f} deg; "
            f"{s['particles']} particles, {s['steps']} steps, {s['wall_s']:.0f} s -> {out}")
    if math.isnan(se_c):
        line += "\n  (two normal stresses: the line is exact, its standard errors are undefined)"
    return line


def _penetration(s, out) -> str:
    at = ", ".join(f"{100 * d:g} cm {v:.0f}" for d, v in zip(s["depths_m"], s["resistance_kPa"]))
    return (f"resistance [kPa]: {at}; {s['particles']} particles, {s['steps']} steps, "
            f"{s['wall_s']:.0f} s -> {out}")


def _repose(s, out) -> str:
    note = " (the material stood where the tube was)" if s["stood"] else ""
    return (f"angle of repose {s['angle_of_repose_deg']:.1f} deg{note}; heap "
            f"{1e3 * s['heap_height_m']:.0f} mm high, {1e3 * s['heap_radius_m']:.0f} mm in "
            f"radius; {s['particles']} particles, {s['steps']} steps, {s['wall_s']:.0f} s -> {out}")


def _tool(s, out) -> str:
    return (f"peak drive torque {s['peak_drive_torque_Nm']:.4g} N m, peak force "
            f"{s['peak_force_N']:.4g} N; {s['particles']} particles, {s['triangles']} triangles, "
            f"{s['steps']} steps, {s['wall_s']:.0f} s -> {out}")


_REPORTS = {"excavation": _excavation, "shear": _shear, "penetration": _penetration,
            "repose": _repose, "tool": _tool}
