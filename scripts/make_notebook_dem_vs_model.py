"""Write notebooks/02_dem_vs_model.ipynb (the DEM virtual tests against the analytic models).

Run ``python scripts/make_notebook_dem_vs_model.py`` after editing the cells below; the tests
execute the notebook in quick mode (``JAXREGOLITH_QUICK=1``), which reads only shipped files.
"""

from __future__ import annotations


from notebook_cells import write_notebook

CELLS = [
    ("markdown", """# DEM virtual tests against the analytic model

This notebook compares the DEM virtual ground tests (the paper's swing-arm shovel digging a JKR
bed in `jaxregolith.dem`; the canonical data set is `data/virtual_tests/study_cpu/`, Table 6's
18 cases at the CPU scale) with the analytic torque models of `jaxregolith.excavation`, with the
trends the paper reports (Jin et al., Aerospace 2025, Sections 3.3-3.4), and with the lunar
torque each predicts.

All DEM data here are **synthetic** (made by `jaxregolith dem study`, see each file's `command`
metadata). Set `JAXREGOLITH_QUICK=1` to run in quick mode: only the shipped curves are read
(seconds); without it, a fresh tiny DEM sweep is also run to show the pipeline (minutes)."""),
    ("code", """import csv, math, os
from pathlib import Path
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from jaxregolith import calibrate, params
from jaxregolith._data import data_dir
from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.excavation import ModelConfig, torque_curve

QUICK = os.environ.get("JAXREGOLITH_QUICK", "0") == "1"
study = data_dir() / "virtual_tests" / "study_cpu"
# four cases of the study: entry 25 deg (digging angle 50) at 1524 kg/m3 on Earth and the Moon,
# the same at 1787 kg/m3, and entry 15 deg (digging angle 30) at 1524 kg/m3
names = ["earth_50deg_1524", "moon_50deg_1524", "earth_50deg_1787", "earth_30deg_1524"]
curves = [read_torque_csv(study / f"{n}.csv") for n in names]
print("quick mode" if QUICK else "full mode", "-", len(curves), "virtual test curves")
for c in curves:
    print(Path(c.path).name, "| entry", c.metadata["entry_angle_deg"], "deg | g",
          c.metadata["gravity_m_s2"], "| density", c.metadata.get("density_kg_m3"), "|",
          c.text.get("scale"), "scale |", c.text.get("command"))"""),
    ("code", """if not QUICK:
    # a fresh (tiny, fast-shovel) DEM sweep, to show the pipeline end to end
    import tempfile
    from jaxregolith.scenes.workflow import run_one
    tmp = Path(tempfile.mkdtemp())
    s = run_one(10.0, 1524.0, "earth", "tiny", tmp / "tiny", progress=False, snapshots=False,
                command="notebook: run_one(10, 1524, earth, tiny)")
    curves.append(read_torque_csv(tmp / "tiny" / "torque.csv"))
    print("tiny sweep:", s["peak_torque_Nm"], "N m peak,", s["wall_s"], "s")"""),
    ("markdown", """## DEM against the analytic models

For each DEM curve the models are evaluated at the same entry angle, gravity, shovel speed and
bulk density, with JLU-6 'medium' strength (Table 3: c = 500 Pa, phi = 27.4 deg, delta = 32 deg):
the paper's simplified torque (Eqs 4-6, as printed) and the mechanical Swick-Perumpral torque."""),
    ("code", """def model_curve(meta, model, soil=None, g=None, n=101):
    soil = soil or params.soil_preset("medium")
    soil = soil.__class__(**{**soil.__dict__, "density": jnp.asarray(meta.get("density_kg_m3", float(soil.density)))})
    op = params.Operation(entry_angle=jnp.asarray(math.radians(meta["entry_angle_deg"])),
                          angular_speed=jnp.asarray(math.radians(meta.get("angular_speed_deg_s", 10.0))),
                          gravity=jnp.asarray(g if g is not None else meta["gravity_m_s2"]))
    r = torque_curve(ModelConfig(model=model), soil, params.shovel_preset(), op, n)
    return np.degrees(np.asarray(r.theta)), np.asarray(r.torque)

fig, axes = plt.subplots(1, len(curves), figsize=(4.5 * len(curves), 3.6), squeeze=False)
rows = []
for ax, c in zip(axes[0], curves):
    ax.plot(c.rotation_deg, c.torque_Nm, "k.-", lw=0.8, label="DEM (%s)" % c.text.get("scale"))
    for model in ("paper", "swick-perumpral"):
        th, tq = model_curve(c.metadata, model)
        ax.plot(th, tq, label=model)
        rows.append((Path(c.path).name, model, float(np.max(c.torque_Nm)), float(tq.max())))
    ax.set_xlabel("rotation [deg]"); ax.set_ylabel("torque [N m]"); ax.legend(fontsize=7)
    ax.set_title("entry %g deg, g = %g m/s2, %g kg/m3" % (c.metadata["entry_angle_deg"],
                 c.metadata["gravity_m_s2"], c.metadata["density_kg_m3"]), fontsize=9)
plt.tight_layout(); plt.show()
for name, model, dem_peak, mod_peak in rows:
    print(f"{name:28s} {model:16s} DEM peak {dem_peak:8.4f} N m   model peak {mod_peak:8.4f} N m   ratio {dem_peak / mod_peak:6.2f}")"""),
    ("markdown", """## The paper's reported trends

Ground tests (Section 3.3): the peak torque rises by about 70 % from 25 to 30 deg entry angle and
by 50-80 % from 30 to 35 deg. DEM study (Figure 7): resistance rises fast, peaks once the bed has
been sheared, then falls; sampled mass grows with the digging angle with shrinking increments."""),
    ("code", """for model in ("paper", "swick-perumpral"):
    peaks = {a: model_curve({"entry_angle_deg": a, "gravity_m_s2": 9.8, "density_kg_m3": 1350.0}, model)[1].max() for a in (25, 30, 35)}
    print(f"{model:16s} 25->30: {100 * (peaks[30] / peaks[25] - 1):5.0f} %   30->35: {100 * (peaks[35] / peaks[30] - 1):5.0f} %   (paper: ~70 %, 50-80 %)")
with open(study / "results.csv") as fh:
    table = [r for r in csv.DictReader(l for l in fh if not l.startswith("#"))]
print(f"{'gravity':8s} {'digging':>8s} {'density':>8s} {'peak N m':>9s} {'mass g':>7s}")
for r in table:
    print(f"{r['gravity']:8s} {float(r['digging_angle_deg']):8g} {float(r['bulk_density_kg_m3']):8g} "
          f"{float(r['peak_torque_Nm']):9.3f} {1e3 * float(r['sampled_mass_kg']):7.1f}")
earth = {(float(r["digging_angle_deg"]), float(r["bulk_density_kg_m3"])): float(r["peak_torque_Nm"])
         for r in table if r["gravity"] == "earth"}
for rho in (1314.0, 1524.0, 1787.0):
    print(f"DEM Earth, {rho:g} kg/m3: 50 -> 70 deg digging angle: x{earth[(70.0, rho)] / earth[(50.0, rho)]:.2f} peak torque")"""),
    ("markdown", """## The lunar torque each predicts

`jaxregolith.calibrate` fits the cohesion to each DEM Earth curve. The density is the file's own
(its `density_kg_m3` metadata, the bed's bulk density) and the friction angle comes from the
JLU-6 'medium' preset (`soil="medium"`): the report says where each fixed value came from. The
prediction at lunar gravity carries the confidence band of the model curve and the prediction
interval of a new measurement; the DEM's own lunar curve, where shipped, is the DEM's answer."""),
    ("code", """moon = {c.metadata["entry_angle_deg"]: c for c in curves if abs(c.metadata["gravity_m_s2"] - 1.633) < 1e-9}
earth_curves = [c for c in curves if abs(c.metadata["gravity_m_s2"] - 9.8) < 1e-9 and c.text.get("scale") != "tiny"]
for c in earth_curves:
    for model in ("paper", "swick-perumpral"):
        res = calibrate.fit(calibrate.load_curves([c.path]), "cohesion", soil="medium",
                            config=ModelConfig(model=model))
        pr = calibrate.predict(res, gravity="moon")
        i = int(np.argmax(pr.torque))
        a = c.metadata["entry_angle_deg"]
        print(f"{Path(c.path).name}, {model}: c = {res.estimates['cohesion']:.0f} +- "
              f"{res.std_errors['cohesion']:.0f} Pa; lunar peak {pr.torque[i]:.3f} N m, "
              f"confidence band [{pr.lower[i]:.3f}, {pr.upper[i]:.3f}], prediction interval "
              f"[{pr.prediction_lower[i]:.3f}, {pr.prediction_upper[i]:.3f}]"
              + (f"; DEM at lunar gravity {moon[a].torque_Nm.max():.3f} N m" if a in moon and c.metadata["density_kg_m3"] == moon[a].metadata["density_kg_m3"] else ""))"""),
    ("markdown", """## All four curves together

One soil fitted to the Earth and Moon curves at entry 25 deg and 1524 kg/m3: cohesion and
density free, the friction angle from the preset. Earth against the Moon is what separates
cohesion (no g) from the weight term (g gamma)."""),
    ("code", """pair = [c.path for c in curves if c.text.get("scale") != "tiny" and c.metadata["entry_angle_deg"] == 25.0
        and c.metadata["density_kg_m3"] == 1524.0]
res = calibrate.fit(calibrate.load_curves(pair), "cohesion,density", soil="medium")
print(res.report())"""),
]


def main() -> None:
    write_notebook(CELLS, "02_dem_vs_model.ipynb")


if __name__ == "__main__":
    main()
