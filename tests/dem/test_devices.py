"""The particle--particle force loop shared over two (forced host) CPU devices is the run over
one: trajectories, wall forces, contact counts, list growth and reverse-mode gradients; run in a
subprocess, since the device count is fixed when JAX starts."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

# one xdist worker runs this module whole (--dist loadgroup): its subprocess runs once
pytestmark = pytest.mark.xdist_group("two-devices")

SCRIPT = textwrap.dedent(r"""
    import json, sys
    from dataclasses import replace
    import jax
    jax.config.update("jax_num_cpu_devices", 2)
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from jaxregolith import dem
    import jaxregolith.dem.forces as I
    from jaxregolith.dem import neighbors
    from jaxregolith.dem.validate import RADIUS, _lattice, uniform_params

    default_min_slots = neighbors.SHARD_MIN_SLOTS
    neighbors.SHARD_MIN_SLOTS = 0  # this test's lists are small: share them all the same

    side = 0.0175
    box = dem.Box((0, 0, 0), (side, side, 0.03), (True, True, False))
    params = uniform_params(restitution=0.5, static_friction=0.5, rolling_friction=0.3,
                            surface_energy=0.05, gravity=(0.0, 0.0, -9.81))
    pos, rng = _lattice(5, 5, 4, side / 5, RADIUS + 2e-4, 1e-4, seed=5)
    vel = jnp.asarray(rng.normal(0, 0.05, pos.shape) + [0.0, 0.0, -0.3])
    omega = jnp.asarray(rng.normal(0, 5.0, pos.shape))
    parts = dem.make_particles(pos, RADIUS, vel=vel, omega=omega)
    walls = (dem.floor(0.0),)
    out = {"devices": len(jax.devices())}

    def cfg_for(devices, blocks=2):
        return dem.make_config(1.5e-5, box, np.asarray(parts.radius), params, rolling="cdt",
                               cohesion="jkr", skin=0.2 * RADIUS, pair_blocks=blocks,
                               devices=devices)

    def run(cfg, steps=300, **kw):
        st = dem.init_state(parts, params, cfg, walls, **kw)
        res = dem.simulate(st, params, cfg, walls, steps, chunk=steps)
        return st, res

    def pair_diff(pa, pb):
        # the springs pair by pair (the lists may differ in capacity and layout)
        def table(pl):
            i, j = np.asarray(pl.i), np.asarray(pl.j)
            ok = i < parts.n
            key = i[ok].astype(np.int64) * parts.n + j[ok]
            order = np.argsort(key)
            return key[order], np.asarray(pl.tangential)[:, ok][:, order]
        ka, ta = table(pa)
        kb, tb = table(pb)
        if not np.array_equal(ka, kb):
            return float("inf")
        return float(np.max(np.abs(ta - tb)))

    def diff(a, b):
        return {
            "pos": float(np.max(np.abs(a.state.particles.pos - b.state.particles.pos))),
            "vel": float(np.max(np.abs(a.state.particles.vel - b.state.particles.vel))),
            "tan": pair_diff(a.state.pairs, b.state.pairs),
            "floor": float(np.max(np.abs(a.outputs.wall_force - b.outputs.wall_force))),
            "floor_scale": float(np.max(np.abs(a.outputs.wall_force))),
            "contacts_equal": bool(np.array_equal(a.outputs.n_contacts, b.outputs.n_contacts)),
            "contacts_max": int(np.max(a.outputs.n_contacts)),
            # the rebuilds of the motion: a reallocation's own build is not one of them
            "builds": [int(a.state.pairs.n_builds) - a.reallocations,
                       int(b.state.pairs.n_builds) - b.reallocations],
        }

    c1, c2 = cfg_for(1), cfg_for(2)
    _, r1 = run(c1)
    # the two-device run: its list starts too small, overflows, is grown on both devices'
    # shares and the chunk redone, with the block-prefix switch inside each device's share on
    # (one run for all three: each compile of the rollout costs this test a quarter of a
    # minute; the redone chunk is the plain two-device run at the grown capacity)
    default_prefix = I.PREFIX_MIN_SLOTS
    I.PREFIX_MIN_SLOTS = 0
    st_small, r2s = run(c2, pair_capacity=40)
    st2 = r2s.state
    out["shards"] = [I.pair_shards(c1, st2.pairs), I.pair_shards(c2, st2.pairs)]
    out["one_block_shards"] = I.pair_shards(c2, replace(st2.pairs, blocks=1))
    neighbors.SHARD_MIN_SLOTS = default_min_slots
    out["small_list_shards"] = I.pair_shards(c2, st2.pairs)
    out["auto_blocks"] = [neighbors.auto_blocks(c, d) for c, d in
                          ((1000, 2), (20000, 1), (20000, 2), (34000, 2), (34000, 3))]
    neighbors.SHARD_MIN_SLOTS = 0
    # the next chunk runs the step the redone chunk compiled (the grown list is placed on the
    # shardings the step gives it, not on the one device its rebuild made it on): it compiles
    # only for a list that grows again
    from jaxregolith.dem.driver import rollout_jit
    compiled = rollout_jit._cache_size()
    more = dem.simulate(r2s.state, params, c2, walls, 300, chunk=300)
    out["compiles_after_growth"] = [rollout_jit._cache_size() - compiled, more.reallocations]
    I.PREFIX_MIN_SLOTS = default_prefix
    out["same"] = out["grown"] = diff(r1, r2s)
    out["grown_reallocations"] = r2s.reallocations
    out["grown_capacity"] = [st_small.pairs.capacity, r2s.state.pairs.capacity]

    # reverse mode through a rollout: d(loss)/d(restitution, friction, surface energy)
    # from the state after 300 steps: the spheres are on the floor and touch each other
    starts = {1: r1.state, 2: r2s.state}

    def loss(theta, cfg):
        e, mu, gam = theta
        p = replace(params, pp=replace(params.pp, restitution=e, static_friction=mu,
                                       surface_energy=gam))
        fin, o = dem.rollout(starts[cfg.devices], p, cfg, walls, n_steps=60)
        return jnp.sum(fin.particles.pos[:, 2]) + 1e-3 * jnp.sum(o.wall_force[:, 0, 2])

    theta = jnp.asarray([0.5, 0.5, 0.05])
    g1 = jax.jit(jax.grad(loss), static_argnums=1)(theta, c1)
    g2 = jax.jit(jax.grad(loss), static_argnums=1)(theta, c2)
    out["grad1"] = np.asarray(g1).tolist()
    out["grad2"] = np.asarray(g2).tolist()
    out["grad_contacts"] = int(np.min(r1.outputs.n_contacts[-1:]))
    print("RESULT" + json.dumps(out))
