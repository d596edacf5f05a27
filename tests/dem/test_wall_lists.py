"""Engine-made wall lists: a plane tests only the particles within reach, and a run with them
is the run that tests every particle (static and moving planes, JKR range, overflow)."""

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import dem
from jaxregolith.dem import neighbors
from jaxregolith.dem.validate import RADIUS, _lattice, uniform_params

SIDE = 0.0105
BOX = dem.Box((0, 0, 0), (SIDE, SIDE, 0.03), (True, True, False))
STEPS = 400
CAP = dict(pair_capacity=400, cell_capacity=12)


def _scene(walls, surface_energy=0.0, cohesion="none", vz=-0.3, friction=0.5):
    params = uniform_params(restitution=0.5, static_friction=friction, rolling_friction=0.3,
                            surface_energy=surface_energy, gravity=(0.0, 0.0, -9.81))
    pos, rng = _lattice(3, 3, 3, SIDE / 3, RADIUS + 2e-4, 2e-4, seed=3)
    vel = jnp.asarray(rng.normal(0, 0.05, pos.shape) + [0.0, 0.0, vz])
    omega = jnp.asarray(rng.normal(0, 5.0, pos.shape))
    parts = dem.make_particles(pos, RADIUS, vel=vel, omega=omega)
    cfg = dem.make_config(1.5e-5, BOX, np.asarray(parts.radius), params, rolling="cdt",
                          cohesion=cohesion, skin=0.2 * RADIUS, pair_blocks=1)
    return parts, params, cfg, walls


def _run(parts, params, cfg, walls, lists, **kw):
    cfg = replace(cfg, wall_lists=lists)
    state = dem.init_state(parts, params, cfg, walls, **CAP, **kw)
    return state, dem.simulate(state, params, cfg, walls, STEPS, chunk=STEPS)


def _same(a, b):
    np.testing.assert_allclose(a.state.particles.pos, b.state.particles.pos, rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.state.particles.vel, b.state.particles.vel, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.outputs.wall_force, b.outputs.wall_force, rtol=1e-10,
                               atol=1e-13)
    np.testing.assert_allclose(a.outputs.wall_torque, b.outputs.wall_torque, rtol=1e-10,
                               atol=1e-15)


def test_floor_list_holds_the_near_layer_and_reproduces_the_full_run():
    parts, params, cfg, walls = _scene((dem.floor(0.0),))
    st_l, listed = _run(parts, params, cfg, walls, True)
    st_f, full = _run(parts, params, cfg, walls, False)
    assert not any(st_f.pairs.wall_capacity)  # every particle tested
    (cap,) = st_l.pairs.wall_capacity
    idx = np.asarray(st_l.pairs.wall_idx[0])
    # at the start only bottom-layer spheres (gaps 0.2 +- 0.2 mm; margin = skin = 0.3 mm) are
    # listed (the lattice runs z fastest: the bottom layer is 0, 3, 6, ...)
    gap = np.asarray(parts.pos[:, 2] - parts.radius)
    expected = np.nonzero(gap < cfg.wall_margin)[0]
    assert 5 <= expected.size <= 9 and np.all(expected % 3 == 0)
    np.testing.assert_array_equal(idx[idx < parts.n], expected)
    assert np.all(idx[expected.size:] == parts.n) and cap >= 32
    # the bottom layer lands on the floor; the list is rebuilt with the pairs; same run
    assert float(np.max(np.abs(full.outputs.wall_force[:, 0, 2]))) > 0
    assert int(listed.state.pairs.n_builds - st_l.pairs.n_builds) >= 2
    assert int(listed.state.pairs.wall_needed[0]) >= expected.size
    _same(listed, full)
    assert np.all(np.isinf(listed.outputs.untested_room))


def test_too_small_wall_list_is_grown_and_gives_the_same_trajectory():
    parts, params, cfg, walls = _scene((dem.floor(0.0),))
    _, full = _run(parts, params, cfg, walls, False)
    # a pair list that holds the run's pairs exactly, without the room x 1.25 a grown one gets
    pair_need = int(full.state.pairs.needed)
    exact = dict(CAP, pair_capacity=pair_need)
    st = dem.init_state(parts, params, cfg, walls, **exact, wall_capacity=(2,))
    small = dem.simulate(st, params, cfg, walls, STEPS, chunk=STEPS)
    assert st.pairs.wall_capacity == (2,) and bool(st.pairs.overflow)
    assert small.reallocations >= 1
    (cap,) = small.state.pairs.wall_capacity
    assert cap >= int(small.state.pairs.wall_needed[0]) > 2
    # only the list that overflowed grew: the pair and cell lists kept their lengths, and
    # the wall list took the doubling ladder's rung holding its need x 1.25
    assert small.state.pairs.capacity == st.pairs.capacity == pair_need
    assert small.state.pairs.cell_capacity == st.pairs.cell_capacity
    need = int(small.state.pairs.wall_needed[0])
    assert cap == 32 * 2 ** max(0, int(np.ceil(np.log2(1.25 * max(need, 32) / 32) - 1e-9)))
    _same(small, full)


