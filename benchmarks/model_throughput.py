"""Throughput of the analytic engine: torque-curve points per second, forward and gradient.

A *point* is one sweep angle of one parameter set. ``forward`` evaluates the paper model's torque
(default configuration: failure angle 45 + phi/2, entry rake law beta = alpha) for a batch of
parameter sets x sweep angles in one jit-compiled, vmapped call (:mod:`jaxregolith.sweep`'s
shape). ``grad`` evaluates, at every point, the gradient of the torque with respect to cohesion,
friction angle and density (forward mode: ``jax.jacfwd`` over the 3 directions). A NumPy row
(hand-vectorised formula, float64 and float32) is printed for comparison.

Timing: compile excluded (one warm-up call), results blocked on (``block_until_ready``), the
median of ``--repeats`` runs (forward and gradient timed in alternation so that background load
hits both alike; the best run is printed too). The machine may be shared: say so when quoting
the figures.

    python benchmarks/model_throughput.py [--sets 4096] [--points 256] [--repeats 15] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxregolith import params, sweep  # noqa: E402
from jaxregolith.excavation import ModelConfig, torque_curve  # noqa: E402

CONFIG = ModelConfig()  # paper model, paper failure angle, entry rake law


def make_cases(n_sets: int, dtype) -> sweep.Cases:
    rng = np.random.default_rng(0)
    soil = params.Soil(
        cohesion=rng.uniform(200, 1350, n_sets),
        friction_angle=np.radians(rng.uniform(20, 35, n_sets)),
        density=rng.uniform(1000, 1500, n_sets),
        external_friction_angle=np.full(n_sets, math.radians(32.0)),
        adhesion=np.zeros(n_sets),
        surcharge=np.zeros(n_sets),
    ).astype(dtype)
    tool = jax.tree_util.tree_map(
        lambda x: jnp.full((n_sets,), x, dtype), params.shovel_preset(dtype)
    )
    op = params.Operation(
        entry_angle=np.radians(rng.uniform(20, 40, n_sets)),
        angular_speed=np.full(n_sets, math.radians(10.0)),
        gravity=rng.choice([9.8, 1.633], n_sets),
    ).astype(dtype)
    return sweep.Cases(soil, tool, op)


def forward_fn(n_points: int):
    def one(case):
        return torque_curve(CONFIG, case.soil, case.tool, case.operation, n_points).torque

    return jax.jit(jax.vmap(one))


def grad_fn(n_points: int):
    """Per-point d T / d (cohesion, friction angle, density): shape (sets, points, 3)."""

    def one(case):
        def torque_of(x):
            soil = params.Soil(
                x[0], x[1], x[2], case.soil.external_friction_angle, case.soil.adhesion,
                case.soil.surcharge,
            )
            return torque_curve(CONFIG, soil, case.tool, case.operation, n_points).torque

        x = jnp.stack([case.soil.cohesion, case.soil.friction_angle, case.soil.density])
        return jax.jacfwd(torque_of)(x)

    return jax.jit(jax.vmap(one))


def numpy_forward(c, phi, gam, delta, alpha, g, w, L, n_points):
    """Hand-vectorised NumPy of the paper's Eqs 4-6 (paper failure angle, entry rake law)."""
    u = np.linspace(-1.0, 1.0, n_points, dtype=c.dtype)
    theta = alpha[:, None] * u
    d = np.maximum(L * (np.cos(theta) - np.cos(alpha)[:, None]), 0.0)
    rho = np.pi / 4 + phi / 2
    beta = alpha
    geom = (1 / np.tan(beta) + 1 / np.tan(rho)) * np.sin(phi + rho)
    k = 2 * w * L / np.sin(phi + delta + beta + rho)
    a = (1.5 * g * gam * geom * k)[:, None]
    b = (c * np.cos(phi) / (2 * np.sin(rho)) * k)[:, None]
    return (a * d + b) * d


