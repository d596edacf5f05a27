"""``jaxregolith calibrate``: fit soil parameters to torque curves and report what they determine.

With no FILE it fits the shipped example curves (data/ground_tests/, SYNTHETIC: JLU-6 medium,
entry angles 25/30/35 deg, Earth gravity; see data/README.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from jaxregolith.cli._common import CLIError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="fit cohesion, friction angle and/or density to torque curves",
        description=(
            "Least-squares identification of soil parameters from torque-curve CSV files (the "
            "format `jaxregolith predict --csv` writes), with standard errors, correlations, an "
            "identifiability check and, optionally, a prediction at another gravity. With no FILE, "
            "runs on the shipped example curves (synthetic, data/ground_tests/)."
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
        "(Pa, deg, kg/m^3; default JLU-6 medium)",
    )
    p.add_argument("--model", default="paper", help="paper, swick-perumpral, mckyes or reece")
    p.add_argument("--failure-angle", default="paper", help="paper, passive or critical")
    p.add_argument("--rake-law", default="entry", help="entry or geometric")
    p.add_argument("--solver", default="lm", help="lm, jaxopt-lm, optax-lbfgs or optax-adam")
    p.add_argument("--starts", type=int, default=4, help="multi-start design size (default 4)")
    p.add_argument("--json", metavar="PATH", help="write the result as JSON")
    p.add_argument("--plot", metavar="PATH", help="write a PNG of data, fit and residuals")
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
        help="entry angle of the prediction [deg] (default: the first curve's)",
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
        try:
            out[name] = float(value)
        except ValueError:
            raise CLIError(f"--fixed {name}: {value!r} is not a number") from None
    return out


def run(args: argparse.Namespace) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxregolith import calibrate
    from jaxregolith._data import data_dir
    from jaxregolith.calibrate.problem import UNITS
    from jaxregolith.excavation import ModelConfig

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
    curves = calibrate.load_curves(paths)
    config = ModelConfig(
        model=args.model, failure_angle=args.failure_angle, rake_law=args.rake_law
    )
    result = calibrate.fit(
        curves,
        args.fit,
        config=config,
        solver=args.solver,
        fixed=_parse_fixed(args.fixed),
        n_starts=args.starts,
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
        prediction = calibrate.predict(
            result, gravity=args.predict_gravity, entry_angle_deg=args.predict_entry_angle
        )
        i = int(prediction.torque.argmax())
        print(
            f"\n  prediction at g = {prediction.gravity:g} m/s^2, entry angle "
            f"{math.degrees(prediction.entry_angle):g} deg: peak torque "
            f"{prediction.torque[i]:.4g} N m, 95% band [{prediction.lower[i]:.4g}, "
            f"{prediction.upper[i]:.4g}] N m (from the parameter covariance)"
        )
        out["prediction"] = {
            "gravity_m_s2": prediction.gravity,
            "entry_angle_deg": math.degrees(prediction.entry_angle),
            "peak_torque_Nm": float(prediction.torque[i]),
            "peak_band95_Nm": [float(prediction.lower[i]), float(prediction.upper[i])],
            "rotation_deg": [float(x) for x in prediction.theta * 180.0 / math.pi],
            "torque_Nm": [float(x) for x in prediction.torque],
            "lower95_Nm": [float(x) for x in prediction.lower],
            "upper95_Nm": [float(x) for x in prediction.upper],
        }
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, allow_nan=False) + "\n")
        print(f"\n  wrote {args.json}")
    if args.plot:
        from jaxregolith.calibrate.plots import save_fit_figure

        save_fit_figure(args.plot, result, prediction)
        print(f"  wrote {args.plot}")
    sys.stdout.flush()
    return 0
