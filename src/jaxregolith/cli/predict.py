"""``jaxregolith predict``: one torque curve of the swing-arm shovel, with its summary.

Writes, on request, the curve as a schema-1 torque CSV (:mod:`jaxregolith.io.torque_csv`), a JSON
summary and a plot; output paths are checked before the work starts and written all-or-nothing.
An entry angle that cuts deeper than the shovel's plate is refused, one outside the paper's tests
is predicted with a warning (:mod:`jaxregolith.excavation.domain`).
"""

from __future__ import annotations

import argparse
import json

import jax
import numpy as np

from jaxregolith import params
from jaxregolith.cli._common import (
    SOIL_OPERATION_NAMES,
    SOIL_OPERATION_OPTIONS,
    add_model_options,
    check_distinct,
    check_output_file,
    degrees,
    metadata_for,
    model_config,
    operation_from_values,
    option_names,
    output_errors,
    plot_formats,
    soil_from_values,
    staged_outputs,
)
from jaxregolith.errors import InputError
from jaxregolith.excavation import (
    check_geometry,
    check_inputs,
    summarize,
    extrapolation_notes,
    torque_curve,
)
from jaxregolith.io.torque_csv import write_torque_csv

__all__ = ["register", "run", "predict"]

_DESCRIPTION = """\
Predict the excavation torque of the paper's swing-arm sampling shovel (w = 0.04 m, L = 0.205 m;
Jin et al., Aerospace 2025, Table 1) over one sweep. The tip enters the surface at the entry
angle alpha, rotates through theta = -alpha ... +alpha (deepest point L (1 - cos alpha) at
theta = 0) and leaves the surface. Soil: a JLU-6 preset (Tables 2-3), optionally with single values
overridden. Prints the peak torque, maximum depth, work and swept volume/mass.
"""

_EPILOG = """\
examples:
  jaxregolith predict --soil dense --entry-angle 35 --gravity moon
  jaxregolith predict --cohesion 800 --friction-angle 30 --density 1500 --csv curve.csv --plot curve.png
  jaxregolith predict --model swick-perumpral --failure-angle critical --json summary.json

units: angles in degrees, cohesion in Pa, density in kg/m^3, gravity in m/s^2, torque in N m,
depth in m, work in J (N m rad).
"""


def add_soil_options(parser: argparse.ArgumentParser, *, many: bool = False) -> None:
    """Soil, entry-angle and gravity options (``many``: help text for comma lists / ranges)."""
    vals = " (comma list or start:stop:step)" if many else ""
    grp = parser.add_argument_group("soil and operation")
    grp.add_argument(
        "--soil",
        default="medium",
        metavar="PRESET" + ("[,PRESET...]" if many else ""),
        help="JLU-6 soil preset: loose, medium or dense (Tables 2-3: density 1290/1350/1430 "
        "kg/m^3, cohesion 250/500/1150 Pa, friction angle 26.2/27.4/25.9 deg)"
        + (", comma-separated" if many else "")
        + " (default: medium)",
    )
    grp.add_argument(
        "--cohesion",
        metavar="PA",
        default=None,
        **({} if many else {"type": float}),
        help="soil cohesion c in Pa, overrides the preset's; valid 0-1e6" + vals,
    )
    grp.add_argument(
        "--friction-angle",
        metavar="DEG",
        default=None,
        **({} if many else {"type": float}),
        help="internal friction angle phi in degrees, overrides the preset's; valid 0-60" + vals,
    )
    grp.add_argument(
        "--density",
        metavar="KG_M3",
        default=None,
        **({} if many else {"type": float}),
        help="bulk density gamma in kg/m^3, overrides the preset's; valid (0, 20000]" + vals,
    )
    grp.add_argument(
        "--external-friction-angle",
        metavar="DEG",
        default=None,
        **({} if many else {"type": float}),
        help="soil-tool friction angle delta in degrees (default: 32, Table 1); valid 0-60" + vals,
    )
    grp.add_argument(
        "--adhesion",
        metavar="PA",
        type=float,
        default=None,
        help="soil-tool adhesion C_a in Pa (default 0; not in the paper's torque)",
    )
    grp.add_argument(
        "--surcharge",
        metavar="KG_M2",
        type=float,
        default=None,
        help="surcharge q on the surface, mass per area in kg/m^2 (default 0; not in the paper's "
        "torque)",
    )
    grp.add_argument(
        "--entry-angle",
        metavar="DEG",
        default=("30" if many else 30.0),
        **({} if many else {"type": float}),
        help="entry angle alpha in degrees; the sweep is theta in [-alpha, alpha]. The shovel's "
        "geometry allows up to 72.98 (deeper, the whole plate is buried); the paper tested "
        "20-40, outside which the model is extrapolated (a warning). Default: 30; the paper's "
        "tests used 25, 30, 35" + vals,
    )
    grp.add_argument(
        "--gravity",
        metavar="G",
        default="earth",
        help="gravity: earth (9.8 m/s^2), moon (1.633 m/s^2) or a value in m/s^2 in [0, 100]"
        + (" (comma list; numbers also as start:stop:step)" if many else "")
        + " (default: earth)",
    )


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "predict",
        help="predict one torque curve (CSV, JSON, PNG)",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_soil_options(parser)
    add_model_options(parser)
    out = parser.add_argument_group("output")
    out.add_argument("--csv", metavar="PATH", help="write the curve as a torque CSV (schema 1)")
    out.add_argument("--json", metavar="PATH", help="write the summary and inputs as JSON")
    out.add_argument("--plot", metavar="PATH", help="write a figure of the torque curve (format "
                     "from the suffix: .png, .pdf, .svg, ...)")
    parser.set_defaults(func=run)


