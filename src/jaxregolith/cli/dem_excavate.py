"""``jaxregolith dem excavate`` and ``jaxregolith dem study``: the virtual test bed's options.

The work is :func:`jaxregolith.scenes.workflow.run_one` (one case and its files, see there),
reached as a scene (:class:`~jaxregolith.scenes.scene_run.ExcavationCase`, run by
:mod:`.dem_run` as ``dem run`` runs a scene file; ``--write-scene`` writes it instead), and
:func:`jaxregolith.scenes.study.run_study` (Table 6's full factorial); this module is argparse,
the console line and the exit codes only.
"""

from __future__ import annotations

import math
from pathlib import Path

from jaxregolith.cli._common import check_output_dir, option_names
from jaxregolith.cli.dem_materials import add_materials_options, materials_from_args
from jaxregolith.cli.dem_run import (add_out_options, add_task_options, destination, finish,
                                     task_options)
from jaxregolith.errors import InputError
from jaxregolith.params import resolve_gravity
from jaxregolith.scenes.excavation import DEFAULT_CULL_MARGIN_D, make_scene
from jaxregolith.scenes.scales import SCALES
from jaxregolith.scenes.scene_run import ExcavationCase, SceneSpec
from jaxregolith.scenes.study import run_study

__all__ = ["register"]


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "excavate",
        help="DEM virtual test: the shovel digs a JKR bed; torque curve, snapshots, summary",
        description=(
            "Run the paper's swing-arm shovel (w = 0.04 m, l = 0.145 m, L = 0.205 m; 10 deg/s at "
            "the cpu and paper scales) through a settled bed in the DEM and write the torque "
            "curve (calibration CSV "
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
    p.add_argument("--scale", default="cpu", choices=tuple(SCALES),
                   help="cpu (default): spheres of 6 mm (coarse-grained x2), shear modulus / 4, "
                        "surface energy x 2, a bed no larger than the cut needs, 10 deg/s "
                        "(minutes on a CPU); fine: the cpu bed and rules with 4.5 mm spheres "
                        "(its accuracy reference, ~3x the cost); paper: the paper's 300 x 100 x 75 mm bed of 3 mm "
                        "spheres at Table 5's values, 10 deg/s (a GPU run); tiny: 5 mm spheres "
                        "in a bed 3 diameters deeper than the cut, the shovel at 60 deg/s, no "
                        "tool lists -- for tests, not physics")
    p.add_argument("--method", default="paper", choices=("paper", "compaction"),
                   help="how the bulk density is reached: paper = particle density changed at "
                        "constant packing; compaction = Table 6's particle density, bed "
                        "compacted to the solid fraction")
    p.add_argument("--cull-margin", type=float, default=None, metavar="DIAMETERS",
                   help="freeze particles farther than this many mean diameters from the swept "
                        "volume (default: 5; at the cpu scale peak torque and work as with no "
                        "culling, the sampled mass 13 %% high; the frozen soil acts by its "
                        "distance in mm: at --scale fine 5 d is 22.5 mm and raises the peak "
                        "25 %%: docs/culling.md)")
    p.add_argument("--no-cull", action="store_true",
                   help="simulate every particle (the cpu scale: 1.27x the time)")
    p.add_argument("--tool", default="analytic", choices=("analytic", "mesh"),
                   help="the scoop as its exact plates (default) or as a triangle mesh of the "
                        "same shape dug by the engine's mesh wall (the mesh tools' check)")
    add_out_options(p)
    p.add_argument("--seed", type=int, default=0, help="random seed of the bed")
    p.add_argument("--checkpoint-every", type=int, default=5, metavar="SAMPLES",
                   help="save a checkpoint every this many 1-degree samples (default 5; also "
                        "every 30 s, on Ctrl-C and on SIGTERM)")
    p.add_argument("--replicates", type=int, default=1, metavar="N",
                   help="dig N beds poured from seeds --seed, --seed + 1, ... (each in "
                        "OUT/replicate_<k>/); torque.csv and summary.json give their mean, "
                        "standard deviation and 95 %% interval (default 1: one bed, as before)")
    add_task_options(p, "the replicates")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_materials_options(p)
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
    s.add_argument("--scale", default="cpu", choices=tuple(SCALES))
    s.add_argument("--method", default="paper", choices=("paper", "compaction"))
    s.add_argument("--digging-angles", default="30,50,70", metavar="DEG,...",
                   help="total sweeps 2 alpha in degrees (default 30,50,70)")
    s.add_argument("--bulk-densities", default="1314,1524,1787", metavar="KG_M3,...")
    s.add_argument("--cull-margin", type=float, default=None, metavar="DIAMETERS",
                   help="culling margin in mean diameters (default: 5, as dem excavate)")
    s.add_argument("--out", required=True, metavar="DIR", help="output directory")
    s.add_argument("--seed", type=int, default=0, help="random seed of the bed")
    s.add_argument("--replicates", type=int, default=1, metavar="N",
                   help="N beds per case, poured from seeds --seed, --seed + 1, ... (each "
                        "case's replicate_<k>/); the table gives their mean, standard deviation "
                        "and 95 %% interval (default 1)")
    add_task_options(s, "the cases")
    s.add_argument("--no-progress", action="store_true")
    add_materials_options(s)
    s.set_defaults(func=_study)


def _floats(text: str, option: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{option} {text!r}: must be a comma-separated list of numbers") from None
    if not vals:
        raise InputError(f"{option} is empty; give at least one number")
    bad = [v for v in vals if not math.isfinite(v)]
    if bad:
        raise InputError(f"{option} {text!r}: {bad[0]} is not a finite number")
    return vals


def _margin_arg(args):
    """The culling margin in diameters (None: no culling), from --cull-margin / --no-cull."""
    if getattr(args, "no_cull", False):
        if args.cull_margin is not None:
            raise InputError("--cull-margin and --no-cull contradict each other; give one")
        return None
    if args.cull_margin is None:
        return DEFAULT_CULL_MARGIN_D
    if not (math.isfinite(args.cull_margin) and args.cull_margin >= 0):
        raise InputError(f"--cull-margin {args.cull_margin:g}: must be a number of diameters "
                         ">= 0 (or --no-cull)")
    return args.cull_margin


#: The library's parameter names -> the options a user types (messages name the latter).
_SCENE_OPTIONS = {"entry_angle": "--entry-angle {value:g}", "bulk_density": "--bulk-density {value:g}",
                  "gravity": "--gravity {value:g}"}
_STUDY_OPTIONS = {"entry_angle": "--digging-angles (half of it: {value:g})",
                  "bulk_density": "--bulk-densities {value:g}", "gravity": "--gravity {value:g}"}


def _excavate(args) -> int:
    destination(args)
    margin = _margin_arg(args)
    if args.checkpoint_every < 1:
        raise InputError(f"--checkpoint-every {args.checkpoint_every}: must be >= 1 sample")
    task_options(args)
    if args.replicates < 1:
        raise InputError(f"--replicates {args.replicates}: must be >= 1 bed")
    materials = materials_from_args(args, args.scale)
    with option_names(_SCENE_OPTIONS):  # every input checked before anything is written
        case = ExcavationCase(args.entry_angle, args.bulk_density, resolve_gravity(args.gravity),
                              args.scale, method=args.method, seed=args.seed, cull_margin_d=margin,
                              materials=materials, tool=args.tool,
                              checkpoint_every_samples=args.checkpoint_every).resolved()
        spec = SceneSpec(case, replicates=args.replicates)
    return finish(args, spec)


def _study(args) -> int:
    out = check_output_dir(args.out)
    gravities = args.gravity or ["earth", "moon"]
    angles = _floats(args.digging_angles, "--digging-angles")
    dens = _floats(args.bulk_densities, "--bulk-densities")
    tasks = task_options(args)
    if args.replicates < 1:
        raise InputError(f"--replicates {args.replicates}: must be >= 1 bed per case")
    margin = _margin_arg(args)
    materials = materials_from_args(args, args.scale)
    for a in angles:  # every case's inputs checked before anything is written
        if not 2.0 <= a <= 90.0:
            raise InputError(f"--digging-angles: {a:g} deg is outside [2, 90] deg (the total "
                             "sweep 2 alpha)")
        for rho in dens:
            for g in gravities:
                with option_names(_STUDY_OPTIONS):
                    make_scene(a / 2.0, rho, g, args.scale, method=args.method,
                               cull_margin_d=margin, seed=args.seed,
                               bed_entry_angle_deg=max(angles) / 2.0, materials=materials)
    rows = run_study(out, angles, dens, gravities, scale=args.scale, method=args.method,
                     cull_margin_d=margin, seed=args.seed,
                     progress=not args.no_progress, replicates=args.replicates,
                     materials=materials, **tasks)
    print(f"{len(rows)} cases -> {Path(args.out) / 'results.csv'}")
    return 0
