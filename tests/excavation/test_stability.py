"""Numerical stability over the documented domain, input checks, traced out-of-domain behaviour,
float32 vs float64, and compile counts."""

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import params
from jaxregolith.excavation import (
    FAILURE_ANGLE_RULES,
    MODELS,
    ModelConfig,
    check_inputs,
    summarize,
    torque_curve,
)

ALL_CONFIGS = [
    ModelConfig(model=m, failure_angle=r, rake_law=law)
    for m in MODELS
    for r in FAILURE_ANGLE_RULES
    for law in ("entry", "geometric")
]


def _op(alpha_deg, g=9.8, dtype=jnp.float64):
    return params.Operation(math.radians(alpha_deg), math.radians(10.0), g).astype(dtype)


def _all_finite(tree):
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


def _loss_and_grads(config, n_points):
    """Sum of the curve's torque and force, and its gradient w.r.t. every soil and operation leaf."""

    def loss(soil, op):
        c = torque_curve(config, soil, params.shovel_preset(soil.cohesion.dtype), op, n_points)
        return jnp.sum(c.torque) + jnp.sum(c.force)

    return jax.jit(jax.value_and_grad(loss, argnums=(0, 1)))


# Edge cases of the documented domain: tiny and large entry (= rake) angles, zero cohesion and
# zero friction, zero gravity, extreme friction angles that still leave a valid wedge.
EDGE_CASES = {
    "small_rake_0.5deg": dict(alpha=0.5),
    "small_rake_0.01deg": dict(alpha=0.01),
    "zero_cohesion": dict(alpha=30.0, cohesion=0.0),
    "zero_friction": dict(alpha=30.0, friction=0.0, external=0.0),
    "zero_gravity": dict(alpha=30.0, g=0.0),
    "steep_entry": dict(alpha=45.0, friction=20.0, external=20.0),
}


# Float32 (the fragile precision): every model and rule with the entry law, the paper and critical
# rules with the geometric law; float64: the paper and critical rules with the entry law (the
# passive rule is the paper rule's code path with another closed-form rho). Keeps compiles down.
EDGE_MATRIX = [
    (c, jnp.float32) for c in ALL_CONFIGS if c.rake_law == "entry" or c.failure_angle != "passive"
] + [(c, jnp.float64) for c in ALL_CONFIGS if c.rake_law == "entry" and c.failure_angle != "passive"]


def _cfg_id(c):
    return f"{c.model}-{c.failure_angle}-{c.rake_law}"


@pytest.mark.parametrize(
    "config,dtype", EDGE_MATRIX, ids=[f"{_cfg_id(c)}-{jnp.dtype(d).name}" for c, d in EDGE_MATRIX]
)
def test_values_and_gradients_finite_at_edges(config, dtype):
    """d = 0 at entry/exit (theta = +-alpha are grid points), theta = 0 (odd grid) for the
    geometric law, small rake angles, zero cohesion... in float32 and float64."""
    fn = _loss_and_grads(config, 21)
    for name, case in EDGE_CASES.items():
        soil = params.soil_preset("medium", dtype)
        soil = replace(
            soil,
            cohesion=jnp.asarray(case.get("cohesion", 500.0), dtype),
            friction_angle=jnp.asarray(math.radians(case.get("friction", 27.4)), dtype),
            external_friction_angle=jnp.asarray(math.radians(case.get("external", 32.0)), dtype),
        )
        op = _op(case["alpha"], case.get("g", 9.8), dtype)
        check_inputs(config, soil, params.shovel_preset(dtype), op)  # inside the domain
        value, grads = fn(soil, op)
        assert value.dtype == dtype, name
        assert bool(jnp.isfinite(value)), name
        assert _all_finite(grads), name
        assert all(g.dtype == dtype for g in jax.tree_util.tree_leaves(grads)), name


def test_entry_and_exit_points_have_zero_torque_and_finite_gradient():
    config = ModelConfig()

    def ends(alpha):
        soil, tool = params.soil_preset("medium"), params.shovel_preset()
        op = params.Operation(alpha, jnp.asarray(0.17), jnp.asarray(9.8))
        t = torque_curve(config, soil, tool, op, 5).torque
        return jnp.stack([t[0], t[-1]])

    alpha = jnp.asarray(math.radians(30.0))
    np.testing.assert_array_equal(np.asarray(jax.jit(ends)(alpha)), 0.0)
    jac = jax.jit(jax.jacfwd(ends))(alpha)
    assert _all_finite(jac)


