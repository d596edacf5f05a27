"""Merge the study tables of this directory into extras/study_results.csv (notebook 02 reads it).

One row per Table 6 case (digging angle x gravity x bulk density), taken from the runs at the
default culling margin of 5 mean diameters (``study_cpu_digging*_margin5d/``) where they exist,
else from the earlier runs at 4 d (``study_cpu_digging{30,50,70}/``); the added columns
``cull_margin_d`` and ``source`` say which. Sorted by digging angle, gravity (Earth first) and
bulk density. Synthetic DEM data (see README.md).

    python data/virtual_tests/merge_study_results.py
"""

import csv
import glob
from pathlib import Path

HERE = Path(__file__).resolve().parent


def read(path):
    with open(path) as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def main():
    rows = {}
    fields = None
    # 4 d first, then 5 d: a 5 d row replaces the 4 d row of its case
    for pattern, margin in (("study_cpu_digging[0-9][0-9]/results*.csv", 4),
                            ("study_cpu_digging*_margin5d/results*.csv", 5)):
        for path in sorted(glob.glob(str(HERE / pattern))):
            for r in read(path):
                fields = fields or list(r)
                key = (float(r["digging_angle_deg"]), r["gravity"], float(r["bulk_density_kg_m3"]))
                rows[key] = {**r, "cull_margin_d": margin,
                             "source": str(Path(path).relative_to(HERE))}
    order = sorted(rows, key=lambda k: (k[0], k[1] != "earth", k[2]))
    out = HERE / "extras" / "study_results.csv"
    with open(out, "w", newline="") as fh:
        fh.write("# jaxregolith dem study, scale = cpu, method = paper; synthetic DEM data; merged by "
                 "data/virtual_tests/merge_study_results.py from the study tables of "
                 "data/virtual_tests/ (5 d culling margin where run, else 4 d; see cull_margin_d)\n")
        w = csv.DictWriter(fh, fieldnames=fields + ["cull_margin_d", "source"])
        w.writeheader()
        for k in order:
            w.writerow(rows[k])
    print(f"{len(order)} cases -> {out}")


if __name__ == "__main__":
    main()
