"""How good is the truncated-window gradient of the excavation torque? (issue 14, item 2)

For ``--replicates`` pours (seeds ``--seed``, ``--seed + 1``, ...) of one excavation scene, the
dig is run forward to the start of sample interval ``--start-sample``; from there the mean scoop
torque over a window of W steps is differentiated with respect to the particle--particle contact
parameters with the start state held fixed (the truncated window): forward mode along the
longest window gives every shorter window's gradient from the same run
(:func:`jaxregolith.scenes.dig_gradient.torque_along`; a window longer than a sample interval
is run in stretches with fresh scoop lists). The longest window is the rest of the dig.
The reference is the derivative of the *ensemble mean* of the same observable with the whole
history in it: central finite differences, each replicate dug from its pour at theta +- h e_j
(common random numbers: the same pours on both sides), step ``--rel-step`` x theta_j.

Reported per window length W: the mean autodiff gradient and the finite-difference gradient
(with its standard error from the replicates' differences), their cosine similarity and
relative error, and the spread (standard deviation) of the per-replicate autodiff gradients;
wall time of each part. ``--json`` writes it all, ``--plot`` draws cosine and relative error
against W.

Each replicate's result is saved under ``--work`` when it ends, so an interrupted run resumes.

Usage::

    python benchmarks/dem_gradient_quality.py [--scale tiny] [--replicates 8]
        [--windows 10 30 100 300 1000 3000] [--start-sample 5] [--rel-step 0.05]
        [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxregolith.scenes import excavation as ex  # noqa: E402
from jaxregolith.scenes.bed_cache import prepare_bed  # noqa: E402
from jaxregolith.scenes.dig import setup_rig  # noqa: E402
from jaxregolith.scenes.dig_gradient import advance, torque_along, with_contact  # noqa: E402
from jaxregolith.scenes.tasks import run_or_raise  # noqa: E402


def _scene(args, seed):
    scene = ex.make_scene(args.entry_angle, args.bulk_density, args.gravity, args.scale,
                          seed=seed)
    return replace(scene, wall_list_margin_d=scene.wall_list_margin_d or 2.0)


def _saved(args, seed, names) -> Path:
    """Where a replicate's result is kept (a rerun with the same settings reads it back)."""
    key = f"{args.scale}_{args.entry_angle:g}_{args.bulk_density:g}_{args.gravity}_" \
          f"s{args.start_sample}_h{args.rel_step:g}_{'-'.join(names)}_" \
          f"w{'-'.join(map(str, args.windows))}_r{'-'.join(map(str, args.restart_steps))}_" \
          f"seed{seed}"
    return Path(args.work) / "gradient_runs" / f"{key}.json"


def _replicate(args, seed, names):
    """Autodiff gradients (per window) and the +-h window values of one pour (saved)."""
    path = _saved(args, seed, names)
    if path.is_file():
        return _int_keys(json.loads(path.read_text()))
    sc = _scene(args, seed)
    bed = prepare_bed(sc, cache_dir=args.work)
    rig = setup_rig(sc, bed, jnp.float64)
    p0 = rig.params
    x0 = np.array([float(getattr(p0.pp, n)) for n in names])
    windows = _windows(args, rig)
    out = {"seed": seed, "x0": x0.tolist(), "ad": {}, "ad_s": {}, "value": {}, "plus": {},
           "minus": {}}
    t0 = time.perf_counter()
    st = advance(rig, None, p0, args.start_sample)
    out["forward_s"] = time.perf_counter() - t0
    # forward mode along the longest window: every window's truncated gradient at once; then
    # the same with the tangent restarted every L steps
    for est, horizon in [("window", None)] + [(f"restart {n}", n) for n in args.restart_steps]:
        t0 = time.perf_counter()
        sens = torque_along(rig, st, p0, args.start_sample, max(windows), names,
                            horizon=horizon)
        out["ad"][est] = {w: sens.window(w)[1].tolist() for w in windows}
        out["value"] = {w: sens.window(w)[0] for w in windows}
        out["ad_s"][est] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for j, _ in enumerate(names):
        for sign, key in ((1.0, "plus"), (-1.0, "minus")):
            x = x0.copy()
            x[j] += sign * args.rel_step * x0[j]
            p = with_contact(p0, names, [jnp.asarray(v, jnp.float64) for v in x])
            sj = advance(rig, None, p, args.start_sample)
            vals = torque_along(rig, sj, p, args.start_sample, max(windows), horizon=None)
            for w in windows:
                out[key].setdefault(w, [None] * len(names))[j] = vals.window(w)[0]
    out["fd_s"] = time.perf_counter() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, default=float))
    tmp.replace(path)
    return out


