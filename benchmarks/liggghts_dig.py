"""The excavation in jaxregolith (analytic and mesh scoop) and in LIGGGHTS 3.8, on the same beds.

For each seed: jaxregolith digs the scene with the analytic scoop and with the same scoop as a
triangle mesh (``dem excavate --tool analytic|mesh``), then ``dem export-liggghts`` writes that
very bed (the analytic run's cached pour), the scoop's STL and the deck, and LIGGGHTS digs it.
Cohesion is off in all three (``--surface-energy 0``: LIGGGHTS 3.8 has no JKR). Reported per code:
peak torque, work, mean torque and the first 5 degrees' mean torque (mean +- standard deviation
over the seeds), wall time and particle-steps per second, and the mean curves (JSON and a plot).

Defaults are the CPU-scale dig of the issues' side-by-side runs: entry 25 deg, 1524 kg/m^3,
Earth, seeds 0 1 2. jaxregolith runs on every core (one XLA device each) and LIGGGHTS on one
core (the Debian build, serial); both are wall times of the whole sweep, pour excluded.
Finished runs are kept under ``--work`` and not redone, so an interrupted comparison resumes.

Usage::

    python benchmarks/liggghts_dig.py [--seeds 0 1 2] [--scale cpu] [--work DIR] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.scenes.liggghts_deck import DECK, read_liggghts_torque

TOOLS = ("analytic", "mesh")


def _sh(cmd, cwd=None, log=None):
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if log is not None:
        Path(log).write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{(proc.stdout + proc.stderr)[-2000:]}")
    return proc.stdout + proc.stderr, time.perf_counter() - t0


def _metrics(rot_deg, torque):
    rot, tq = np.asarray(rot_deg, float), np.asarray(torque, float)
    th = np.radians(rot)
    first = rot <= rot[0] + 5.0
    return {"peak_torque_Nm": float(tq.max()),
            "work_J": float(np.sum(0.5 * (tq[1:] + tq[:-1]) * np.diff(th))),
            "mean_torque_Nm": float(tq.mean()), "first5_mean_torque_Nm": float(tq[first].mean())}


def ours(args, seed, tool, work: Path) -> dict:
    out = work / f"ours_{tool}_seed{seed}"
    summ = out / "summary.json"
    if not (summ.is_file() and json.loads(summ.read_text()).get("complete")):
        _sh(["jaxregolith", "dem", "excavate", "--scale", args.scale, "--entry-angle",
             str(args.entry_angle), "--bulk-density", str(args.bulk_density), "--gravity",
             args.gravity, "--surface-energy", "0", "--seed", str(seed), "--tool", tool,
             "--out", str(out), "--no-progress"], log=work / f"ours_{tool}_seed{seed}.log")
    s = json.loads(summ.read_text())
    curve = read_torque_csv(out / "torque.csv")
    steps = s["steps"]
    return {"code": f"jaxregolith ({tool})", "seed": seed,
            **_metrics(curve.rotation_deg, curve.torque_Nm), "wall_s": s["wall_s"],
            "particles": s["particles"], "simulated_particles": s["simulated_particles"],
            "steps": steps, "particle_steps_per_s": s["simulated_particles"] * steps / s["wall_s"],
            "rotation_deg": curve.rotation_deg.tolist(), "torque_Nm": curve.torque_Nm.tolist()}


def liggghts(args, seed, work: Path) -> dict:
    out = work / f"liggghts_seed{seed}"
    done = out / "done.json"
    if not done.is_file():
        scene = work / f"scene_seed{seed}.toml"
        _sh(["jaxregolith", "dem", "excavate", "--scale", args.scale, "--entry-angle",
             str(args.entry_angle), "--bulk-density", str(args.bulk_density), "--gravity",
             args.gravity, "--surface-energy", "0", "--seed", str(seed), "--write-scene",
             str(scene)])
        if out.exists():
            shutil.rmtree(out)
        _sh(["jaxregolith", "dem", "export-liggghts", str(scene), str(out), "--no-progress",
             "--bed-cache", str(work / f"ours_analytic_seed{seed}" / "checkpoint")])
        log, wall = _sh(["liggghts", "-in", DECK, "-log", "log.txt"], cwd=out)
        loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps "
                           r"with (\d+) atoms", log)
        done.write_text(json.dumps({"wall_s": wall, "loops": loops}))
    d = json.loads(done.read_text())
    c = read_liggghts_torque(out)
    loop_s = sum(float(t) for t, *_ in d["loops"])
    steps = sum(int(n) for _, _, n, _ in d["loops"])
    atoms = int(d["loops"][-1][3])
    sweep_loop = d["loops"][-1]
    return {"code": "LIGGGHTS 3.8 (mesh)", "seed": seed, **_metrics(c["rotation_deg"], c["torque_Nm"]),
            "wall_s": loop_s, "process_wall_s": d["wall_s"], "particles": atoms,
            "simulated_particles": atoms, "steps": steps,
            "particle_steps_per_s": atoms * int(sweep_loop[2]) / float(sweep_loop[0]),
            "rotation_deg": c["rotation_deg"].tolist(), "torque_Nm": c["torque_Nm"].tolist()}


def summarise(runs):
    keys = ("peak_torque_Nm", "work_J", "mean_torque_Nm", "first5_mean_torque_Nm", "wall_s",
            "particle_steps_per_s")
    out = {}
    for code in dict.fromkeys(r["code"] for r in runs):
        rs = [r for r in runs if r["code"] == code]
        row = {"runs": len(rs)}
        for k in keys:
            v = np.array([r[k] for r in rs], float)
            row[k] = float(v.mean())
            row[k + "_std"] = float(v.std(ddof=1)) if v.size > 1 else math.nan
        n = min(len(r["torque_Nm"]) for r in rs)
        tq = np.array([r["torque_Nm"][:n] for r in rs])
        row["rotation_deg"] = rs[0]["rotation_deg"][:n]
        row["torque_mean_Nm"] = tq.mean(0).tolist()
        row["torque_std_Nm"] = (tq.std(0, ddof=1) if len(rs) > 1 else 0 * tq[0]).tolist()
        out[code] = row
    return out


def plot(summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for code, row in summary.items():
        x = np.asarray(row["rotation_deg"])
        m, s = np.asarray(row["torque_mean_Nm"]), np.asarray(row["torque_std_Nm"])
        ax.plot(x, m, label=f"{code} ({row['runs']} beds)")
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.set_xlabel("rotation [deg]")
    ax.set_ylabel("torque about the pivot [N m]")
    ax.set_title("CPU-scale dig, cohesion off: mean and one standard deviation over beds")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--scale", default="cpu", choices=("tiny", "cpu"))
    ap.add_argument("--entry-angle", type=float, default=25.0)
    ap.add_argument("--bulk-density", type=float, default=1524.0)
    ap.add_argument("--gravity", default="earth")
    ap.add_argument("--tools", nargs="+", default=list(TOOLS), choices=TOOLS)
    ap.add_argument("--no-liggghts", action="store_true", help="only jaxregolith's runs")
    ap.add_argument("--work", type=Path, default=Path("benchmarks/results/liggghts_dig"),
                    help="folder of the runs (kept; a rerun skips finished runs)")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--plot", type=Path, help="write the curves' plot here (PNG)")
    args = ap.parse_args(argv)
    if not args.no_liggghts and shutil.which("liggghts") is None:
        print("LIGGGHTS is not installed (apt-get install liggghts); use --no-liggghts")
        return 2
    args.work.mkdir(parents=True, exist_ok=True)
    runs = []
    for seed in args.seeds:
        # the analytic run always: it pours the bed the others dig
        for tool in ["analytic"] + [t for t in args.tools if t != "analytic"]:
            runs.append(ours(args, seed, tool, args.work))
            print(f"seed {seed} jaxregolith {tool}: peak {runs[-1]['peak_torque_Nm']:.3f} N m, "
                  f"work {runs[-1]['work_J']:.4f} J, {runs[-1]['wall_s']:.0f} s", flush=True)
        if not args.no_liggghts:
            runs.append(liggghts(args, seed, args.work))
            print(f"seed {seed} LIGGGHTS: peak {runs[-1]['peak_torque_Nm']:.3f} N m, "
                  f"work {runs[-1]['work_J']:.4f} J, {runs[-1]['wall_s']:.0f} s", flush=True)
    summary = summarise(runs)
    print(f"\n{'code':<24}{'peak [N m]':>16}{'work [J]':>16}{'first 5 deg':>16}"
          f"{'wall [s]':>12}{'p-steps/s':>12}")
    for code, r in summary.items():
        print(f"{code:<24}{r['peak_torque_Nm']:>9.3f} ±{r['peak_torque_Nm_std']:<5.3f}"
              f"{r['work_J']:>9.4f} ±{r['work_J_std']:<5.4f}"
              f"{r['first5_mean_torque_Nm']:>9.3f} ±{r['first5_mean_torque_Nm_std']:<5.3f}"
              f"{r['wall_s']:>12.0f}{r['particle_steps_per_s']:>12.3g}")
    result = {"scene": {"scale": args.scale, "entry_angle_deg": args.entry_angle,
                        "bulk_density_kg_m3": args.bulk_density, "gravity": args.gravity,
                        "surface_energy_J_m2": 0.0, "seeds": args.seeds},
              "machine": sys.platform, "runs": runs, "summary": summary}
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    if args.plot:
        plot(summary, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
