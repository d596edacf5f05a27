"""``jaxregolith calibrate``: fit soil parameters to torque curves and report what they determine.

With no FILE it fits the shipped example curves (data/ground_tests/, SYNTHETIC: JLU-6 medium,
entry angles 25/30/35 deg, Earth gravity; see data/README.md).

Non-fitted parameters come from ``--fixed``, then the files' metadata (when they agree), then the
preset ``--soil``; the report says which, and with none of the three the command stops and says
what to pass. Output paths are checked before the fit starts, and written all-or-nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from jaxregolith import calibrate, params
from jaxregolith._data import data_dir
from jaxregolith.calibrate.problem import UNITS
from jaxregolith.cli._common import (
    CLIError,
    check_distinct,
    check_output_file,
    option_names,
    output_errors,
    plot_formats,
    staged_outputs,
)
from jaxregolith.excavation import ModelConfig, check_geometry

__all__ = ["register", "run"]

# How the library's messages and the report call the ways of giving values.
_NAMES = {
    "fixed": "--fixed",
    "soil": "--soil",
    "free": "--fit",
    "predict_entry_angle": "--predict-entry-angle",
    "predict_gravity": "--predict-gravity",
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="fit cohesion, friction angle and/or density to torque curves",
        description=(
            "Least-squares identification of soil parameters from torque-curve CSV files (the "
            "format `jaxregolith predict --csv` writes), with standard errors, correlations, an "
            "identifiability check, a lack-of-fit check and, optionally, a prediction at another "
            "gravity or entry angle. With no FILE, runs on the shipped example curves "
            "(synthetic, data/ground_tests/)."
        ),
    )
    p.add_argument("files", nargs="*", metavar="FILE", help="torque-curve CSV files (schema 1)")
    p.add_argument(
        "--fit",
        default="cohesion,friction_angle,density",
        help="comma-separated parameters to fit (default: all three)",
    )
    p.add_argument(
        "--fixed",
        default="",
        help="values of non-fitted parameters, e.g. 'friction_angle=27.4,density=1350' "
        "(Pa, deg, kg/m^3). What --fixed does not give comes from the files' metadata "
        "(cohesion_Pa, friction_angle_deg, density_kg_m3) when they agree, then from --soil",
    )
    p.add_argument(
        "--soil",
        metavar="PRESET",
        choices=params.SOIL_PRESETS,
        help="JLU-6 preset (loose, medium, dense; Tables 2-3) for the non-fitted parameters that "
        "neither --fixed nor the files give (default: none; the command then says what is missing)",
    )
    p.add_argument("--model", default="paper", help="paper, swick-perumpral, mckyes or reece")
    p.add_argument("--failure-angle", default="paper", help="paper, passive or critical")
    p.add_argument("--rake-law", default="entry", help="entry or geometric")
    p.add_argument("--solver", default="lm", help="lm, jaxopt-lm, optax-lbfgs or optax-adam")
    p.add_argument("--starts", type=int, default=4, help="multi-start design size, >= 1 (default 4)")
    p.add_argument("--json", metavar="PATH", help="write the result as JSON")
    p.add_argument("--plot", metavar="PATH", help="write a figure of data, fit and residuals "
                   "(format from the suffix: .png, .pdf, .svg, ...)")
    p.add_argument(
        "--predict-gravity",
        metavar="G",
        help="predict the curve at this gravity: earth, moon or a value in m/s^2 (default with "
        "no FILE: moon)",
    )
    p.add_argument(
        "--predict-entry-angle",
        type=float,
        metavar="DEG",
        help="entry angle of the prediction [deg] (default: the curves' own when they share one, "
        "else the first curve's; the report says which)",
    )
    p.add_argument(
        "--profile", action="store_true", help="also compute profile-likelihood 95%% intervals"
    )
    p.set_defaults(func=run)


def _parse_fixed(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise CLIError(f"--fixed entry {item!r} is not NAME=VALUE")
        name, value = (s.strip() for s in item.split("=", 1))
        if name in out:
            raise CLIError(f"--fixed gives {name} twice")
        try:
            out[name] = float(value)
        except ValueError:
            raise CLIError(f"--fixed {name}={value}: {value!r} is not a number") from None
    return out


def _check_before_work(args, paths) -> None:
    """Everything that can be checked without fitting: output paths, option values."""
    if args.json:
        check_output_file(args.json, "--json")
    if args.plot:
        check_output_file(args.plot, "--plot", formats=plot_formats())
    check_distinct({"--json": args.json, "--plot": args.plot}, inputs=paths)
    if args.starts < 1:
        raise CLIError(f"--starts {args.starts} is outside the valid range [1, inf)")
    if args.predict_gravity is not None:
        with option_names({"gravity": "--predict-gravity {value:g}"}):
            params.resolve_gravity(args.predict_gravity)
    if args.predict_entry_angle is not None:
        a = args.predict_entry_angle
        if not (math.isfinite(a) and 0.0 < a < 90.0):
            raise CLIError(f"--predict-entry-angle {a:g} is outside the valid range (0, 90) deg")


def run(args: argparse.Namespace) -> int:
    if args.files:
        paths = [Path(f) for f in args.files]
    else:
        folder = data_dir() / "ground_tests"
        paths = sorted(folder.glob("*.csv"))
        if not paths:
            raise CLIError(f"no example curves found in {folder}")
        if args.predict_gravity is None:
            # The main job: what the fitted soil means for the same sweep on the Moon.
            args.predict_gravity = "moon"
    _check_before_work(args, paths)
    fixed = _parse_fixed(args.fixed)
    curves = calibrate.load_curves(paths)
    if args.predict_entry_angle is not None:
        check_geometry(curves[0].tool, math.radians(args.predict_entry_angle),
                       name="--predict-entry-angle")
    config = ModelConfig(model=args.model, failure_angle=args.failure_angle, rake_law=args.rake_law)
    with option_names({n: f"--fixed {n}={{value:g}}" for n in fixed}):
        result = calibrate.fit(
            curves,
            args.fit,
            config=config,
            solver=args.solver,
            fixed=fixed,
            soil=args.soil,
            n_starts=args.starts,
            option_names=_NAMES,
        )
    print(result.report())
    synthetic = [c for c in curves if c.source == "synthetic"]
    truths = [c.truth for c in curves if c.truth]
    if synthetic:
        print(
            f"\n  note: {len(synthetic)} of {len(curves)} curves are SYNTHETIC (file metadata "
            "'source = synthetic'), not measurements"
        )
    if truths and all(t == truths[0] for t in truths):
        t = truths[0]
        inside = []
        for n in result.names:
            if n in t:
                v = math.degrees(t[n]) if n == "friction_angle" else t[n]
                lo, hi = result.ci95[n]
                inside.append(f"{n} {v:.5g} ({'inside' if lo <= v <= hi else 'OUTSIDE'} the 95% interval)")
        if inside:
            print("  parameters stated in the files: " + "; ".join(inside))
    out = result.to_dict()
    if args.profile:
        profs = {}
        for n in result.names:
            pr = calibrate.profile(result, n)
            profs[n] = {"interval95": list(pr.interval)}
            lo, hi = pr.interval
            fmt = lambda x, side: f"{x:.5g}" if x is not None else f"(reaches the {side} bound)"  # noqa: E731
            print(f"  profile 95% interval of {n}: [{fmt(lo, 'lower')}, {fmt(hi, 'upper')}] {UNITS[n]}")
        out["profile"] = profs
    prediction = None
    if args.predict_gravity is not None or args.predict_entry_angle is not None:
        with option_names({"entry_angle": "--predict-entry-angle {value:g}",
                           "gravity": "--predict-gravity {value:g}"}):
            prediction = calibrate.predict(
                result, gravity=args.predict_gravity, entry_angle_deg=args.predict_entry_angle
            )
        print()
        print(_prediction_text(prediction))
        out["prediction"] = _prediction_json(prediction)
    with staged_outputs() as st:
        if args.json:
            with output_errors(args.json):
                st.path(args.json).write_text(json.dumps(out, indent=2, allow_nan=False) + "\n")
        if args.plot:
            # Deferred: matplotlib is heavy, and only this output needs it.
            from jaxregolith.calibrate.plots import save_fit_figure

            with output_errors(args.plot):
                save_fit_figure(st.path(args.plot), result, prediction)
    for path in (args.json, args.plot):
        if path:
            print(f"  wrote {path}")
    sys.stdout.flush()
    return 0


def _where(source: str) -> str:
    return "" if source == "given" else f", {source}"


def _prediction_text(pr) -> str:
    i = int(pr.torque.argmax())
    pct = round(100 * pr.level)
    lines = [
        f"  prediction at g = {pr.gravity:g} m/s^2{_where(pr.conditions['gravity'])}; entry angle "
        f"{math.degrees(pr.entry_angle):g} deg{_where(pr.conditions['entry_angle'])}:",
        f"    peak torque {pr.torque[i]:.4g} N m at theta = {round(math.degrees(pr.theta[i]), 6) + 0.0:g} deg",
        f"    {pct}% confidence band of the model curve  [{pr.lower[i]:.4g}, {pr.upper[i]:.4g}] N m "
        "(parameter covariance, delta method)",
        f"    {pct}% prediction interval of a new measurement  [{pr.prediction_lower[i]:.4g}, "
        f"{pr.prediction_upper[i]:.4g}] N m (adds the fit's residual sigma {pr.sigma:.3g} N m)",
        "    not included: the error of the model itself at these conditions (how the torque "
        "scales with gravity and entry angle beyond the calibration curves) and any error of the "
        "fixed parameters",
    ]
    lines += [f"  WARNING: {n}" for n in pr.notes]
    return "\n".join(lines)


def _prediction_json(pr) -> dict:
    i = int(pr.torque.argmax())
    floats = lambda a: [float(x) for x in a]  # noqa: E731
    return {
        "gravity_m_s2": pr.gravity,
        "gravity_source": pr.conditions["gravity"],
        "entry_angle_deg": math.degrees(pr.entry_angle),
        "entry_angle_source": pr.conditions["entry_angle"],
        "level": pr.level,
        "peak_torque_Nm": float(pr.torque[i]),
        "peak_rotation_deg": math.degrees(float(pr.theta[i])),
        "peak_confidence_band_Nm": [float(pr.lower[i]), float(pr.upper[i])],
        "peak_prediction_interval_Nm": [float(pr.prediction_lower[i]), float(pr.prediction_upper[i])],
        "residual_sigma_Nm": pr.sigma,
        "not_included": "the model's own error at these conditions; errors of fixed parameters",
        "rotation_deg": floats(pr.theta * 180.0 / math.pi),
        "torque_Nm": floats(pr.torque),
        "confidence_lower_Nm": floats(pr.lower),
        "confidence_upper_Nm": floats(pr.upper),
        "prediction_lower_Nm": floats(pr.prediction_lower),
        "prediction_upper_Nm": floats(pr.prediction_upper),
        "warnings": pr.notes,
    }