# ----------------------------------------------------------------------------------------------
# Concrete out-of-domain input: ValueError naming the parameter, its value and the range
# ----------------------------------------------------------------------------------------------

BAD_SOIL = [
    ("cohesion", -1.0, r"cohesion = -1 Pa is outside the valid range \[0, 1e\+06\] Pa"),
    ("density", 0.0, r"density = 0 kg/m\^3 is outside the valid range \(0, 20000\]"),
    ("density", -1300.0, r"density = -1300 kg/m\^3"),
    ("friction_angle", math.radians(61.0), r"friction_angle = 61 deg is outside the valid range \[0, 60\] deg"),
    ("external_friction_angle", math.radians(-1.0), r"external_friction_angle = -1 deg"),
    ("adhesion", -5.0, r"adhesion = -5 Pa"),
    ("cohesion", float("nan"), r"cohesion = nan Pa"),
]


@pytest.mark.parametrize("field,value,message", BAD_SOIL)
def test_soil_out_of_domain_raises(field, value, message):
    soil = replace(params.soil_preset("medium"), **{field: jnp.asarray(value)})
    with pytest.raises(ValueError, match=message):
        soil.validate()
    with pytest.raises(ValueError, match=message):
        check_inputs(ModelConfig(), soil, params.shovel_preset(), _op(30.0))


@pytest.mark.parametrize(
    "alpha_deg,g,message",
    [
        (0.0, 9.8, r"entry_angle = 0 deg is outside the valid range \(0, 90\) deg"),
        (90.0, 9.8, r"entry_angle = 90 deg"),
        (30.0, -9.8, r"gravity = -9.8 m/s\^2 is outside the valid range \[0, 100\]"),
    ],
)
def test_operation_out_of_domain_raises(alpha_deg, g, message):
    with pytest.raises(ValueError, match=message):
        check_inputs(ModelConfig(), params.soil_preset("medium"), params.shovel_preset(), _op(alpha_deg, g))


def test_geometric_rake_law_near_90_deg_raises():
    """sqrt(alpha^2 + floor^2) >= 90 deg for alpha >= 89.86 deg (floor 5 deg): no silent NaN."""
    soil = replace(
        params.soil_preset("medium"),
        friction_angle=jnp.asarray(0.0),
        external_friction_angle=jnp.asarray(0.0),
    )
    config = ModelConfig(rake_law="geometric")
    check_inputs(config, soil, params.shovel_preset(), _op(89.8))  # still valid
    with pytest.raises(ValueError, match=r"entry_angle = 89.9 deg is outside the valid range \(0, 89.86\) deg"):
        check_inputs(config, soil, params.shovel_preset(), _op(89.9))


def test_wedge_angle_out_of_domain_raises():
    soil = replace(
        params.soil_preset("medium"),
        friction_angle=jnp.asarray(math.radians(50.0)),
        external_friction_angle=jnp.asarray(math.radians(50.0)),
    )
    with pytest.raises(ValueError, match=r"wedge angle eta = .* deg is outside the valid range"):
        check_inputs(ModelConfig(), soil, params.shovel_preset(), _op(40.0))


def test_bad_static_configuration_raises():
    with pytest.raises(ValueError, match="unknown model 'coulomb'"):
        ModelConfig(model="coulomb")
    with pytest.raises(ValueError, match="unknown failure-angle rule"):
        ModelConfig(failure_angle="active")
    with pytest.raises(ValueError, match=r"rake_floor_deg = 0 is outside the valid range \(0, 45\]"):
        ModelConfig(rake_law="geometric", rake_floor_deg=0.0)


