"""How good is the restarted forward-mode gradient of the direct shear test's peak? (issue 14,
item 2, for the shear observable)

For ``--replicates`` pours (seeds ``--seed``...) of one shear box at one normal stress, the
estimator (:func:`jaxregolith.scenes.shear_gradient.shear_sensitivity`: the shear's servo
intervals in forward mode, the tangent restarted every ``--horizons`` steps) gives the
peak's and the residual's gradients with respect to the particle--particle parameters, raw
(platen held) and at constant normal stress (the servo's part removed along the pours'
envelope slope, which the calibrator uses). The reference is the derivative of the
*ensemble mean* with the whole history in it: central finite differences of the plain test
(the servo on), each pour sheared at theta +- h e_j (common random numbers: the same pours
on both sides), step ``--rel-step`` x theta_j.

Reported per horizon and observable: the mean estimator gradient, the finite-difference
gradient with its standard error, their cosine similarity and relative error (each
parameter scaled by its value), the spread of the per-pour gradients; wall times. Each pour's
result is saved under ``--work``, so an interrupted run resumes; the pours are Dask tasks
(``--jobs``).

Usage::

    python benchmarks/shear_gradient_quality.py [--scale tiny] [--replicates 8]
        [--sigma 300] [--horizons 100 400] [--rel-step 0.05] [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxregolith.scenes import shear  # noqa: E402
from jaxregolith.scenes.mohr_coulomb import peak_window  # noqa: E402
from jaxregolith.scenes.shear_gradient import shear_sensitivity, with_values  # noqa: E402
from jaxregolith.scenes.tasks import run_or_raise  # noqa: E402


def _spec(args) -> shear.ShearSpec:
    return shear.ShearSpec(scale=args.scale, bulk_density=args.bulk_density,
                           normal_stresses=(args.sigma, 2 * args.sigma), height_d=args.height,
                           travel_fraction=args.travel, inertial_number=args.inertial_number,
                           seed=args.seed).validate()


def _replicate(args, rep, names):
    """One pour: the estimator's gradients per horizon and the plain test at x +- h e_j."""
    key = (f"{args.scale}_{args.bulk_density:g}_{args.sigma:g}_{args.height:g}_{args.travel:g}_"
           f"{args.inertial_number:g}_h{args.rel_step:g}_{'-'.join(names)}_"
           f"H{'-'.join(map(str, args.horizons))}_seed{args.seed + rep}")
    path = Path(args.work) / "shear_gradient_runs" / f"{key}.json"
    if path.is_file():
        return json.loads(path.read_text())
    spec = _spec(args)
    sp = shear.prepare_specimen(spec, rep, cache_dir=Path(args.work) / "pours")
    x0 = np.array([spec.mats.particle_contact(n) for n in names])
    out = {"seed": args.seed + rep, "x0": x0.tolist(), "est": {}, "wall_s": {}}
    for H in args.horizons:
        t = time.perf_counter()
        s = shear_sensitivity(spec, sp, args.sigma, names, horizon=H,
                              windows=("peak", "residual"))
        w = peak_window(s.run.shear_stress_Pa)
        out["est"][str(H)] = {
            "peak": s.run.peak_Pa, "residual": s.run.residual_Pa,
            "d_peak_tau": s.d_tau[w].mean(0).tolist(), "d_peak_sigma": s.d_sigma[w].mean(0).tolist(),
            "d_res_tau": s.residual()[1].tolist(),
            "d_res_sigma": s.d_sigma[s.run.displacement_m >= 0.8 * s.run.displacement_m[-1]]
            .mean(0).tolist(), "forced_restarts": s.forced_restarts}
        out["wall_s"][f"estimator_{H}"] = time.perf_counter() - t
    t = time.perf_counter()
    for sign in ("plus", "minus"):
        out[sign] = []
        for j in range(len(names)):
            x = x0.copy()
            x[j] *= 1 + (args.rel_step if sign == "plus" else -args.rel_step)
            run = shear.shear_once(with_values(spec, names, x), sp, args.sigma)
            out[sign].append([run.peak_Pa, run.residual_Pa])
    out["wall_s"]["finite_differences"] = time.perf_counter() - t
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return out


