"""``jaxregolith dem calibrate``: fit the DEM's contact parameters to a torque curve or to a
direct shear envelope, by gradient.

The work is :func:`jaxregolith.calibrate.dem_torque.fit_torque_curve` (files:
:mod:`jaxregolith.calibrate.dem_torque_files`) and :func:`jaxregolith.calibrate.dem_shear.fit_shear`
(files: :mod:`jaxregolith.calibrate.dem_shear_files`); this module is argparse, the checks of
every input before anything is written, and the progress bar.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from tqdm.auto import tqdm

from jaxregolith.cli._common import CLIError, check_output_dir, option_names
from jaxregolith.cli.dem_lab import add_box_options, box_spec
from jaxregolith.cli.dem_materials import add_materials_options, materials_from_args
from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.params import resolve_gravity
from jaxregolith.scenes.scales import SCALES

__all__ = ["register"]

_OPTIONS = {"entry_angle": "--entry-angle {value:g}", "bulk_density": "--bulk-density {value:g}",
            "gravity": "--gravity {value:g}"}


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "calibrate",
        help="fit the DEM's surface energy and friction to a torque curve or to Table 3's "
             "shear strength, by gradient",
        description=(
            "Calibrate the DEM's particle-particle contact parameters by gradient. "
            "--target torque: the excavation torque of the DEM (the mean over --replicates "
            "pours, the same pours at every step) is made to match a torque curve in the "
            "calibration CSV schema (a ground test, or a DEM run's torque.csv). --target "
            "shear: the virtual shear box's peak shear stress at the excavation's normal "
            "stresses is made to lie on Table 3's Mohr-Coulomb line for --state (or --targets' "
            "row), with the specimens at the state's Table 2 bulk density. Gauss-Newton / "
            "Levenberg-Marquardt steps in the logarithm of the parameters, with the gradient "
            "by forward-mode autodiff through the DEM (the restarted estimator, "
            "docs/dem-gradients.md) and its length corrected from the steps; then fresh pours "
            "(seeds never used in the fit) are run with the calibrated materials. Writes "
            "calibrated_materials.json (for --materials of every DEM command), history.csv "
            "(every trial), curves.csv or envelope.csv, calibration.png and summary.json. "
            "Run the same command again to resume."
        ),
    )
    p.add_argument("--target", required=True, choices=("torque", "shear"),
                   help="what to match: torque = a torque curve (--curve); shear = Table 3's "
                        "cohesion and friction angle of --state")
    p.add_argument("--curve", metavar="FILE",
                   help="torque: the target torque curve (CSV in the calibration schema: "
                        "rotation_deg, torque_Nm)")
    p.add_argument("--state", choices=("loose", "medium", "dense"),
                   help="shear: the JLU-6 state whose Table 3 c and phi are the target, at its "
                        "Table 2 bulk density (1290, 1350, 1430 kg/m^3)")
    p.add_argument("--targets", metavar="FILE",
                   help="shear: a table in Table 3's schema (state, cohesion_kPa, "
                        "internal_friction_angle_deg) instead of Table 3")
    add_box_options(p)
    p.add_argument("--entry-angle", type=float, metavar="DEG",
                   help="entry angle alpha in degrees (default: the curve's entry_angle_deg)")
    p.add_argument("--gravity", metavar="earth|moon|M_S2",
                   help="gravity (default: the curve's gravity_m_s2)")
    p.add_argument("--bulk-density", type=float, metavar="KG_M3",
                   help="bulk density of the DEM beds or specimens in kg/m^3 (default: torque "
                        "1524, Table 6's middle; shear the state's, Table 2)")
    p.add_argument("--scale", default="cpu", choices=tuple(SCALES),
                   help="particle scale as for 'dem excavate' (default cpu; tiny: tests)")
    p.add_argument("--fit", metavar="NAME,...",
                   help="parameters to fit, of surface_energy, static_friction, "
                        "rolling_friction (default: torque surface_energy; shear "
                        "surface_energy,static_friction: c and phi are two numbers)")
    p.add_argument("--replicates", type=int, default=2, metavar="N",
                   help="pours in the fit, seeds --seed .. --seed + N - 1 (default 2; at "
                        "least 2: their spread is the noise)")
    p.add_argument("--validation-replicates", type=int, default=2, metavar="N",
                   help="fresh pours run with the calibrated materials, seeds from --seed + "
                        "1000 (default 2)")
    p.add_argument("--seed", type=int, default=0, help="first seed of the fit's pours")
    p.add_argument("--max-iterations", type=int, default=8, metavar="K",
                   help="trial steps at most (each one DEM run per pour, and per normal "
                        "stress for shear; default 8)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_materials_options(p)
    p.set_defaults(func=_calibrate)


def _names(args, default: str, check) -> tuple:
    text = default if args.fit is None else args.fit
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    try:
        check(names)
    except InputError as exc:
        raise CLIError(f"--fit {text}: {exc}") from None
    return names


def _counts(args) -> None:
    for opt, v, lo in (("--replicates", args.replicates, 2),
                       ("--validation-replicates", args.validation_replicates, 1),
                       ("--max-iterations", args.max_iterations, 1)):
        if v < lo:
            raise CLIError(f"{opt} {v}: must be >= {lo}")


def _run_with_bar(args, names, calibrate) -> dict:
    """``calibrate(progress=...)`` with a progress bar over the trials (unless --no-progress);
    the fitted values printed; the summary."""
    bar = None if args.no_progress else tqdm(total=args.max_iterations + 1, unit="trial",
                                             desc="dem calibrate")

    def tell(k, row):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(objective=f"{row['objective']:.3g}",
                            **{n: f"{row[n]:.3g}" for n in names})

    try:
        summary = calibrate(progress=tell)
    finally:
        if bar is not None:
            bar.close()
    se = summary["std_errors"] or {}
    for n, v in summary["fitted"].items():
        print(f"{n} = {v:.4g}" + (f" +- {se[n]:.2g}" if n in se else " (no standard error)"))
    return summary


def _check_start(x0, names) -> None:
    if any(v <= 0 for v in x0):
        raise CLIError(f"--fit {','.join(names)}: the start values {x0} must be positive (the "
                       "fit works in their logarithm); set them with --materials or the options")


def _calibrate(args) -> int:
    if args.target == "shear":
        return _calibrate_shear(args)
    from jaxregolith.calibrate import dem_torque as dt
    from jaxregolith.calibrate import dem_torque_files
    from jaxregolith.scenes.excavation import make_scene

    for opt, v in (("--state", args.state), ("--targets", args.targets),
                   ("--normal-stress", args.normal_stress), ("--lab-range", args.lab_range or None)):
        if v is not None:
            raise CLIError(f"{opt} is for --target shear; a torque fit takes --curve")
    if args.curve is None:
        raise CLIError("--target torque needs --curve FILE (a torque curve in the calibration "
                       "CSV schema)")
    out = check_output_dir(args.out)
    curve_file = read_torque_csv(args.curve)
    names = _names(args, "surface_energy", dt._check_names)
    _counts(args)
    if args.bulk_density is None:
        args.bulk_density = 1524.0
    meta = curve_file.metadata
    alpha = args.entry_angle if args.entry_angle is not None else meta["entry_angle_deg"]
    gravity = resolve_gravity(args.gravity) if args.gravity is not None \
        else meta["gravity_m_s2"]
    if not math.isfinite(args.bulk_density):
        raise CLIError(f"--bulk-density {args.bulk_density}: must be a finite number")
    materials = materials_from_args(args, args.scale)
    with option_names(_OPTIONS):
        scene = make_scene(alpha, args.bulk_density, gravity, args.scale, seed=args.seed,
                           materials=materials)
    curve = dt.Curve(curve_file.rotation_deg, curve_file.torque_Nm, str(args.curve))
    inside = (curve.rotation_deg >= -alpha) & (curve.rotation_deg <= alpha)
    if inside.sum() < 2:
        raise CLIError(f"--curve {args.curve}: fewer than two of its points lie in the dig's "
                       f"-{alpha:g} to {alpha:g} deg; give --entry-angle of the curve's test")
    _check_start(dt.start_values(scene.materials, names), names)
    seeds = [args.seed + k for k in range(args.replicates)]
    val_seeds = [args.seed + 1000 + k for k in range(args.validation_replicates)]
    summary = _run_with_bar(args, names, lambda progress: dem_torque_files.calibrate_to_curve(
        scene=scene, curve=curve, names=names, seeds=seeds, validation_seeds=val_seeds,
        out=out, max_iterations=args.max_iterations, command=" ".join(sys.argv),
        progress=progress))
    a = summary["achieved"]
    print(f"fresh pours: peak {a['peak_torque_Nm']:.3g} +- {a['peak_torque_Nm_std']:.2g} N m "
          f"(target {summary['target']['peak_torque_Nm']:.3g}), rms gap {a['rms_gap_Nm']:.3g} "
          f"N m; {summary['stop_reason']} -> {Path(out) / 'summary.json'}")
    return 0


def _calibrate_shear(args) -> int:
    from jaxregolith.calibrate import dem_shear as ds
    from jaxregolith.calibrate import dem_shear_files
    from jaxregolith.scenes.scene_run import state_bulk_density

    for opt, v in (("--curve", args.curve), ("--entry-angle", args.entry_angle),
                   ("--gravity", args.gravity)):
        if v is not None:
            raise CLIError(f"{opt} is for --target torque; a shear fit takes --state")
    if args.state is None:
        raise CLIError("--target shear needs --state loose|medium|dense (the row of Table 3, "
                       "or of --targets, to match)")
    density = state_bulk_density(args.state) if args.bulk_density is None else args.bulk_density
    target = (ds.table3_target(args.state, density) if args.targets is None
              else ds.read_targets(args.targets, args.state, density))
    names = _names(args, ",".join(ds.DEFAULT_FIT), ds._check_names)
    _counts(args)
    materials = materials_from_args(args, args.scale)
    spec = box_spec(args, scale=args.scale, bulk_density=density, materials=materials,
                    seed=args.seed)
    _check_start([materials.particle_contact(n) for n in names], names)
    out = check_output_dir(args.out)
    summary = _run_with_bar(args, names, lambda progress: dem_shear_files.calibrate_to_envelope(
        spec=spec, target=target, names=names, replicates=args.replicates,
        validation_replicates=args.validation_replicates, out=out,
        max_iterations=args.max_iterations, command=" ".join(sys.argv), progress=progress))
    a = summary["achieved"]
    print(f"fresh pours: c = {a['cohesion_Pa']:.0f} +- {a['cohesion_se_Pa']:.0f} Pa, phi = "
          f"{a['friction_angle_deg']:.1f} +- {a['friction_angle_se_deg']:.1f} deg (target "
          f"{target.cohesion_Pa:.0f} Pa, {target.friction_angle_deg:.1f} deg); "
          f"{summary['stop_reason']} -> {Path(out) / 'summary.json'}")
    return 0
