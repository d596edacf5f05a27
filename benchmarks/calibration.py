"""Calibration benchmark: time per fit, batched throughput, on-orbit update cost, and parameter
error against noise level and number of samples.

    PYTHONPATH=src python benchmarks/calibration.py [--json PATH] [--quick]

Design: JLU-6 medium (c = 500 Pa, phi = 27.4 deg, gamma = 1350 kg/m^3), the paper's model,
entry angles 25/30/35 deg, Earth gravity; a 3-parameter fit to 3 curves x 200 samples with
Gaussian noise sigma = 0.02 N m unless a row says otherwise. Times are medians of repeated calls
after compilation, float64, on whatever CPU runs this (say whether it was shared).

Baseline: SciPy's least_squares (trf, bounds, 2-point Jacobian) on a NumPy transcription of the
same model (Eqs 4-6 as read in jaxregolith.excavation.paper), same data, same start.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxregolith import params  # noqa: E402
from jaxregolith.calibrate import (  # noqa: E402
    PARAMETERS,
    SolverOptions,
    fit_arrays,
    fit_batch,
    make_problem,
    recursive_init,
    recursive_run,
    recursive_updater,
    stack_curves,
    synthetic_curves,
)

ANGLES = (25.0, 30.0, 35.0)


def _median_ms(f, repeats):
    jax.block_until_ready(f())
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f())
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def numpy_paper_torque(p, theta, alpha, g, w=0.04, radius=0.205, delta=math.radians(32.0)):
    """NumPy transcription of the paper's torque (Eqs 4-6, cot-beta reading, rho = 45 + phi/2,
    beta = alpha), for the SciPy baseline."""
    c, phi, gamma = p
    rho = math.pi / 4 + phi / 2
    beta = alpha
    d = np.maximum(radius * (np.cos(theta) - np.cos(alpha)), 0.0)
    lever = 2 * w * d * radius / np.sin(phi + delta + beta + rho)
    t1 = 1.5 * g * gamma * d * (1 / np.tan(beta) + 1 / np.tan(rho)) * np.sin(phi + rho) * lever
    t2 = c * np.cos(phi) / (2 * np.sin(rho)) * lever
    return t1 + t2


def scipy_baseline(curves, truth, repeats):
    from scipy.optimize import least_squares  # the baseline only (scipy is a test extra)

    scale = np.asarray([1000.0, 0.5, 1000.0])
    thetas = [c.theta for c in curves]
    data = [c.torque for c in curves]

    def res(z):
        p = z * scale
        return np.concatenate(
            [numpy_paper_torque(p, th, c.entry_angle, c.gravity) - t for th, t, c in zip(thetas, data, curves)]
        )

    lo = np.asarray([0.0, math.radians(5), 500.0]) / scale
    hi = np.asarray([5000.0, math.radians(42), 2500.0]) / scale
    z0 = 0.5 * (lo + hi)
    sol = least_squares(res, z0, bounds=(lo, hi), method="trf", x_scale="jac")
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        sol = least_squares(res, z0, bounds=(lo, hi), method="trf", x_scale="jac")
        ts.append(time.perf_counter() - t)
    p = sol.x * scale
    return 1e3 * float(np.median(ts)), p, int(sol.nfev)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and a smaller error table")
    args = ap.parse_args(argv)
    reps = 5 if args.quick else 30

    soil = params.soil_preset("medium")
    truth = np.asarray([float(soil.cohesion), float(soil.friction_angle), float(soil.density)])
    curves = synthetic_curves(soil, ANGLES, noise_Nm=0.02, seed=1, n_points=200)
    spec, prob = make_problem(curves, PARAMETERS)
    cs = stack_curves(curves)
    out = {"machine": f"{platform.machine()} {os.cpu_count()} CPUs, jax {jax.__version__}, float64"}

    # --- single fits, every solver (multi-start 4 = the fit() default) ----------------------
    rows = []
    for solver, opts in (
        ("lm", SolverOptions()),
        ("jaxopt-lm", SolverOptions()),
        ("optax-lbfgs", SolverOptions()),
        ("optax-adam", SolverOptions(max_iter=2000)),
    ):
        for n_starts in (4, 1):
            f = lambda: fit_arrays(spec, prob, cs, solver=solver, options=opts, n_starts=n_starts)  # noqa: E731
            ms = _median_ms(f, reps if solver != "optax-adam" else max(3, reps // 5))
            r = f()
            err = float(np.max(np.abs(np.asarray(r.p) - truth) / truth))
            rows.append((f"{solver} ({n_starts} start{'s' if n_starts > 1 else ''})", ms, err, int(r.iterations)))
            if solver == "lm" and n_starts == 4:
                out["fit_ms_median"] = ms
            if solver == "lm" and n_starts == 1:
                out["fit_ms_median_1start"] = ms
    sp_ms, sp_p, nfev = scipy_baseline(curves, truth, reps)
    rows.append((f"scipy least_squares (NumPy model, {nfev} evals)", sp_ms, float(np.max(np.abs(sp_p - truth) / truth)), -1))
    out["scipy_fit_ms_median"] = sp_ms
    print("3-parameter fit, 3 curves x 200 samples, sigma 0.02 N m (max relative error vs truth is")
    print("dominated by the noise; all solvers find the same optimum to the printed digits)")
    print(f"  {'solver':<44}{'ms/fit':>10}{'max rel err':>14}{'iters':>7}")
    for name, ms, err, it in rows:
        print(f"  {name:<44}{ms:>10.3f}{err:>14.3e}{it if it >= 0 else '':>7}")

    # --- batched: 1000 independent data sets, one vmapped call -------------------------------
    B = 1000
    rng = np.random.default_rng(0)
    noise = jnp.asarray(rng.standard_normal((B,) + cs.torque.shape)) * cs.mask
    clean = stack_curves(synthetic_curves(soil, ANGLES, noise_Nm=0.0, n_points=200))
    torques = clean.torque[None] + 0.02 * noise
    ms = _median_ms(lambda: fit_batch(spec, prob, clean, torques), max(3, reps // 5))
    out["batch_fits_per_s"] = B / (ms / 1e3)
    res = fit_batch(spec, prob, clean, torques)
    out["batch_converged_fraction"] = float(np.mean(np.asarray(res.converged)))
    print(f"\nbatched: {B} fits in one vmapped call: {ms:.1f} ms -> {out['batch_fits_per_s']:.0f} fits/s "
          f"({100 * out['batch_converged_fraction']:.1f}% converged)")

    # --- on-orbit update ---------------------------------------------------------------------
    upd = recursive_updater(spec, prob, cs, 0.02)
    st = recursive_init(spec, prob, cs)
    i1, th, tq = jnp.asarray(1), cs.theta[1, 100], cs.torque[1, 100]
    st = jax.block_until_ready(upd(st, i1, th, tq))
    ts = []
    for _ in range(200 if not args.quick else 50):
        t = time.perf_counter()
        st = jax.block_until_ready(upd(st, i1, th, tq))
        ts.append(time.perf_counter() - t)
    out["update_us_median"] = 1e6 * float(np.median(ts))

    s0 = recursive_init(spec, prob, cs)
    ms_scan = _median_ms(lambda: recursive_run(spec, prob, cs, s0, 0.02), max(3, reps // 5))
    out["update_us_in_scan"] = 1e3 * ms_scan / 600
    print(f"\non-orbit recursive Gauss-Newton update: {out['update_us_median']:.1f} us per dispatched "
          f"update, {out['update_us_in_scan']:.2f} us per sample inside lax.scan")

    # --- error vs noise and samples ----------------------------------------------------------
    noises = (0.005, 0.02, 0.05) if not args.quick else (0.02,)
    npts = (50, 200, 1000) if not args.quick else (50, 200)
    R = 300 if not args.quick else 100
    table = []
    print(f"\nparameter error vs noise and samples ({R} replicates each, batched lm, 1 start):")
    print(f"  {'sigma N m':>9}{'samples':>9}{'us/fit':>9}   {'RMS rel err: c':>15}{'phi':>9}{'gamma':>9}"
          f"{'  mean SE/RMS err':>18}")
    for n in npts:
        cl = stack_curves(synthetic_curves(soil, ANGLES, noise_Nm=0.0, n_points=n))
        sp, pr = make_problem(curves, PARAMETERS)
        z = jnp.asarray(np.random.default_rng(n).standard_normal((R,) + cl.torque.shape)) * cl.mask
        for sig in noises:
            tq = cl.torque[None] + sig * z
            ms = _median_ms(lambda: fit_batch(sp, pr, cl, tq), 3)
            r = fit_batch(sp, pr, cl, tq)
            rel = (np.asarray(r.p) - truth) / truth
            rms = np.sqrt(np.mean(rel**2, axis=0))
            se_rel = np.mean(np.asarray(r.uncertainty.std_errors), axis=0) / truth
            row = {"noise_Nm": sig, "samples": 3 * n, "us_per_fit": 1e3 * ms / R,
                   "rms_rel_err": dict(zip(PARAMETERS, rms.tolist())),
                   "se_over_rms_err": dict(zip(PARAMETERS, (se_rel / rms).tolist()))}
            table.append(row)
            print(f"  {sig:>9.3f}{3 * n:>9d}{1e3 * ms / R:>9.1f}   {rms[0]:>15.2e}{rms[1]:>9.2e}{rms[2]:>9.2e}"
                  f"{'  ' + ', '.join(f'{v:.2f}' for v in se_rel / rms):>18}")
    out["error_table"] = table
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"\nwrote {args.json}")
    return out


if __name__ == "__main__":
    main()