def predict(config, soil, tool, operation, n_points: int):
    """Curve and summary as NumPy float64: ``(columns, summary)``; see :func:`run`."""
    with option_names(SOIL_OPERATION_OPTIONS):
        check_inputs(config, soil, tool, operation, names=SOIL_OPERATION_NAMES)

    @jax.jit
    def evaluate(soil, tool, operation):
        curve = torque_curve(config, soil, tool, operation, n_points)
        return curve, summarize(curve, soil, tool, operation)

    curve, summary = jax.device_get(evaluate(soil, tool, operation))
    columns = {
        "rotation_deg": degrees(curve.theta),
        "depth_m": curve.depth,
        "torque_Nm": curve.torque,
        "torque_t1_Nm": curve.t1,
        "torque_t2_Nm": curve.t2,
    }
    if config.model != "paper":
        columns["torque_adhesion_Nm"] = curve.t_adhesion
        columns["torque_inertia_Nm"] = curve.t_inertia
    columns["force_N"] = curve.force
    columns["rake_deg"] = degrees(curve.rake)
    columns["failure_angle_deg"] = degrees(curve.failure_angle)
    for name, values in columns.items():
        if not np.all(np.isfinite(values)):
            raise InputError(
                f"the model gave non-finite {name} for these inputs (outside the model's domain)"
            )
    out = {
        "peak_torque_Nm": float(summary.peak_torque),
        "peak_rotation_deg": float(degrees(summary.peak_rotation)),
        "max_depth_m": float(summary.max_depth),
        "work_J": float(summary.work),
        "swept_volume_m3": float(summary.swept_volume),
        "swept_mass_kg": float(summary.swept_mass),
    }
    return columns, out


def run(args) -> int:
    for option in ("csv", "json"):
        if getattr(args, option):
            check_output_file(getattr(args, option), f"--{option}")
    if args.plot:
        check_output_file(args.plot, "--plot", formats=plot_formats())
    check_distinct({"--csv": args.csv, "--json": args.json, "--plot": args.plot})
    config = model_config(args)
    with option_names(SOIL_OPERATION_OPTIONS):
        soil = soil_from_values(
            args.soil,
            cohesion_Pa=args.cohesion,
            friction_angle_deg=args.friction_angle,
            density_kg_m3=args.density,
            external_friction_angle_deg=args.external_friction_angle,
            adhesion_Pa=args.adhesion,
            surcharge_kg_m2=args.surcharge,
        )
        gravity = params.resolve_gravity(args.gravity)
        op = operation_from_values(args.entry_angle, gravity, args.angular_speed)
    tool = params.shovel_preset()
    check_geometry(tool, op.entry_angle, name="--entry-angle")
    warnings = extrapolation_notes(tool, op.entry_angle)
    columns, summary = predict(config, soil, tool, op, args.points)
    meta = metadata_for(soil, tool, op)
    text = {
        "source": f"model:{config.model}",
        "model": config.model,
        "failure_angle_rule": config.failure_angle,
        "rake_law": config.rake_law,
        "soil_preset": args.soil,
        "generator": "jaxregolith predict",
    }
    print(
        f"model {config.model} (failure angle: {config.failure_angle}, rake law: "
        f"{config.rake_law}), soil {args.soil}: c = {meta['cohesion_Pa']:g} Pa, "
        f"phi = {meta['friction_angle_deg']:.4g} deg, gamma = {meta['density_kg_m3']:g} kg/m^3, "
        f"delta = {meta['external_friction_angle_deg']:.4g} deg"
    )
    print(
        f"entry angle {meta['entry_angle_deg']:g} deg, gravity {meta['gravity_m_s2']:g} m/s^2, "
        f"{args.points} points"
    )
    for w in warnings:
        print(f"WARNING: {w}")
    print(
        f"peak torque   {summary['peak_torque_Nm']:.6g} N m at theta = "
        f"{summary['peak_rotation_deg']:.3g} deg"
    )
    print(f"max depth     {1e3 * summary['max_depth_m']:.4g} mm")
    print(f"work          {summary['work_J']:.6g} J")
    print(
        f"swept volume  {1e6 * summary['swept_volume_m3']:.5g} cm^3, "
        f"swept mass {1e3 * summary['swept_mass_kg']:.5g} g"
    )
    with staged_outputs() as st:
        if args.csv:
            with output_errors(args.csv):
                write_torque_csv(st.path(args.csv), columns, meta, text)
        if args.json:
            report = dict(summary)
            report["inputs"] = dict(meta, **text, points=args.points)
            report["warnings"] = warnings
            with output_errors(args.json):
                st.path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        if args.plot:
            # Deferred: matplotlib is heavy, and only this output needs it.
            from jaxregolith.plot import plot_torque_curve

            with output_errors(args.plot):
                plot_torque_curve(
                    st.path(args.plot),
                    columns["rotation_deg"],
                    columns["torque_Nm"],
                    t1_Nm=columns["torque_t1_Nm"],
                    t2_Nm=columns["torque_t2_Nm"],
                    depth_m=columns["depth_m"],
                    title=f"{config.model} model, {args.soil} soil, entry angle "
                    f"{meta['entry_angle_deg']:g} deg, g = {meta['gravity_m_s2']:g} m/s^2",
                )
    for path in (args.csv, args.json, args.plot):
        if path:
            print(f"wrote {path}")
    return 0
