"""Recover a hidden surface energy from a DEM torque curve by gradient (issue 14, item 6).

The target is a DEM dig of *another* pour (``--target-seed``) at a hidden particle--particle
surface energy (``--hidden-factor`` x the scale's value; the tool's surface energy left at
the scale's), made by ``jaxregolith dem excavate --materials`` and read back from its
torque.csv; the fit is ``jaxregolith dem calibrate --target torque`` from the scale's value
with ``--replicates`` pours of other seeds, then fresh pours at the fit. Both through the
command line, as a user runs them. Reported: the fitted value against the hidden one in
standard errors, the trials, DEM runs and particle-steps, wall time, the remaining gap
(the fresh pours' curve against the target) beside the pour-to-pour noise.

Usage::

    python benchmarks/dem_torque_calibration.py [--scale tiny] [--entry-angle 10]
        [--hidden-factor 1.6] [--replicates 2] [--max-iterations 6] [--work DIR]
        [--json PATH]

Tiny scale: about 15-20 min on the 2-core CPU of docs/; the cpu scale costs about 15 min per
forward-mode dig and pour (see docs/dem-gradients.md).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path


def _run(cmd, env):
    print("$", " ".join(cmd), flush=True)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="tiny", choices=("tiny", "cpu"))
    ap.add_argument("--entry-angle", type=float, default=10.0)
    ap.add_argument("--bulk-density", type=float, default=1524.0)
    ap.add_argument("--hidden-factor", type=float, default=1.6)
    ap.add_argument("--target-seed", type=int, default=99)
    ap.add_argument("--replicates", type=int, default=2)
    ap.add_argument("--max-iterations", type=int, default=6)
    ap.add_argument("--work", default="benchmarks/results/dem_torque_calibration_work")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from jaxregolith.io.materials import write_materials
    from jaxregolith.scenes.scales import scale_materials

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    base = scale_materials(args.scale)
    g0 = base.particle_particle.surface_energy_J_m2
    hidden = replace(base, particle_particle=replace(base.particle_particle,
                                                     surface_energy_J_m2=args.hidden_factor * g0))
    write_materials(work / "hidden_materials.json", hidden)
    exe = [sys.executable, "-m", "jaxregolith.cli", "dem"]
    common = ["--entry-angle", f"{args.entry_angle:g}", "--bulk-density",
              f"{args.bulk_density:g}", "--scale", args.scale]
    t_target = _run(exe + ["excavate", *common, "--seed", str(args.target_seed), "--materials",
                           str(work / "hidden_materials.json"), "--no-progress",
                           "--out", str(work / "target")], env)
    t_fit = _run(exe + ["calibrate", "--target", "torque", "--curve",
                        str(work / "target" / "torque.csv"), *common,
                        "--replicates", str(args.replicates),
                        "--max-iterations", str(args.max_iterations), "--no-progress",
                        "--out", str(work / "fit")], env)
    s = json.loads((work / "fit" / "summary.json").read_text())
    g, se = s["fitted"]["surface_energy"], (s["std_errors"] or {}).get("surface_energy")
    g_hidden = args.hidden_factor * g0
    res = {
        "scale": args.scale, "entry_angle_deg": args.entry_angle,
        "bulk_density_kg_m3": args.bulk_density, "surface_energy_start_J_m2": g0,
        "surface_energy_hidden_J_m2": g_hidden, "surface_energy_fitted_J_m2": g,
        "surface_energy_std_error_J_m2": se,
        "error_in_std_errors": None if not se else (g - g_hidden) / se,
        "relative_error": g / g_hidden - 1.0,
        "iterations": s["iterations"], "dem_runs": s["dem_runs"],
        "dem_particle_steps": s["dem_particle_steps"], "converged": s["converged"],
        "stop_reason": s["stop_reason"], "jacobian_scale": s["jacobian_scale"],
        "target_rms_Nm": float((sum(v * v for v in s["target"]["torque_Nm"])
                                / len(s["target"]["torque_Nm"])) ** 0.5),
        "start_rms_gap_Nm": s["start_pours"]["rms_gap_Nm"],
        "fit_rms_gap_Nm": s["fit_pours"]["rms_gap_Nm"],
        "validation_rms_gap_Nm": s["achieved"]["rms_gap_Nm"],
        "validation_rms_gap_per_pour_Nm": s["achieved"]["rms_gap_per_pour_Nm"],
        "peak_torque_ratio": s["achieved"]["peak_torque_ratio"],
        "target_wall_s": t_target, "calibrate_wall_s": t_fit,
        "fit_wall_s": s["fit_wall_s"], "validation_wall_s": s["validation_wall_s"],
        "commit": s["commit"],
    }
    rows = [("surface energy start / hidden / fitted [J/m^2]",
             f"{g0:.4g} / {g_hidden:.4g} / {g:.4g}" + (f" +- {se:.2g}" if se else "")),
            ("fitted - hidden [standard errors]",
             "n/a" if res["error_in_std_errors"] is None else f"{res['error_in_std_errors']:+.2f}"),
            ("relative error", f"{res['relative_error']:+.1%}"),
            ("trials / DEM runs / particle-steps",
             f"{len(json.loads((work / 'fit' / 'fit_state.json').read_text())['rows'])} / "
             f"{s['dem_runs']} / {s['dem_particle_steps']:.3g}"),
            ("stop", s["stop_reason"]),
            ("rms gap to target: start / fit pours / fresh pours [N m]",
             f"{res['start_rms_gap_Nm']:.3g} / {res['fit_rms_gap_Nm']:.3g} / "
             f"{res['validation_rms_gap_Nm']:.3g}  (target rms {res['target_rms_Nm']:.3g})"),
            ("wall: target dig / calibrate (fit + validation) [s]",
             f"{t_target:.0f} / {t_fit:.0f} ({s['fit_wall_s']:.0f} + {s['validation_wall_s']:.0f})")]
    w = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{w}}  {b}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
