"""Integration, driver safety nets (overflow, divergence, dt), frozen particles, outputs."""

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import dem
from jaxregolith.dem.validate import RADIUS, _lattice, uniform_params

# the engine's programs at LLVM level 3 (tests/conftest.py): the tolerances here are the
# agreement measured at the engine's production level
pytestmark = pytest.mark.engine_opt_level(3)

SIDE = 0.0105
BOX = dem.Box((0, 0, 0), (SIDE, SIDE, 0.03), (True, True, False))


def _scene(dtype=jnp.float64, rolling="cdt", skin=None, mobile=None, pair_blocks=2, **kw):
    params = uniform_params(restitution=0.5, static_friction=0.5, rolling_friction=0.3,
                            gravity=(0.0, 0.0, -9.81), dtype=dtype)
    pos, rng = _lattice(3, 3, 3, SIDE / 3, RADIUS + 2e-4, 2e-4, seed=3, dtype=dtype)
    vel = jnp.asarray(rng.normal(0, 0.05, pos.shape) + [0.0, 0.0, -0.3], dtype)
    omega = jnp.asarray(rng.normal(0, 5.0, pos.shape), dtype)
    parts = dem.make_particles(pos, RADIUS, vel=vel, omega=omega, mobile=mobile)
    # skin pinned at 10% of d (the old default): at the lattice's 2e-4 m gaps the list then
    # starts non-empty, which the overflow tests need
    cfg = dem.make_config(1.5e-5, BOX, np.asarray(parts.radius, np.float64), params,
                          rolling=rolling, skin=0.2 * RADIUS if skin is None else skin,
                          pair_blocks=pair_blocks)
    walls = (dem.floor(0.0, dtype=dtype),)
    state = dem.init_state(parts, params, cfg, walls, **kw)
    return state, params, cfg, walls


N_STEPS = 1200
CHUNK = 400  # every run in this file uses this chunk and these capacities, so they share compiles
CAP = dict(pair_capacity=400, cell_capacity=12)


@pytest.fixture(scope="module")
def reference_run():
    # generous fixed capacities: no reallocation in the reference
    state, params, cfg, walls = _scene(**CAP)
    return dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK), (state, params, cfg, walls)


def test_scene_has_contacts_and_rebuilds(reference_run):
    res, _ = reference_run
    assert res.outputs.n_contacts[-1] > 10
    assert int(res.state.pairs.n_builds) > 1
    assert res.reallocations == 0


@pytest.mark.slow
def test_too_small_capacity_gives_same_trajectory(reference_run):
    ref, _ = reference_run
    # 2 slots (one per block) for the 4 pairs the start needs; a cell capacity of 1 (too small later)
    state, params, cfg, walls = _scene(pair_capacity=2, cell_capacity=1)
    assert state.pairs.blocks == 2
    assert bool(state.pairs.overflow)
    res = dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK, growth=2.0)
    assert res.reallocations >= 1
    assert res.state.pairs.capacity >= int(res.state.pairs.needed)
    # Same trajectory up to round-off: the capacity changes the array sizes, hence XLA's
    # summation order in the force scatter (1e-16 relative), which 1200 steps of collisions
    # amplify; a missed contact would show as a difference of order the overlap (1e-6 m).
    pos_scale = SIDE
    for a, b, scale in ((res.state.particles.pos, ref.state.particles.pos, pos_scale),
                        (res.state.particles.vel, ref.state.particles.vel, 0.3)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-8 * scale)
    weight = float(np.mean(ref.outputs.wall_force[-100:, 0, 2]))
    np.testing.assert_allclose(res.outputs.wall_force[:, 0, 2], ref.outputs.wall_force[:, 0, 2],
                               rtol=0, atol=1e-6 * abs(weight))


