"""``jaxregolith dem shear``, ``dem penetrate`` and ``dem repose``: the virtual laboratory.

The work is :func:`jaxregolith.scenes.shear.run_shear` (files:
:func:`jaxregolith.scenes.shear_files.write_shear_outputs`),
:func:`jaxregolith.scenes.penetration.run_penetration` (files:
:func:`jaxregolith.scenes.penetration_files.write_penetration_outputs`) and
:func:`jaxregolith.scenes.repose.run_repose` (files:
:func:`jaxregolith.scenes.repose_files.write_repose_outputs`); this module is argparse, the
console lines and the exit codes. Each test is built as a scene
(:class:`~jaxregolith.scenes.scene_run.SceneSpec`) and run by :mod:`.dem_run` as ``dem run``
runs a scene file; ``--write-scene FILE`` writes the scene instead.
"""

from __future__ import annotations

from jaxregolith.cli._common import option_names
from jaxregolith.cli.dem_materials import add_materials_options, materials_from_args
from jaxregolith.cli.dem_run import add_out_options, add_task_options, destination, finish
from jaxregolith.errors import InputError
from jaxregolith.params import resolve_gravity
from jaxregolith.scenes.penetration import ASABE_CONE, PenetrationSpec
from jaxregolith.scenes.repose import ReposeSpec
from jaxregolith.scenes.scales import SCALES
from jaxregolith.scenes.scene_run import STATES, SceneSpec, state_bulk_density
from jaxregolith.scenes.shear import EXCAVATION_STRESSES_PA, LAB_STRESSES_PA, ShearSpec

__all__ = ["register"]