# ----------------------------------------------------------------------------------------------
# Traced out-of-domain input: NaN with zero gradient, and it does not poison a batch
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
def test_traced_out_of_domain_gives_nan_with_zero_gradient(model):
    config = ModelConfig(model=model)
    tool = params.shovel_preset()

    def peak(friction_angle):
        soil = replace(params.soil_preset("medium"), friction_angle=friction_angle)
        c = torque_curve(config, soil, tool, _op(40.0), 11)
        return c.torque[5]  # the deepest point

    # eta = 40 + 1.5 phi + 32 + 45 deg >= 180 deg for phi >= 42 deg: out of domain.
    phis = jnp.asarray(np.radians([27.4, 50.0, 30.0, 59.0]))
    values = jax.jit(jax.vmap(peak))(phis)
    grads = jax.jit(jax.vmap(jax.grad(peak)))(phis)
    assert np.all(np.isfinite(np.asarray(values)[[0, 2]]))
    assert np.all(np.isnan(np.asarray(values)[[1, 3]]))
    np.testing.assert_array_equal(np.asarray(grads)[[1, 3]], 0.0)
    # The in-domain gradients in the batch equal those computed alone.
    grad_alone = jax.jit(jax.grad(peak))
    alone = [float(grad_alone(phis[i])) for i in (0, 2)]
    np.testing.assert_allclose(np.asarray(grads)[[0, 2]], alone, rtol=1e-13)
    assert all(np.isfinite(alone)) and all(a != 0 for a in alone)
    # And a loss summed over the batch with NaN rows masked keeps a finite gradient.
    def masked_loss(p):
        v = jax.vmap(peak)(p)
        return jnp.sum(jnp.where(jnp.isnan(v), 0.0, v))
    assert _all_finite(jax.grad(masked_loss)(phis))


def test_traced_entry_angle_out_of_domain_gives_nan():
    config = ModelConfig()
    soil, tool = params.soil_preset("medium"), params.shovel_preset()

    def total(alpha):
        op = params.Operation(alpha, jnp.asarray(0.17), jnp.asarray(9.8))
        return jnp.sum(torque_curve(config, soil, tool, op, 11).torque)

    assert np.isnan(float(jax.jit(total)(jnp.asarray(math.radians(95.0)))))
    assert float(jax.jit(jax.grad(total))(jnp.asarray(math.radians(95.0)))) == 0.0


# ----------------------------------------------------------------------------------------------
# float32 vs float64, dtype discipline, compile counts
# ----------------------------------------------------------------------------------------------


AGREEMENT_CONFIGS = [
    c
    for c in ALL_CONFIGS
    if (c.rake_law == "entry" and c.failure_angle != "passive")
    or (c.rake_law == "geometric" and c.failure_angle == "paper" and c.model in ("paper", "reece"))
]


@pytest.mark.parametrize("config", AGREEMENT_CONFIGS, ids=_cfg_id)
def test_float32_agrees_with_float64(config):
    def curve(dtype):
        soil, tool = params.soil_preset("dense", dtype), params.shovel_preset(dtype)
        op = _op(35.0, 1.633, dtype)
        c = torque_curve(config, soil, tool, op, 41)
        return c, summarize(c, soil, tool, op)

    c32, s32 = curve(jnp.float32)
    c64, s64 = curve(jnp.float64)
    assert c32.torque.dtype == jnp.float32 and s32.work.dtype == jnp.float32
    scale = float(jnp.max(jnp.abs(c64.torque)))
    eps32 = float(jnp.finfo(jnp.float32).eps)
    for a, b in [(c32.torque, c64.torque), (c32.t1, c64.t1), (c32.t2, c64.t2)]:
        np.testing.assert_allclose(np.asarray(a, np.float64), np.asarray(b), rtol=0, atol=64 * eps32 * scale)
    np.testing.assert_allclose(float(s32.peak_torque), float(s64.peak_torque), rtol=64 * eps32)
    np.testing.assert_allclose(float(s32.work), float(s64.work), rtol=64 * eps32)


def test_presets_follow_the_requested_dtype():
    for dtype in (jnp.float32, jnp.float64):
        for tree in (params.soil_preset("loose", dtype), params.shovel_preset(dtype)):
            assert {x.dtype for x in jax.tree_util.tree_leaves(tree)} == {jnp.dtype(dtype)}


def test_second_call_with_same_shapes_does_not_retrace():
    traces = []

    @jax.jit
    def fn(soil, op):
        traces.append(1)  # runs once per trace
        c = torque_curve(ModelConfig(failure_angle="critical"), soil, params.shovel_preset(), op, 33)
        return summarize(c, soil, params.shovel_preset(), op).peak_torque

    a = fn(params.soil_preset("loose"), _op(25.0))
    b = fn(params.soil_preset("dense"), _op(35.0, 1.633))
    assert len(traces) == 1
    assert fn._cache_size() == 1
    assert float(a) != float(b)