@pytest.mark.slow
def test_grown_list_gets_the_blocks_of_its_new_capacity(reference_run, monkeypatch):
    # A list allocated small (a bed poured from a sparse lattice) used to keep its one block
    # when simulate grew it. With automatic blocks (pair_blocks=0) the grown list is laid out
    # for its new capacity: here auto_blocks gives 1 block under 20 slots and 2 above.
    from jaxregolith.dem import neighbors

    monkeypatch.setattr(neighbors, "auto_blocks", lambda cap, devices=1: 1 if cap < 20 else 2)
    ref, _ = reference_run
    state, params, cfg, walls = _scene(pair_blocks=0, pair_capacity=2, cell_capacity=12)
    assert state.pairs.blocks == 1 and bool(state.pairs.overflow)
    res = dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK, growth=2.0)
    assert res.reallocations >= 1
    assert res.state.pairs.capacity >= 20 and res.state.pairs.blocks == 2
    for a, b, scale in ((res.state.particles.pos, ref.state.particles.pos, SIDE),
                        (res.state.particles.vel, ref.state.particles.vel, 0.3)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-8 * scale)


def test_history_follows_pairs_across_rebuilds(reference_run):
    # a tiny skin rebuilds the list almost every step; the trajectory must not change
    ref, _ = reference_run
    state, params, cfg, walls = _scene(skin=2e-6, **CAP)
    res = dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK)
    assert int(res.state.pairs.n_builds) > 5 * int(ref.state.pairs.n_builds)
    np.testing.assert_allclose(np.asarray(res.state.particles.pos),
                               np.asarray(ref.state.particles.pos), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(res.state.particles.omega),
                               np.asarray(ref.state.particles.omega), rtol=1e-10, atol=1e-9)


def test_pair_blocks_give_the_same_forces_and_trajectory(reference_run):
    """The blocked force loop (2 blocks, this file's default) against one block: the same
    forces to round-off at the start, and the same trajectory over 1200 steps."""
    ref, (state2, params, cfg2, walls) = reference_run
    state1, _, cfg1, _ = _scene(pair_blocks=1, **CAP)
    assert state1.pairs.blocks == 1 and state2.pairs.blocks == 2
    np.testing.assert_allclose(np.asarray(state1.particles.force),
                               np.asarray(state2.particles.force), rtol=1e-12, atol=1e-18)
    res = dem.simulate(state1, params, cfg1, walls, N_STEPS, chunk=CHUNK)
    for a, b, scale in ((res.state.particles.pos, ref.state.particles.pos, SIDE),
                        (res.state.particles.vel, ref.state.particles.vel, 0.3)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-8 * scale)


def test_second_run_does_not_recompile(reference_run):
    _, (state, params, cfg, walls) = reference_run
    dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK)
    before = dem.rollout_jit._cache_size()
    assert before >= 1
    dem.simulate(state, params, cfg, walls, N_STEPS, chunk=CHUNK)
    # new parameter values, same shapes: no new trace either
    p2 = uniform_params(restitution=0.6, static_friction=0.4, rolling_friction=0.2,
                        gravity=(0.0, 0.0, -1.633))
    dem.simulate(state, p2, cfg, walls, N_STEPS, chunk=CHUNK)
    assert dem.rollout_jit._cache_size() == before
    # a new chunk length is a new shape: one more compile (the count can fail)
    dem.simulate(state, p2, cfg, walls, N_STEPS, chunk=CHUNK // 2)
    assert dem.rollout_jit._cache_size() == before + 1


def test_divergence_reported_with_step(reference_run):
    _, (state, params, cfg, walls) = reference_run
    res = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK)
    p = res.state.particles
    bad = res.state.replace(particles=p.__class__(**{**p.__dict__, "vel": p.vel.at[4, 2].set(jnp.nan)}))
    with pytest.raises(dem.DEMDivergenceError, match=f"non-finite at step {CHUNK + 1}") as info:
        dem.simulate(bad, params, cfg, walls, CHUNK, chunk=CHUNK)
    assert info.value.step == CHUNK + 1
    held = info.value.state
    assert int(held.step) == CHUNK  # held at the last finite state, not carried on
    assert np.all(np.isfinite(np.asarray(held.particles.pos)))