def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "shear",
        help="virtual direct shear test (ASTM D3080 split box): c and phi of the DEM soil",
        description=(
            "Shear the DEM soil in a split box as a laboratory does (Table 3): a specimen "
            "poured to the bulk density, consolidated by a servo-controlled platen at each "
            "normal stress, sheared at a quasi-static speed; writes shear.csv, envelope.csv, "
            "shear.png (with Table 3 beside) and summary.json with the Mohr-Coulomb cohesion "
            "and friction angle of the peak and residual shear stress. The default normal "
            "stresses are the excavation's (0.1-1.5 kPa); --lab-range uses 25-200 kPa. Run "
            "again to resume: finished runs are kept."
        ),
    )
    _add_density(p, "specimen")
    p.add_argument("--scale", default="cpu", choices=tuple(SCALES),
                   help="particle scale: cpu (6 mm, default), paper (3 mm), tiny (tests)")
    add_box_options(p)
    p.add_argument("--pour-surface-energy", type=float, default=None, metavar="J_M2",
                   help="pour the specimen with this surface energy (default: the test's), so "
                        "that tests at several --surface-energy values shear the same packing")
    _add_run_options(p, "every scalar is also given as *_mean and *_std")
    p.set_defaults(func=_shear)

    c = dem_subparsers.add_parser(
        "penetrate",
        help="virtual cone penetration test (ASABE S313.3 cone): resistance against depth",
        description=(
            "Push a standard cone penetrometer (ASABE S313.3: 30 deg cone, 20.27 mm base, "
            "15.88 mm shaft, 30 mm/s) into a periodic bed poured to the bulk density, to "
            "12.5 cm as Table 4; writes penetration.csv (the cone index in kPa against the "
            "depth of the cone's base), penetration.png with Table 4 beside it, and "
            "summary.json (the resistance at Table 4's depths, the wall and floor effect). "
            "Run again to resume."
        ),
    )
    _add_density(c, "bed")
    c.add_argument("--scale", default="cpu", choices=tuple(SCALES),
                   help="particle scale: cpu (6 mm, default), paper (3 mm), tiny (tests)")
    c.add_argument("--max-depth", type=float, default=0.125, metavar="M",
                   help="deepest cone-base depth in m (default 0.125, Table 4's)")
    c.add_argument("--cone-diameter", type=float, default=ASABE_CONE["base_diameter"],
                   metavar="M", help="cone base diameter in m (default 0.02027, ASABE's small cone)")
    c.add_argument("--cone-angle", type=float, default=ASABE_CONE["cone_angle_deg"],
                   metavar="DEG", help="the cone's included angle in degrees (default 30)")
    c.add_argument("--shaft-diameter", type=float, default=ASABE_CONE["shaft_diameter"],
                   metavar="M", help="shaft diameter in m (default 0.01588)")
    c.add_argument("--speed", type=float, default=ASABE_CONE["speed"], metavar="M_S",
                   help="push speed in m/s (default 0.03, ASABE's)")
    c.add_argument("--cell-width", type=float, default=6.0, metavar="CONES",
                   help="the periodic bed's width in cone base diameters (default 6)")
    c.add_argument("--gravity", default="earth", metavar="earth|moon|M_S2",
                   help="gravity of the pour and the test (default earth: Table 4 is a ground test)")
    _add_run_options(c, "the summary gives the mean and the standard deviation")
    c.set_defaults(func=_penetrate)

    r = dem_subparsers.add_parser(
        "repose",
        help="angle of repose by the lifting cylinder (EDEM's calibration kit)",
        description=(
            "Fill a tube standing on the floor, lift it slowly and measure the slope of the "
            "heap the material forms: summary.json (angle_of_repose_deg, the heap's height and "
            "radius) and repose.png (the heap from the side and its profile). A cohesive "
            "material may stand where the tube was: its angle is then 90 deg."
        ),
    )
    r.add_argument("--scale", default="cpu", choices=tuple(SCALES), help="particle scale (default cpu)")
    r.add_argument("--cylinder-diameter", type=float, default=12.0, metavar="D_MAX",
                   help="the tube's diameter in largest particle diameters (default 12)")
    r.add_argument("--fill", type=float, default=1.5, metavar="RATIO",
                   help="fill height over the tube's diameter (default 1.5)")
    r.add_argument("--lift-speed", type=float, default=0.01, metavar="M_S",
                   help="the tube's speed upwards in m/s (default 0.01)")
    r.add_argument("--seed", type=int, default=0, help="random seed of the fill")
    add_out_options(r)
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_materials_options(r)
    r.set_defaults(func=_repose)


def add_box_options(p) -> None:
    """The shear box's options (``dem shear``, ``dem calibrate --target shear``)."""
    s = p.add_mutually_exclusive_group()
    s.add_argument("--normal-stress", metavar="PA,PA,...",
                   help="normal stresses in Pa (default: "
                        + ",".join(f"{v:g}" for v in EXCAVATION_STRESSES_PA) + ", the excavation's)")
    s.add_argument("--lab-range", action="store_true",
                   help="the laboratory's normal stresses, "
                        + ",".join(f"{v:g}" for v in LAB_STRESSES_PA) + " Pa")
    p.add_argument("--box-width", type=float, default=10.0, metavar="D_MAX",
                   help="box width in largest particle diameters (default 10, ASTM's minimum)")
    p.add_argument("--inertial-number", type=float, default=1e-3, metavar="I",
                   help="the shear's inertial number, which sets the speed (default 1e-3)")
    p.add_argument("--travel", type=float, default=0.15, metavar="FRACTION",
                   help="shear displacement over the box width (default 0.15)")


def box_spec(args, **kw) -> ShearSpec:
    """The :class:`ShearSpec` of the box options and ``kw``, validated (errors name the
    options)."""
    spec = ShearSpec(normal_stresses=_stresses(args), width_d=args.box_width,
                     inertial_number=args.inertial_number, travel_fraction=args.travel, **kw)
    with option_names(_OPTIONS):
        return spec.validate()


