"""Sphere-scoop contact: Hertz force law, action-reaction, torque sign about the pivot."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.dem import bodies
from jaxregolith.scenes import shovel as sh

L, R = 0.205, 0.003


@pytest.fixture
def setup():
    tool = sh.paper_shovel(math.radians(25.0), surface_z=0.0)
    mat = bodies.tool_material_from_table5(restitution=1.0)  # no damping: pure Hertz
    return tool, mat


def _one(tool, mat, q_local, theta=0.0, v=None):
    x = sh.from_local(tool, theta, jnp.asarray(q_local)[None])
    n = x.shape[0]
    v = jnp.zeros((n, 3)) if v is None else jnp.asarray(v)[None]
    m = jnp.full((n,), 2900.0 * 4 / 3 * math.pi * R**3)
    return bodies.shovel_contact(tool, theta, x, v, jnp.zeros((n, 3)), jnp.full((n,), R), m,
                                 jnp.zeros((n, sh.N_PLATES, 3)), 1e-5, mat)


def test_hertz_force_on_cutting_plate(setup):
    tool, mat = setup
    delta = 2e-5
    # sphere inside the scoop resting on the cutting plate at its middle, overlap delta
    ph = -0.5 * tool.arc_angle
    q = [(L - R + delta) * math.sin(ph), 0.0, -(L - R + delta) * math.cos(ph)]
    out = _one(tool, mat, q)
    f = np.asarray(out.particle_force[0])
    expected = 4.0 / 3.0 * float(mat.e_star) * math.sqrt(R) * delta**1.5
    # pushed towards the pivot (inwards), and the tool feels the opposite force
    radial = -np.array([math.sin(ph), 0, -math.cos(ph)])
    assert np.dot(f, radial) == pytest.approx(expected, rel=1e-12)
    # tangential: one step of the Mindlin spring dragged by the tool's surface speed omega L
    s_t = 8.0 * float(mat.g_star) * math.sqrt(R * delta)
    ft = f - np.dot(f, radial) * radial
    assert np.linalg.norm(ft) == pytest.approx(s_t * float(tool.angular_speed) * L * 1e-5, rel=1e-9)
    np.testing.assert_allclose(out.body_force, -f, rtol=1e-12)
    assert int(out.n_contacts) == 1
    # the radial part has no moment about the pivot axis; friction (lever L) and the rolling
    # resistance against the tool's spin (mu_r F_n R, constant-torque model) resist the rotation
    w = float(tool.angular_speed)
    roll = 0.5 * expected * R * w / math.sqrt(w * w + float(mat.rolling_eps) ** 2)
    assert float(out.body_torque[1]) == pytest.approx(np.linalg.norm(ft) * L + roll, rel=1e-9)


def test_soil_ahead_of_pushing_plate_resists_rotation(setup):
    tool, mat = setup
    Phi = float(tool.arc_angle)
    delta = 1e-5
    # sphere on the scoop's inside face of the pushing plate (the side facing the digging direction)
    rr = L - 0.02
    e = np.array([math.sin(-Phi), 0, -math.cos(-Phi)])
    t = np.array([math.cos(-Phi), 0, math.sin(-Phi)])  # direction of increasing phi
    q = rr * e + (R - delta) * t
    for theta in (-0.3, 0.0, 0.25):
        out = _one(tool, mat, q, theta)
        assert float(out.body_torque[1]) > 0  # resisting torque (positive = opposes the motion)
        fmag = 4.0 / 3.0 * float(mat.e_star) * math.sqrt(R) * delta**1.5
        w = float(tool.angular_speed)
        roll = 0.5 * fmag * R * w / math.sqrt(w * w + float(mat.rolling_eps) ** 2)
        assert float(out.body_torque[1]) == pytest.approx(fmag * rr + roll, rel=1e-9)


def test_no_contact_when_apart_and_history_cleared(setup):
    tool, mat = setup
    out = _one(tool, mat, [0.0, 0.0, -(L - 2 * R)])
    assert int(out.n_contacts) == 0
    np.testing.assert_array_equal(out.particle_force, 0.0)
    np.testing.assert_array_equal(out.history, 0.0)


def test_friction_capped_and_opposes_sliding(setup):
    tool, _ = setup
    mat = bodies.tool_material_from_table5(restitution=0.5)
    delta = 2e-5
    q = [0.0, 0.0, -(L - R + delta)]
    # particle at rest while the tool slides under it at omega L in +x
    out = _one(tool, mat, q, 0.0)
    f = np.asarray(out.particle_force[0])
    fn = abs(f[2])
    assert f[0] > 0  # dragged along with the tool
    assert abs(f[0]) <= 0.5 * 4.0 / 3.0 * float(mat.e_star) * math.sqrt(R) * delta**1.5 * (1 + 1e-12)
    assert fn > 0


def test_gradient_finite(setup):
    tool, mat = setup
    q = jnp.array([[0.0, 0.0, -(L - R + 1e-5)], [0.0, 0.0, -(L - 3 * R)]])

    def f(xx):
        x = sh.from_local(tool, 0.0, xx)
        n = 2
        out = bodies.shovel_contact(tool, 0.0, x, jnp.zeros((n, 3)), jnp.zeros((n, 3)),
                                    jnp.full((n,), R), jnp.full((n,), 1e-4),
                                    jnp.zeros((n, sh.N_PLATES, 3)), 1e-5, mat)
        return out.body_torque[1] + jnp.sum(out.particle_force**2)

    g = jax.grad(f)(q)
    assert np.all(np.isfinite(np.asarray(g)))
    assert np.any(np.asarray(g) != 0)
