"""Hypothesis property tests: monotone in depth and density, T1 proportional to g and T2
independent of g, torque linear in density and in cohesion (fixed failure-angle rule)."""

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxregolith import params
from jaxregolith.excavation import MODELS, ModelConfig, mckyes, paper, reece, response, swick_perumpral

SETTINGS = settings(max_examples=15, deadline=None, derandomize=True)

soils = st.builds(
    lambda c, phi, gam, delta: params.Soil(
        *(jnp.asarray(v, jnp.float64) for v in (c, math.radians(phi), gam, math.radians(delta), 0.0, 0.0))
    ),
    st.floats(0.0, 1350.0),
    st.floats(20.0, 35.0),
    st.floats(1000.0, 1500.0),
    st.floats(20.0, 40.0),
)
entry_angles = st.floats(20.0, 40.0).map(math.radians)
gravities = st.floats(0.5, 10.0)
models = st.sampled_from(MODELS)
rules = st.sampled_from(["paper", "passive"])

THETA_U = jnp.linspace(-1.0, 1.0, 21, dtype=jnp.float64)


@jax.jit
def _all_models(soil, alpha, g, speed):
    tool = params.shovel_preset()
    op = params.Operation(alpha, speed, g)
    out = {}
    for m in MODELS:
        for r in ("paper", "passive"):
            out[(m, r)] = response(ModelConfig(model=m, failure_angle=r), soil, tool, op, THETA_U * alpha)
    return out


def curves(soil, alpha, g, speed=0.0):
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _all_models(soil, f(alpha), f(g), f(speed))


@SETTINGS
@given(soils, entry_angles, gravities)
def test_monotone_in_depth(soil, alpha, g):
    """At a fixed rake and failure angle the paper torque and every wedge force grow with depth;
    with the entry rake law the paper torque rises from entry to the deepest point."""
    tool = params.shovel_preset()
    d = jnp.linspace(0.0, 0.05, 26, dtype=jnp.float64)
    beta = jnp.asarray(alpha)
    rho = 0.25 * math.pi + 0.5 * soil.friction_angle
    t = np.asarray(paper.torque(soil, tool.width, tool.radius, d, beta, jnp.asarray(g), rho).total)
    g = jnp.asarray(g)
    v = jnp.asarray(0.5)
    forces = [
        swick_perumpral.reaction(soil, tool.width, d, beta, v, g, rho).total,
        mckyes.force(soil, tool.width, d, beta, v, g, rho).total,
        reece.force(soil, tool.width, d, beta, g, rho).total,
    ]
    assert np.all(np.diff(t) > 0)
    for f in forces:
        assert np.all(np.diff(np.asarray(f)) > 0)
    half = np.asarray(curves(soil, alpha, float(g))[("paper", "paper")].torque)[:11]
    assert np.all(np.diff(half) > 0)


@SETTINGS
@given(soils, entry_angles, gravities, st.floats(1.01, 1.5))
def test_monotone_in_density(soil, alpha, g, factor):
    a = curves(soil, alpha, g)
    b = curves(replace(soil, density=soil.density * factor), alpha, g)
    for key in a:
        ta, tb = np.asarray(a[key].torque), np.asarray(b[key].torque)
        inside = np.asarray(a[key].depth) > 0
        assert np.all(tb[inside] > ta[inside]), key
        np.testing.assert_array_equal(tb[~inside], ta[~inside])


@SETTINGS
@given(soils, entry_angles, gravities, st.floats(0.1, 6.0), st.floats(0.0, 2.0))
def test_t1_proportional_to_gravity_t2_independent(soil, alpha, g, k, speed):
    a = curves(soil, alpha, g, speed)
    b = curves(soil, alpha, g * k, speed)
    for key in a:
        np.testing.assert_allclose(np.asarray(b[key].t1), k * np.asarray(a[key].t1), rtol=1e-12, atol=0)
        np.testing.assert_allclose(np.asarray(b[key].t2), np.asarray(a[key].t2), rtol=1e-12, atol=0)
        # and the rest (adhesion, inertia) does not depend on g either
        np.testing.assert_allclose(
            np.asarray(b[key].torque - b[key].t1), np.asarray(a[key].torque - a[key].t1),
            rtol=1e-12, atol=1e-15,
        )


@SETTINGS
@given(soils, entry_angles, gravities, st.floats(0.0, 3.0))
def test_linear_in_density_and_in_cohesion(soil, alpha, g, k):
    """T(gamma) and T(c) are affine: T(p0 + k p) - T(p0) = k (T(p0 + p) - T(p0)), and with zero
    cohesion and zero density (no inertia) the torque vanishes."""
    zero_c = curves(replace(soil, cohesion=jnp.zeros_like(soil.cohesion)), alpha, g)
    one_c = curves(soil, alpha, g)
    k_c = curves(replace(soil, cohesion=soil.cohesion * k), alpha, g)
    tiny_g = replace(soil, density=jnp.asarray(1e-6, jnp.float64))  # density > 0 domain
    base_g = curves(tiny_g, alpha, g)
    one_g = curves(replace(tiny_g, density=soil.density), alpha, g)
    k_g = curves(replace(tiny_g, density=1e-6 + k * (soil.density - 1e-6)), alpha, g)
    for key in one_c:
        t0, t1, tk = (np.asarray(x[key].torque) for x in (zero_c, one_c, k_c))
        scale = np.max(np.abs(t1))
        np.testing.assert_allclose(tk - t0, k * (t1 - t0), rtol=1e-10, atol=1e-12 * scale)
        t0, t1, tk = (np.asarray(x[key].torque) for x in (base_g, one_g, k_g))
        np.testing.assert_allclose(tk - t0, k * (t1 - t0), rtol=1e-10, atol=1e-12 * scale)
    zero = curves(replace(soil, cohesion=jnp.zeros_like(soil.cohesion), density=jnp.asarray(1e-300, jnp.float64)), alpha, g)
    for key in zero:
        assert np.max(np.abs(np.asarray(zero[key].torque))) < 1e-290