def _add_run_options(p, replicates_say: str) -> None:
    """Replicates, seed, output folder (or --write-scene), progress bars and the materials
    options."""
    p.add_argument("--replicates", type=int, default=1, metavar="N",
                   help=f"pours from N seeds (--seed, --seed + 1, ...); {replicates_say} "
                        "(default 1)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the first pour")
    add_out_options(p)
    add_task_options(p, "the pours and the runs not yet done")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_materials_options(p)


def _add_density(p, what: str) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--bulk-density", type=float, metavar="KG_M3",
                   help=f"the {what}'s bulk density in kg/m^3 (Table 2: 1290, 1350, 1430)")
    g.add_argument("--state", choices=STATES,
                   help="a JLU-6 state of Table 2 (its bulk density: loose 1290, medium 1350, "
                        "dense 1430 kg/m^3)")


def _density(args) -> float:
    if args.state is not None:
        return state_bulk_density(args.state)
    return args.bulk_density


def _replicates(args) -> int:
    if not (isinstance(args.replicates, int) and args.replicates >= 1):
        raise InputError(f"--replicates {args.replicates}: must be >= 1")
    return args.replicates


def _stresses(args) -> tuple:
    if args.lab_range:
        return LAB_STRESSES_PA
    if args.normal_stress is None:
        return EXCAVATION_STRESSES_PA
    try:
        vals = tuple(float(v) for v in args.normal_stress.split(",") if v.strip())
    except ValueError:
        raise InputError(f"--normal-stress {args.normal_stress!r}: must be a comma-separated "
                         "list of numbers in Pa") from None
    return vals


_OPTIONS = {"normal_stress": "--normal-stress {value:g}", "bulk_density": "--bulk-density {value:g}",
            "box_width_d": "--box-width {value:g}", "inertial_number": "--inertial-number {value:g}",
            "travel_fraction": "--travel {value:g}"}


def _shear(args) -> int:
    destination(args)
    density = _density(args)
    replicates = _replicates(args)
    materials = materials_from_args(args, args.scale)
    spec = box_spec(args, scale=args.scale, bulk_density=density, materials=materials,
                    seed=args.seed, pour_surface_energy=args.pour_surface_energy)
    return finish(args, SceneSpec(spec, replicates=replicates))


_PEN_OPTIONS = {"bulk_density": "--bulk-density {value:g}", "max_depth": "--max-depth {value:g}",
                "base_diameter": "--cone-diameter {value:g}",
                "cone_angle_deg": "--cone-angle {value:g}",
                "shaft_diameter": "--shaft-diameter {value:g}", "speed": "--speed {value:g}",
                "width_cones": "--cell-width {value:g}", "gravity": "--gravity {value:g}"}


def _penetrate(args) -> int:
    destination(args)
    replicates = _replicates(args)
    materials = materials_from_args(args, args.scale)
    spec = PenetrationSpec(scale=args.scale, bulk_density=_density(args), max_depth=args.max_depth,
                           base_diameter=args.cone_diameter, cone_angle_deg=args.cone_angle,
                           shaft_diameter=args.shaft_diameter, speed=args.speed,
                           width_cones=args.cell_width, gravity=resolve_gravity(args.gravity),
                           materials=materials, seed=args.seed)
    with option_names(_PEN_OPTIONS):
        spec.validate()
    return finish(args, SceneSpec(spec, replicates=replicates))


_REPOSE_OPTIONS = {"cylinder_d": "--cylinder-diameter {value:g}", "fill_ratio": "--fill {value:g}",
                   "lift_speed": "--lift-speed {value:g}"}


def _repose(args) -> int:
    destination(args)
    materials = materials_from_args(args, args.scale)
    spec = ReposeSpec(scale=args.scale, cylinder_d=args.cylinder_diameter, fill_ratio=args.fill,
                      lift_speed=args.lift_speed, materials=materials, seed=args.seed)
    with option_names(_REPOSE_OPTIONS):
        spec.validate()
    return finish(args, SceneSpec(spec))
