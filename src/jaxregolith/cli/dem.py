"""``jaxregolith dem``: the particle engine's commands.

* ``jaxregolith dem validate [--json PATH] [--case NAME ...]`` runs the analytic validation
  cases (:mod:`jaxregolith.dem.validate`) and prints measured against reference values.
* ``jaxregolith dem excavate`` and ``jaxregolith dem study``: :mod:`.dem_excavate`.
* ``jaxregolith dem materials``: :mod:`.dem_materials`.
* ``jaxregolith dem shear``, ``dem penetrate``, ``dem repose``: :mod:`.dem_lab`.
* ``jaxregolith dem calibrate``: :mod:`.dem_calibrate`.
* ``jaxregolith dem run SCENE.toml``: :mod:`.dem_run` (a scene file; ``--write-scene`` on the
  commands above writes one).
"""

from __future__ import annotations

import json
import time

from jaxregolith.cli import (dem_calibrate, dem_excavate, dem_export, dem_lab, dem_materials,
                             dem_run)
from jaxregolith.cli._common import check_output_file
from jaxregolith.dem import validate as v
from jaxregolith.errors import InputError

__all__ = ["register"]

CASE_NAMES = (
    "restitution_e0.3",
    "restitution_e0.5",
    "restitution_e0.84",
    "hertz_contact_time",
    "jkr_pull_off",
    "energy_drift",
    "floor_force_over_weight",
    "incline_stick_speed",
    "incline_slide_acceleration",
)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "dem",
        help="sphere DEM: validation and runs",
        description="The sphere DEM (Hertz-Mindlin, JKR cohesion, rolling friction).",
    )
    dem_sub = parser.add_subparsers(dest="dem_command", metavar="DEM_COMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])

    val = dem_sub.add_parser(
        "validate",
        help="run the analytic validation cases and compare with theory",
        description=(
            "Run the DEM validation cases (two-sphere restitution and Hertz contact time, JKR "
            "pull-off, energy conservation, floor force of a settled bed, sphere on an incline) "
            "and print measured against reference values with the tolerance. Takes about a "
            "minute or two on a laptop CPU."
        ),
    )
    val.add_argument("--json", metavar="PATH", help="also write the results as JSON to PATH")
    val.add_argument(
        "--case",
        action="append",
        metavar="NAME",
        help="run only this case (repeatable); one of " + ", ".join(CASE_NAMES),
    )
    val.set_defaults(func=_validate)

    dem_excavate.register(dem_sub)
    dem_materials.register(dem_sub)
    dem_lab.register(dem_sub)
    dem_run.register(dem_sub)
    dem_export.register(dem_sub)
    dem_calibrate.register(dem_sub)


def _runners():
    return {
        "restitution_e0.3": lambda: v.restitution(0.3),
        "restitution_e0.5": lambda: v.restitution(0.5),
        "restitution_e0.84": lambda: v.restitution(0.84),
        "hertz_contact_time": v.hertz_contact_time_case,
        "jkr_pull_off": v.jkr_pull_off,
        "energy_drift": v.energy_drift,
        "floor_force_over_weight": v.floor_force,
        "incline_stick_speed": lambda: v.incline(0.8),
        "incline_slide_acceleration": lambda: v.incline(1.2),
    }


def _validate(args) -> int:
    names = list(CASE_NAMES) if not args.case else list(args.case)
    for name in names:
        if name not in CASE_NAMES:
            raise InputError(f"unknown validation case {name!r}; choose from {', '.join(CASE_NAMES)}")
    if args.json:
        check_output_file(args.json, "--json")
    runners = _runners()
    cases = []
    print(f"{'case':<28} {'measured':>14} {'reference':>14} {'unit':<6} {'error':>10} {'tol':>8}  result")
    t0 = time.perf_counter()
    for name in names:
        c = runners[name]()
        cases.append(c)
        print(
            f"{c.name:<28} {c.measured:>14.6g} {c.reference:>14.6g} {c.unit:<6} {c.rel_error:>10.3g} "
            f"{c.tolerance:>8.3g}  {'pass' if c.passed else 'FAIL'}",
            flush=True,
        )
    n_pass = sum(c.passed for c in cases)
    print(f"{n_pass}/{len(cases)} passed in {time.perf_counter() - t0:.1f} s (error: relative to "
          "the reference; energy_drift, incline_stick_speed: absolute against 0; unit 1: "
          "dimensionless)")
    if args.json:
        with open(args.json, "w") as fh:  # checked before the cases ran
            json.dump({"cases": [c.as_json() for c in cases]}, fh, indent=2)
    return 0 if n_pass == len(cases) else 1
