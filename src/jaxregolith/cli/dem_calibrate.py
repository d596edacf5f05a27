"""``jaxregolith dem calibrate``: fit the DEM's contact parameters to a torque curve by gradient.

The work is :func:`jaxregolith.calibrate.dem_torque.fit_torque_curve` (files:
:func:`jaxregolith.calibrate.dem_torque_files.write_calibration_outputs`); this module is
argparse, the checks of every input before anything is written, and the progress bar.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from tqdm.auto import tqdm

from jaxregolith.cli._common import CLIError, check_output_dir, option_names
from jaxregolith.cli.dem_materials import add_materials_options, materials_from_args
from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.params import resolve_gravity

__all__ = ["register"]

_OPTIONS = {"entry_angle": "--entry-angle {value:g}", "bulk_density": "--bulk-density {value:g}",
            "gravity": "--gravity {value:g}"}


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "calibrate",
        help="fit the DEM's surface energy (and friction) to a torque curve, by gradient",
        description=(
            "Calibrate the DEM's particle-particle contact parameters so that the excavation "
            "torque of the DEM (the mean over --replicates pours, the same pours at every "
            "step) matches a torque curve in the calibration CSV schema (a ground test, or a "
            "DEM run's torque.csv). Gauss-Newton / Levenberg-Marquardt steps in the "
            "logarithm of the parameters, with the torque's gradient by forward-mode "
            "autodiff through the DEM (the restarted estimator, docs/dem-gradients.md) and "
            "its length corrected from the steps; then fresh pours (seeds never used in the "
            "fit) are dug with the calibrated materials. Writes calibrated_materials.json "
            "(for --materials of every DEM command), history.csv (every trial), curves.csv, "
            "calibration.png and summary.json. Run the same command again to resume."
        ),
    )
    p.add_argument("--target", required=True, choices=("torque",),
                   help="what to match: torque = a torque curve (--curve)")
    p.add_argument("--curve", required=True, metavar="FILE",
                   help="the target torque curve (CSV in the calibration schema: rotation_deg, "
                        "torque_Nm)")
    p.add_argument("--entry-angle", type=float, metavar="DEG",
                   help="entry angle alpha in degrees (default: the curve's entry_angle_deg)")
    p.add_argument("--gravity", metavar="earth|moon|M_S2",
                   help="gravity (default: the curve's gravity_m_s2)")
    p.add_argument("--bulk-density", type=float, default=1524.0, metavar="KG_M3",
                   help="bulk density of the DEM beds in kg/m^3 (default 1524, Table 6's "
                        "middle)")
    p.add_argument("--scale", default="cpu", choices=("cpu", "paper", "tiny"),
                   help="particle scale as for 'dem excavate' (default cpu; tiny: tests)")
    p.add_argument("--fit", default="surface_energy", metavar="NAME,...",
                   help="parameters to fit, of surface_energy, static_friction, "
                        "rolling_friction (default surface_energy)")
    p.add_argument("--replicates", type=int, default=2, metavar="N",
                   help="pours in the fit, seeds --seed .. --seed + N - 1 (default 2; at "
                        "least 2: their spread is the noise)")
    p.add_argument("--validation-replicates", type=int, default=2, metavar="N",
                   help="fresh pours dug with the calibrated materials, seeds from --seed + "
                        "1000 (default 2)")
    p.add_argument("--seed", type=int, default=0, help="first seed of the fit's pours")
    p.add_argument("--max-iterations", type=int, default=8, metavar="K",
                   help="trial steps at most (each one DEM run per pour; default 8)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_materials_options(p)
    p.set_defaults(func=_calibrate)


def _calibrate(args) -> int:
    from jaxregolith.calibrate import dem_torque as dt
    from jaxregolith.calibrate import dem_torque_files
    from jaxregolith.scenes.excavation import make_scene

    out = check_output_dir(args.out)
    curve_file = read_torque_csv(args.curve)
    names = tuple(n.strip() for n in args.fit.split(",") if n.strip())
    try:
        dt._check_names(names)
    except InputError as exc:
        raise CLIError(f"--fit {args.fit}: {exc}") from None
    for opt, v, lo in (("--replicates", args.replicates, 2),
                       ("--validation-replicates", args.validation_replicates, 1),
                       ("--max-iterations", args.max_iterations, 1)):
        if v < lo:
            raise CLIError(f"{opt} {v}: must be >= {lo}")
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
    x0 = dt.start_values(scene.materials, names)
    if any(v <= 0 for v in x0):
        raise CLIError(f"--fit {args.fit}: the start values {x0} must be positive (the fit "
                       "works in their logarithm); set them with --materials or the options")
    seeds = [args.seed + k for k in range(args.replicates)]
    val_seeds = [args.seed + 1000 + k for k in range(args.validation_replicates)]
    bar = None if args.no_progress else tqdm(total=args.max_iterations + 1, unit="trial",
                                             desc="dem calibrate")

    def tell(k, row):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(objective=f"{row['objective']:.3g}",
                            **{n: f"{row[n]:.3g}" for n in names})

    try:
        summary = dem_torque_files.calibrate_to_curve(
            scene=scene, curve=curve, names=names, seeds=seeds, validation_seeds=val_seeds,
            out=out, max_iterations=args.max_iterations, command=" ".join(sys.argv),
            progress=tell)
    finally:
        if bar is not None:
            bar.close()
    se = summary["std_errors"] or {}
    for n, v in summary["fitted"].items():
        print(f"{n} = {v:.4g}" + (f" +- {se[n]:.2g}" if n in se else " (no standard error)"))
    a = summary["achieved"]
    print(f"fresh pours: peak {a['peak_torque_Nm']:.3g} +- {a['peak_torque_Nm_std']:.2g} N m "
          f"(target {summary['target']['peak_torque_Nm']:.3g}), rms gap {a['rms_gap_Nm']:.3g} "
          f"N m; {summary['stop_reason']} -> {Path(out) / 'summary.json'}")
    return 0
