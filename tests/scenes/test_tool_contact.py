"""The scoop as an engine wall body: contact slots (normal, overlap, point, velocity)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.scenes.shovel_body import ShovelBody
from jaxregolith.scenes import shovel as sh
from jaxregolith.scenes.shovel_mesh import shovel_triangles

L, R = 0.205, 0.003


@pytest.fixture
def body():
    tool = sh.paper_shovel(math.radians(25.0), surface_z=0.04, pivot_xy=(0.1, 0.05))
    return ShovelBody(tool, jnp.asarray(0.5), jnp.asarray([0.2, 0.1, 0.0]))


def test_overlap_and_normal_on_cutting_plate(body):
    tool = body.shovel
    t = 0.5 + 0.3 / float(tool.angular_speed)  # theta = -alpha + 0.3
    theta = float(body.theta(jnp.asarray(t)))
    delta = 2e-5
    ph = -0.5 * float(tool.arc_angle)
    q = jnp.array([[(L - R + delta) * math.sin(ph), 0.0, -(L - R + delta) * math.cos(ph)]])
    x = sh.from_local(tool, theta, q)
    c = body.contacts(x, jnp.full((1,), R), jnp.asarray(t))
    assert c.normal.shape == (1, sh.N_PLATES, 3)
    assert float(c.overlap[0, 0]) == pytest.approx(delta, abs=1e-15)
    outward = np.asarray(sh.from_local(tool, theta, jnp.array([[math.sin(ph), 0, -math.cos(ph)]]))
                         - tool.pivot)[0]
    np.testing.assert_allclose(c.normal[0, 0], outward, atol=1e-12)  # from centre towards plate
    # the plate point moves with the rigid rotation, perpendicular to the radius, at omega L
    v = np.asarray(c.velocity[0, 0])
    assert np.linalg.norm(v) == pytest.approx(float(tool.angular_speed) * L, rel=1e-12)
    assert abs(np.dot(v, outward)) < 1e-15
    np.testing.assert_allclose(c.angular_velocity[0, 0], [0, -float(tool.angular_speed), 0])
    # other plates are apart
    assert np.all(np.asarray(c.overlap[0, 1:]) < 0)


def test_periodic_image_is_used(body):
    """A particle one period away in x sees the scoop exactly like its image."""
    tool = body.shovel
    t = jnp.asarray(0.5 + 0.2 / float(tool.angular_speed))
    theta = body.theta(t)
    x = sh.from_local(tool, theta, jnp.array([[0.0, 0.0, -(L - R + 1e-5)]]))
    shifted = x + jnp.array([0.2, -0.1, 0.0])
    c0 = body.contacts(x, jnp.full((1,), R), t)
    c1 = body.contacts(shifted, jnp.full((1,), R), t)
    np.testing.assert_allclose(c1.overlap, c0.overlap, atol=1e-15)
    np.testing.assert_allclose(c1.normal, c0.normal, atol=1e-12)
    # the contact point is reported next to the particle (its own image)
    np.testing.assert_allclose(c1.point - shifted[:, None, :], c0.point - x[:, None, :], atol=1e-14)


def test_tool_above_surface_before_start(body):
    """Before t_start the scoop is above the bed surface: no bed particle can touch it."""
    tool = body.shovel
    for t in (0.0, 0.25, 0.49):
        v, _ = shovel_triangles(tool, n_arc=24, theta=float(body.theta(jnp.asarray(t))))
        assert v[:, 2].min() > 0.04


def test_gradient_finite_on_the_plate(body):
    tool = body.shovel

    def f(q):
        x = sh.from_local(tool, 0.0, q)
        c = body.contacts(x, jnp.full((2,), R), jnp.asarray(0.5 + float(tool.entry_angle) / float(tool.angular_speed)))
        return jnp.sum(c.overlap) + jnp.sum(c.normal)

    q = jnp.array([[0.0, 0.0, -L], [0.0, 0.0, -(L - 3 * R)]])
    g = np.asarray(jax.grad(f)(q))
    assert np.all(np.isfinite(g)) and np.any(g != 0)


def test_shared_edge_counted_once(body):
    """A sphere just beyond the edge where the cutting plate meets a side plate touches the
    edge once, not once per plate."""
    tool = body.shovel
    t = jnp.asarray(0.5 + 0.2 / float(tool.angular_speed))
    theta = body.theta(t)
    ph = -0.3 * float(tool.arc_angle)
    off = (R - 1e-5) / math.sqrt(2.0)
    q = jnp.array([[(L + off) * math.sin(ph), 0.02 + off, -(L + off) * math.cos(ph)]])
    c = body.contacts(sh.from_local(tool, theta, q), jnp.full((1,), R), t)
    touching = np.asarray((c.overlap > 0) & c.valid)[0]
    assert touching.sum() == 1 and touching[0]
    assert float(c.overlap[0, 0]) == pytest.approx(1e-5, abs=1e-12)


def test_travel_bounds_every_plate_point_and_is_zero_while_parked():
    """``travel`` (the engine's wall lists rebuild before it reaches skin/2) bounds how far
    any point of the scoop moves: the arc at the digging radius; zero while parked, and
    through the approach's faster swing into the turn."""
    tool = sh.paper_shovel(math.radians(25.0), surface_z=0.04, pivot_xy=(0.1, 0.05))
    alpha, w = float(tool.entry_angle), float(tool.angular_speed)
    body = ShovelBody(tool, jnp.asarray(0.5), jnp.asarray([0.2, 0.1, 0.0]),
                      theta_park=jnp.asarray(-alpha - 0.1), approach_speedup=jnp.asarray(4.0))
    t_turn = 0.5 - 0.1 / (4.0 * w)  # leaves the parking angle
    assert float(body.travel(jnp.asarray(0.0), jnp.asarray(t_turn - 1e-3))) == 0.0
    t0, t1 = jnp.asarray(t_turn + 1e-3), jnp.asarray(0.6)
    arc = float(body.theta(t1) - body.theta(t0))
    assert arc == pytest.approx(4.0 * w * (0.5 - float(t0)) + w * 0.1, rel=1e-9)
    bound = float(body.travel(t0, t1))
    assert bound == pytest.approx(L * arc, rel=1e-12) and float(body.travel(t1, t0)) == bound
    # the plates' points (a mesh of the scoop) move by less, the tip by nearly as much
    th0, th1 = float(body.theta(t0)), float(body.theta(t1))
    verts = np.asarray(shovel_triangles(tool, 8, theta=th0)[0])
    q = sh.to_local(tool, th0, jnp.asarray(verts))
    moved = np.linalg.norm(np.asarray(sh.from_local(tool, th1, q)) - verts, axis=-1)
    assert np.max(moved) <= bound and np.max(moved) > 0.99 * bound