def time_interleaved(fns: dict, args, repeats: int) -> dict:
    """Median wall time [s] of each function, compile excluded (one warm-up call each), results
    blocked on. The functions are timed in alternation, round after round, so that on a shared
    machine they see the same background load."""
    for fn in fns.values():
        jax.block_until_ready(fn(*args))  # compile + warm-up
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            times[name].append(time.perf_counter() - t0)
    return {name: (statistics.median(ts), min(ts)) for name, ts in times.items()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", type=int, default=4096, help="parameter sets per call (default 4096)")
    ap.add_argument("--points", type=int, default=256, help="sweep angles per set (default 256)")
    ap.add_argument("--repeats", type=int, default=15, help="timed runs; the median is reported")
    ap.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    args = ap.parse_args(argv)
    n = args.sets * args.points
    results: dict[str, float] = {}
    rows = []
    for dtype, tag in ((jnp.float32, "f32"), (jnp.float64, "f64")):
        cases = make_cases(args.sets, dtype)
        timed = time_interleaved(
            {"forward": forward_fn(args.points), "grad": grad_fn(args.points)}, (cases,),
            args.repeats,
        )
        (t_fwd, t_fwd_min), (t_grad, t_grad_min) = timed["forward"], timed["grad"]
        results[f"forward_points_per_s_{tag}"] = n / t_fwd
        results[f"grad_points_per_s_{tag}"] = n / t_grad
        results[f"forward_points_per_s_{tag}_best"] = n / t_fwd_min
        results[f"grad_points_per_s_{tag}_best"] = n / t_grad_min
        rows.append((f"jax forward {tag}", n / t_fwd, t_fwd, n / t_fwd_min))
        rows.append((f"jax grad (3 params, jacfwd) {tag}", n / t_grad, t_grad, n / t_grad_min))
        # NumPy baseline on the same inputs
        s, t, o = cases.soil, cases.tool, cases.operation
        np_args = [np.asarray(x) for x in (s.cohesion, s.friction_angle, s.density,
                                           s.external_friction_angle, o.entry_angle, o.gravity)]
        w, L = np.asarray(t.width[0]), np.asarray(t.radius[0])
        ref = numpy_forward(*np_args, w, L, args.points)
        got = np.asarray(forward_fn(args.points)(cases))
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(got - ref)) <= 1e-4 * scale, "JAX and NumPy disagree"
        times = []
        for _ in range(max(3, args.repeats // 2)):
            t0 = time.perf_counter()
            numpy_forward(*np_args, w, L, args.points)
            times.append(time.perf_counter() - t0)
        t_np = statistics.median(times)
        results[f"numpy_forward_points_per_s_{tag}"] = n / t_np
        rows.append((f"numpy forward {tag}", n / t_np, t_np, n / min(times)))
    results["grad_over_forward_cost_f32"] = (
        results["forward_points_per_s_f32"] / results["grad_points_per_s_f32"]
    )
    results["grad_over_forward_cost_f64"] = (
        results["forward_points_per_s_f64"] / results["grad_points_per_s_f64"]
    )
    results.update(sets=args.sets, points=args.points, repeats=args.repeats,
                   backend=jax.default_backend(), devices=len(jax.devices()),
                   jax_version=jax.__version__)
    print(f"{args.sets} parameter sets x {args.points} points = {n} points per call "
          f"({jax.default_backend()}, jax {jax.__version__}); median of {args.repeats}")
    print(f"{'':36s} {'points/s':>12s} {'s/call':>10s} {'best pts/s':>12s}")
    for name, rate, secs, best in rows:
        print(f"{name:36s} {rate:12.3e} {secs:10.4f} {best:12.3e}")
    print(f"grad / forward cost: f32 {results['grad_over_forward_cost_f32']:.2f}x, "
          f"f64 {results['grad_over_forward_cost_f64']:.2f}x")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
            fh.write("\n")
    return results


if __name__ == "__main__":
    main()
