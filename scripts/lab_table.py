"""Print the virtual laboratory's results (data/virtual_tests/lab_cpu, or the folders given) as
the Markdown tables of docs/virtual-lab.md: the shear tests' Mohr-Coulomb envelopes beside
Table 3, the penetration resistance beside Table 4, the angle of repose.

    python scripts/lab_table.py [FOLDER ...]

A shear test continued with more pours in a folder of its own (``X_s1`` made by the same
command with ``--seed 1``, after ``X`` with the default seed 0) is one row: the envelopes are
refitted through every pour's points, as ``dem shear --replicates N`` fits them, and the spread
is over every pour's own fit.
"""

from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

import numpy as np

from jaxregolith._data import data_dir
from jaxregolith.scenes.mohr_coulomb import fit_envelope
from jaxregolith.scenes.penetration_files import table4
from jaxregolith.scenes.shear_files import table3


def _pm(summary, key, fmt):
    v = summary[key]
    se = summary.get(key.replace("_Pa", "_se_Pa").replace("_deg", "_se_deg"))
    txt = format(v, fmt) + (f" ± {format(se, fmt)}" if se is not None else "")
    if f"{key}_std" in summary:
        txt += f" (spread {format(summary[key + '_std'], fmt)})"
    return txt


def _envelope_rows(folder):
    with open(folder / "envelope.csv") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def pooled_summary(folders):
    """One test's summary from several folders of the same command and seeds that follow
    each other: the envelopes refitted through every pour's points, the spread over every
    pour's own fit, the cost summed."""
    sums = [json.loads((f / "summary.json").read_text()) for f in folders]
    if len(folders) == 1:
        return sums[0]
    seeds = [s for summ in sums for s in summ["seeds"]]
    if len(set(seeds)) != len(seeds):
        raise SystemExit(f"{[f.name for f in folders]}: the same seed twice ({seeds})")
    points = {}  # seed -> [(normal stress, peak, residual)]
    for f, summ in zip(folders, sums):
        for row in _envelope_rows(f):
            seed = summ["seeds"][int(row["replicate"])]
            points.setdefault(seed, []).append(
                (float(row["normal_stress_Pa"]), float(row["peak_shear_stress_Pa"]),
                 float(row["residual_shear_stress_Pa"])))
    allp = np.array([p for pts in points.values() for p in pts])
    peak, resid = fit_envelope(allp[:, 0], allp[:, 1]), fit_envelope(allp[:, 0], allp[:, 2])
    out = {**peak.as_dict(), **resid.as_dict("residual_")}
    for key, idx in (("cohesion_Pa", 1), ("friction_angle_deg", 1)):
        own = [getattr(fit_envelope(np.array(p)[:, 0], np.array(p)[:, idx]), key)
               for p in points.values()]
        out[f"{key}_std"] = float(np.std(own, ddof=1))
    out.update(replicates=len(points), bond_numbers=sums[0]["bond_numbers"],
               inertial_number_max=max(s["inertial_number_max"] for s in sums),
               particles=sums[0]["particles"], wall_s=sum(s["wall_s"] for s in sums))
    return out


def _groups(folders):
    """Folders by test: ``X``, ``X_s1``, ``X_s3``... are one test."""
    groups = {}
    for f in folders:
        groups.setdefault(re.sub(r"_s\d+$", "", f.name), []).append(f)
    return groups


def shear_rows(folders):
    t3 = {r["state"]: r for r in table3()}
    print("| test | replicates | c [Pa] | φ [deg] | R² | residual c [Pa] | residual φ [deg] | "
          "Bo at the lowest σ | I max | particles | one core [min] | Table 3 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, group in _groups(folders).items():
        s = pooled_summary(group)
        state = name.removeprefix("shear_").split("_")[0]
        ref = t3.get(state)
        print(f"| {name} | {s['replicates']} | {_pm(s, 'cohesion_Pa', '.0f')} | "
              f"{_pm(s, 'friction_angle_deg', '.1f')} | {s['r2']:.3f} | "
              f"{s['residual_cohesion_Pa']:.0f} | {s['residual_friction_angle_deg']:.1f} | "
              f"{s['bond_numbers'][0]:.2f} | {s['inertial_number_max']:.1e} | {s['particles']} | "
              f"{s['wall_s'] / 60:.0f} | "
              + (f"{ref['cohesion_Pa']:.0f} Pa, {ref['friction_angle_deg']:.1f}° |" if ref else "– |"))


def penetration_rows(folders):
    t4 = table4()
    depths = [f"{100 * d:g} cm" for d in t4["depth_m"]]
    print("| test | " + " | ".join(depths) + " | floor share | floor / edge displacement [d] | one core [min] |")
    print("|---" * (len(depths) + 4) + "|")
    for f in folders:
        s = json.loads((f / "summary.json").read_text())
        vals = " | ".join(f"{v:.0f}" for v in s["resistance_kPa"])
        print(f"| {f.name} (DEM, kPa) | {vals} | {s['floor_load_share'][0]:.2f} | "
              f"{s['floor_displacement_d'][0]:.2f} / {s['edge_displacement_d'][0]:.2f} | "
              f"{s['wall_s'] / 60:.0f} |")
    for state in ("loose", "medium", "dense"):
        print(f"| Table 4 {state} (kPa) | " + " | ".join(f"{v:g}" for v in t4[state]) + " | | | |")


def main(argv):
    root = [Path(a) for a in argv] or [data_dir() / "virtual_tests" / "lab_cpu"]
    folders = sorted(p for r in root for p in ([r] if (r / "summary.json").is_file() else r.iterdir())
                     if (p / "summary.json").is_file())
    shear_rows([f for f in folders if (f / "envelope.csv").is_file()])
    print()
    penetration_rows([f for f in folders if (f / "penetration.csv").is_file()])
    print()
    for f in folders:
        s = json.loads((f / "summary.json").read_text())
        if "angle_of_repose_deg" in s:
            print(f"{f.name}: angle of repose {s['angle_of_repose_deg']:.1f}°"
                  + (" (the material stood where the tube was)" if s["stood"] else "")
                  + f"; {s['particles']} particles, {s['wall_s'] / 60:.0f} min on one core")


if __name__ == "__main__":
    main(sys.argv[1:])
