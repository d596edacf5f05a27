"""Roofline of the DEM step: flops, bytes and nanoseconds per pair and per particle per step.

What bounds a step on this CPU (docs/roofline.md reads the results):

1. machine: clock and SIMD flags (/proc/cpuinfo) -> peak flops; numpy copy bandwidth;
2. counts: XLA's cost analysis (``jit(f).lower(...).compile().cost_analysis()``: flops,
   transcendentals, bytes accessed) of a pair block (gathers, Hertz-Mindlin, tangential
   history, rolling friction, JKR where on, scatter), the law alone, the forces, a rebuild
   and a step, per pair slot and per particle, float32 and float64;
3. timings (min of ``--repeats``) on dem_throughput.py's settled bed (10,000 spheres, one XLA
   device): a rollout, then the parts alone and a 64-sphere step (the fixed per-step cost);
4. a dig step: the ``tiny`` excavation mid-sweep (its bed is in data/beds), float64.

Pin it to one core; the numbers are one core's (another process there slows them)::

    JAXREGOLITH_CPU_DEVICES=1 PYTHONPATH=src taskset -c 1 python benchmarks/roofline.py \\
        --bed-cache /tmp/bed10k.pkl --json benchmarks/results/roofline.json

Making the settled bed takes minutes (20,000 steps); ``--bed-cache`` keeps it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np

import jaxregolith
from jaxregolith import dem
from jaxregolith.dem import forces as dforces
from jaxregolith.dem import integrate, neighbors
from jaxregolith.dem.contact import ContactGeometry, contact_law, cross
from jaxregolith.dem.materials import pair_material

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dem_throughput as bench

#: Variants of the settled bed's laws: (rolling, cohesion). "scene" is the benchmark's.
VARIANTS = {"scene": ("cdt", "none"), "norolling": ("none", "none"), "jkr": ("cdt", "jkr")}

#: Hand count of a pair slot (forces._block_forces + contact.contact_law, Hertz-Mindlin + CDT;
#: docs/roofline.md): ops by kind, and the least bytes a slot moves (i, j; both springs in and
#: out; 11 values and a flag gathered per end; 6 sums per end read and written).
HAND = {"arith": 183, "div": 10, "sqrt": 6, "cmp_select": 46,
        "bytes_f32": 8 + 2 * 2 * 3 * 4 + 2 * (11 * 4 + 1) + 2 * 2 * 6 * 4,
        "bytes_f64": 8 + 2 * 2 * 3 * 8 + 2 * (11 * 8 + 1) + 2 * 2 * 6 * 8}
HAND_JKR_EXTRA = {"arith": 40, "div": 5, "sqrt": 4, "exp_log": 4, "cmp_select": 14}


def machine() -> dict:
    """CPU model, clock, SIMD flags and the peak flops of one core they imply."""
    cpu = {}
    if os.path.exists("/proc/cpuinfo"):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, val = line.partition(":")
            cpu.setdefault(key.strip(), val.strip())
    info = {"model": cpu.get("model name", platform.machine()),
            "mhz": float(cpu.get("cpu MHz", 0.0))}
    flags = set(cpu.get("flags", "").split())
    width = 512 if "avx512f" in flags else 256 if "avx2" in flags else 128
    fma = 2 if "fma" in flags or "avx512f" in flags else 1  # an FMA counts two flops
    # two vector FMA (or mul/add) pipes per core, as Zen 2/3/4 and Skylake-SP Gold/Platinum
    per_cycle = {"float32": 2 * fma * width // 32, "float64": 2 * fma * width // 64}
    ghz = info["mhz"] / 1e3
    info.update(simd_bits=width, fma=fma == 2, avx512="avx512f" in flags, cores=os.cpu_count(),
                affinity=sorted(os.sched_getaffinity(0)), peak_flops_per_cycle=per_cycle,
                peak_gflops={k: v * ghz for k, v in per_cycle.items()})
    return info


def stream(sizes_mib=(256.0, 8.0, 1.0), repeats=20) -> dict:
    """numpy copy bandwidth [GB/s] (2 x size bytes, best single copy) at DRAM (256 MiB) and L3
    (1 MiB) sizes; copies under ~0.5 MiB ran at ~4 GB/s here (numpy's), so no L2 size."""
    out = {}
    for mib in sizes_mib:
        a = np.random.default_rng(0).random(int(mib * 2**20 / 4), dtype=np.float32)
        b = np.empty_like(a)
        np.copyto(b, a)
        best = math.inf
        for _ in range(max(repeats, int(64 / mib))):
            t0 = time.perf_counter()
            np.copyto(b, a)
            best = min(best, time.perf_counter() - t0)
        out[f"{mib:g}MiB"] = 2 * a.nbytes / best / 1e9
    return out


def jit(f, **kw):
    return jax.jit(f, compiler_options=dem.compiler_options(), **kw)


def cost(compiled) -> dict:
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    return {"flops": float(ca.get("flops", 0.0)), "bytes": float(ca.get("bytes accessed", 0.0)),
            "transcendentals": float(ca.get("transcendentals", 0.0))}


def per(c: dict, n: float) -> dict:
    return {k: v / n for k, v in c.items()}


def minus(a: dict, *bs) -> dict:
    return {k: a[k] - sum(b[k] for b in bs) for k in a}


def best_time(fn, repeats: int, inner: int = 1) -> float:
    """Smallest wall time of ``fn()`` [s] (``inner`` calls per repeat, averaged)."""
    jax.block_until_ready(fn())
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready([fn() for _ in range(inner)][-1])
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def thunks(compiled) -> int:
    """Kernels of the compiled program: the fusions, gathers, scatters, sorts and custom calls
    of its unfused computations (entry, loop bodies, branches; not inside fusions)."""
    ops = ("fusion(", "scatter(", "sort(", "gather(", "custom-call(")
    count, fused = 0, False
    for line in compiled.as_text().splitlines():
        if line.endswith("{") and " = " not in line:  # a computation's header
            fused = line.lstrip("%").startswith("fused") or "fused_computation" in line
        elif " = " in line and not fused and any(o in line for o in ops):
            count += 1
    return count


def computed_slots(pairs, n: int) -> int:
    """Pair slots the force loop computes: the prefix lax.switch's shortest fraction that holds
    each block's real pairs (forces.PREFIX_FRACTIONS), or the whole list."""
    cap, nb = pairs.capacity, pairs.blocks
    per_block = -(-int(np.sum(np.asarray(pairs.i) < n)) // nb)
    fits = [min(cap // nb, math.ceil(f * (cap // nb))) for f in dforces.PREFIX_FRACTIONS]
    fits = [ln for ln in fits if per_block <= ln] if cap >= dforces.PREFIX_MIN_SLOTS else []
    return min(fits) * nb if fits else cap


def compiled_parts(state, params, cfg, walls, t, dt, only=None):
    """The step and its parts (``only`` these), compiled for ``state``: {name: (compiled,
    its arguments)}."""
    p, pairs = state.particles, state.pairs
    n = p.n
    derived = dforces.derived_quantities(p, params)
    mat = pair_material(params.particle, params.particle, params.pp)
    pts = (p.pos.T, p.vel.T, p.omega.T, p.radius, derived[0], p.mobile, mat)
    geom = _geometry(p, pairs, derived, cfg)
    fns = {
        # one block holding the whole list: the pair loop's work per slot
        "block": (lambda i, j, xi, mr, pts: dforces._block_forces(
            cfg.box, cfg.features, n, i, j, xi, mr, pts, dt),
            (pairs.i, pairs.j, pairs.tangential, pairs.rolling, pts)),
        "law": (lambda g, xi, mr: contact_law(g, mat, xi, mr, dt, cfg.features),
                (geom, pairs.tangential, pairs.rolling)),
        "pairs": (lambda s: dforces.pair_forces(s.particles, s.pairs, params, cfg, derived, dt),
                  (state,)),
        "forces": (lambda s, w: dforces.compute_forces(
            s.particles, s.pairs, s.wall_tangential, s.wall_rolling, params, cfg, w, t,
            derived, dt, wall_slots=s.wall_slots), (state, walls)),
        "rebuild": (lambda s, w: neighbors.rebuild(
            s.pairs, s.particles.pos, s.particles.mobile, cfg.box, cfg.list_cutoff, walls=w,
            radius=s.particles.radius, t=t, wall_margin=cfg.wall_margin), (state, walls)),
        "step": (lambda s, w: integrate.step(s, params, cfg, w, derived), (state, walls)),
    }
    return {k: (jit(f).lower(*a).compile(), a) for k, (f, a) in fns.items()
            if only is None or k in only}


def count(parts, n: int, cap: int) -> dict:
    """Cost analysis of the parts, per pair slot and per particle."""
    k = {name: cost(c) for name, (c, _) in parts.items()}
    out = {"cost_per_pair_slot": per(k["block"], cap), "law_per_pair_slot": per(k["law"], cap)}
    if "step" not in k:
        return out
    return {**out, "cost_pairs": k["pairs"],
            "cost_walls_gravity_per_particle": per(minus(k["forces"], k["pairs"]), n),
            "cost_rebuild_per_particle": per(k["rebuild"], n),
            # the step's cond holds the rebuild: XLA's analysis counts its costlier branch
            "cost_integration_per_particle": per(minus(k["step"], k["forces"], k["rebuild"]), n),
            "cost_step_no_rebuild": minus(k["step"], k["rebuild"]),
            "step_kernels": thunks(parts["step"][0])}


def part_times(parts, t_step, reps) -> dict:
    """Best time [ns] of each part called alone (several calls per repeat)."""
    inner = max(1, int(0.3 / max(t_step, 1e-6)))
    return {k: best_time(lambda c=c, a=a: c(*a), reps, inner) * 1e9
            for k, (c, a) in parts.items() if k != "block" and k != "step"}


def bed_case(settled, dtype, args) -> list:
    """The settled bed in ``dtype``: the scene's laws counted and timed, the other variants'
    pair block and law counted on the same list. One row per variant."""
    def setup(variant):
        rolling, cohesion = VARIANTS[variant]
        params = bench.scene_params(dtype, gamma=0.1 if cohesion == "jkr" else 0.0)
        cfg = dem.make_config(bench.DT, bench.box_for(), np.asarray(
            settled.particles.radius, np.float64), params, rolling=rolling, cohesion=cohesion,
            devices=1)
        return params, cfg, {"dtype": jnp.dtype(dtype).name, "variant": variant,
                             "rolling": rolling, "cohesion": cohesion}

    params, cfg, row = setup("scene")
    walls = (dem.floor(0.0, dtype=dtype),)
    state = dem.reconfigure(bench.cast_state(settled, dtype), params, cfg, walls)
    reps, steps = args.repeats, args.timed_steps
    if args.relax_steps:
        state = dem.simulate(state, params, cfg, walls, args.relax_steps,
                             chunk=args.relax_steps).state
    best, s, out, state = timed_rollout(state, params, cfg, walls, steps, reps)
    pairs, n = state.pairs, state.particles.n
    t0 = jnp.asarray(0.0, dtype)
    parts = compiled_parts(state, params, cfg, walls, t0, bench.DT)
    rebuilds = int(s.pairs.n_builds - pairs.n_builds)
    slots = computed_slots(pairs, n)
    contacts = max(float(np.mean(np.asarray(out.n_contacts))), 1.0)
    t_step = best / steps
    ns = part_times(parts, t_step, reps)
    ns["gathers"], ns["scatter"] = _gather_scatter_times(state, slots, reps, t_step)
    t_small, n_small = _small_step(settled, dtype, params, cfg, walls, steps, reps)
    ns[f"step_{n_small}_spheres"] = t_small * 1e9
    ns["trivial_jit_call"] = best_time(lambda: _TRIVIAL(jnp.float32(1.0)), reps, 200) * 1e9
    ns["walls_gravity"] = ns["forces"] - ns["pairs"]
    ns["rebuild_amortised"] = ns["rebuild"] * rebuilds / steps
    ns["integration_rest"] = t_step * 1e9 - ns["forces"] - ns["rebuild_amortised"]
    row.update(
        particles=n, pair_capacity=pairs.capacity, pair_blocks=pairs.blocks,
        pairs_listed=int(np.sum(np.asarray(pairs.i) < n)), floor_list=list(pairs.wall_capacity),
        **count(parts, n, pairs.capacity), timed_steps=steps, repeats=reps, rollout_s=best,
        rebuilds=rebuilds, steps_per_rebuild=steps / max(rebuilds, 1), pair_slots_computed=slots,
        active_contacts=contacts, particle_steps_per_s=n / t_step, ns_per_step=t_step * 1e9,
        ns_per_particle_step=t_step * 1e9 / n, ns_per_pair_slot_step=t_step * 1e9 / slots,
        ns_per_contact_step=t_step * 1e9 / contacts, parts_ns=ns,
        ns_per_pair_slot={"pair_loop": ns["pairs"] / slots, "gathers": ns["gathers"] / slots,
                          "scatter": ns["scatter"] / slots, "law": ns["law"] / pairs.capacity},
        ns_per_particle={"rebuild_amortised": ns["rebuild_amortised"] / n,
                         "rebuild_per_build": ns["rebuild"] / n,
                         "integration_rest": ns["integration_rest"] / n})
    rows = [row]
    for v in [v for v in args.variants.split(",") if v and v != "scene"]:
        params_v, cfg_v, row_v = setup(v)
        parts_v = compiled_parts(state, params_v, cfg_v, walls, t0, bench.DT, ("block", "law"))
        rows.append({**row_v, "particles": n, "pair_capacity": pairs.capacity,
                     **count(parts_v, n, pairs.capacity)})
    return rows


def timed_rollout(state, params, cfg, walls, steps, reps):
    """Best wall time of a compiled ``steps``-step rollout (the same start each repeat), its
    result and its start (after a list overflow, dem.simulate grows the list and the timing
    is redone from where it got to)."""
    for _attempt in range(4):
        run = dem.rollout_jit.lower(state, params, cfg, walls, n_steps=steps).compile()
        best = math.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            s, out = jax.block_until_ready(run(state, params, walls))
            best = min(best, time.perf_counter() - t0)
        if not bool(s.pairs.overflow):
            break
        state = dem.simulate(state, params, cfg, walls, steps, chunk=steps).state
    assert not bool(s.pairs.overflow), "the pair list overflowed during the timed run"
    assert int(s.bad_step) == -1, "non-finite state during the timed run"
    return best, s, out, state


_TRIVIAL = jax.jit(lambda x: x + 1.0)


def _geometry(p, pairs, derived, cfg):
    """The pair law's inputs for every slot, computed once (to time the law alone)."""
    i_s, j_s = [jnp.where(k < p.n, k, 0) for k in (pairs.i, pairs.j)]
    pos_t, vel_t, om_t = p.pos.T, p.vel.T, p.omega.T
    dx = cfg.box.displacement(pos_t[:, i_s], pos_t[:, j_s], axis=0)
    dist = jnp.sqrt(jnp.sum(dx * dx, axis=0))
    nrm = dx / jnp.where(dist > 0, dist, 1.0)
    ri, rj, mi, mj = p.radius[i_s], p.radius[j_s], derived[0][i_s], derived[0][j_s]
    delta = ri + rj - dist
    wi, wj = om_t[:, i_s], om_t[:, j_s]
    v_rel = vel_t[:, i_s] - vel_t[:, j_s] + cross((ri - delta / 2) * wi + (rj - delta / 2) * wj,
                                                  nrm)
    r_star = ri * rj / (ri + rj)
    return jax.block_until_ready(ContactGeometry(
        nrm, delta, pairs.i < p.n, v_rel, wi - wj, r_star, mi * mj / (mi + mj), r_star))


def _gather_scatter_times(state, slots, reps, t_step):
    """The pair loop's gathers alone (24 particle values a slot, summed so that nothing large
    is written) and its scatter alone (forces._pair_sum of two [3, slots] arrays) [ns]."""
    p, pairs = state.particles, state.pairs
    n = p.n
    i, j = pairs.i[:slots], pairs.j[:slots]
    inner = max(1, int(0.3 / max(t_step, 1e-6)))

    @jit
    def gathers(x, v, w, r, mob, i, j):
        a, b = jnp.where(i < n, i, 0), jnp.where(j < n, j, 0)
        acc = x[:, a] - x[:, b] + v[:, a] - v[:, b] + w[:, a] + w[:, b]
        return (jnp.sum(acc, axis=0) + r[a] * r[b] + r[a] / r[b]
                + jnp.where(mob[a] & mob[b], 1.0, 0.0))

    g_args = (p.pos.T, p.vel.T, p.omega.T, p.radius, p.mobile, i, j)
    t_g = best_time(lambda: gathers(*g_args), reps, inner)
    f, tau = jnp.asarray(np.random.default_rng(1).standard_normal((2, 3, slots)), p.pos.dtype)
    scatter = jit(lambda f, ti, tj, i, j: dforces._pair_sum(f, ti, tj, i, j, n))
    t_s = best_time(lambda: scatter(f, tau, -tau, i, j), reps, inner)
    return t_g * 1e9, t_s * 1e9


def _small_step(settled, dtype, params, cfg, walls, steps, reps, m=64):
    """Per-step time of a rollout of the ``m`` lowest spheres of the bed (its arithmetic is
    ~1% of the bed's): the fixed cost of a step, whatever its size."""
    sp = settled.particles
    keep = np.argsort(np.asarray(sp.pos[:, 2]))[:m]
    parts = dem.make_particles(*[jnp.asarray(np.asarray(a)[keep], dtype)
                                 for a in (sp.pos, sp.radius)],
                               vel=jnp.asarray(np.asarray(sp.vel)[keep], dtype))
    cfg_s = dem.make_config(bench.DT, bench.box_for(), np.asarray(parts.radius, np.float64),
                            params, rolling=cfg.features.rolling,
                            cohesion=cfg.features.cohesion, devices=1)
    state = dem.init_state(parts, params, cfg_s, walls)
    run = dem.rollout_jit.lower(state, params, cfg_s, walls, n_steps=steps).compile()
    return best_time(lambda: run(state, params, walls)[0], reps) / steps, m


def dig_case(args) -> dict:
    """The dig, float64 (as the sweep runs): mid-sweep, one sample interval timed."""
    from jaxregolith.scenes import excavation as ex
    from jaxregolith.scenes.bed_cache import prepare_bed
    from jaxregolith.scenes.dig import setup_rig

    dtype = jnp.float64
    scene = ex.make_scene(args.dig_angle, 1524.0, "earth", args.dig_scale)
    bed = prepare_bed(scene, cache_dir=args.dig_cache)
    rig = setup_rig(scene, bed, dtype)
    mid, seg = rig.n_samples // 2, rig.seg
    t0 = time.perf_counter()
    state = rig.lists.simulate(rig.initial_state(), rig.params, rig.cfg, rig.walls,
                               rig.n_relax + rig.n_approach + mid * seg, rig.theta_park,
                               rig.theta(mid)).state
    t_pre = time.perf_counter() - t0
    walls = rig.lists.walls(rig.walls, state.particles.pos, rig.theta(mid), rig.theta(mid + 1))
    best, s, out, state = timed_rollout(state, rig.params, rig.cfg, walls, seg, args.repeats)
    assert float(np.min(np.asarray(out.untested_room))) >= 0.0, "wall lists too short: rerun"
    pairs, n = state.pairs, state.particles.n
    parts = compiled_parts(state, rig.params, rig.cfg, walls, jnp.asarray(0.0, dtype), rig.dt,
                           ("block", "law", "pairs", "forces", "rebuild", "step"))
    t_step = best / seg
    ns = part_times(parts, t_step, args.repeats)
    rebuilds = int(s.pairs.n_builds - pairs.n_builds)
    slots = computed_slots(pairs, n)
    ns["walls_gravity"] = ns["forces"] - ns["pairs"]
    ns["rebuild_amortised"] = ns["rebuild"] * rebuilds / seg
    ns["integration_rest"] = t_step * 1e9 - ns["forces"] - ns["rebuild_amortised"]
    tool = walls[1].candidates
    margin = scene.cull_margin
    return {
        "scale": args.dig_scale, "entry_angle_deg": args.dig_angle, "dtype": "float64",
        "cull_margin_d": None if margin is None else margin / (2 * scene.bed.radius_mean),
        "bed_particles": bed.n, "particles": n,
        "mobile": int(np.sum(np.asarray(state.particles.mobile))), "to_mid_sweep_s": t_pre,
        "timed_steps": seg, "repeats": args.repeats, "rollout_s": best, "rebuilds": rebuilds,
        "steps_per_rebuild": seg / max(rebuilds, 1), "pair_capacity": pairs.capacity,
        "pair_blocks": pairs.blocks, "pair_slots_computed": slots,
        "active_contacts": float(np.mean(np.asarray(out.n_contacts))),
        "tool_list": None if tool is None else int(np.sum(np.asarray(tool) < n)),
        "particle_steps_per_s": n / t_step,
        "ns_per_step": t_step * 1e9, "ns_per_particle_step": t_step * 1e9 / n,
        "ns_per_pair_slot_step": t_step * 1e9 / slots, "parts_ns": ns,
        **count(parts, n, pairs.capacity)}


def roofline(row: dict, peak_gflops: float, bw: dict) -> dict:
    """A timed row's attained rates and roofline floors (its step, the rebuild amortised
    taken off, against its cost analysis)."""
    c, t = row["cost_step_no_rebuild"], (row["ns_per_step"]
                                          - row["parts_ns"]["rebuild_amortised"]) * 1e-9
    return {"flops": c["flops"], "bytes": c["bytes"],
            "intensity_flop_per_byte": c["flops"] / max(c["bytes"], 1.0),
            "attained_gflops": c["flops"] / t / 1e9, "attained_gbytes_s": c["bytes"] / t / 1e9,
            "floor_compute_ns": c["flops"] / peak_gflops, "measured_ns": t * 1e9,
            **{f"floor_stream_{k}_ns": c["bytes"] / v for k, v in bw.items()}}


def print_table(result: dict) -> None:
    m = result["machine"]
    print(f"\n{m['model']}, {m['mhz']:.0f} MHz, {m['simd_bits']}-bit SIMD, peak "
          f"{m['peak_gflops']['float32']:.1f} / {m['peak_gflops']['float64']:.1f} GFLOP/s "
          "(f32 / f64, one core); copy bandwidth " + ", ".join(
              f"{k} {v:.1f} GB/s" for k, v in result["stream_gb_s"].items()))
    print(f"\n{'case':<22} {'flop/slot':>9} {'tr/slot':>7} {'B/slot':>7} {'ns/slot':>8} "
          f"{'ns/ptcl':>8} {'Mp-st/s':>8} {'flop/B':>6} {'GF/s':>6} {'GB/s':>6}")
    rows = result.get("bed", []) + ([result["dig"]] if result.get("dig") else [])
    for r in rows:
        c = r["cost_per_pair_slot"]
        line = (f"{r.get('variant', 'dig ' + r.get('scale', '')) + ' ' + r['dtype']:<22} "
                f"{c['flops']:>9.0f} {c['transcendentals']:>7.1f} {c['bytes']:>7.0f}")
        if "parts_ns" in r:
            rf = r["roofline"]
            line += (f" {r['ns_per_pair_slot_step']:>8.1f} {r['ns_per_particle_step']:>8.1f} "
                     f"{r['particle_steps_per_s'] / 1e6:>8.2f} "
                     f"{rf['intensity_flop_per_byte']:>6.2f} {rf['attained_gflops']:>6.2f} "
                     f"{rf['attained_gbytes_s']:>6.1f}")
        print(line)
    print("\nwhere a step's time goes [us] (parts timed alone):")
    for r in [r for r in rows if "parts_ns" in r]:
        print(f"  {r.get('variant', 'dig')} {r['dtype']}: step {r['ns_per_step'] / 1e3:.1f}; "
              + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in r["parts_ns"].items()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=(
        "Roofline of the DEM step: flops and bytes per pair and per particle (XLA's cost "
        "analysis) and ns per pair and per particle (timed on the settled bed and a small "
        "dig) against the machine's peak flops and copy bandwidth. Pin it to one core "
        "(taskset -c 1, JAXREGOLITH_CPU_DEVICES=1); docs/roofline.md reads the results."))
    ap.add_argument("--json", metavar="PATH", help="write every number here as JSON")
    ap.add_argument("--n", type=int, default=10_000, help="spheres in the settled bed")
    ap.add_argument("--settle-steps", type=int, default=20_000,
                    help="steps that make the settled bed (dem_throughput.py's protocol)")
    ap.add_argument("--bed-cache", metavar="PATH",
                    help="reuse/save the settled bed here (dem.save_state; saves minutes)")
    ap.add_argument("--relax-steps", type=int, default=500, help="untimed steps before timing")
    ap.add_argument("--timed-steps", type=int, default=1000, help="steps of each timed rollout")
    ap.add_argument("--repeats", type=int, default=3, help="timings are the min of this many")
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--variants", default="scene,norolling,jkr",
                    help="laws counted (only 'scene', the benchmark's, is timed)")
    ap.add_argument("--parts", default="bed,dig",
                    help="bed, dig, or none (print the --json file's table); a part not run "
                         "keeps its results from an existing --json file")
    ap.add_argument("--dig-scale", default="tiny", choices=("tiny", "cpu"))
    ap.add_argument("--dig-angle", type=float, default=10.0, help="entry angle [deg]")
    ap.add_argument("--dig-cache", default="data/beds", help="folder of cached excavation beds")
    args = ap.parse_args(argv)
    n_dev = jaxregolith.cpu_devices(1)
    parts = set(args.parts.split(",")) - {"none"}
    old = json.loads(Path(args.json).read_text()) if args.json and os.path.exists(args.json) \
        else {}
    result = {"jax": jax.__version__, "devices": n_dev, "machine": machine(),
              "command": " ".join(sys.argv), "loadavg_start": os.getloadavg(),
              "note": f"one core (taskset), possibly shared; min of {args.repeats} repeats",
              "hand_count_per_pair_slot": {"hertz_mindlin_cdt": HAND, "jkr_extra": HAND_JKR_EXTRA},
              **{k: old[k] for k in ("bed", "dig", "stream_gb_s") if k in old}}
    peak = result["machine"]["peak_gflops"]

    def save():
        result["loadavg_end"] = os.getloadavg()
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=2))

    if parts:
        result["stream_gb_s"] = stream()
    if "bed" in parts:
        if args.bed_cache and os.path.exists(args.bed_cache):
            settled = dem.load_state(args.bed_cache)
        else:
            settled = bench.settle(args.n, args.settle_steps)
            if args.bed_cache:
                dem.save_state(args.bed_cache, settled)
        result["bed"] = []
        for name in args.dtypes.split(","):
            t0 = time.perf_counter()
            rows = bed_case(settled, jnp.dtype(name), args)
            rows[0]["case_s"] = time.perf_counter() - t0
            rows[0]["roofline"] = roofline(rows[0], peak[name], result["stream_gb_s"])
            result["bed"] += rows
            save()
            print(f"bed {name}: done in {rows[0]['case_s']:.0f} s", flush=True)
    if "dig" in parts:
        t0 = time.perf_counter()
        d = result["dig"] = dig_case(args)
        d["case_s"] = time.perf_counter() - t0
        d["roofline"] = roofline(d, peak["float64"], result["stream_gb_s"])
        save()
        print(f"dig: done in {d['case_s']:.0f} s", flush=True)
    save()
    print_table(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
