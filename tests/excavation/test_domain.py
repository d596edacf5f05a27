"""Where the models apply: concrete out-of-domain input raises from the model functions
themselves, the tool's geometry limit, the paper's tested range, and the separable form of the
paper model that calibration uses (public names of jaxregolith.excavation)."""

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import params
from jaxregolith.errors import InputError
from jaxregolith.excavation import (
    ModelConfig,
    check_geometry,
    check_inputs,
    depth_coefficients,
    is_separable,
    kinematics,
    max_entry_angle,
    max_friction_angle,
    response,
    extrapolation_notes,
    torque_curve,
)


def _op(alpha_deg):
    return params.Operation(math.radians(alpha_deg), math.radians(10.0), 9.8).astype(None)


@pytest.mark.parametrize("alpha_deg", [120.0, -30.0, 90.0, 0.0])
def test_concrete_entry_angle_outside_the_domain_raises(alpha_deg):
    """Issue 17 item 5: torque_curve and response raise (they used to return NaN)."""
    soil, tool = params.soil_preset("medium"), params.shovel_preset()
    with pytest.raises(InputError, match=rf"entry_angle = {alpha_deg:g} deg is outside the valid range \(0, 90\) deg") as e:
        torque_curve(ModelConfig(), soil, tool, _op(alpha_deg), 11)
    assert e.value.parameter == "entry_angle" and e.value.valid_range == "(0, 90) deg"
    with pytest.raises(InputError, match="entry_angle"):
        response(ModelConfig(), soil, tool, _op(alpha_deg), jnp.zeros(3))


def test_traced_entry_angle_still_gives_nan_with_zero_gradient():
    soil, tool = params.soil_preset("medium"), params.shovel_preset()

    def total(alpha):
        op = params.Operation(alpha, jnp.asarray(0.17), jnp.asarray(9.8))
        return jnp.sum(torque_curve(ModelConfig(), soil, tool, op, 11).torque)

    for deg in (120.0, -30.0):
        a = jnp.asarray(math.radians(deg))
        assert np.isnan(float(jax.jit(total)(a)))
        assert float(jax.jit(jax.grad(total))(a)) == 0.0


def test_geometry_limit_from_the_plate_length():
    """L (1 - cos alpha) = l at the limit: the plate's upper end at the surface at theta = 0."""
    tool = params.shovel_preset()
    lim = max_entry_angle(tool)
    L, l = float(tool.radius), float(tool.length)
    assert float(kinematics.max_depth(lim, L)) == pytest.approx(l, rel=1e-12)
    assert math.degrees(lim) == pytest.approx(72.98, abs=0.01)
    check_geometry(tool, lim)  # at the limit: allowed
    check_geometry(tool, np.radians([20.0, 40.0, 72.9]))
    with pytest.raises(InputError, match=r"--entry-angle 89 deg cuts 201 mm deep .* plate \(l = 145 mm\)"):
        check_geometry(tool, math.radians(89.0), name="--entry-angle")


def test_extrapolation_notes_follow_table1():
    tool = params.shovel_preset()
    assert extrapolation_notes(tool, math.radians(30.0)) == []
    assert extrapolation_notes(tool, np.radians([20.0, 40.0])) == []
    (note,) = extrapolation_notes(tool, math.radians(60.0))
    assert "outside the paper's tested entry angles 20-40 deg" in note
    assert "deepest cut 102 mm is beyond the tested depths (0-50 mm)" in note
    assert "tested entry angles" in extrapolation_notes(tool, math.radians(15.0))[0]


@pytest.mark.parametrize("rule", ["paper", "passive", "critical"])
def test_max_friction_angle_is_the_check_inputs_bound(rule):
    """Just inside it check_inputs accepts, just outside it refuses (the same fact, one place)."""
    config = ModelConfig(failure_angle=rule)
    alpha, delta = math.radians(35.0), math.radians(32.0)
    phi = float(max_friction_angle(config, alpha, delta))
    tool, op = params.shovel_preset(), _op(35.0)
    soil = params.soil_preset("medium")
    if phi < math.radians(60.0):
        check_inputs(config, replace(soil, friction_angle=phi - 1e-9), tool, op)
        with pytest.raises(InputError, match="wedge angle"):
            check_inputs(config, replace(soil, friction_angle=phi + 1e-9), tool, op)


def test_depth_coefficients_reproduce_the_curve():
    """T(theta) = k2 d^2 + k1 d with per-sweep k2, k1 equals the engine's response to 1e-13."""
    config = ModelConfig()
    assert is_separable(config)
    soil, tool = params.soil_preset("dense"), params.shovel_preset()
    op = params.Operation(math.radians(35.0), math.radians(10.0), 1.633).astype(None)
    curve = torque_curve(config, soil, tool, op, 41)
    c = depth_coefficients(config, soil, tool, op)
    d = np.asarray(curve.depth)
    np.testing.assert_allclose(float(c.k2) * d**2 + float(c.k1) * d, np.asarray(curve.torque),
                               rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(float(c.k1) * d, np.asarray(curve.t2), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("config", [ModelConfig(failure_angle="critical"),
                                    ModelConfig(rake_law="geometric"),
                                    ModelConfig(model="swick-perumpral")])
def test_depth_coefficients_refuse_non_separable_models(config):
    assert not is_separable(config)
    with pytest.raises(InputError, match="not k2 d\\^2 \\+ k1 d"):
        depth_coefficients(config, params.soil_preset("medium"), params.shovel_preset(), _op(30.0))
