"""``jaxregolith sweep``: torque-curve summaries over a grid of parameters, in one compiled call.

Every option of ``predict`` that describes the soil or the operation takes a comma list and/or
``start:stop:step`` ranges here; the sweep is their Cartesian product (soil presets slowest, then
entry angle, cohesion, friction angle, density, external friction angle, gravity, the last
fastest). Output: one CSV.

CSV layout (``#`` lines first: ``key = value`` metadata, the model choices):

* default: one row per parameter set, ``case`` (0-based), its inputs (``soil``,
  ``entry_angle_deg``, ``cohesion_Pa``, ``friction_angle_deg``, ``density_kg_m3``,
  ``external_friction_angle_deg``, ``gravity_m_s2``) and its summary (``peak_torque_Nm``,
  ``peak_rotation_deg``, ``max_depth_m``, ``work_J``, ``swept_volume_m3``, ``swept_mass_kg``);
* ``--per-point``: one row per sweep point of every set: ``case``, the inputs, ``rotation_deg``,
  ``depth_m``, ``torque_Nm``, ``torque_t1_Nm``, ``torque_t2_Nm``.
"""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np

from jaxregolith import params, sweep
from jaxregolith.cli._common import (
    SOIL_OPERATION_NAMES,
    SOIL_OPERATION_OPTIONS,
    add_model_options,
    check_output_file,
    degrees,
    model_config,
    option_names,
    output_errors,
    soil_from_values,
    staged_outputs,
)
from jaxregolith.cli.predict import add_soil_options
from jaxregolith.errors import InputError
from jaxregolith.excavation import check_geometry, check_inputs, extrapolation_notes

__all__ = ["register", "run", "parse_values", "MAX_SETS_TIMES_POINTS"]

# Upper bound on (parameter sets) x (points per curve) for one sweep (memory: ~100 bytes a point).
MAX_SETS_TIMES_POINTS = 20_000_000
_MAX_VALUES = 100_000

_DESCRIPTION = """\
Sweep the shovel's torque model over a grid of parameters and write one CSV: by default one row
per parameter set with its summary (peak torque, maximum depth, work, swept volume and mass); with
--per-point, one row per sweep point. Values: a comma list (25,30,35), ranges start:stop:step with
the stop included when it falls on the step (20:40:5 = 20,25,30,35,40), or both (20:30:5,40).
Presets: --soil loose,medium,dense; --gravity earth,moon or numbers. The grid is the Cartesian
product of every option given; explicit soil values override each preset's.
"""

_EPILOG = """\
examples:
  jaxregolith sweep --entry-angle 20:40:5 --gravity earth,moon --csv sweep.csv
  jaxregolith sweep --soil loose,medium,dense --cohesion 200:1350:50 --csv c.csv
  jaxregolith sweep --friction-angle 20,25,30,35 --per-point --points 61 --csv points.csv

units: angles in degrees, cohesion in Pa, density in kg/m^3, gravity in m/s^2, torque in N m,
depth in m, work in J.
"""


def parse_values(text: str, name: str) -> list[float]:
    """``"25,30,35"``, ``"20:40:5"`` (stop included when on the step) or a mix -> floats."""
    out: list[float] = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            raise InputError(f"{name}: empty value in {text!r}; use e.g. 25,30,35 or 20:40:5")
        if ":" in item:
            parts = item.split(":")
            if len(parts) != 3:
                raise InputError(
                    f"{name}: range {item!r} must be start:stop:step, e.g. 20:40:5"
                )
            try:
                start, stop, step = (float(p) for p in parts)
            except ValueError:
                raise InputError(
                    f"{name}: range {item!r} must be three numbers start:stop:step, e.g. 20:40:5"
                ) from None
            if not all(math.isfinite(v) for v in (start, stop, step)):
                raise InputError(f"{name}: range {item!r} must be finite numbers")
            if step <= 0.0:
                raise InputError(f"{name}: range {item!r} needs a step > 0")
            if stop < start:
                raise InputError(f"{name}: range {item!r} needs stop >= start")
            count = int(math.floor((stop - start) / step * (1 + 1e-12) + 1e-9)) + 1
            if count > _MAX_VALUES:
                raise InputError(
                    f"{name}: range {item!r} has {count} values; at most {_MAX_VALUES} allowed"
                )
            # Rounded to 12 decimals: 0:1:0.1 gives 0.3, not 0.30000000000000004.
            out.extend(float(v) for v in np.round(start + step * np.arange(count), 12))
        else:
            try:
                value = float(item)
            except ValueError:
                raise InputError(
                    f"{name}: {item!r} is not a number (use a comma list such as 25,30,35 or a "
                    "range start:stop:step such as 20:40:5)"
                ) from None
            if not math.isfinite(value):
                raise InputError(f"{name}: {item!r} is not a finite number")
            out.append(value)
    return out