""")


@pytest.fixture(scope="module")
def result():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    # the session's compile options stay (conftest.py); a forced device count would not
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if not f.startswith("--xla_force_host_platform_device_count"))
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")][-1]
    return json.loads(line[len("RESULT"):])


def _assert_same(d):
    # two devices add the blocks' sums in the same order as one ((b0 + b1) here), so the runs
    # agree to the last bits; XLA may fuse the two programs' arithmetic differently (FMA), so
    # a few ulps are allowed, far below the 1e-4 m particle size and the Newtons on the floor
    assert d["pos"] < 1e-12, d
    assert d["vel"] < 1e-9, d
    assert d["tan"] < 1e-12, d
    assert d["floor"] < 1e-9 * max(1.0, d["floor_scale"]), d
    assert d["contacts_equal"] and d["contacts_max"] > 20, d
    assert d["builds"][0] == d["builds"][1] and d["builds"][0] >= 2, d


def test_two_devices_share_the_list_and_give_the_one_device_run(result):
    assert result["devices"] == 2
    assert result["shards"] == [1, 2]
    assert result["one_block_shards"] == 1
    # below SHARD_MIN_SLOTS a list is not shared; above it blocks round up to whole shares
    assert result["small_list_shards"] == 1
    assert result["auto_blocks"] == [1, 3, 4, 4, 6]
    _assert_same(result["same"])


def test_overflow_on_two_devices_is_grown_and_gives_the_same_run(result):
    """With the block-prefix switch on in each device's share (a list of one block is not
    shared at all: ``one_block_shards`` above, the one-device path)."""
    assert result["grown_reallocations"] >= 1
    small, grown = result["grown_capacity"]
    assert small == 40 and grown > 40 and grown % 2 == 0
    _assert_same(result["grown"])
    compiles, regrown = result["compiles_after_growth"]
    assert compiles == regrown


def test_gradients_through_two_devices_equal_one_device(result):
    g1, g2 = result["grad1"], result["grad2"]
    assert result["grad_contacts"] > 20
    assert all(abs(a) > 0 for a in g1), g1
    for a, b in zip(g1, g2):
        assert abs(a - b) <= 1e-9 * abs(a) + 1e-15, (g1, g2)


def test_cpu_devices_rejects_a_bad_count(monkeypatch):
    import jaxregolith

    monkeypatch.setenv("JAXREGOLITH_CPU_DEVICES", "abc")
    with pytest.raises(ValueError, match="JAXREGOLITH_CPU_DEVICES = 'abc'"):
        jaxregolith.cpu_devices()
    monkeypatch.setenv("JAXREGOLITH_CPU_DEVICES", "0")
    with pytest.raises(ValueError, match="JAXREGOLITH_CPU_DEVICES = '0' must be an integer >= 1"):
        jaxregolith.cpu_devices()
    monkeypatch.delenv("JAXREGOLITH_CPU_DEVICES")
    with pytest.raises(ValueError, match="n = 0 CPU devices"):
        jaxregolith.cpu_devices(0)
    # once JAX has started (the test session keeps one device) the count is fixed
    import jax

    assert jaxregolith.cpu_devices(2) == len(jax.devices("cpu"))