def test_divergence_mid_chunk_stops_the_rollout_and_recovers_the_last_finite_state(
        reference_run):
    """A particle far above the bed, falling ~1e202 m per step, hits the floor on its third step
    and the Hertz force overflows: the rollout takes no step after that one (state held at it,
    NaN outputs), and simulate hands back the state one step before, redone and finite."""
    _, (state, params, cfg, walls) = reference_run
    start = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK).state
    p = start.particles
    far = start.replace(particles=p.__class__(**{
        **p.__dict__,
        "pos": p.pos.at[0, 2].set(5e202),
        "vel": p.vel.at[0].set(jnp.asarray([0.0, 0.0, -2e202 / cfg.dt], p.vel.dtype)),
    }))
    s0 = int(far.step)
    # jitted with the engine's compile options, as simulate's rollout is: held against its run
    # bit for bit below
    rollout = jax.jit(dem.rollout, static_argnums=(2, 4), compiler_options=dem.compiler_options())
    final, out = rollout(far, params, cfg, walls, CHUNK)
    bad = int(final.bad_step)
    assert bad > s0 + 1  # finite for at least one step first: the redo path is exercised
    assert int(final.step) == bad  # no step after the bad one
    k = bad - s0  # outputs of steps s0+1 .. s0+k-1 are finite, the later ones skipped (NaN)
    assert np.all(np.isfinite(np.asarray(out.wall_force[: k - 1])))
    assert np.all(np.isnan(np.asarray(out.wall_force[k:])))
    assert np.all(np.asarray(out.n_contacts[k:]) == 0)
    with pytest.raises(dem.DEMDivergenceError, match=f"non-finite at step {bad}") as info:
        dem.simulate(far, params, cfg, walls, CHUNK, chunk=CHUNK)
    held = info.value.state
    assert info.value.step == bad and int(held.step) == bad - 1 and int(held.bad_step) == -1
    for leaf in jax.tree_util.tree_leaves(held.particles):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    direct, _ = rollout(far, params, cfg, walls, bad - 1 - s0)
    np.testing.assert_array_equal(np.asarray(held.particles.pos), np.asarray(direct.particles.pos))
    np.testing.assert_array_equal(np.asarray(held.particles.vel), np.asarray(direct.particles.vel))


def test_timestep_beyond_bound_refused():
    params = uniform_params()
    t_r = dem.rayleigh_time(RADIUS, 2900.0, 1.35e7, 0.39)
    assert float(t_r) == pytest.approx(7.346e-5, rel=1e-3)  # the notes' 7.4e-5 s example
    assert dem.suggest_timestep(params, [RADIUS]) == pytest.approx(0.2 * float(t_r))
    with pytest.raises(ValueError, match="exceeds the stability bound"):
        dem.make_config(0.5 * float(t_r), BOX, [RADIUS], params)


def test_bad_parameters_raise_naming_them():
    with pytest.raises(ValueError, match=r"pp.restitution = 0 is outside the valid range \(0, 1\]"):
        uniform_params(restitution=0.0).validate()
    with pytest.raises(ValueError, match="density"):
        uniform_params(density=-1.0).validate()
    with pytest.raises(ValueError, match="surface_energy"):
        dem.make_config(1e-6, BOX, [RADIUS], uniform_params(), cohesion="jkr")
    with pytest.raises(ValueError, match="rolling"):
        dem.make_config(1e-6, BOX, [RADIUS], uniform_params(), rolling="epsd2")


def test_float32_run_keeps_dtype_and_matches_float64(reference_run):
    ref, _ = reference_run
    _, (s64, p64, c64, w64) = reference_run
    state, params, cfg, walls = _scene(dtype=jnp.float32, **CAP)
    res = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK)
    for leaf in jax.tree_util.tree_leaves(res.state):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert leaf.dtype == jnp.float32
    r64 = dem.simulate(s64, p64, c64, w64, CHUNK, chunk=CHUNK)
    np.testing.assert_allclose(np.asarray(res.state.particles.pos, np.float64),
                               np.asarray(r64.state.particles.pos), atol=2e-6)


def test_frozen_particles_stay_and_still_push():
    n = 27
    mobile = np.ones(n, bool)
    mobile[::3] = False  # the bottom layer (the lattice runs z fastest)
    state, params, cfg, walls = _scene(mobile=jnp.asarray(mobile), **CAP)
    pos0 = np.asarray(state.particles.pos)
    res = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK)
    pos = np.asarray(res.state.particles.pos)
    np.testing.assert_array_equal(pos[~mobile], pos0[~mobile])
    assert np.all(np.linalg.norm(pos[mobile] - pos0[mobile], axis=1) > 0)
    i, j = np.asarray(res.state.pairs.i), np.asarray(res.state.pairs.j)
    ok = i < n
    assert np.all(mobile[i[ok]] | mobile[j[ok]])


