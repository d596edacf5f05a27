"""Culling benchmark: speed-up and torque error of freezing/dropping the far field.

For one scene (default: the tiny test bed; ``--scale cpu`` for the CPU default) the sweep is run
once with every particle simulated and once per culling margin (in mean particle diameters).
Printed: particles mobile and simulated, wall time, speed-up, peak torque, and the errors
against the full simulation -- peak torque, work over the sweep, and the RMS difference of the
torque curves over the full run's peak. ``--json PATH`` writes the table.

    PYTHONPATH=src python benchmarks/excavation_culling.py [--scale tiny|cpu] [--entry-angle DEG]
        [--margins 1,2,3,4] [--spread] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scale", default="tiny", choices=("tiny", "cpu", "paper"))
    ap.add_argument("--entry-angle", type=float, default=None, metavar="DEG",
                    help="entry angle (default: 10 for tiny, 25 for cpu/paper)")
    ap.add_argument("--bulk-density", type=float, default=1524.0)
    ap.add_argument("--gravity", default="earth")
    ap.add_argument("--margins", default="1,2,3,4", help="culling margins in mean diameters")
    ap.add_argument("--cache", default=".bench_cache", help="directory for the poured bed")
    ap.add_argument("--json", metavar="PATH", help="write the results table as JSON")
    ap.add_argument("--spread", action="store_true",
                    help="also run the full sweep with one pair block (forces summed in another "
                         "order): the run-to-run spread the margins' errors are judged against")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxregolith.scenes import excavation as ex
    from jaxregolith.scenes.bed_cache import prepare_bed
    from jaxregolith.scenes.dig import run_sweep

    angle = args.entry_angle or (10.0 if args.scale == "tiny" else 25.0)
    margins = [float(m) for m in args.margins.split(",") if m.strip()]
    base = ex.make_scene(angle, args.bulk_density, args.gravity, args.scale, cull_margin_d=None)
    t0 = time.perf_counter()
    bed = prepare_bed(base, cache_dir=args.cache)
    print(f"bed: {bed.n} particles, solid fraction {bed.solid_fraction:.4f} "
          f"({time.perf_counter() - t0:.1f} s incl. cache)", flush=True)

    def run(margin_d, pair_blocks=None):
        sc = replace(base, cull_margin=None if margin_d is None else margin_d * 2 * base.bed.radius_mean,
                     pair_blocks=pair_blocks)
        run_sweep(sc, bed, stop_after_samples=1)  # compile outside the timing
        t = time.perf_counter()
        res = run_sweep(sc, bed)
        return res, time.perf_counter() - t

    full, t_full = run(None)
    rows = [{"margin_d": None, "mobile": full.mobile, "simulated": full.kept, "steps": full.steps,
             "wall_s": t_full, "speedup": 1.0, "peak_torque_Nm": full.peak_torque_Nm,
             "work_J": full.work_J, "sampled_mass_kg": full.sampled_mass_kg,
             "peak_err": 0.0, "work_err": 0.0, "rms_err": 0.0}]
    print(f"full: {full.kept} particles, {t_full:.1f} s", flush=True)
    cases = [(m, None) for m in margins] + ([(None, 1)] if args.spread else [])
    for m, blocks in cases:
        res, t = run(m, blocks)
        rows.append({"margin_d": m, "pair_blocks": blocks, "mobile": res.mobile, "simulated": res.kept,
                     "steps": res.steps, "wall_s": t, "speedup": t_full / t,
                     "peak_torque_Nm": res.peak_torque_Nm, "work_J": res.work_J,
                     "sampled_mass_kg": res.sampled_mass_kg,
                     "peak_err": abs(res.peak_torque_Nm - full.peak_torque_Nm) / full.peak_torque_Nm,
                     "work_err": abs(res.work_J - full.work_J) / abs(full.work_J),
                     "rms_err": float(np.sqrt(np.mean((res.torque_Nm - full.torque_Nm) ** 2))
                                      / full.peak_torque_Nm)})
        print(f"{'full, 1 pair block' if m is None else f'margin {m:g} d'}: {res.kept} "
              f"particles, {t:.1f} s", flush=True)
    hdr = ("margin [d]", "mobile", "simulated", "wall [s]", "speed-up", "peak T [N m]",
           "peak err", "work err", "rms err", "mass [g]")
    print(f"\nscene: scale {args.scale}, entry {angle:g} deg, {args.bulk_density:g} kg/m3, "
          f"{args.gravity}; {bed.n} particles, {full.steps} steps")
    print(" | ".join(f"{h:>11s}" for h in hdr))
    for r in rows:
        label = ("full" if not r.get("pair_blocks") else "full, 1 blk") if r["margin_d"] is None \
            else f"{r['margin_d']:g}"
        vals = (label, str(r["mobile"]),
                str(r["simulated"]), f"{r['wall_s']:.1f}", f"{r['speedup']:.2f}",
                f"{r['peak_torque_Nm']:.4g}", f"{100 * r['peak_err']:.1f}%",
                f"{100 * r['work_err']:.1f}%", f"{100 * r['rms_err']:.1f}%",
                f"{1e3 * r['sampled_mass_kg']:.2f}")
        print(" | ".join(f"{v:>11s}" for v in vals))
    if args.json:
        Path(args.json).write_text(json.dumps({"scale": args.scale, "entry_angle_deg": angle,
                                               "bulk_density_kg_m3": args.bulk_density,
                                               "gravity": args.gravity, "particles": bed.n,
                                               "command": " ".join(sys.argv), "rows": rows},
                                              indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