def test_moving_lid_forces_rebuilds_and_reproduces_the_full_run():
    # a lid 0.5 mm above the top spheres coming down at 0.3 m/s: it reaches them after ~110
    # steps and pushes 1.2 mm into the top layer by the end
    top = 2 * (SIDE / 3) + RADIUS + 2e-4 + RADIUS
    lid = dem.Plane(point=jnp.asarray([0.0, 0.0, top + 5e-4]), normal=jnp.asarray([0.0, 0.0, -1.0]),
                    velocity=jnp.asarray([0.0, 0.0, -0.3]), torque_center=jnp.zeros(3),
                    material="floor")
    parts, params, cfg, walls = _scene((dem.floor(0.0), lid), vz=0.0)
    st_l, listed = _run(parts, params, cfg, walls, True)
    _, full = _run(parts, params, cfg, walls, False)
    assert st_l.pairs.wall_capacity[1] > 0
    assert float(np.max(np.abs(full.outputs.wall_force[:, 1, 2]))) > 0  # the lid pushed
    # the lid alone moves skin/2 = 0.15 mm in 33 steps: at least STEPS/33 builds
    assert int(listed.state.pairs.n_builds - st_l.pairs.n_builds) >= STEPS // 34
    _same(listed, full)
    # needs_rebuild: the lid's motion alone triggers it, summed over the steps
    pl = st_l.pairs
    pos = st_l.particles.pos
    t_half = 0.5 * cfg.skin / 0.3
    for frac, expect in ((0.99, False), (1.01, True)):
        moved = neighbors.add_wall_travel(pl, walls, 0.0, 0.5 * frac * t_half)
        moved = neighbors.add_wall_travel(moved, walls, 0.5 * frac * t_half, frac * t_half)
        assert float(moved.wall_travel[1]) == pytest.approx(0.3 * frac * t_half, rel=1e-12)
        assert float(moved.wall_travel[0]) == 0.0  # the floor stays
        assert bool(neighbors.needs_rebuild(moved, pos, st_l.particles.mobile, BOX,
                                            cfg.skin)) is expect


