"""The paper's shovel written as a mesh against the analytic scoop: the same pose, the same
motion, the same contacts within the facets' sagitta."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.scenes import shovel as sh
from jaxregolith.scenes.shovel_body import ShovelBody
from jaxregolith.scenes.shovel_mesh import sagitta, shovel_mesh_wall, shovel_triangles

jax.config.update("jax_enable_x64", True)

# one xdist worker runs this module (--dist loadgroup): its first case pays half a minute of
# eager compiling that the others reuse (spread over two workers, two cases paid it)
pytestmark = pytest.mark.xdist_group("shovel-mesh")

R = 0.003


@pytest.fixture(scope="module")
def body():
    tool = sh.paper_shovel(math.radians(25.0), surface_z=0.04, pivot_xy=(0.1, 0.05))
    return ShovelBody(tool, jnp.asarray(0.5), jnp.asarray([1.0, 1.0, 0.0]),
                      theta_park=jnp.asarray(-math.radians(30.0)),
                      approach_speedup=jnp.asarray(5.0))


def test_the_mesh_lies_on_the_analytic_plates(body):
    v, f = shovel_triangles(body.shovel, n_arc=24)
    q = sh.to_local(body.shovel, 0.0, jnp.asarray(v))
    cp = sh.closest_points(body.shovel, q)
    gap = np.min(np.linalg.norm(np.asarray(cp - q[:, None, :]), axis=-1), axis=1)
    assert gap.max() < 1e-12  # every vertex is on a plate
    assert sagitta(body.shovel, 24) < 25e-6


@pytest.mark.parametrize("t", [0.1, 0.45, 0.5 + 0.3 / math.radians(10.0)])
def test_the_mesh_moves_and_touches_as_the_analytic_scoop(body, t):
    """Spheres around the scoop (inside, outside, at the edges) at a parked, an approaching and
    a turning time: the summed Hertz-shaped contact delta^1.5 n agrees to the sagitta, and the
    plate velocities and the rotation agree."""
    wall = shovel_mesh_wall(body, R, n_arc=48, n_slots=16)
    theta = float(body.theta(jnp.asarray(t)))
    rng = np.random.default_rng(1)
    L, phi = float(body.shovel.radius), float(body.shovel.arc_angle)
    n = 400
    ph = rng.uniform(-phi - 0.05, 0.05, n)
    r = rng.uniform(L - 0.06, L + 0.004, n)
    y = rng.uniform(-0.026, 0.026, n)
    q = np.stack([r * np.sin(ph), y, -r * np.cos(ph)], 1)
    # each centre moved to 0.98-1 R from its nearest plate, so that every sphere touches
    cp = np.asarray(sh.closest_points(body.shovel, jnp.asarray(q)))
    d = q[:, None, :] - cp
    k = np.argmin(np.linalg.norm(d, axis=-1), axis=1)
    near, off = cp[np.arange(n), k], d[np.arange(n), k]
    q = near + off / np.linalg.norm(off, axis=1, keepdims=True) * R * rng.uniform(0.98, 1.0, (n, 1))
    x = sh.from_local(body.shovel, theta, jnp.asarray(q))
    rad = jnp.full((n,), R)
    ta = jnp.asarray(t)
    slots, need = wall.assign_slots(wall.empty_slots(n), x, rad, ta)
    assert int(need) <= wall.n_slots
    cm = wall.contacts(x, rad, ta, slots)
    # the engine's one-pass path reuses the assignment's closest points: the same contacts
    s1, n1, c1 = wall.slot_contacts(wall.empty_slots(n), x, rad, ta)
    assert np.array_equal(np.asarray(s1), np.asarray(slots)) and int(n1) == int(need)
    for a, b in zip(c1, cm):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-15)
    ca = body.contacts(x, rad, ta)

    def hertz(c):
        on = c.valid & (c.overlap > 0)
        ov = jnp.where(on, c.overlap, 0.0)
        return np.asarray(jnp.sum((ov**1.5)[..., None] * c.normal, axis=1))

    # a sphere placed by one plate may sit deep in another at a corner: keep the overlaps a
    # DEM run has (below 2 % of R on every plate)
    real = np.asarray(jnp.max(jnp.where(ca.valid, ca.overlap, -1.0), axis=1)) <= 0.02 * R
    assert real.sum() > 0.7 * n
    fa, fm = hertz(ca)[real], hertz(cm)[real]
    assert np.all(np.linalg.norm(fa, axis=1) > 0)
    # delta^1.5 changes by at most 1.5 delta^0.5 * sagitta when the surface moves by the sagitta
    s = sagitta(body.shovel, 48)
    bound = 1.5 * math.sqrt(R) * s * 2 + 1e-12  # two plates at a corner
    assert np.max(np.linalg.norm(fm - fa, axis=1)) < bound
    # velocities at the contact points and the body rotation are the scoop's
    on = np.asarray(cm.valid & (cm.overlap > 0)) & real[:, None]
    v_ref = np.asarray(sh.point_velocity(body.shovel, theta, cm.point)) * (
        float(body._rate(ta)) / float(body.shovel.angular_speed) if bool(body.turning(ta)) else 0.0)
    np.testing.assert_allclose(np.asarray(cm.velocity)[on], v_ref[on], atol=1e-12)
    np.testing.assert_allclose(np.asarray(cm.angular_velocity)[on],
                               np.asarray(ca.angular_velocity)[:, :1].repeat(16, 1)[on], atol=1e-15)
