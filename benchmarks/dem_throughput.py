"""DEM throughput: particle-steps per second on a settled bed, and reverse-mode cost.

Scene (the issue's): 10,000 monodisperse spheres, d = 3 mm, rho = 2900 kg/m^3, G = 1.35e7 Pa,
nu = 0.39, e = 0.84, mu_s = 0.75, mu_r = 0.6 (constant directional torque), JKR off; box
0.07 m x 0.07 m periodic in x and y, floor wall at z = 0, g = 9.81 m/s^2 down, dt = 1.5e-5 s.
The bed is made as LIGGGHTS' run in liggghts_compare.py makes it (the anchor's protocol): the
same 3.5 mm simple-cubic lattice with random horizontal velocities, settled for 20,000 steps
with the scene's parameters (float64). Each variant continues that state, contact histories
included, in its own dtype and laws: --relax-steps untimed steps, then 5000 timed steps.

Variants timed, float32 and float64: the scene as given (CDT, no JKR); the same on one device
(``scene1``); no rolling friction; CDT with JKR (Gamma = 0.1 J/m^2). The particle--particle force
loop is shared over ``--devices`` XLA host devices (default: one per usable core,
``jaxregolith.cpu_devices``; ``DEMConfig.devices``). Reverse mode: gradient of a loss after a 1000-step rollout of a
smaller settled bed w.r.t. all parameters, with and without chunk checkpointing; peak memory
is XLA's compiled temp allocation for the gradient (plus arguments and outputs).

    PYTHONPATH=src python benchmarks/dem_throughput.py --json out.json [--timed-steps 5000]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxregolith  # noqa: E402
from jaxregolith import dem  # noqa: E402
import jaxregolith.dem.neighbors  # noqa: E402,F401


D = 3e-3
R = D / 2
SIDE = 0.07
DT = 1.5e-5


def scene_params(dtype, restitution=0.84, gamma=0.0):
    solid = dem.Elastic(1.35e7, 0.39)
    inter = dem.Interaction(restitution, 0.75, 0.6, gamma)
    return dem.DEMParams(solid, 2900.0, inter, {"floor": dem.WallMaterial(solid, inter)},
                         (0.0, 0.0, -9.81)).astype(dtype)


SPACING = 3.5e-3  # the LIGGGHTS deck's simple-cubic lattice (liggghts_compare.bed_deck)
HEIGHT = 0.1  # box height [m], as the deck's


def lattice(n, side=SIDE, seed=0):
    """The LIGGGHTS deck's start: a simple-cubic lattice of spacing 3.5 mm (0.5 mm gaps), filled
    layer by layer from the floor, with N(0, 0.02 m/s) horizontal velocities. Returns (pos, vel)."""
    per_side = int(round(side / SPACING))
    layers = math.ceil(n / per_side**2)
    g = np.stack(np.meshgrid(np.arange(per_side), np.arange(per_side), np.arange(layers),
                             indexing="ij"), -1).reshape(-1, 3)
    g = g[np.lexsort((g[:, 0], g[:, 1], g[:, 2]))][:n]
    pos = (g + 0.5) * SPACING
    rng = np.random.default_rng(seed)
    vel = np.zeros_like(pos)
    vel[:, :2] = rng.normal(0.0, 0.02, (n, 2))
    return pos, vel


def box_for(side=SIDE):
    return dem.Box((0.0, 0.0, 0.0), (side, side, HEIGHT), (True, True, False))


def settle(n, steps, side=SIDE):
    """The settled bed as a float64 :class:`DEMState`, contact histories included.

    The protocol of LIGGGHTS' run in liggghts_compare.py (the 3.9e6 anchor): the same lattice
    and velocities (sorted by cell here, for memory locality), ``steps`` steps with the
    scene's parameters, and the timed run continues that state. (An earlier protocol settled a
    tighter lattice with extra damping and restarted from the positions alone, dropping the
    springs that hold the packing: that bed slumped 3.5 mm during the timed run, its median
    speed was 15x LIGGGHTS', and its list was rebuilt every ~24 steps.)
    """
    pos, vel = lattice(n, side)
    box = box_for(side)
    parts = dem.make_particles(jnp.asarray(pos), R, vel=jnp.asarray(vel))
    parts, _ = dem.sort_by_cell(parts, box, 2 * R * 1.1)
    params = scene_params(jnp.float64)
    cfg = dem.make_config(DT, box, parts.radius, params, rolling="cdt")
    walls = (dem.floor(0.0),)
    state = dem.init_state(parts, params, cfg, walls)
    t0 = time.perf_counter()
    res = dem.simulate(state, params, cfg, walls, steps, chunk=1000)
    st = res.state
    sp = np.linalg.norm(np.asarray(st.particles.vel), axis=1)
    q50, q99 = np.quantile(sp, [0.5, 0.99])
    print(f"settled {n} particles for {steps} steps in {time.perf_counter() - t0:.1f} s "
          f"(speed median {q50:.2g}, 99% {q99:.2g}, largest {sp.max():.2g} m/s; "
          f"{res.reallocations} reallocations)", flush=True)
    return st


def cast_state(state, dtype):
    return jax.tree_util.tree_map(
        lambda a: a.astype(dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a, state)


def time_forward(settled, dtype, rolling, cohesion, steps, relax_steps, devices=None):
    """Continue the settled state in ``dtype`` with the variant's laws: ``relax_steps`` untimed
    (the variant's own histories form; it also compiles), then ``steps`` timed."""
    gamma = 0.1 if cohesion == "jkr" else 0.0
    params = scene_params(dtype, gamma=gamma)
    st = cast_state(settled, dtype)
    cfg = dem.make_config(DT, box_for(), np.asarray(st.particles.radius, np.float64),
                          params, rolling=rolling, cohesion=cohesion, devices=devices)
    walls = (dem.floor(0.0, dtype=dtype),)
    state = dem.reconfigure(st, params, cfg, walls)
    if relax_steps:
        state = dem.simulate(state, params, cfg, walls, relax_steps, chunk=relax_steps).state
    for _attempt in range(4):
        run = dem.rollout_jit.lower(state, params, cfg, walls, n_steps=steps).compile()
        t0 = time.perf_counter()
        c0 = time.process_time()
        s, out = run(state, params, walls)
        jax.block_until_ready(s)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if not bool(s.pairs.overflow):
            break
        # as dem.simulate does: grow the list, redo the run (the timed run is the redone one)
        grown = tuple(max(c, int(int(w) * 1.25)) if c else 0
                      for c, w in zip(state.pairs.wall_capacity, s.pairs.wall_needed))
        pairs = dem.neighbors.allocate(
            state.particles.pos, state.particles.mobile, cfg.box, cfg.list_cutoff,
            old=state.pairs, capacity=int(int(s.pairs.needed) * 1.25),
            cell_capacity=max(state.pairs.cell_capacity, int(int(s.pairs.cell_needed) * 1.25) + 1),
            walls=walls, radius=state.particles.radius, t=float(state.step) * DT,
            wall_margin=cfg.wall_margin, wall_capacity=grown)
        state = state.replace(pairs=pairs)
        print(f"  (pair list grown to {pairs.capacity}, timing again)", flush=True)
    assert not bool(s.pairs.overflow), "pair list overflowed during the timed run"
    assert int(s.bad_step) == -1, "non-finite state during the timed run"
    rate = state.particles.n * steps / wall
    return dict(dtype=jnp.dtype(dtype).name, rolling=rolling, cohesion=cohesion, steps=steps,
                seconds=wall, cpu_seconds=cpu, particle_steps_per_s=rate, pairs=int(s.pairs.capacity),
                pairs_needed=int(s.pairs.needed), floor_list=list(s.pairs.wall_capacity),
                rebuilds=int(s.pairs.n_builds - state.pairs.n_builds), devices=cfg.devices,
                shards=dem.pair_shards(cfg, s.pairs))


def reverse_mode(n, steps, chunk, side):
    state = settle(n, 6000, side)
    params = scene_params(jnp.float64)
    cfg = dem.make_config(DT, box_for(side), np.asarray(state.particles.radius), params,
                          rolling="cdt")
    walls = (dem.floor(0.0),)

    def loss(prm, k, ck):
        s, out = dem.rollout(state, prm, cfg, walls, k, checkpoint_every=ck)
        return jnp.sum(s.particles.pos[:, 2]) + jnp.mean(out.wall_force[:, 0, 2])

    def sqrt_divisor(k):
        return min((d for d in range(1, k + 1) if k % d == 0), key=lambda d: abs(d - math.sqrt(k)))

    fwd = jax.jit(lambda prm: dem.rollout(state, prm, cfg, walls, steps)[0].particles.pos)
    jax.block_until_ready(fwd(params))
    t0 = time.perf_counter()
    jax.block_until_ready(fwd(params))
    t_fwd = time.perf_counter() - t0
    print(f"  forward {steps} steps: {t_fwd:.2f} s", flush=True)
    rows = [dict(steps=steps, mode="forward", seconds=t_fwd)]
    for k, ck in [(steps // 4, None), (steps // 2, None), (steps, None)] + [
            (k, sqrt_divisor(k)) for k in (steps // 4, steps // 2, steps)]:
        g = jax.jit(jax.grad(loss), static_argnums=(1, 2))
        comp = g.lower(params, k, ck).compile()
        mem = comp.memory_analysis()
        peak = None
        if mem is not None:
            peak = int(mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes)
        t0 = time.perf_counter()
        gr = comp(params)
        jax.block_until_ready(gr)
        wall = time.perf_counter() - t0
        rows.append(dict(steps=k, mode="reverse", checkpoint_every=ck, seconds=wall,
                         peak_bytes=peak,
                         grad_density=float(gr.density)))
        print(f"  reverse {k:5d} steps, checkpoint_every={ck}: {wall:7.2f} s, "
              f"peak {peak / 2**20 if peak else float('nan'):8.1f} MiB", flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--timed-steps", type=int, default=5000)
    ap.add_argument("--settle-steps", type=int, default=20000,
                    help="settling steps (LIGGGHTS' run settles for 20,000)")
    ap.add_argument("--relax-steps", type=int, default=1000,
                    help="untimed steps of each variant before its timed steps")
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--reverse-n", type=int, default=1000)
    ap.add_argument("--reverse-side", type=float, default=0.035)
    ap.add_argument("--reverse-steps", type=int, default=1000)
    ap.add_argument("--skip-reverse", action="store_true")
    ap.add_argument("--bed-cache", metavar="PATH",
                    help="reuse/save the settled state here (dem.save_state)")
    ap.add_argument("--variants", default="scene,scene1,norolling,jkr")
    ap.add_argument("--devices", type=int, default=None,
                    help="XLA host devices to share the force loop over (default: one per core)")
    args = ap.parse_args(argv)
    n_dev = jaxregolith.cpu_devices(args.devices)  # before JAX's first computation

    print(f"jax {jax.__version__}, {n_dev} devices {jax.devices()}, cpu count {os.cpu_count()}")
    cache = args.bed_cache
    if cache and os.path.exists(cache):
        settled = dem.load_state(cache)
        print(f"settled bed read from {cache}")
    else:
        settled = settle(args.n, args.settle_steps)
        if cache:
            dem.save_state(cache, settled)
    variants = {"scene": ("cdt", "none", None), "scene1": ("cdt", "none", 1),
                "norolling": ("none", "none", None), "jkr": ("cdt", "jkr", None)}
    rows = []
    print(f"{'dtype':<8} {'rolling':<8} {'cohesion':<9} {'devices':>7} {'particle-steps/s':>17} "
          f"{'s':>8} {'pairs':>7}")
    for dtype in (jnp.float32, jnp.float64):
        for v in args.variants.split(","):
            rolling, cohesion, devices = variants[v]
            r = time_forward(settled, dtype, rolling, cohesion, args.timed_steps,
                             args.relax_steps, devices)
            r["variant"] = v
            rows.append(r)
            print(f"{r['dtype']:<8} {rolling:<8} {cohesion:<9} {r['shards']:>7d} "
                  f"{r['particle_steps_per_s']:>17.3e} "
                  f"{r['seconds']:>8.2f} {r['pairs']:>7d}", flush=True)
    result = {"n_particles": args.n, "timed_steps": args.timed_steps,
              "settle_steps": args.settle_steps,
              "relax_steps": args.relax_steps, "devices": n_dev, "forward": rows}
    for r in rows:
        if r["variant"] == "scene":
            result[f"particle_steps_per_s_{'f32' if r['dtype'] == 'float32' else 'f64'}"] = \
                r["particle_steps_per_s"]
    if not args.skip_reverse:
        print(f"reverse mode, {args.reverse_n} particles:")
        result["reverse"] = reverse_mode(args.reverse_n, args.reverse_steps,
                                         int(round(math.sqrt(args.reverse_steps))),
                                         args.reverse_side)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return result


if __name__ == "__main__":
    main()