def _windows(args, rig) -> list[int]:
    """The window lengths [steps] that fit between the start and the end of the dig, and the
    whole rest of the dig."""
    rest = (rig.n_samples - args.start_sample) * rig.seg
    if rest < 1:
        raise SystemExit(f"--start-sample {args.start_sample}: the dig has {rig.n_samples} "
                         "sample intervals; start earlier")
    return sorted({w for w in args.windows if w < rest} | {rest})


def _int_keys(obj):
    """JSON's string keys back to the window lengths (ints) they were."""
    if isinstance(obj, dict):
        return {(int(k) if k.isdigit() else k): _int_keys(v) for k, v in obj.items()}
    return obj


def _rest(r) -> int:
    """A replicate's longest window: the rest of its dig (its steps differ from pour to pour,
    as each pour's time step does)."""
    return max(r["value"])


def summarise(reps, names, rel_step):
    """One row per (estimator, window): the windows all replicates share, and the rest of the
    dig (each replicate's own length)."""
    x0 = np.array(reps[0]["x0"])
    h = rel_step * x0
    shared = sorted(set.intersection(*({w for w in r["value"] if w < _rest(r)} for r in reps)))
    rows = []
    for est, label in ((e, w) for e in reps[0]["ad"] for w in shared + ["rest"]):
        keys = [(_rest(r) if label == "rest" else label) for r in reps]
        ad = np.array([r["ad"][est][w] for r, w in zip(reps, keys)])   # [R, P]
        diff = np.array([(np.array(r["plus"][w]) - np.array(r["minus"][w])) / (2 * h)
                         for r, w in zip(reps, keys)])                  # [R, P]
        g_ad, g_fd = ad.mean(0), diff.mean(0)
        se_fd = diff.std(0, ddof=1) / math.sqrt(len(reps)) if len(reps) > 1 else np.nan * g_fd
        # scale each parameter by its value: a relative change of each parameter
        a, b = g_ad * x0, g_fd * x0
        cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
        rel = float(np.linalg.norm(a - b) / np.linalg.norm(b))
        rows.append({"estimator": est, "window": label, "window_steps": float(np.mean(keys)),
                     "cosine": cos, "relative_error": rel,
                     "ad_mean": g_ad.tolist(), "ad_std": ad.std(0, ddof=1).tolist()
                     if len(reps) > 1 else None, "fd_mean": g_fd.tolist(),
                     "fd_se": np.asarray(se_fd).tolist(),
                     "torque_mean_Nm": float(np.mean([r["value"][w] for r, w in zip(reps, keys)]))})
    return rows


