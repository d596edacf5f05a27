"""Where a dig's step goes: one sample interval of the excavation timed in variants.

Steps the excavation (default: the CPU scale, entry 25 deg, 1524 kg/m^3, Earth, cohesion off
as in benchmarks/liggghts_dig.py) through its relaxation, approach and first ``--samples``
intervals (printing each interval's time and the wall lists' capacities, the engine's lists
by default, ``--wall-list-margin-d`` for the scene's: an interval whose list grew includes a
compile and a redone interval), then times the next interval twice each as run, and without
the scoop (a state with the floor alone, the same particles and pair list capacity). Prints ms
per step, particle-steps/s and the neighbour rebuilds; ``--json PATH`` writes them. The device
count is the process's (``JAXREGOLITH_CPU_DEVICES``; default one per core, as the command line).

    python benchmarks/dig_profile.py [--scale cpu] [--samples 8] [--cache DIR] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scale", default="cpu", choices=("cpu", "tiny"))
    ap.add_argument("--entry-angle", type=float, default=25.0, metavar="DEG")
    ap.add_argument("--bulk-density", type=float, default=1524.0, metavar="KG_M3")
    ap.add_argument("--surface-energy", type=float, default=0.0, metavar="J_M2",
                    help="particle surface energy (default 0: liggghts_dig.py's scene)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--samples", type=int, default=8, help="intervals before the timed one")
    ap.add_argument("--wall-list-margin-d", type=float, default=None, metavar="D",
                    help="the scene's per-stretch lists at this margin [mean diameters] "
                         "instead of the engine's lists")
    ap.add_argument("--cache", default=".bench_cache", help="folder of poured beds")
    ap.add_argument("--json", metavar="PATH")
    a = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxregolith._xla import cpu_devices

    devices = cpu_devices()
    import jax.numpy as jnp

    from jaxregolith.dem.driver import simulate
    from jaxregolith.dem.integrate import init_state
    from jaxregolith.scenes import excavation as ex
    from jaxregolith.scenes.bed_cache import prepare_bed
    from jaxregolith.scenes.dig import setup_rig
    from jaxregolith.scenes.scales import scale_materials

    mat = scale_materials(a.scale).with_contact(surface_energy_J_m2=a.surface_energy)
    scene = replace(ex.make_scene(a.entry_angle, a.bulk_density, "earth", a.scale,
                                  materials=mat, seed=a.seed),
                    wall_list_margin_d=a.wall_list_margin_d)
    bed = prepare_bed(scene, cache_dir=a.cache, progress=True)
    rig = setup_rig(scene, bed, jnp.float64)
    n, kept = rig.seg, rig.idx.size
    print(f"{kept} particles simulated ({int(rig.mobile.sum())} mobile), {n} steps an "
          f"interval, dt {rig.dt:.3g} s, {devices} device(s)")
    state = rig.entered()
    intervals = []
    def caps(state):
        if rig.lists.enabled:
            return tuple(rig.lists.capacity)
        return tuple(int(c) for c in state.pairs.wall_capacity)

    for k in range(a.samples):
        t = time.perf_counter()
        state = rig.interval(state, k).state
        intervals.append({"interval": k, "s": time.perf_counter() - t, "lists": caps(state),
                          "pair_slots": int(state.pairs.i.shape[-1])})
        print(f"interval {k}: {intervals[-1]['s']:.2f} s, lists (floor, scoop) "
              f"{intervals[-1]['lists']}, {intervals[-1]['pair_slots']} pair slots", flush=True)
    th0 = rig.theta(a.samples)
    walls = rig.lists.walls(rig.walls, state.particles.pos, th0,
                            th0 + scene.angular_speed * n * rig.dt)
    floor_only = walls[:1]
    bare = init_state(state.particles, rig.params, rig.cfg, floor_only,
                      pair_capacity=int(state.pairs.capacity),
                      cell_capacity=int(state.pairs.cell_capacity))
    bare = replace(bare, step=state.step)
    rows = []
    for name, st, w in (("as run", state, walls), ("without the scoop", bare, floor_only)):
        best = float("inf")
        for _ in range(2):
            t = time.perf_counter()
            res = simulate(st, rig.params, rig.cfg, w, n_steps=n, chunk=n)
            jax.block_until_ready(res.state.particles.pos)
            best = min(best, time.perf_counter() - t)
        builds = int(res.state.pairs.n_builds) - int(st.pairs.n_builds)
        rows.append({"variant": name, "ms_per_step": 1e3 * best / n,
                     "particle_steps_per_s": kept * n / best, "rebuilds": builds,
                     "pair_slots": int(res.state.pairs.i.shape[-1]),
                     "wall_lists": [int(c) for c in res.state.pairs.wall_capacity]})
        r = rows[-1]
        print(f"{name:>18}: {r['ms_per_step']:.3f} ms/step, {r['particle_steps_per_s']:.3g} "
              f"particle-steps/s, {builds} rebuilds, {r['pair_slots']} pair slots")
    if a.json:
        Path(a.json).write_text(json.dumps({"devices": devices, "particles": kept,
                                            "wall_list_margin_d": a.wall_list_margin_d,
                                            "steps_per_interval": n, "intervals": intervals,
                                            "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
