"""Pure pair laws: analytic values, safe gradients, dtype, feature switches."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxregolith.dem import contact as c
from jaxregolith.dem.materials import Elastic, Interaction, effective_moduli, pair_material

R_STAR, E_STAR, GAMMA = 7.5e-4, 2.2e7, 0.1


def test_jkr_closed_form_inverts_edem_relation():
    a0 = float(c.jkr_scale(R_STAR, E_STAR, GAMMA))
    k = np.linspace(0.64, 8.0, 200)  # stable branch (k > turning point 0.63)
    a = k * a0
    delta = a**2 / R_STAR - np.sqrt(4 * math.pi * GAMMA * a / E_STAR)
    back = np.asarray(c.jkr_contact_radius(jnp.asarray(delta), R_STAR, E_STAR, GAMMA))
    np.testing.assert_allclose(back, a, rtol=1e-12)


def test_jkr_force_at_a_c_and_minimum():
    # EDEM's documented pull-out value is F(a_c) = -1.5 pi Gamma R*; the minimum of F(a) is -3.
    _, a_c = c.jkr_critical_overlap(R_STAR, E_STAR, GAMMA)
    f_c, _ = c.jkr_force(a_c, R_STAR, E_STAR, GAMMA)
    assert float(f_c) / (math.pi * GAMMA * R_STAR) == pytest.approx(-1.5, rel=1e-4)
    a_min = (9 * math.pi * GAMMA * R_STAR**2 / (4 * E_STAR)) ** (1 / 3)
    f_min, _ = c.jkr_force(a_min, R_STAR, E_STAR, GAMMA)
    assert float(f_min) / (math.pi * GAMMA * R_STAR) == pytest.approx(-3.0, rel=1e-12)


def test_jkr_tends_to_hertz_at_large_overlap():
    delta = 1e-4
    a = c.jkr_contact_radius(delta, R_STAR, E_STAR, 1e-9)
    assert float(a) == pytest.approx(math.sqrt(R_STAR * delta), rel=1e-3)


def test_jkr_float32_follows_dtype():
    d = jnp.asarray([1e-6, 0.0, -3e-7], jnp.float32)
    a = c.jkr_contact_radius(d, jnp.float32(R_STAR), jnp.float32(E_STAR), jnp.float32(GAMMA))
    assert a.dtype == jnp.float32
    a64 = c.jkr_contact_radius(d.astype(jnp.float64), R_STAR, E_STAR, GAMMA)
    np.testing.assert_allclose(np.asarray(a), np.asarray(a64), rtol=1e-5)


def test_hertz_force_and_energy_consistent():
    delta = 1e-5
    _, _, f = c.hertz(delta, R_STAR, E_STAR)
    assert float(f) == pytest.approx(4 / 3 * E_STAR * math.sqrt(R_STAR) * delta**1.5, rel=1e-12)
    du = jax.grad(lambda d: c.hertz_energy(d, R_STAR, E_STAR))(delta)
    assert float(du) == pytest.approx(float(f), rel=1e-10)


def test_safe_functions_have_finite_gradients_at_zero():
    z = jnp.zeros(3)
    assert np.all(np.isfinite(jax.grad(lambda v: c.safe_norm(v))(z)))
    assert np.all(np.isfinite(jax.jacobian(c.safe_normalize)(z)))
    assert np.isfinite(jax.grad(lambda x: c.safe_sqrt(x))(0.0))
    # zero tangential spring and zero relative rotation
    n = jnp.asarray([1.0, 0.0, 0.0])

    def f(xi, w):
        ft, _ = c.mindlin_tangential(xi, jnp.zeros(3), n, 1e3, 0.1, 1.0, 1e-5)
        return jnp.sum(ft) + jnp.sum(c.rolling_cdt(w, 0.5, 1.0, R_STAR))

    gx, gw = jax.grad(f, argnums=(0, 1))(z, z)
    assert np.all(np.isfinite(gx)) and np.all(np.isfinite(gw))


def _geom(delta, v_rel, w_rel=(0.0, 0.0, 0.0)):
    return c.ContactGeometry(
        n=jnp.asarray([[1.0], [0.0], [0.0]]),
        delta=jnp.asarray([delta]),
        valid=jnp.asarray([True]),
        v_rel=jnp.asarray(v_rel)[:, None],
        w_rel=jnp.asarray(w_rel)[:, None],
        r_star=jnp.asarray([R_STAR]),
        m_star=jnp.asarray([1e-5]),
        inertia_r=jnp.asarray([1e-12]),
    )


def _mat(mu=0.5, mu_r=0.3, gamma=0.1, e=0.5):
    s = Elastic(1.35e7, 0.39)
    return pair_material(s, s, Interaction(e, mu, mu_r, gamma))


def test_coulomb_cap_and_reset_on_separation():
    feats = c.Features(friction=True, damping=False)
    xi = jnp.asarray([[0.0], [1.0], [0.0]])  # a huge spring: must be capped
    res = c.contact_law(_geom(1e-5, (0.0, 0.0, 0.0)), _mat(), xi, jnp.zeros((3, 1)), 1e-6, feats)
    ft = float(jnp.linalg.norm(res.force[1:, 0]))
    assert ft == pytest.approx(0.5 * float(res.f_normal[0]), rel=1e-12)
    apart = c.contact_law(_geom(-1e-6, (0.0, 0.0, 0.0)), _mat(), xi, jnp.zeros((3, 1)), 1e-6, feats)
    assert np.all(np.asarray(apart.tangential) == 0.0) and np.all(np.asarray(apart.force) == 0.0)


def test_damping_returns_small_attraction_at_contact_end():
    # separating at the end of a contact: F_n = k delta + gamma ddelta < 0 is kept (not clamped)
    feats = c.Features(friction=False)
    res = c.contact_law(_geom(1e-9, (-1.0, 0.0, 0.0)), _mat(), jnp.zeros((3, 1)),
                        jnp.zeros((3, 1)), 1e-6, feats)
    assert float(res.f_normal[0]) < 0


def _primitives(fn, *args):
    jaxpr = jax.make_jaxpr(fn)(*args)
    names = set()

    def walk(jx):
        for eqn in jx.eqns:
            names.add(eqn.primitive.name)
            for sub in jax.core.subjaxprs(eqn) if hasattr(jax.core, "subjaxprs") else []:
                walk(sub)

    walk(jaxpr.jaxpr)
    return names, len(jaxpr.jaxpr.eqns)


def test_features_switched_off_are_not_traced():
    g = _geom(1e-5, (0.1, 0.2, 0.0), (0.0, 3.0, 0.0))
    h = jnp.zeros((3, 1))

    def law(feats):
        return lambda: c.contact_law(g, _mat(), h, h, 1e-6, feats)

    hertz_names, n_hertz = _primitives(law(c.Features(friction=False, damping=False)))
    jkr_names, n_jkr = _primitives(law(c.Features(friction=False, damping=False, cohesion="jkr")))
    # JKR's cube roots are exp(log(x)/3) (contact.cbrt_pos): the exp marks the JKR branch
    assert "exp" not in hertz_names and "exp" in jkr_names
    _, n_roll = _primitives(law(c.Features(rolling="cdt")))
    _, n_fric = _primitives(law(c.Features()))
    assert n_hertz < n_fric < n_roll


@pytest.mark.parametrize("dtype, rtol", [(jnp.float64, 5e-15), (jnp.float32, 4e-6)])
def test_cbrt_pos_matches_numpy(dtype, rtol):
    # the arguments JKR meets: a_0^3 ~ 1e-21..1e-12 m^3 and Cardano's 0.25..10
    x = np.concatenate([np.logspace(-21, -12, 50), np.linspace(0.25, 10.0, 50)])
    got = np.asarray(c.cbrt_pos(jnp.asarray(x, dtype)), np.float64)
    ref = np.cbrt(np.asarray(x, dtype).astype(np.float64))
    np.testing.assert_allclose(got, ref, rtol=rtol)
    # zero, with a zero (finite) gradient, at and below 0
    assert float(c.cbrt_pos(jnp.asarray(0.0, dtype))) == 0.0
    g = jax.grad(lambda v: c.cbrt_pos(v))(jnp.asarray(-1.0, dtype))
    assert float(g) == 0.0


def test_cbrt_pos_gradients():
    check_grads(c.cbrt_pos, (jnp.asarray([0.3, 1.0, 7.0]),), order=2, modes=("fwd", "rev"))
    # a JKR-sized argument, scaled so the finite-difference step stays inside x > 0
    check_grads(lambda u: c.cbrt_pos(u * 1e-18) * 1e6, (jnp.asarray([0.5, 2.0]),), order=2,
                modes=("fwd", "rev"))


def test_bad_feature_names_raise():
    with pytest.raises(ValueError, match="rolling = 'cdtt'.*cdt"):
        c.Features(rolling="cdtt")
    with pytest.raises(ValueError, match="cohesion"):
        c.Features(cohesion="dmt")


def test_effective_moduli_match_formula():
    a, b = Elastic(1.35e7, 0.39), Elastic(1e8, 0.5)
    e_star, g_star = effective_moduli(a, b)
    ea, eb = 2 * 1.35e7 * 1.39, 2 * 1e8 * 1.5
    assert float(e_star) == pytest.approx(1 / ((1 - 0.39**2) / ea + (1 - 0.25) / eb))
    assert float(g_star) == pytest.approx(
        1 / (2 * (2 - 0.39) * 1.39 / ea + 2 * 1.5 * 1.5 / eb)
    )