def test_a_lid_slowing_down_between_calls_is_rebuilt_for_and_reproduces_the_full_run():
    """A servo changes a platen's speed between calls. The lid here slows down call after call
    so that its speed in each call times the time since the first build stays under skin/2 (a
    bound from the current speed alone would never ask for a rebuild), while it travels ~2
    skins into spheres it was 1.2 skins above: the travel summed step by step rebuilds the
    lists, and the run equals the one that tests every particle."""
    params = uniform_params(restitution=0.5, static_friction=0.5, rolling_friction=0.3,
                            gravity=(0.0, 0.0, 0.0))
    pos, _ = _lattice(3, 3, 3, SIDE / 3, RADIUS + 2e-4, 2e-4, seed=3)
    parts = dem.make_particles(pos, RADIUS)  # at rest, apart: only the lid moves anything
    dt, skin = 1.5e-5, 0.2 * RADIUS
    cfg0 = dem.make_config(dt, BOX, np.asarray(parts.radius), params, rolling="cdt",
                           skin=skin, pair_blocks=1)
    top = float(np.max(np.asarray(pos)[:, 2])) + RADIUS

    def lid(z, v, t):  # at height z at time t, moving at v (m/s, downward)
        return dem.Plane(point=jnp.asarray([0.0, 0.0, z + v * t]),
                         normal=jnp.asarray([0.0, 0.0, -1.0]),
                         velocity=jnp.asarray([0.0, 0.0, -v]), torque_center=jnp.zeros(3),
                         material="floor")

    n = 5  # steps a call (one compiled program)
    schedule = [0.9 * 0.5 * skin / (n * dt)]  # speeds: 0.9 skin/2 in the first call
    t_end = n * dt
    for _ in range(31):
        t_end += n * dt
        schedule.append(0.95 * 0.5 * skin / t_end)
    travel = sum(n * dt * v for v in schedule)
    assert travel > 1.9 * skin  # the lid ends 0.7 skins deep in the top layer

    def run(lists):
        cfg = replace(cfg0, wall_lists=lists)
        z, t = top + 1.2 * skin, 0.0
        walls = (dem.floor(0.0), lid(z, schedule[0], t))
        state = dem.init_state(parts, params, cfg, walls, **CAP)
        forces = []
        for v in schedule:
            walls = (walls[0], lid(z, v, t))
            res = dem.simulate(state, params, cfg, walls, n, chunk=n)
            state, z, t = res.state, z - v * n * dt, t + n * dt
            forces.append(np.asarray(res.outputs.wall_force[:, 1, 2]))
        return state, np.concatenate(forces)

    listed, f_listed = run(True)
    full, f_full = run(False)
    assert listed.pairs.wall_capacity[1] > 0
    assert int(listed.pairs.n_builds) >= 2  # the lid's summed travel asked for rebuilds
    assert float(np.max(np.abs(f_full))) > 0  # the lid pushed
    np.testing.assert_allclose(f_listed, f_full, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(listed.particles.pos, full.particles.pos, rtol=0, atol=1e-13)


def test_jkr_wall_range_lists_particles_within_the_attraction_range():
    parts, params, cfg, walls = _scene((dem.floor(0.0),), surface_energy=0.5, cohesion="jkr")
    assert cfg.wall_range > 0 and cfg.wall_margin == pytest.approx(cfg.skin + cfg.wall_range)
    # one sphere just inside the wall's JKR range (below skin + range, beyond skin alone)
    gap = cfg.skin + 0.5 * cfg.wall_range
    pos = np.asarray(parts.pos).copy()
    pos[0, 2] = RADIUS + gap
    p2 = replace(parts, pos=jnp.asarray(pos))
    idx, cnt = neighbors.build_wall_list(walls[0], p2.pos, p2.radius, p2.mobile, 0.0,
                                         cfg.wall_margin, 32)
    assert 0 in np.asarray(idx)[: int(cnt)]
    idx2, cnt2 = neighbors.build_wall_list(walls[0], p2.pos, p2.radius, p2.mobile, 0.0,
                                           cfg.skin, 32)
    assert 0 not in np.asarray(idx2)[: int(cnt2)]
    _, listed = _run(parts, params, cfg, walls, True)
    _, full = _run(parts, params, cfg, walls, False)
    _same(listed, full)


def test_frozen_particles_are_not_listed_and_scene_lists_are_kept():
    parts, params, cfg, walls = _scene((dem.floor(0.0),))
    mobile = np.ones(parts.n, bool)
    mobile[[3, 6, 9]] = False  # three of the bottom layer
    p2 = replace(parts, mobile=jnp.asarray(mobile))
    st = dem.init_state(p2, params, cfg, walls, **CAP)
    idx = np.asarray(st.pairs.wall_idx[0])
    near = np.asarray(parts.pos[:, 2] - parts.radius) < cfg.wall_margin
    assert near[[3, 6, 9]].all()
    np.testing.assert_array_equal(idx[idx < parts.n], np.nonzero(near & mobile)[0])
    # a wall with its own candidates gets no engine list
    own = (replace(walls[0], candidates=jnp.arange(parts.n, dtype=jnp.int32),
                   ref_pos=parts.pos, slack=jnp.full(parts.n, 1.0)),)
    assert neighbors.listed_walls(own) == (False,)
    assert dem.init_state(parts, params, cfg, own, **CAP).pairs.wall_capacity == (0,)


def test_reconfigure_carries_histories_into_float32_and_new_laws():
    # friction high enough that no contact slides: a sliding spring sits exactly at its Coulomb
    # cap, where an evaluation that does not advance it (dt = 0, as init_state's) switches its
    # damping on or off by round-off, so two compiled programs may differ there
    parts, params, cfg, walls = _scene((dem.floor(0.0),), friction=5.0)
    state = dem.init_state(parts, params, cfg, walls, **CAP)
    res = dem.simulate(state, params, cfg, walls, 3 * STEPS, chunk=STEPS)
    assert res.outputs.n_contacts[-1] >= 5
    run = res.state
    # same config: the state continues as if never reconfigured
    again = dem.reconfigure(run, params, cfg, walls)
    live = np.asarray(run.pairs.i) < parts.n
    key = lambda pl: np.asarray(pl.i) * (parts.n + 1) + np.asarray(pl.j)  # noqa: E731
    old = dict(zip(key(run.pairs)[live], np.asarray(run.pairs.tangential).T[live]))
    # (the list is built afresh at the current positions: pairs that came into range since the
    # last build are new, with no history; every pair of the old list keeps its spring)
    new_live = np.asarray(again.pairs.i) < parts.n
    new = dict(zip(key(again.pairs)[new_live], np.asarray(again.pairs.tangential).T[new_live]))
    assert set(old) <= set(new)
    assert any(np.any(xi != 0) for xi in old.values())
    for k, xi in new.items():
        np.testing.assert_array_equal(xi, old.get(k, np.zeros(3)))
    # its forces are those of the old lists at the same state (evaluated, as init_state does,
    # at the state's velocities without advancing the springs)
    derived = dem.mass_and_inertia(run.particles.radius, params.density)
    f_old, t_old, _, _, _ = jax.jit(dem.compute_forces, static_argnums=(5,))(
        run.particles, run.pairs, run.wall_tangential, run.wall_rolling, params, cfg, walls,
        0.0, derived, 0.0)
    np.testing.assert_allclose(again.particles.force, f_old, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(again.particles.torque, t_old, rtol=1e-12, atol=1e-18)
    assert again.pairs.wall_capacity[0] > 0
    # float32 and no rolling friction: a state of that dtype whose forces are those laws'
    p32 = params.astype(jnp.float32)
    st32 = jax.tree_util.tree_map(
        lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a, run)
    cfg2 = dem.make_config(cfg.dt, BOX, np.asarray(parts.radius), p32, rolling="none",
                           skin=cfg.skin)
    w32 = (dem.floor(0.0, dtype=jnp.float32),)
    st2 = dem.reconfigure(st32, p32, cfg2, w32)
    assert st2.particles.force.dtype == jnp.float32
    assert st2.pairs.tangential.dtype == jnp.float32
    ref = dem.init_state(st32.particles, p32, cfg2, w32)
    f, _, _, _, _ = dem.compute_forces(st2.particles, st2.pairs, st2.wall_tangential,
                                       st2.wall_rolling, p32, cfg2, w32, 0.0,
                                       dem.mass_and_inertia(st32.particles.radius, p32.density),
                                       0.0)
    np.testing.assert_allclose(st2.particles.force, f, rtol=1e-6, atol=1e-9)
    # ... and which differ from a fresh start's (the springs were carried over)
    assert not np.allclose(st2.particles.force, ref.particles.force, rtol=1e-3, atol=1e-9)


def test_moving_plates_and_a_tool_get_engine_lists_and_reproduce_the_full_run():
    """Walls that bound their travel (here a side plate sweeping into the lattice and a cone
    coming down on it, 0.2 m/s each) get the engine's lists, rebuilt before they travel skin/2,
    and give the run that tests every particle."""
    from jaxregolith.dem.plates import Plates
    from jaxregolith.dem.revolved import cone_tip

    a = jnp.asarray
    plate = Plates(center=a([[3.5e-3, SIDE / 2, 6e-3]]), u=a([[0.0, 1.0, 0.0]]),
                   v=a([[0.0, 0.0, 1.0]]), half=a([[0.45 * SIDE, 6e-3]]),
                   velocity=a([0.2, 0.0, 0.0]), torque_center=a([0.0, 0.0, 0.0]))
    cone = cone_tip(4e-3, 60.0, 4e-3, tip=(5.3e-3, 5.3e-3, 10.7e-3), velocity=(0.0, 0.0, -0.2),
                    material="floor", dtype=jnp.float64)
    parts, params, cfg, walls = _scene((dem.floor(0.0), plate, cone), vz=0.0)
    st_l, listed = _run(parts, params, cfg, walls, True)
    _, full = _run(parts, params, cfg, walls, False)
    assert all(c > 0 for c in st_l.pairs.wall_capacity)
    for w in (1, 2):
        idx = np.asarray(listed.state.pairs.wall_idx[w])
        assert 0 < np.sum(idx < parts.n) < parts.n
        assert float(np.max(np.abs(full.outputs.wall_force[:, w]))) > 0  # it pushed
    # each moves skin/2 = 0.15 mm in 50 steps: at least STEPS/50 builds
    assert int(listed.state.pairs.n_builds - st_l.pairs.n_builds) >= STEPS // 51
    _same(listed, full)
    assert float(plate.travel(0.0, 0.01)) == pytest.approx(2e-3, rel=1e-12)
    assert float(cone.travel(0.02, 0.01)) == pytest.approx(2e-3, rel=1e-12)
