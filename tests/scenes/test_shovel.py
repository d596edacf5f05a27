"""Shovel geometry and prescribed kinematics: exact checks against closed forms."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.excavation import kinematics
from jaxregolith.scenes import shovel as sh
from jaxregolith.scenes.shovel_mesh import shovel_triangles

L, W, LEN = 0.205, 0.04, 0.145


@pytest.fixture
def tool():
    return sh.paper_shovel(math.radians(25.0), surface_z=0.05, pivot_xy=(0.1, 0.02))


def test_pivot_height_and_entry_exit_on_surface(tool):
    a = math.radians(25.0)
    assert float(tool.pivot[2]) == pytest.approx(0.05 + L * math.cos(a), abs=1e-15)
    for theta in (-a, a):
        tip = np.asarray(sh.tip_position(tool, jnp.asarray(theta)))
        assert tip[2] == pytest.approx(0.05, abs=1e-15)
        assert tip[0] == pytest.approx(0.1 + L * math.sin(theta), abs=1e-15)
    tip0 = np.asarray(sh.tip_position(tool, jnp.asarray(0.0)))
    assert 0.05 - tip0[2] == pytest.approx(L * (1 - math.cos(a)), abs=1e-15)


def test_dimensions_come_from_table1():
    """The scenes' one source of the tool's size is Table 1 (data/tables), as the analytic
    model reads it."""
    from jaxregolith import params

    dims = sh.paper_dimensions()
    assert dims == (W, LEN, L)
    tool = params.shovel_preset()
    assert (float(tool.width), float(tool.length), float(tool.radius)) == tuple(dims)


def test_tip_on_circle_and_depth_formula(tool):
    th = jnp.linspace(-0.6, 0.6, 31)
    tip = sh.tip_position(tool, th)
    r = jnp.linalg.norm((tip - tool.pivot)[:, [0, 2]], axis=1)
    np.testing.assert_allclose(r, L, rtol=1e-14)
    a = float(tool.entry_angle)
    np.testing.assert_allclose(0.05 - tip[:, 2], L * (np.cos(th) - math.cos(a)), atol=1e-15)
    inside = np.abs(np.asarray(th)) <= a
    np.testing.assert_allclose((0.05 - tip[:, 2])[inside],
                               kinematics.depth(th, a, L)[inside], atol=1e-15)


def test_point_velocity_is_rigid_rotation(tool):
    """Finite difference of a body-fixed point's world position equals Omega x r."""
    q = jnp.array([[0.01, 0.005, -0.19], [0.0, 0.0, -L], [-0.05, -0.01, -0.17]])
    th, eps = 0.1, 1e-6
    w = float(tool.angular_speed)
    x0 = sh.from_local(tool, th - eps, q)
    x1 = sh.from_local(tool, th + eps, q)
    fd = (x1 - x0) / (2 * eps) * w
    np.testing.assert_allclose(sh.point_velocity(tool, th, sh.from_local(tool, th, q)), fd, atol=1e-9)
    # tip at theta = 0 moves in +x at omega L
    v = sh.point_velocity(tool, 0.0, sh.tip_position(tool, jnp.asarray(0.0)))
    np.testing.assert_allclose(v, [w * L, 0, 0], atol=1e-15)


def test_local_frame_round_trip(tool):
    x = jax.random.uniform(jax.random.PRNGKey(0), (50, 3), jnp.float64)
    for th in (-0.4, 0.0, 0.3):
        np.testing.assert_allclose(sh.from_local(tool, th, sh.to_local(tool, th, x)), x, atol=1e-15)
    # the tip in the shovel frame is (0, 0, -L) for every theta
    for th in (-0.4, 0.3):
        np.testing.assert_allclose(sh.to_local(tool, th, sh.tip_position(tool, jnp.asarray(th))),
                                   [0, 0, -L], atol=1e-15)


def test_closest_points_against_brute_force(tool):
    """Closest points on each plate agree with a dense sampling of that plate."""
    Phi, h, hw = LEN / L, 0.05, W / 2
    key = jax.random.PRNGKey(1)
    q = jnp.stack([jax.random.uniform(key, (200,), jnp.float64, -0.12, 0.08),
                   jax.random.uniform(jax.random.PRNGKey(2), (200,), jnp.float64, -0.05, 0.05),
                   jax.random.uniform(jax.random.PRNGKey(3), (200,), jnp.float64, -0.25, -0.13)], 1)
    cp = np.asarray(sh.closest_points(tool, q))
    u, v = np.meshgrid(np.linspace(0, 1, 161), np.linspace(0, 1, 81), indexing="ij")
    u, v = u.ravel(), v.ravel()
    ph = -Phi * u
    rr = (L - h) + h * u
    plates = [
        np.stack([L * np.sin(ph), -hw + 2 * hw * v, -L * np.cos(ph)], 1),
        np.stack([rr * np.sin(-Phi), -hw + 2 * hw * v, -rr * np.cos(-Phi)], 1),
    ]
    ph2, r2 = -Phi * v, (L - h) + h * u
    plates.append(np.stack([r2 * np.sin(ph2), -hw + 0 * u, -r2 * np.cos(ph2)], 1))
    plates.append(np.stack([r2 * np.sin(ph2), hw + 0 * u, -r2 * np.cos(ph2)], 1))
    qn = np.asarray(q)
    for k, pts in enumerate(plates):
        dist_brute = np.min(np.linalg.norm(qn[:, None, :] - pts[None], axis=-1), axis=1)
        dist = np.linalg.norm(qn - cp[:, k], axis=1)
        assert np.all(dist <= dist_brute + 1e-12)           # never farther than a sampled point
        # and no nearer than the sampling allows: half the diagonal of the coarsest sample cell
        res = 0.5 * math.hypot(LEN / 80 if k >= 2 else LEN / 160, W / 80 if k < 2 else 0.05 / 160)
        assert np.all(dist >= dist_brute - res)