def plot(rows, dt, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for est in dict.fromkeys(r["estimator"] for r in rows):
        sel = [r for r in rows if r["estimator"] == est]
        w = np.array([r["window_steps"] for r in sel]) * dt * 1e3
        label = "truncated window" if est == "window" else f"{est} steps"
        ax[0].semilogx(w, [r["cosine"] for r in sel], "o-", label=label)
        ax[1].loglog(w, [r["relative_error"] for r in sel], "o-", label=label)
    ax[0].legend(fontsize=8)
    ax[0].set(xlabel="window [ms]", ylabel="cosine(autodiff, FD of the mean)", ylim=(-1.05, 1.05))
    ax[1].set(xlabel="window [ms]", ylabel="relative error")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("truncated-window gradient of the scoop torque against finite differences")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", default="tiny", choices=("tiny", "cpu"))
    ap.add_argument("--entry-angle", type=float, default=10.0, help="degrees (default 10)")
    ap.add_argument("--bulk-density", type=float, default=1524.0)
    ap.add_argument("--gravity", default="earth")
    ap.add_argument("--replicates", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--windows", type=int, nargs="+", default=[10, 30, 100, 300, 1000, 3000],
                    help="window lengths [steps] (those shorter than the rest of the dig; the "
                         "rest of the dig is always added)")
    ap.add_argument("--start-sample", type=int, default=5,
                    help="the window starts this many sample intervals after entry")
    ap.add_argument("--restart-steps", type=int, nargs="*", default=[100, 300],
                    help="also the estimator with the tangent restarted every this many steps "
                         "(each is one more forward-mode run of the longest window)")
    ap.add_argument("--rel-step", type=float, default=0.05,
                    help="finite-difference step over each parameter's value")
    ap.add_argument("--names", nargs="+",
                    default=["surface_energy", "static_friction", "rolling_friction"])
    ap.add_argument("--work", type=Path, default=Path("benchmarks/results/gradient_quality"),
                    help="poured beds are cached here")
    ap.add_argument("--jobs", type=int, default=None,
                    help="replicates run as Dask tasks on this many workers (default one per core)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args(argv)
    scene = _scene(args, args.seed)
    names = tuple(args.names)
    t0 = time.perf_counter()
    # the pours first, here (the workers read them), then one task per replicate
    for r in range(args.replicates):
        prepare_bed(_scene(args, args.seed + r), cache_dir=args.work, progress=True)
    reps = run_or_raise(_replicate, {f"replicate {r}": (args, args.seed + r, names)
                                     for r in range(args.replicates)},
                        workers=args.jobs, desc="replicates")
    reps = [reps[f"replicate {r}"] for r in range(args.replicates)]
    rig = setup_rig(scene, prepare_bed(scene, cache_dir=args.work), jnp.float64)
    dt = float(rig.dt)
    rows = summarise(reps, names, args.rel_step)
    print(f"{args.scale} scale, {args.replicates} replicates, window from sample "
          f"{args.start_sample}, FD step {args.rel_step:g} x value; parameters {', '.join(names)}")
    print(f"{'estimator':>12} {'W [steps]':>10} {'W [ms]':>8} {'cosine':>8} {'rel err':>8}   "
          "autodiff (x theta)   FD of the mean (x theta) +- se")
    x0 = np.array(reps[0]["x0"])
    for r in rows:
        ad = np.array(r["ad_mean"]) * x0
        fd = np.array(r["fd_mean"]) * x0
        se = np.array(r["fd_se"]) * x0
        print(f"{r['estimator']:>12} {r['window']:>10} "
              f"{r['window_steps'] * dt * 1e3:>8.2f} "
              f"{r['cosine']:>8.3f} "
              f"{r['relative_error']:>8.3f}   {np.array2string(ad, precision=3)}   "
              f"{np.array2string(fd, precision=3)} +- {np.array2string(se, precision=2)}")
    result = {"scale": args.scale, "entry_angle_deg": args.entry_angle,
              "bulk_density": args.bulk_density, "gravity": args.gravity, "names": list(names),
              "replicates": args.replicates, "start_sample": args.start_sample,
              "rel_step": args.rel_step, "dt_s": dt, "steps_per_sample": rig.seg,
              "rows": rows, "runs": reps,
              "wall_s": time.perf_counter() - t0, "argv": sys.argv[1:]}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1, default=float))
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, dt, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
