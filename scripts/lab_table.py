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

import json
import sys
from pathlib import Path

from jaxregolith._data import data_dir
from jaxregolith.scenes.penetration_files import table4
from jaxregolith.scenes.shear_files import group_continuations, pooled_summary, table3


def _pm(summary, key, fmt):
    v = summary[key]
    se = summary.get(key.replace("_Pa", "_se_Pa").replace("_deg", "_se_deg"))
    txt = format(v, fmt) + (f" ± {format(se, fmt)}" if se is not None else "")
    if f"{key}_std" in summary:
        txt += f" (spread {format(summary[key + '_std'], fmt)})"
    return txt


def shear_rows(folders):
    t3 = {r["state"]: r for r in table3()}
    print("| test | replicates | c [Pa] | φ [deg] | R² | residual c [Pa] | residual φ [deg] | "
          "Bo at the lowest σ | I max | particles | one core [min] | Table 3 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, group in group_continuations(folders).items():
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
