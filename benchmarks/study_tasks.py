"""A study's wall time on Dask workers against another source tree's (e.g. the old process pool).

Runs the same ``jaxregolith dem study`` command (default: the tiny scale, digging angle 20 deg,
1314 and 1524 kg/m^3, Earth and Moon: four cases on one bed) once per source tree given, each
in a fresh output folder whose bed is poured once beforehand and copied in (so that only the
cases are timed, not the pour), and prints the wall time, the cases' summed stepping time and
their peak torques (equal between trees that run the same physics). ``--json PATH`` writes the
table.

    python benchmarks/study_tasks.py --tree new=src --tree old=/path/to/old/checkout/src \
        [--jobs 2] [--json benchmarks/results/study_tasks.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _study_args(a) -> list[str]:
    args = ["dem", "study", "--scale", a.scale, "--digging-angles", a.digging_angles,
            "--bulk-densities", a.bulk_densities, "--no-progress"]
    for g in a.gravity or ["earth", "moon"]:
        args += ["--gravity", g]
    return args


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tree", action="append", required=True, metavar="NAME=SRC",
                    help="a name and the src/ folder of a checkout to time (repeatable)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--scale", default="tiny", choices=("tiny", "cpu"))
    ap.add_argument("--digging-angles", default="20")
    ap.add_argument("--bulk-densities", default="1314,1524")
    ap.add_argument("--gravity", action="append", metavar="earth|moon")
    ap.add_argument("--repeats", type=int, default=1, help="runs per tree (default 1)")
    ap.add_argument("--json", metavar="PATH", help="write the table as JSON")
    a = ap.parse_args(argv)
    trees = [t.split("=", 1) for t in a.tree]
    work = Path(tempfile.mkdtemp(prefix="study-tasks-"))
    base = _study_args(a)

    # the bed, poured once by the first tree (a one-case study with --jobs 1), then copied
    env0 = dict(os.environ, PYTHONPATH=str(Path(trees[0][1]).resolve()))
    pour = work / "pour"
    cmd = [sys.executable, "-m", "jaxregolith.cli", "dem", "study", "--scale", a.scale,
           "--digging-angles", a.digging_angles, "--bulk-densities",
           a.bulk_densities.split(",")[0], "--gravity", "earth", "--jobs", "1",
           "--no-progress", "--out", str(pour)]
    subprocess.run(cmd, env=env0, check=True, capture_output=True)
    rows = []
    for rep in range(a.repeats):
        for name, src in trees:
            out = work / f"{name}-{rep}"
            shutil.copytree(pour / "beds", out / "beds")
            env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()))
            env.pop("JAX_COMPILATION_CACHE_DIR", None)  # every tree compiles, as a user's run
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "jaxregolith.cli", *base, "--jobs",
                                str(a.jobs), "--out", str(out)], env=env, capture_output=True,
                               text=True)
            wall = time.perf_counter() - t0
            if p.returncode != 0:
                print(p.stderr[-2000:], file=sys.stderr)
                return p.returncode
            res = json.loads((out / "results.json").read_text())
            rows.append({"tree": name, "repeat": rep, "jobs": a.jobs, "cases": len(res),
                         "wall_s": wall, "stepping_s": sum(r["wall_s"] for r in res),
                         "peak_torque_Nm": [r["peak_torque_Nm"] for r in res]})
    print(f"{'tree':>8} {'rep':>3} {'cases':>5} {'wall [s]':>9} {'stepping [s]':>12}  peaks [N m]")
    for r in rows:
        peaks = " ".join(f"{v:.5g}" for v in r["peak_torque_Nm"])
        print(f"{r['tree']:>8} {r['repeat']:>3} {r['cases']:>5} {r['wall_s']:9.1f} "
              f"{r['stepping_s']:12.1f}  {peaks}")
    if a.json:
        meta = {"command": base + ["--jobs", str(a.jobs)], "cpus": os.cpu_count(),
                "machine": _cpu_name()}
        Path(a.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    shutil.rmtree(work, ignore_errors=True)
    return 0


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


if __name__ == "__main__":
    raise SystemExit(main())
