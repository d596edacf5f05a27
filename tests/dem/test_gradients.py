"""Reverse-mode gradients through rollouts: finite differences vs autodiff, checkpointing."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxregolith import dem
from jaxregolith.dem.validate import RADIUS

BOX = dem.Box((0, 0, -0.005), (0.012, 0.012, 0.02), (True, True, False))
BASE = dict(restitution=0.5, static_friction=0.4, surface_energy=0.1, density=2900.0,
            shear_modulus=1.35e7)
NAMES = tuple(BASE)


def _params(x):
    """Parameters from multipliers x [5] of (e, mu_s, Gamma, rho, G) around BASE."""
    v = {k: BASE[k] * x[i] for i, k in enumerate(NAMES)}
    solid = dem.Elastic(v["shear_modulus"], jnp.asarray(0.39, x.dtype))
    inter = dem.Interaction(v["restitution"], v["static_friction"], jnp.asarray(0.0, x.dtype),
                            v["surface_energy"])
    return dem.DEMParams(solid, v["density"], inter, {"floor": dem.WallMaterial(solid, inter)},
                         jnp.asarray([0.0, 0.0, -9.81], x.dtype))


def _scene():
    """Two spheres in lasting, sliding contact with each other and with the floor (JKR on)."""
    r = RADIUS
    a = np.array([0.006, 0.006, r - 2e-6])
    u = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    pos = jnp.asarray(np.stack([a, a + (2 * r - 1.5e-6) * u]))
    vel = jnp.asarray([[0.05, 0.0, 0.0], [-0.03, 0.02, 0.0]])
    omega = jnp.asarray([[0.0, 3.0, 0.0], [1.0, 0.0, -2.0]])
    parts = dem.make_particles(pos, r, vel=vel, omega=omega)
    p0 = _params(jnp.ones(5))
    cfg = dem.make_config(1.5e-5, BOX, [r], p0, cohesion="jkr")
    walls = (dem.floor(0.0),)
    return dem.init_state(parts, p0, cfg, walls), cfg, walls


STATE, CFG, WALLS = _scene()
W_POS = jnp.asarray(np.random.default_rng(0).normal(size=(2, 3)))
W_VEL = jnp.asarray(np.random.default_rng(1).normal(size=(2, 3)))


def _loss(x, n_steps=40, checkpoint_every=None):
    s, out = dem.rollout(STATE, _params(x), CFG, WALLS, n_steps, checkpoint_every)
    p = s.particles
    return (jnp.sum(W_POS * p.pos) * 1e3 + jnp.sum(W_VEL * p.vel) * 10.0
            + 1e3 * jnp.mean(out.wall_force[:, 0, 2]))


def test_scene_contacts_last_and_slide():
    s, out = jax.jit(lambda x: dem.rollout(STATE, _params(x), CFG, WALLS, 40))(jnp.ones(5))
    assert np.all(np.asarray(out.n_contacts) == 1)  # the pair stays in contact
    assert int(s.bad_step) == -1 and int(s.pairs.n_builds) == int(STATE.pairs.n_builds)


LOSS = jax.jit(_loss)
GRAD = jax.jit(jax.grad(_loss))


def test_first_order_gradients_match_finite_differences():
    # reverse mode vs central differences, one parameter at a time so a failure names it
    x0 = jnp.ones(5)
    grad = np.asarray(GRAD(x0))
    assert np.all(np.isfinite(grad))
    for k, name in enumerate(NAMES):
        h = 1e-6
        e = jnp.zeros(5).at[k].set(h)
        fd = (float(LOSS(x0 + e)) - float(LOSS(x0 - e))) / (2 * h)
        assert abs(fd) > 1e-6, name  # the loss does depend on every parameter
        assert grad[k] == pytest.approx(fd, rel=1e-5, abs=1e-7), name


# A cheaper-to-compile scene for second order and checkpointing: the same two spheres,
# Hertz with restitution damping, no friction or cohesion (smooth in e, rho and G).
CFG_SIMPLE = dem.DEMConfig(CFG.dt, CFG.box, CFG.cutoff, CFG.skin,
                           dem.Features(friction=False, damping=True))


def _simple_loss(x, n_steps, checkpoint_every=None):
    s, _ = dem.rollout(STATE, _params(x), CFG_SIMPLE, WALLS, n_steps, checkpoint_every)
    return jnp.sum(W_POS * s.particles.pos) * 1e3 + jnp.sum(W_VEL * s.particles.vel) * 10.0


@pytest.mark.slow
def test_first_and_second_order_check_grads():
    # jax.test_util.check_grads: JVP and JVP-of-JVP against finite differences (reverse mode
    # is checked against central differences above; rev-over-rev compiles for minutes here)
    f = jax.jit(lambda x: _simple_loss(x, 20))
    check_grads(f, (jnp.ones(5),), order=2, modes=("fwd",), eps=1e-5, atol=1e-4, rtol=1e-4)


def _compiled_grad(n_steps, k):
    return jax.jit(jax.grad(lambda x: _simple_loss(x, n_steps, k))).lower(jnp.ones(5)).compile()


def _temp_bytes(comp):
    mem = comp.memory_analysis()
    if mem is None:
        pytest.skip("this backend reports no compiled memory statistics")
    return mem.temp_size_in_bytes


@pytest.mark.slow
def test_checkpointing_same_gradient_and_sublinear_memory():
    # XLA's compiled temp allocation of the gradient: a plain scan stores every step's
    # residuals (linear in steps); the nested checkpointed scan with k = sqrt(n) stores n/k
    # states plus one chunk's residuals (about sqrt(n)).
    x0 = jnp.ones(5)
    plain64, ckpt64 = _compiled_grad(64, None), _compiled_grad(64, 8)
    np.testing.assert_allclose(np.asarray(ckpt64(x0)), np.asarray(plain64(x0)), rtol=1e-12,
                               atol=1e-14)
    ckpt256 = _compiled_grad(256, 16)
    plain = _temp_bytes(plain64)
    ckpt = [_temp_bytes(ckpt64), _temp_bytes(ckpt256)]
    assert ckpt[1] / ckpt[0] < 2.5, ckpt  # ~2x for 4x the steps (plain: 4x; see benchmarks/)
    assert ckpt[1] < plain * 4 / 3, (ckpt, plain)  # well under the plain scan's 4 x plain64