def _gravities(text: str) -> list[float]:
    values: list[float] = []
    for item in str(text).split(","):
        key = item.strip().lower()
        if key in params.GRAVITY_PRESETS:
            values.append(params.gravity_preset(key))
        else:
            try:
                values.extend(parse_values(key, "--gravity"))
            except ValueError:
                raise InputError(
                    f"--gravity: {item.strip()!r} is neither a preset (earth, moon) nor a number "
                    "or start:stop:step range in m/s^2"
                ) from None
    for v in values:
        params.resolve_gravity(v)  # range check with a clear message
    return values


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="sweep the torque model over a parameter grid (one CSV)",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_soil_options(parser, many=True)
    add_model_options(parser)
    out = parser.add_argument_group("output")
    out.add_argument("--csv", metavar="PATH", required=True, help="the CSV to write (required)")
    out.add_argument(
        "--per-point",
        action="store_true",
        help="one row per sweep point (rotation angle) instead of one per parameter set",
    )
    out.add_argument(
        "--shard",
        action="store_true",
        help="split the batch over all local accelerator devices (no effect with one device)",
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    check_output_file(args.csv, "--csv")
    # Every soil and operation value here comes from the option of the same name.
    with option_names(SOIL_OPERATION_OPTIONS):
        return _run(args)


def _run(args) -> int:
    config = model_config(args)
    presets = [p.strip() for p in str(args.soil).split(",")]
    for p in presets:
        if p not in params.SOIL_PRESETS:
            raise InputError(
                f"--soil: unknown soil preset {p!r}; choose from {', '.join(params.SOIL_PRESETS)} "
                "(comma-separated)"
            )
    # (axis name in sweep.grid, option text, option name, degrees?)
    specs = [
        ("entry_angle", args.entry_angle, "--entry-angle", True),
        ("cohesion", args.cohesion, "--cohesion", False),
        ("friction_angle", args.friction_angle, "--friction-angle", True),
        ("density", args.density, "--density", False),
        ("external_friction_angle", args.external_friction_angle, "--external-friction-angle", True),
    ]
    axes: dict[str, list[float]] = {}
    for axis, text, option, is_angle in specs:
        if text is None:
            continue
        values = parse_values(text, option)
        axes[axis] = [math.radians(v) for v in values] if is_angle else values
    axes["gravity"] = _gravities(args.gravity)
    soils = [
        soil_from_values(p, adhesion_Pa=args.adhesion, surcharge_kg_m2=args.surcharge)
        for p in presets
    ]
    n_sets = len(soils) * math.prod(len(v) for v in axes.values())
    if n_sets * args.points > MAX_SETS_TIMES_POINTS:
        raise InputError(
            f"the sweep has {n_sets} parameter sets x {args.points} points = "
            f"{n_sets * args.points:.3g} points; at most {MAX_SETS_TIMES_POINTS:.3g} allowed "
            "(use fewer values or --points)"
        )
    speed = math.radians(args.angular_speed)
    if not math.isfinite(speed) or speed < 0.0:
        raise InputError(f"--angular-speed {args.angular_speed:g} is outside the valid range "
                         "[0, 5729] deg/s")
    op = params.Operation(entry_angle=math.radians(30.0), angular_speed=speed, gravity=9.8)
    tool = params.shovel_preset()
    cases = sweep.grid(soils, tool, op.astype(None), **axes)
    alphas = np.unique(np.asarray(cases.operation.entry_angle))
    params.Operation(alphas, speed, 9.8).validate()  # (0, 90) deg first, then the geometry
    check_geometry(tool, alphas, name="--entry-angle")
    check_inputs(config, cases.soil, cases.tool, cases.operation, names=SOIL_OPERATION_NAMES)
    warnings = extrapolation_notes(tool, alphas)
    result = sweep.evaluate(config, cases, args.points, shard=args.shard, check=False)
    with staged_outputs() as st, output_errors(args.csv):
        _write(st.path(args.csv), args, config, presets, cases, result)
    s = result.summary
    peak = np.asarray(s.peak_torque)
    print(
        f"{n_sets} parameter sets x {args.points} points, model {config.model} "
        f"(failure angle: {config.failure_angle}, rake law: {config.rake_law})"
    )
    for w in warnings:
        print(f"WARNING: {w}")
    print(f"peak torque {np.min(peak):.5g} ... {np.max(peak):.5g} N m")
    print(f"wrote {args.csv}")
    return 0


def _write(path, args, config, presets, cases, result) -> None:
    n_sets = cases.size
    per_soil = n_sets // len(presets)
    soil_names = np.repeat(np.array(presets, dtype=object), per_soil)
    inputs = {
        "entry_angle_deg": degrees(cases.operation.entry_angle),
        "cohesion_Pa": np.asarray(cases.soil.cohesion),
        "friction_angle_deg": degrees(cases.soil.friction_angle),
        "density_kg_m3": np.asarray(cases.soil.density),
        "external_friction_angle_deg": degrees(cases.soil.external_friction_angle),
        "gravity_m_s2": np.asarray(cases.operation.gravity),
    }
    meta = {
        "generator": "jaxregolith sweep",
        "model": config.model,
        "failure_angle_rule": config.failure_angle,
        "rake_law": config.rake_law,
        "points_per_curve": args.points,
        "angular_speed_deg_s": args.angular_speed,
        "tool_width_m": float(cases.tool.width[0]),
        "tool_length_m": float(cases.tool.length[0]),
        "tool_radius_m": float(cases.tool.radius[0]),
        "adhesion_Pa": float(cases.soil.adhesion[0]),
        "surcharge_kg_m2": float(cases.soil.surcharge[0]),
        "layout": "one row per sweep point" if args.per_point else "one row per parameter set",
    }
    with open(path, "w", newline="") as fh:
        fh.write("# jaxregolith sweep\n")
        for key, value in meta.items():
            fh.write(f"# {key} = {value}\n")
        w = csv.writer(fh, lineterminator="\n")
        if not args.per_point:
            s = result.summary
            cols = dict(inputs)
            cols.update(
                peak_torque_Nm=np.asarray(s.peak_torque),
                peak_rotation_deg=degrees(s.peak_rotation),
                max_depth_m=np.asarray(s.max_depth),
                work_J=np.asarray(s.work),
                swept_volume_m3=np.asarray(s.swept_volume),
                swept_mass_kg=np.asarray(s.swept_mass),
            )
            w.writerow(["case", "soil", *cols])
            arrays = [np.asarray(v, dtype=np.float64) for v in cols.values()]
            for i in range(n_sets):
                w.writerow([i, soil_names[i], *(repr(float(a[i])) for a in arrays)])
        else:
            c = result.curves
            point_cols = {
                "rotation_deg": degrees(c.theta),
                "depth_m": np.asarray(c.depth),
                "torque_Nm": np.asarray(c.torque),
                "torque_t1_Nm": np.asarray(c.t1),
                "torque_t2_Nm": np.asarray(c.t2),
            }
            w.writerow(["case", "soil", *inputs, *point_cols])
            in_arrays = [np.asarray(v, dtype=np.float64) for v in inputs.values()]
            pt_arrays = [np.asarray(v, dtype=np.float64) for v in point_cols.values()]
            for i in range(n_sets):
                head = [i, soil_names[i], *(repr(float(a[i])) for a in in_arrays)]
                for j in range(pt_arrays[0].shape[1]):
                    w.writerow(head + [repr(float(a[i, j])) for a in pt_arrays])
