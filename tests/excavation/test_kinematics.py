"""Kinematics of the swing-arm shovel, and the curve summary (peak, depth, work, swept volume)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

from jaxregolith import params
from jaxregolith.excavation import ModelConfig, kinematics, summarize, torque_curve

L = 0.205


@pytest.mark.parametrize("alpha_deg", [1.0, 25.0, 30.0, 35.0, 60.0, 89.0])
def test_depth_is_zero_at_entry_and_exit_and_max_at_bottom(alpha_deg):
    alpha = jnp.asarray(math.radians(alpha_deg))
    theta = kinematics.rotation_grid(alpha, 101)
    d = np.asarray(kinematics.depth(theta, alpha, L))
    assert d[0] == 0.0 and d[-1] == 0.0  # exactly
    assert np.all(d >= 0.0)
    d_max = L * (1 - math.cos(math.radians(alpha_deg)))
    assert d[50] == pytest.approx(d_max, rel=1e-14)
    assert float(kinematics.max_depth(alpha, L)) == pytest.approx(d_max, rel=1e-14)
    assert np.max(d) == pytest.approx(d_max, rel=1e-14)


def test_paper_depths_for_the_ground_test_entry_angles():
    """Notes: alpha = 25, 30, 35 deg give d_max of about 19, 27, 37 mm."""
    got = [1e3 * float(kinematics.max_depth(math.radians(a), L)) for a in (25, 30, 35)]
    assert np.round(got) == pytest.approx([19, 27, 37])


def test_tip_is_on_the_circle_and_on_the_surface_at_the_ends():
    alpha = math.radians(30.0)
    theta = kinematics.rotation_grid(jnp.asarray(alpha), 31)
    tip = np.asarray(kinematics.tip_position(theta, alpha, L))
    pivot = np.array([0.0, L * math.cos(alpha)])
    np.testing.assert_allclose(np.linalg.norm(tip - pivot, axis=-1), L, rtol=1e-14)
    assert abs(tip[0, 1]) < 1e-15 and abs(tip[-1, 1]) < 1e-15
    # depth is minus the tip's height
    np.testing.assert_allclose(-tip[:, 1], np.asarray(kinematics.depth(theta, alpha, L)), atol=1e-15)


@pytest.mark.parametrize("alpha_deg", [10.0, 30.0, 50.0])
def test_swept_area_matches_numerical_integration(alpha_deg):
    """Area between the surface and the arc: integral of d over x, x = L sin(theta)."""
    alpha = math.radians(alpha_deg)
    x_end = L * math.sin(alpha)

    def depth_of_x(x):
        theta = math.asin(x / L)
        return float(kinematics.depth(jnp.asarray(theta), alpha, L))

    area, _ = integrate.quad(depth_of_x, -x_end, x_end, epsabs=1e-14, epsrel=1e-12)
    assert float(kinematics.swept_area(jnp.asarray(alpha), L)) == pytest.approx(area, rel=1e-10)
    assert float(kinematics.swept_volume(jnp.asarray(alpha), L, 0.04)) == pytest.approx(
        0.04 * area, rel=1e-10
    )


def test_rake_laws():
    alpha = jnp.asarray(math.radians(30.0))
    theta = kinematics.rotation_grid(alpha, 11)
    entry = np.asarray(kinematics.rake_angle(theta, alpha, "entry"))
    np.testing.assert_array_equal(entry, math.radians(30.0))
    geo = np.asarray(kinematics.rake_angle(theta, alpha, "geometric", floor_deg=5.0))
    np.testing.assert_allclose(geo, np.hypot(np.asarray(theta), math.radians(5.0)), rtol=1e-15)
    assert geo[5] == pytest.approx(math.radians(5.0))  # the floor at theta = 0
    with pytest.raises(ValueError, match="rake law"):
        kinematics.rake_angle(theta, alpha, "vertical")


def test_summary_peak_depth_work_volume_mass():
    soil, tool = params.soil_preset("dense"), params.shovel_preset()
    op = params.Operation(math.radians(35.0), math.radians(10.0), 1.633).astype(None)
    cfg = ModelConfig()
    curve = torque_curve(cfg, soil, tool, op, 401)
    s = summarize(curve, soil, tool, op)
    torque, theta = np.asarray(curve.torque), np.asarray(curve.theta)
    assert float(s.peak_torque) == np.max(torque)
    assert float(s.peak_rotation) == theta[np.argmax(torque)]
    assert float(s.max_depth) == pytest.approx(L * (1 - math.cos(math.radians(35))), rel=1e-14)
    assert float(s.work) == pytest.approx(np.trapezoid(torque, theta), rel=1e-13)
    # The trapezoid work converges to the integral of T d(theta) (finer grid, Richardson-free).
    fine = torque_curve(cfg, soil, tool, op, 20001)
    assert float(s.work) == pytest.approx(
        float(summarize(fine, soil, tool, op).work), rel=1e-4
    )
    area = L**2 * (2 * math.radians(35) - math.sin(2 * math.radians(35))) / 2
    assert float(s.swept_volume) == pytest.approx(0.04 * area, rel=1e-14)
    assert float(s.swept_mass) == pytest.approx(1430.0 * 0.04 * area, rel=1e-14)
