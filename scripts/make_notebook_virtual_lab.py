"""Write notebooks/03_virtual_lab.ipynb (the DEM soil in the virtual laboratory).

Run ``python scripts/make_notebook_virtual_lab.py`` after editing the cells below; the tests
execute the notebook in quick mode (``JAXREGOLITH_QUICK=1``), which reads only shipped files.
"""

from __future__ import annotations


from notebook_cells import write_notebook

CELLS = [
    ("markdown", """# The DEM soil in the virtual laboratory

Which soil is the DEM bed? A geotechnical engineer calibrating a simulant measures it in a
shear box and with a penetrometer first; this notebook shows the DEM's answers to the same
tests beside the paper's measurements of JLU-6 (Jin et al., Aerospace 2025: Table 3, direct
shear; Table 4, penetration resistance), at the CPU scale with Table 5's parameters.

All DEM data here are **synthetic**, made by `jaxregolith dem shear`, `dem penetrate` and
`dem repose` (the command of each is in its `summary.json`); they are shipped in
`data/virtual_tests/lab_cpu/`, whose README says how. Set `JAXREGOLITH_QUICK=1` to run in quick
mode (only the shipped files are read, seconds); without it a tiny shear test and a tiny
penetration are also run, to show the pipeline (a few minutes)."""),
    ("code", """import csv, json, math, os
from pathlib import Path
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from jaxregolith._data import data_dir
from jaxregolith.scenes.shear_files import group_continuations, pooled_summary, read_envelope_rows, table3
from jaxregolith.scenes.penetration_files import table4

QUICK = os.environ.get("JAXREGOLITH_QUICK", "0") == "1"
lab = data_dir() / "virtual_tests" / "lab_cpu"

def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))

# a test continued with more pours in folders of its own (X_s1, X_s2: --seed 1, 2) is one test
tests = group_continuations(p for p in sorted(lab.glob("shear_*")) if (p / "summary.json").is_file())
shear = {name.removeprefix("shear_"): folders for name, folders in tests.items()}
pen = {p.name.removeprefix("pen_"): p for p in sorted(lab.glob("pen_*")) if (p / "summary.json").is_file()}
print("quick mode" if QUICK else "full mode", "- shear tests:", ", ".join(shear), "| penetration:", ", ".join(pen))"""),
    ("markdown", """## Shear stress against displacement

JLU-6 medium (1350 kg/m3, Table 2), every replicate (one colour per normal stress). The
normal stresses are the excavation's, 0.1-1.5 kPa (docs/virtual-lab.md says why)."""),
    ("code", """name = "medium" if "medium" in shear else next(iter(shear))
curves = rows(shear[name][0] / "shear.csv")
fig, ax = plt.subplots(figsize=(6, 4))
colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
sig_all = sorted({float(r["normal_stress_Pa"]) for r in curves})
for k, sig in enumerate(sig_all):
    for rep in sorted({r["replicate"] for r in curves}):
        sel = [r for r in curves if float(r["normal_stress_Pa"]) == sig and r["replicate"] == rep]
        ax.plot([1e3 * float(r["displacement_m"]) for r in sel], [float(r["shear_stress_Pa"]) for r in sel],
                color=colors[k % len(colors)], lw=0.8, label=f"{sig:g} Pa" if rep == "0" else None)
ax.set_xlabel("horizontal displacement [mm]"); ax.set_ylabel("shear stress [Pa]")
ax.set_title(f"virtual direct shear, {name}"); ax.legend(title="normal stress", fontsize=8)
plt.show() if not QUICK else plt.close(fig)
print(len(curves), "records of", name)"""),
    ("markdown", """## Mohr-Coulomb envelopes against Table 3

The peak shear stresses of every replicate at each normal stress, the fitted line with its
standard errors (through every pour's points, the continuations' folders included), and Table
3's JLU-6 envelopes."""),
    ("code", """t3 = {r["state"]: r for r in table3()}
fig, ax = plt.subplots(figsize=(6, 4))
print(f"{'DEM test':<22}{'pours':>6}{'c [Pa]':>14}{'phi [deg]':>14}{'R^2':>7}   Table 3 (c, phi)")
for k, (name, folders) in enumerate(shear.items()):
    env = [r for f in folders for r in read_envelope_rows(f)]
    s = np.array([float(r["normal_stress_Pa"]) for r in env])
    t = np.array([float(r["peak_shear_stress_Pa"]) for r in env])
    fit = pooled_summary(folders)  # the line through every pour's points (one folder: its own)
    pours = fit.get("replicates", 1)
    state = name.split("_")[0]
    ref = t3.get(state)
    print(f"{name:<22}{pours:>6}{fit['cohesion_Pa']:>8.0f} +- {fit['cohesion_se_Pa']:<4.0f}{fit['friction_angle_deg']:>8.1f} +- "
          f"{fit['friction_angle_se_deg']:<4.1f}{fit['r2']:>6.3f}   "
          + (f"{ref['cohesion_Pa']:.0f} Pa, {ref['friction_angle_deg']:.1f} deg" if ref else "-"))
    xs = np.linspace(0, 1.05 * s.max(), 20)
    ax.plot(s, t, "o", color=colors[k % len(colors)], ms=4)
    ax.plot(xs, fit['cohesion_Pa'] + xs * math.tan(math.radians(fit['friction_angle_deg'])),
            color=colors[k % len(colors)], lw=1, label=f"DEM {name}")
for state, ref in t3.items():
    ax.plot(xs, ref["cohesion_Pa"] + xs * math.tan(math.radians(ref["friction_angle_deg"])),
            "k", ls=":", lw=1)
ax.plot([], [], "k:", label="Table 3 (loose, medium, dense)")
ax.set_xlabel("normal stress [Pa]"); ax.set_ylabel("peak shear stress [Pa]"); ax.legend(fontsize=7)
plt.show() if not QUICK else plt.close(fig)"""),
    ("markdown", """## Penetration resistance against Table 4

ASABE S313.3's small cone (30 deg, 20.27 mm base) pushed at 30 mm/s; the cone index against the
depth of the cone's base."""),
    ("code", """t4 = table4()
fig, ax = plt.subplots(figsize=(5, 5))
for k, (name, path) in enumerate(pen.items()):
    recs = rows(path / "penetration.csv")
    ax.plot([float(r["resistance_kPa"]) for r in recs], [1e2 * float(r["depth_m"]) for r in recs],
            color=colors[k % len(colors)], lw=0.8, label=f"DEM {name}")
    s = json.loads((path / "summary.json").read_text())
    print(f"{name}: DEM", [round(v) for v in s["resistance_kPa"]], "kPa at", [round(100 * d, 1) for d in s["depths_m"]], "cm")
for state in ("loose", "medium", "dense"):
    ax.plot(t4[state], [1e2 * d for d in t4["depth_m"]], "o--", ms=3, lw=0.8, label=f"Table 4 {state}")
    print(f"Table 4 {state}:", t4[state])
ax.invert_yaxis(); ax.set_xlabel("resistance [kPa]"); ax.set_ylabel("depth [cm]"); ax.legend(fontsize=7)
plt.show() if not QUICK else plt.close(fig)"""),
    ("code", """rep = lab / "repose_cpu" / "summary.json"
if rep.is_file():
    r = json.loads(rep.read_text())
    print(f"angle of repose: {r['angle_of_repose_deg']:.1f} deg" + (" (stood)" if r["stood"] else ""),
          f"({r['particles']} particles, {r['wall_s']:.0f} s)")"""),
    ("markdown", """## The pipeline on a tiny scene (full mode only)

A two-stress shear test and a shallow penetration on the tiny scale: the same functions the
command line calls."""),
    ("code", """if not QUICK:
    import jax
    jax.config.update("jax_enable_x64", True)
    from jaxregolith.scenes import shear as sh, penetration as pn
    res = sh.run_shear(sh.ShearSpec(scale="tiny", normal_stresses=(300.0, 1000.0), height_d=4.0,
                                    travel_fraction=0.05, inertial_number=3e-3))
    print(f"tiny shear: c = {res.peak.cohesion_Pa:.0f} Pa, phi = {res.peak.friction_angle_deg:.1f} deg")
    spec = pn.PenetrationSpec(scale="tiny", base_diameter=0.012, cone_angle_deg=60.0, shaft_diameter=0.008,
                              speed=0.1, max_depth=0.015, width_cones=4.0, floor_clearance_d=2.0)
    run = pn.run_penetration(spec)[0]
    print("tiny penetration: resistance at the deepest record", round(float(run.resistance_kPa[-1]), 1), "kPa")"""),
]


def main() -> None:
    write_notebook(CELLS, "03_virtual_lab.ipynb")


if __name__ == "__main__":
    main()