def summarise(reps, names, rel_step, slope):
    x0 = np.array(reps[0]["x0"])
    h = rel_step * x0
    rows = []
    for which, idx in (("peak", 0), ("residual", 1)):
        fd = np.array([[(r["plus"][j][idx] - r["minus"][j][idx]) / (2 * h[j])
                        for j in range(len(names))] for r in reps])  # [R, P]
        g_fd = fd.mean(0)
        se_fd = fd.std(0, ddof=1) / math.sqrt(len(reps))
        values = np.array([r["est"][next(iter(r["est"]))][which] for r in reps])
        for H in reps[0]["est"]:
            key = "peak" if which == "peak" else "res"
            tau = np.array([r["est"][H][f"d_{key}_tau"] for r in reps])
            sig = np.array([r["est"][H][f"d_{key}_sigma"] for r in reps])
            # at one normal stress the envelope's slope is not measured: --slope gives it
            for label, est in (("platen held", tau), ("constant sigma", tau - slope * sig)):
                g = est.mean(0)
                a, b = g * x0, g_fd * x0
                rows.append({
                    "observable": which, "horizon_steps": int(H), "estimator": label,
                    "cosine": float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b))),
                    "relative_error": float(np.linalg.norm(a - b) / np.linalg.norm(b)),
                    "ratio_per_parameter": (g / g_fd).tolist(),
                    "est_mean": g.tolist(), "est_std": est.std(0, ddof=1).tolist(),
                    "fd_mean": g_fd.tolist(), "fd_se": se_fd.tolist(),
                    "value_mean_Pa": float(values.mean()), "value_std_Pa": float(values.std(ddof=1))})
    return rows


def plot(rows, names, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, which in zip(axes, ("peak", "residual")):
        sel = [r for r in rows if r["observable"] == which]
        labels = [f"{r['estimator']}\nH = {r['horizon_steps']}" for r in sel]
        xk = np.arange(len(sel))
        for j, n in enumerate(names):
            ax.bar(xk + 0.8 * j / len(names), [r["est_mean"][j] / r["fd_mean"][j] for r in sel],
                   width=0.8 / len(names), label=f"d/d {n}: estimator / FD")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xticks(xk + 0.4 - 0.4 / len(names), labels, fontsize=7)
        ax.set(ylabel="estimator / finite differences of the mean", title=which)
        ax.legend(fontsize=7)
    fig.suptitle("restarted forward-mode gradient of the shear test against FD of the mean")
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", default="tiny", choices=("tiny", "cpu"))
    ap.add_argument("--bulk-density", type=float, default=1350.0)
    ap.add_argument("--sigma", type=float, default=300.0, help="normal stress [Pa]")
    ap.add_argument("--height", type=float, default=6.0, help="specimen height [d_max]")
    ap.add_argument("--travel", type=float, default=0.03, help="travel / box width")
    ap.add_argument("--inertial-number", type=float, default=3e-3)
    ap.add_argument("--replicates", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--names", default="surface_energy,static_friction")
    ap.add_argument("--horizons", type=int, nargs="+", default=[100, 400],
                    help="restart intervals of the tangent [steps]")
    ap.add_argument("--slope", type=float, default=0.8,
                    help="tan(phi) of the constant-stress correction (the calibrator takes the "
                         "pours' envelope; here one stress: give the soil's)")
    ap.add_argument("--rel-step", type=float, default=0.05)
    ap.add_argument("--jobs", type=int, default=None, help="Dask workers (default: one per core)")
    ap.add_argument("--work", default="benchmarks/.work")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args(argv)
    names = tuple(n.strip() for n in args.names.split(","))
    t0 = time.perf_counter()
    reps = run_or_raise(_replicate, {f"pour {r}": (args, r, names)
                                     for r in range(args.replicates)},
                        workers=args.jobs, desc="pours")
    reps = [reps[f"pour {r}"] for r in range(args.replicates)]
    rows = summarise(reps, names, args.rel_step, args.slope)
    print(f"| observable | horizon | estimator | cosine | rel. error | est/FD per parameter "
          f"({', '.join(names)}) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['observable']} | {r['horizon_steps']} | {r['estimator']} | "
              f"{r['cosine']:.3f} | {r['relative_error']:.2f} | "
              + ", ".join(f"{v:.2f}" for v in r["ratio_per_parameter"]) + " |")
    result = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
              "names": names, "rows": rows, "replicates": reps,
              "wall_s": time.perf_counter() - t0}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1, default=float))
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, names, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