def test_wall_force_and_torque_of_resting_sphere():
    params = uniform_params(restitution=0.3, static_friction=0.5, gravity=(0.0, 0.0, -9.81))
    m, _ = dem.mass_and_inertia(RADIUS, 2900.0)
    e_star, _ = dem.effective_moduli(params.particle, params.particle)
    w = float(m) * 9.81
    d_eq = (3 * w / (4 * float(e_star) * math.sqrt(RADIUS))) ** (2 / 3)
    x0, y0 = 0.004, 0.007
    parts = dem.make_particles(jnp.asarray([[x0, y0, RADIUS - d_eq]]), RADIUS)
    cfg = dem.make_config(1.5e-5, BOX, [RADIUS], params)
    walls = (dem.floor(0.0),)
    res = dem.simulate(dem.init_state(parts, params, cfg, walls), params, cfg, walls, 100)
    f = res.outputs.wall_force[-1, 0]
    tq = res.outputs.wall_torque[-1, 0]
    np.testing.assert_allclose(f, [0, 0, -w], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(tq, [-y0 * w, x0 * w, 0.0], rtol=1e-9, atol=1e-15)


def test_checkpoint_file_roundtrip(tmp_path, reference_run):
    _, (state, params, cfg, walls) = reference_run
    path = tmp_path / "state.pkl"
    res = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK, checkpoint_path=path,
                       progress=True)
    back = dem.load_state(path)
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(res.state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert back.pairs.cell_capacity == res.state.pairs.cell_capacity


def test_moon_gravity_preset():
    p = dem.table5_params(2500.0, gravity="moon")
    np.testing.assert_allclose(np.asarray(p.gravity), [0, 0, -1.633])
    with pytest.raises(ValueError, match="Table 5 level"):
        dem.table5_params(2600.0)


def test_wall_candidates_give_the_same_trajectory():
    # the floor tested only against a list of particles: all of them (shuffled, with padding)
    # or only the bottom layer (the lattice runs z fastest: indices 0, 3, 6, ...), which alone
    # reaches the floor in these steps; both must reproduce the full run
    state, params, cfg, walls = _scene(**CAP)
    n = state.particles.n
    ref = dem.simulate(state, params, cfg, walls, CHUNK, chunk=CHUNK)
    assert np.all(np.isinf(ref.outputs.untested_room))
    rng = np.random.default_rng(0)
    every = np.concatenate([rng.permutation(n), [n, n + 5]]).astype(np.int32)
    bottom = np.concatenate([np.arange(0, n, 3), [n] * 4]).astype(np.int32)
    pos0 = state.particles.pos
    slack = pos0[:, 2] - state.particles.radius  # gap to the floor
    for cand in (every, bottom):
        w = (replace(walls[0], candidates=jnp.asarray(cand), ref_pos=pos0, slack=slack),)
        st = dem.init_state(state.particles, params, cfg, w, **CAP)
        res = dem.simulate(st, params, cfg, w, CHUNK, chunk=CHUNK)
        np.testing.assert_allclose(res.state.particles.pos, ref.state.particles.pos,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.outputs.wall_force, ref.outputs.wall_force,
                                   rtol=1e-9, atol=1e-12)
        room = res.outputs.untested_room[:, 0]
        if cand is every:
            assert np.all(np.isinf(room))
        else:  # the upper layers never came near the floor
            assert np.all(np.isfinite(room)) and np.all(room > 0)
    # one more step: the room is the unlisted particles' gap minus how far they moved (the
    # step compiled: run op by op it took half a minute)
    step = jax.jit(dem.step, static_argnums=2)
    _, out = step(res.state, params, cfg, w)
    p = res.state.particles
    m, _ = dem.mass_and_inertia(p.radius, params.density)
    v_half = np.asarray(p.vel) + 0.5 * cfg.dt * np.asarray(p.force) / np.asarray(m)[:, None]
    x_new = np.asarray(p.pos) + cfg.dt * v_half  # (nothing crosses a periodic side here)
    unlisted = np.ones(n, bool)
    unlisted[bottom[bottom < n]] = False
    moved = np.linalg.norm(x_new - np.asarray(pos0), axis=1)
    expected = np.min((np.asarray(slack) - moved)[unlisted])
    assert float(out.untested_room[0]) == pytest.approx(expected, rel=1e-9)
    # a slack too small for the motion is reported as negative room
    w_bad = (replace(w[0], slack=jnp.zeros(n)),)
    _, out_bad = step(res.state, params, cfg, w_bad)
    assert float(out_bad.untested_room[0]) < 0


@pytest.mark.parametrize("fractions", [(0.9,), (0.05,)])
def test_prefix_of_the_pair_blocks_gives_the_same_run(monkeypatch, fractions):
    # with the threshold lowered, the force loop computes only a prefix of every block when
    # the real pairs fit in it (0.9 of this list's blocks: they do; 0.05: they do not, and the
    # whole blocks are computed): the run must be the one over the whole list
    import jaxregolith.dem.forces as forces

    state, params, cfg, walls = _scene(**CAP)

    def run():
        f = jax.jit(lambda s, p, w: dem.rollout(s, p, cfg, w, CHUNK),
                    compiler_options=dem.compiler_options())
        return f(state, params, walls)

    ref_state, ref_out = run()
    monkeypatch.setattr(forces, "PREFIX_MIN_SLOTS", 1)
    monkeypatch.setattr(forces, "PREFIX_FRACTIONS", fractions)
    st, out = run()
    real = int(jnp.max(jnp.sum(ref_state.pairs.i < state.particles.n)))
    assert real > 0
    if fractions == (0.9,):  # the real pairs of each block fit in the prefix
        assert -(-real // ref_state.pairs.blocks) <= math.ceil(0.9 * CAP["pair_capacity"] / 2)
    np.testing.assert_allclose(st.particles.pos, ref_state.particles.pos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(st.pairs.tangential, ref_state.pairs.tangential, rtol=0,
                               atol=1e-18)
    np.testing.assert_allclose(out.wall_force, ref_out.wall_force, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(out.n_contacts, ref_out.n_contacts)


def test_wall_torque_leaves_out_rolling_torque_unless_asked():
    """EDEM's default (and LIGGGHTS'): a wall's torque is that of its contacts' forces; with
    wall_rolling_torque=True it also takes the reaction of their rolling torques. The particle
    moves the same either way."""
    mu_r = 0.3
    params = uniform_params(restitution=0.5, static_friction=0.5, rolling_friction=mu_r,
                            gravity=(0.0, 0.0, -9.81))
    m, _ = dem.mass_and_inertia(RADIUS, 2900.0)
    e_star, _ = dem.effective_moduli(params.particle, params.particle)
    w = float(m) * 9.81
    d_eq = (3 * w / (4 * float(e_star) * math.sqrt(RADIUS))) ** (2 / 3)
    parts = dem.make_particles(jnp.asarray([[0.004, 0.007, RADIUS - d_eq]]), RADIUS,
                               omega=jnp.asarray([[0.0, 50.0, 0.0]]))
    walls = (dem.floor(0.0),)
    out = {}
    for flag in (False, True):
        cfg = dem.make_config(1.5e-5, BOX, [RADIUS], params, rolling="cdt",
                              wall_rolling_torque=flag)
        res = dem.simulate(dem.init_state(parts, params, cfg, walls), params, cfg, walls, 3)
        out[flag] = res
    np.testing.assert_array_equal(np.asarray(out[False].state.particles.pos),
                                  np.asarray(out[True].state.particles.pos))
    diff = out[True].outputs.wall_torque[0, 0] - out[False].outputs.wall_torque[0, 0]
    # CDT: the particle's rolling torque is -mu_r R |F_n| along its spin (+y), the wall's
    # reaction the opposite; F_n is the elastic force at the equilibrium overlap, about the weight
    f_n = 4.0 / 3.0 * float(e_star) * math.sqrt(RADIUS) * d_eq ** 1.5
    np.testing.assert_allclose(diff, [0.0, mu_r * RADIUS * f_n, 0.0], rtol=1e-3, atol=1e-15)
