"""Build notebooks/01_calibrate_analytic.ipynb (unexecuted) with nbformat.

    python scripts/make_notebook_calibrate.py

The notebook runs top to bottom in the test suite with JAXREGOLITH_QUICK=1 (smaller grids), and
finds the package through JAXREGOLITH_SRC (a path inserted into sys.path) when it is not
installed.
"""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

md = new_markdown_cell
code = new_code_cell

cells = [
    md("""# Calibrating soil parameters from shovel torque curves

This notebook identifies the soil's **cohesion** *c*, **internal friction angle** φ and **density**
γ from torque curves of the swing-arm sampling shovel of Jin et al. (Aerospace 2025, 12(4), 315),
with the paper's torque model (Eqs 4–6: *T = T1 + T2*, T1 ∝ g γ d², T2 ∝ c d). It shows

1. loading torque-curve CSV files (the format `jaxregolith predict --csv` writes);
2. a least-squares fit with standard errors, correlations and a condition number;
3. profile likelihoods;
4. **identifiability**: what one Earth ground test can and cannot determine, and what curves at
   other entry angles or in lunar gravity add;
5. a **lunar prediction** with the confidence band of the model curve and the prediction
   interval of a new measurement;
6. the **on-orbit** recursive estimator.

> The example curves in `data/ground_tests/` are **synthetic** — the paper's measured curves are
> not published. They were made by `scripts/make_ground_tests.py` from JLU-6 *medium*
> (c = 500 Pa, φ = 27.4°, γ = 1350 kg/m³; Tables 2–3), entry angles 25/30/35°, Earth gravity,
> Gaussian noise σ = 0.02 N m, seed 315. So here we know the truth and can check the answers."""),
    code("""import os, sys, math
if os.environ.get("JAXREGOLITH_SRC"):
    sys.path.insert(0, os.environ["JAXREGOLITH_SRC"])
QUICK = os.environ.get("JAXREGOLITH_QUICK") == "1"

import jax
jax.config.update("jax_enable_x64", True)   # identification needs float64
import numpy as np
import matplotlib
if QUICK:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt

from jaxregolith import calibrate, params
from jaxregolith._data import data_dir
print("quick mode:", QUICK)"""),
    md("""## 1. Load the curves

`load_curves` reads schema-1 torque-curve files. Metadata lines (`# key = value`) give the entry
angle and gravity; a malformed file raises an error naming the file, line and column."""),
    code("""paths = sorted((data_dir() / "ground_tests").glob("*.csv"))
curves = calibrate.load_curves(paths)
for c in curves:
    print(f"{c.label}: {c.n} samples, entry angle {math.degrees(c.entry_angle):g} deg, "
          f"g = {c.gravity} m/s^2, source = {c.source}, peak {c.torque.max():.3f} N m")"""),
    md("""## 2. Fit all three parameters to the three Earth curves

`fit` minimises the squared torque residuals over the free parameters inside physical bounds
(a logit reparametrisation keeps them inside and scales them to order one), from a small
multi-start design, with a Levenberg–Marquardt solver written in JAX (other choices:
`jaxopt-lm`, `optax-lbfgs`, `optax-adam`). The standard errors are Gauss–Newton's
σ̂²(JᵀJ)⁻¹."""),
    code("""result = calibrate.fit(curves, "cohesion,friction_angle,density")
print(result.report())"""),
    code("""from jaxregolith.calibrate.plots import fit_figure
fig = fit_figure(result)
plt.show() if not QUICK else plt.close(fig)"""),
    md("""## 3. Profile likelihoods

For each parameter, refit the others on a grid of its values; the 95% profile interval is where
Δχ² < 3.84. For this nearly linear problem it agrees with the Wald interval (estimate ± 1.96 SE)."""),
    code("""n_grid = 9 if QUICK else 25
names = ["friction_angle"] if QUICK else result.names   # quick mode (CI): one profile
profiles = [calibrate.profile(result, n, n_grid=n_grid) for n in names]
for pr in profiles:
    lo, hi = result.ci95[pr.name]
    print(f"{pr.name:15s} profile [{pr.interval[0]:.5g}, {pr.interval[1]:.5g}]   Wald [{lo:.5g}, {hi:.5g}]")
from jaxregolith.calibrate.plots import profile_figure
fig = profile_figure(profiles)
plt.show() if not QUICK else plt.close(fig)"""),
    md("""## 4. Identifiability: what one Earth ground test determines

With the paper's model and the rake angle equal to the entry angle, one curve is

  T(θ) = A(φ) · g γ · d(θ)² + B(φ) · c · d(θ),

so its shape (d² against d) fixes the **two** numbers g γ A(φ) and c B(φ) — not three. One curve
therefore cannot separate φ from c and γ; with φ known (e.g. from a direct shear test) it gives c
and γ. Lunar gravity changes only the known factor g of the first term, so an Earth + Moon pair at
one entry angle still determines only those two combinations (it does sharpen c, whose share of
the torque rises several-fold on the Moon). Curves at **other entry angles** change A and B
differently and separate φ.

Below: the same noise (σ = 0.02 N m), synthetic curves from the true parameters."""),
    code("""soil = params.soil_preset("medium")
def design(angles, gravities, seed=11):
    return calibrate.synthetic_curves(soil, angles, gravities, noise_Nm=0.02, seed=seed)
cases = {
    "1 curve (30 deg, Earth)":              design([30.0], ["earth"]),
    "Earth + Moon at 30 deg":               design([30.0, 30.0], ["earth", "moon"]),
    "3 entry angles (Earth)":               design([25.0, 30.0, 35.0], ["earth"] * 3),
    "3 entry angles, Earth + Moon":         design([25.0, 30.0, 35.0] * 2, ["earth"] * 3 + ["moon"] * 3),
}
rows = []
for name, cs in cases.items():
    # quick mode (CI) skips the two-parameter fit of the six-curve case (one compile fewer)
    frees = ("cohesion,friction_angle,density",) if QUICK and len(cs) == 6 else \
            ("cohesion,friction_angle,density", "cohesion,density")
    for free in frees:
        r = calibrate.fit(cs, free)
        se = r.std_errors
        corr = r.correlation
        rows.append((name, free, r.condition_number, r.identifiable, se, corr))
        ses = "  ".join(f"SE({k[:4]}) {v:9.3g}" for k, v in se.items())
        cmax = max((abs(corr[a][b]) for a in r.names for b in r.names if a < b), default=0)
        print(f"{name:30s} fit {free:32s} cond {r.condition_number:9.3g}  max|corr| {cmax:.3f}  "
              f"{'identifiable' if r.identifiable else 'NOT identifiable':16s} {ses}")"""),
    md("""Reading the table: with all three free, one Earth curve (and an Earth + Moon pair at one
angle) gives a numerically singular normal matrix (condition number ~10¹³) and the fit prints a
**NOT IDENTIFIABLE** warning; its "standard errors" are meaningless. Three entry angles make the
problem well posed (condition number a few hundred), with φ and γ still strongly anti-correlated.
With φ fixed, one curve determines c and γ, and adding the Moon sweep shrinks SE(c) because the
cohesion share of the lunar torque is larger.

The warning the user sees for the single-curve case:"""),
    code("""r1 = calibrate.fit(cases["1 curve (30 deg, Earth)"])
for w in r1.warnings:
    print("WARNING:", w)"""),
    md("""## 5. Predicting the lunar torque

With the parameters from the three Earth curves, predict the 30° sweep in lunar gravity. Two
bands, for two questions: the **confidence band of the model curve** (delta method, Jᵀ Cov J with
J = ∂T/∂p, from the fit's covariance) says where the *mean* lunar torque lies; the **prediction
interval of a new measurement** adds the fit's residual σ and says where one new, noisy sample would
lie. Neither includes the error of the model itself at lunar gravity (Earth curves cannot test how
the torque scales with g). Since the data are synthetic we can draw the true lunar curve too."""),
    code("""pred = calibrate.predict(result, gravity="moon", entry_angle_deg=30.0)
truth_moon = calibrate.synthetic_curve(soil, 30.0, gravity="moon", n_points=pred.theta.size)
i = pred.torque.argmax()
print(f"predicted lunar peak {pred.torque[i]:.4f} N m (true {truth_moon.torque[i]:.4f} N m)")
print(f"  95% confidence band of the model curve   [{pred.lower[i]:.4f}, {pred.upper[i]:.4f}] N m")
print(f"  95% prediction interval of a measurement [{pred.prediction_lower[i]:.4f}, "
      f"{pred.prediction_upper[i]:.4f}] N m (residual sigma {pred.sigma:.3f} N m)")
fig = fit_figure(result, pred)
fig.axes[2].plot(np.degrees(truth_moon.theta), truth_moon.torque, "k--", lw=1, label="true (synthetic)")
fig.axes[2].legend(fontsize=7)
plt.show() if not QUICK else plt.close(fig)"""),
    md("""## 6. On-orbit: estimates as the samples arrive

The recursive estimator folds each torque sample into per-sweep sums and takes two warm-started
Levenberg–Marquardt steps on all the samples so far (exact for the paper's model). Here the three
sweeps arrive one after the other; the estimate settles during the second sweep, once two depth
ranges are seen, and ends on the batch fit."""),
    code("""spec, prob = calibrate.make_problem(curves, "cohesion,friction_angle,density")
cs = calibrate.stack_curves(curves)
state0 = calibrate.recursive_init(spec, prob, cs)
final, hist_u = calibrate.recursive_run(spec, prob, cs, state0, 0.02)
from jaxregolith.calibrate.problem import to_physical
hist = np.asarray(to_physical(hist_u, prob.lo, prob.hi))
p_on, se_on = calibrate.recursive_estimates(spec, prob, cs, final)
print("recursive:", np.asarray(p_on), " batch:", np.asarray(result.arrays.p))
fig, axes = plt.subplots(1, 3, figsize=(11, 3))
for j, (ax, name) in enumerate(zip(axes, result.names)):
    conv = np.degrees if name == "friction_angle" else (lambda x: x)
    ax.plot(conv(hist[:, j]))
    ax.axhline(result.estimates[name], color="k", lw=0.8, label="batch fit")
    ax.set_title(name); ax.set_xlabel("samples received")
axes[0].legend(fontsize=7); fig.tight_layout()
plt.show() if not QUICK else plt.close(fig)"""),
    md("""## Summary

* Three Earth curves at 25/30/35° determine c, φ and γ (here to about ±2%, ±0.7%, ±1.2% at
  σ = 0.02 N m), with φ–γ correlated at about −0.92.
* One Earth curve determines only two combinations; fix φ (direct shear) or add entry angles.
  Lunar-gravity data sharpen cohesion but do not separate φ at a single entry angle.
* The model is the paper's simplified torque as printed (factors 3 and 2 kept); a fit of real
  data should also be tried with `--model swick-perumpral` and the results compared."""),
]

nb = new_notebook(cells=cells, metadata={
    "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
    "language_info": {"name": "python"},
})
out = Path(__file__).resolve().parents[1] / "notebooks" / "01_calibrate_analytic.ipynb"
nbformat.write(nb, out)
print(f"wrote {out}")