def test_swept_distance_zero_inside_and_gradient_safe(tool):
    a = float(tool.entry_angle)
    x_in = sh.from_local(tool, 0.0, jnp.array([[0.0, 0.0, -(L - 0.01)]]))
    assert float(sh.swept_distance(tool, x_in, -a, a)[0]) == 0.0
    g = jax.grad(lambda x: sh.swept_distance(tool, x, -a, a).sum())(x_in)
    assert np.all(np.isfinite(np.asarray(g)))
    # a point straight above the pivot at distance D from the volume's y edge
    x_side = sh.from_local(tool, 0.0, jnp.array([[0.0, W / 2 + 0.03, -(L - 0.01)]]))
    assert float(sh.swept_distance(tool, x_side, -a, a)[0]) == pytest.approx(0.03, abs=1e-14)
    # a point below the tip circle at theta = 0, 0.02 below
    x_below = sh.from_local(tool, 0.0, jnp.array([[0.0, 0.0, -(L + 0.02)]]))
    assert float(sh.swept_distance(tool, x_below, -a, a)[0]) == pytest.approx(0.02, abs=1e-14)


def test_closest_points_gradient_safe_on_axis_and_on_plate(tool):
    q = jnp.array([[0.0, 0.0, 0.0], [0.0, 0.0, -L]])
    f = lambda q: jnp.sum(sh.closest_points(tool, q) ** 2)
    assert np.all(np.isfinite(np.asarray(jax.grad(f)(q))))


def test_inside_scoop(tool):
    Phi = LEN / L
    q = jnp.array([[(L - 0.02) * math.sin(-Phi / 2), 0.0, -(L - 0.02) * math.cos(Phi / 2)],
                   [0.0, W, -(L - 0.02)], [0.0, 0.0, -(L + 0.001)], [0.02, 0.0, -(L - 0.02)]])
    for th in (-0.3, 0.2):
        ins = np.asarray(sh.inside_scoop(tool, th, sh.from_local(tool, th, q)))
        assert ins.tolist() == [True, False, False, False]


def test_mesh_vertices_on_plates(tool):
    v, t = shovel_triangles(tool, n_arc=6, theta=0.1)
    assert t.shape[1] == 3 and t.max() < len(v)
    q = np.asarray(sh.to_local(tool, 0.1, jnp.asarray(v)))
    cp = np.asarray(sh.closest_points(tool, jnp.asarray(q)))
    d = np.min(np.linalg.norm(cp - q[:, None, :], axis=-1), axis=1)
    np.testing.assert_allclose(d, 0.0, atol=1e-14)


def test_digging_angle_reading():
    assert sh.entry_angle_from_digging_angle(math.radians(70.0)) == pytest.approx(math.radians(35.0))


def test_validation_messages():
    with pytest.raises(ValueError, match="entry_angle"):
        sh.paper_shovel(math.radians(85.0))


def test_the_scoops_reach_is_where_its_cutting_plate_meets_the_beds_top():
    """scoop_reach_x against the plate itself: the farthest x from the pivot at which the
    cutting plate (the tip's circle over the arc l behind the tip), anywhere in the sweep,
    comes within 2 r_max of the mean surface -- the reach a periodic bed must hold twice."""
    from jaxregolith.scenes import excavation as ex

    tool = sh.paper_dimensions()
    for alpha_deg, r_max in ((10.0, 3e-3), (25.0, 3.6e-3), (35.0, 1.8e-3)):
        a = math.radians(alpha_deg)
        phi_plate = tool.length / tool.radius
        thetas = np.linspace(-a, a, 201)
        phis = (thetas[:, None] - np.linspace(0.0, phi_plate, 2001)[None, :]).ravel()
        # height of the plate above the mean surface (the pivot stands R cos(alpha) above it)
        height = tool.radius * (math.cos(a) - np.cos(phis))
        near = height <= 2.0 * r_max
        reach = float(np.max(np.abs(tool.radius * np.sin(phis[near])))) + r_max
        assert ex.scoop_reach_x(a, r_max) == pytest.approx(reach, rel=2e-3), alpha_deg
        assert reach > tool.radius * math.sin(a) + 2 * r_max  # beyond the tip's own reach


def test_a_bed_shorter_than_twice_the_reach_is_refused():
    from dataclasses import replace

    from jaxregolith.errors import InputError
    from jaxregolith.scenes import excavation as ex

    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    assert scene.bed.length >= 2 * ex.scoop_reach_x(scene.entry_angle, scene.bed.radius_max)
    short = replace(scene, bed=replace(scene.bed, length=0.0912))  # the tiny bed before
    with pytest.raises(InputError, match=r"bed length = 0.0912 m is too short.*\+-0.06345 m") \
            as err:
        ex._check_fits(short)
    assert err.value.parameter == "bed_length" and err.value.valid_range == ">= 0.1269 m"


def test_the_approach_speed_is_checked_and_names_its_own_checkpoints():
    from jaxregolith.errors import InputError
    from jaxregolith.scenes import excavation as ex

    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    assert scene.approach_speedup == 1.0  # the ground test's one speed
    fast = ex.make_scene(10.0, 1524.0, "earth", "tiny", approach_speedup=5.0)
    assert fast.key() != scene.key()  # a checkpoint of one is not resumed as the other
    assert fast.bed_key() == scene.bed_key()  # the same bed
    with pytest.raises(InputError, match="approach_speedup") as err:
        ex.make_scene(10.0, 1524.0, "earth", "tiny", approach_speedup=0.5)
    assert err.value.parameter == "approach_speedup"
