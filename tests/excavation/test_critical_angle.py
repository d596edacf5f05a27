"""The critical failure angle minimises the force (dense-grid check) and its implicit gradient
matches finite differences."""

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import params
from jaxregolith.excavation import MODELS, ModelConfig, paper, response
from jaxregolith.excavation.failure_angle import critical_bracket
from jaxregolith.excavation.torque import _reaction

TOOL = params.shovel_preset()


def objective(model, soil, depth, rake, speed, g, rho):
    if model == "paper":
        return paper.torque(soil, TOOL.width, TOOL.radius, depth, rake, g, rho).total
    return _reaction(model, soil, TOOL.width, depth, rake, speed, g, rho).total


def soil_at(c, phi_deg, gam, delta_deg):
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return params.Soil(f(c), jnp.deg2rad(f(phi_deg)), f(gam), jnp.deg2rad(f(delta_deg)), f(50.0), f(5.0))


def critical_rho(model, soil, alpha, g=9.8, omega=1.0, theta=0.0):
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _critical_rho(model, soil, f(alpha), f(g), f(omega), f(theta))


@partial(jax.jit, static_argnums=0)
def _critical_rho(model, soil, alpha, g, omega, theta):
    op = params.Operation(alpha, omega, g)
    out = response(ModelConfig(model=model, failure_angle="critical"), soil, TOOL, op, theta)
    return out.failure_angle, out.force, out.torque


@pytest.mark.parametrize("model", MODELS)
def test_critical_angle_minimises_the_objective_on_a_dense_grid(model):
    rng = np.random.default_rng(7)
    for _ in range(4):
        soil = soil_at(rng.uniform(0, 1350), rng.uniform(20, 35), rng.uniform(1000, 1500), rng.uniform(20, 40))
        alpha = math.radians(rng.uniform(20, 40))
        theta = rng.uniform(-0.8, 0.8) * alpha
        rho_star, _, _ = critical_rho(model, soil, alpha, theta=theta)
        depth = jnp.asarray(0.205 * (math.cos(theta) - math.cos(alpha)))
        rake = jnp.asarray(alpha)
        speed = 1.0 * 0.205
        lo, hi = critical_bracket(rake, soil.friction_angle, soil.external_friction_angle)
        grid = jnp.linspace(float(lo), float(hi), 200001, dtype=jnp.float64)
        obj = jax.jit(lambda r: objective(model, soil, depth, rake, speed, jnp.asarray(9.8), r))
        vals = np.asarray(obj(grid))
        best = float(obj(jnp.broadcast_to(rho_star, (1,)))[0])
        assert best <= np.min(vals) * (1 + 1e-14)
        # and it is the grid's minimiser, to the grid spacing
        spacing = float(grid[1] - grid[0])
        assert abs(float(rho_star) - float(grid[np.argmin(vals)])) <= 2 * spacing
        assert float(lo) < float(rho_star) < float(hi)


@pytest.mark.parametrize("model", ["paper", "swick-perumpral", "reece"])
def test_implicit_gradient_matches_finite_differences(model):
    """d rho*/dp from the implicit function theorem vs central differences of the solved angle,
    and d F(rho*)/dp likewise, for p = cohesion, friction angle, density, delta, entry angle."""
    base = dict(c=640.0, phi=27.4, gam=1350.0, delta=32.0, alpha=30.0)

    def solved(x):
        soil = soil_at(x[0], x[1], x[2], x[3])
        rho, force, torque = critical_rho(model, soil, jnp.deg2rad(x[4]), theta=0.1)
        return jnp.stack([rho, force, torque])

    x0 = jnp.asarray([base[k] for k in ("c", "phi", "gam", "delta", "alpha")], jnp.float64)
    jac = np.asarray(jax.jit(jax.jacfwd(solved))(x0))
    jac_rev = np.asarray(jax.jit(jax.jacrev(solved))(x0))
    np.testing.assert_allclose(jac_rev, jac, rtol=1e-10, atol=1e-14)
    f = jax.jit(solved)
    steps = 1e-5 * np.asarray(x0)
    fd = np.stack(
        [
            (np.asarray(f(x0.at[i].add(h))) - np.asarray(f(x0.at[i].add(-h)))) / (2 * h)
            for i, h in enumerate(steps)
        ],
        axis=1,
    )
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-12)
    # The solved angle really moves with the parameters (the test is not about a constant).
    assert np.all(np.abs(jac[0, [1, 3, 4]]) > 1e-4)


def test_critical_force_not_above_fixed_rules():
    soil = params.soil_preset("medium")
    op = params.Operation(*(jnp.asarray(v) for v in (math.radians(30.0), 0.17, 9.8)))
    theta = jnp.linspace(-0.4, 0.4, 9, dtype=jnp.float64)
    crit = response(ModelConfig("swick-perumpral", "critical"), soil, TOOL, op, theta).force
    for rule in ("paper", "passive"):
        other = response(ModelConfig("swick-perumpral", rule), soil, TOOL, op, theta).force
        assert np.all(np.asarray(crit) <= np.asarray(other) * (1 + 1e-14))
