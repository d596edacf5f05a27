"""The triangle-mesh wall: closest points against an independent reference, a flat mesh against
the plane wall, continuity over convex edges and vertices, gradients, slots that keep their
triangle, overflow reported, bad meshes named."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxregolith import dem
from jaxregolith.dem import driver
from jaxregolith.dem.mesh import check_mesh, closest_point
from jaxregolith.dem.mesh_wall import mesh_wall
from jaxregolith.dem.motion import RigidMotion
from jaxregolith.errors import InputError

jax.config.update("jax_enable_x64", True)

R = 1e-3


def _reference_closest(p, a, b, c):
    """Independent float64 reference: the projection if it falls inside the triangle
    (barycentric coordinates by least squares), else the nearest of the three segments."""
    e1, e2 = b - a, c - a
    m = np.stack([e1, e2], axis=1)
    uv = np.linalg.lstsq(m, p - a, rcond=None)[0]
    if uv[0] >= 0 and uv[1] >= 0 and uv.sum() <= 1:
        return a + m @ uv
    best = None
    for s, e in ((a, b), (b, c), (c, a)):
        t = np.clip(np.dot(p - s, e - s) / np.dot(e - s, e - s), 0.0, 1.0)
        q = s + t * (e - s)
        if best is None or np.sum((p - q) ** 2) < np.sum((p - best) ** 2):
            best = q
    return best


def test_closest_point_matches_an_independent_reference():
    rng = np.random.default_rng(3)
    tri = rng.normal(size=(200, 3, 3))
    p = rng.normal(size=(200, 3)) * 2.0
    got, region = closest_point(jnp.asarray(p), *(jnp.asarray(tri[:, k]) for k in range(3)))
    ref = np.array([_reference_closest(p[i], *tri[i]) for i in range(200)])
    np.testing.assert_allclose(np.asarray(got), ref, atol=1e-12)
    assert set(np.unique(np.asarray(region))) <= set(range(7))
    assert np.any(np.asarray(region) == 0) and np.any(np.asarray(region) >= 4)


def _square(half=0.05):
    v = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_flat_two_triangle_mesh_pushes_as_the_plane_wall():
    """Spheres sliding and bouncing on a floor, one on the shared diagonal: the mesh floor gives
    the plane floor's trajectories to round-off (the springs carry over the diagonal)."""
    v, f = _square()
    wall = mesh_wall(v, f, radius_max=R, material="floor")
    params = dem.table5_params(2900.0)
    rng = np.random.default_rng(0)
    n = 6
    pos = np.c_[rng.uniform(-0.02, 0.02, (n, 2)), np.full(n, R)]
    pos[0, :2] = (0.001, 0.001)  # on the diagonal, sliding across it
    vel = np.c_[rng.normal(0, 0.05, (n, 2)), np.zeros(n)]
    vel[0, :2] = (0.05, -0.05)
    parts = dem.make_particles(jnp.asarray(pos), radius=R, vel=jnp.asarray(vel))
    box = dem.Box(lo=(-0.05, -0.05, -0.01), hi=(0.05, 0.05, 0.05), periodic=(False,) * 3)
    cfg = dem.make_config(2e-7, box, parts.radius, params, rolling="epsd")
    out = {}
    for name, w in (("plane", dem.floor(0.0)), ("mesh", wall)):
        st = dem.init_state(parts, params, cfg, (w,))
        out[name] = dem.simulate(st, params, cfg, (w,), n_steps=1500, chunk=1500)
    a, b = out["plane"].state.particles, out["mesh"].state.particles
    assert np.max(np.abs(out["plane"].outputs.wall_force[:, 0, :2])) > 1e-6  # friction acted
    np.testing.assert_allclose(np.asarray(b.pos), np.asarray(a.pos), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(b.vel), np.asarray(a.vel), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(out["mesh"].outputs.wall_force, out["plane"].outputs.wall_force,
                               rtol=1e-9, atol=1e-12)


def _cube_corner():
    """The top, front and right faces around the corner (0, 0, 0) of the cube [-1, 0]^3 x s:
    two convex edges along x and y and a convex vertex, each face as two triangles."""
    s = 0.01
    v = np.array([[0, 0, 0], [-s, 0, 0], [-s, -s, 0], [0, -s, 0],          # top z = 0
                  [-s, 0, -s], [0, 0, -s], [0, -s, -s]], float)            # down the sides
    f = np.array([[0, 1, 2], [0, 2, 3],                                    # top, normal +z
                  [0, 5, 4], [0, 4, 1],                                    # y = 0 face, +y
                  [0, 3, 6], [0, 6, 5]])                                   # x = 0 face, +x
    return v, f


def _hertz_sum(wall, pos, slots=None):
    """sum over counted contacts of delta^1.5 n (the shape of the Hertz force), for one sphere."""
    pos = pos[None, :]
    rad = jnp.full((1,), R)
    if slots is None:
        slots, _ = wall.assign_slots(wall.empty_slots(1), pos, rad, 0.0)
    c = wall.contacts(pos, rad, 0.0, slots)
    on = (c.valid & (c.overlap > 0))[0]
    ov = jnp.where(on, c.overlap[0], 1.0)  # double where: d^2/dx^2 of 0^1.5 is not finite
    return jnp.sum(jnp.where(on, ov**1.5, 0.0)[:, None] * c.normal[0], axis=0)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_force_is_continuous_over_a_convex_edge_and_vertex(dtype):
    """A sphere carried over the top face, around the x-edge, down the side face, and over the
    vertex: the summed contact is the block's own, delta^1.5 along the line from the block's
    closest point (the clamp of the centre to the block, an independent reference) --
    counted once at every edge and vertex, continuous throughout."""
    v, f = _cube_corner()
    s = 0.01
    wall = mesh_wall(v, f, radius_max=R, dtype=dtype)
    h = 0.9 * R
    phi = np.linspace(0, np.pi / 2, 41)
    a = np.linspace(0.003, 0.0, 10)
    x0 = -0.005
    top = np.stack([np.full_like(a, x0), -a, np.full_like(a, h)], 1)
    around = np.stack([np.full_like(phi, x0), h * np.sin(phi), h * np.cos(phi)], 1)
    side = np.stack([np.full_like(a, x0), np.full_like(a, h), -a[::-1]], 1)
    over = np.stack([h * np.sin(phi) * np.cos(0.6), h * np.sin(phi) * np.sin(0.6),
                     h * np.cos(phi)], 1)
    slide = np.stack([np.linspace(-0.004, 0.0008, 30), np.full(30, -0.002), np.full(30, h)], 1)
    path = np.concatenate([top, around, side, over, slide])
    forces = np.asarray(jax.jit(jax.vmap(lambda x: _hertz_sum(wall, x)))(jnp.asarray(path, dtype)))
    gap = path - np.clip(path, -s, 0.0)
    dist = np.linalg.norm(gap, axis=1)
    expect = np.maximum(R - dist, 0.0)[:, None] ** 1.5 * (-gap / dist[:, None])
    tol = 1e-9 if dtype == jnp.float64 else 3e-4
    np.testing.assert_allclose(forces, expect, rtol=tol, atol=tol * (0.1 * R) ** 1.5)


def test_gradients_are_finite_and_match_finite_differences_at_every_region():
    v, f = _cube_corner()
    wall = mesh_wall(v, f, radius_max=R)
    h = 0.9 * R
    face = jnp.array([-0.004, -0.003, h])
    edge = jnp.array([-0.004, 0.6 * h, 0.8 * h])
    vertex = jnp.array([0.5 * h, 0.5 * h, np.sqrt(0.5) * h])
    pts = jnp.stack([face, edge, vertex])
    slots, _ = wall.assign_slots(wall.empty_slots(3), pts, jnp.full((3,), R), 0.0)
    weights = jnp.array([1.0, 2.0, 3.0])

    def g(x):  # the three regions at once: one compile
        one = lambda y, s: jnp.sum(_hertz_sum(wall, y, s[None]) * weights)  # noqa: E731
        return jnp.sum(jax.vmap(one)(x, slots) * jnp.array([1.0, -0.5, 0.25]))

    check_grads(jax.jit(g), (pts,), order=2, modes=("rev",), eps=1e-7)
    # exactly on an edge, a vertex and the surface (distance 0): finite values and gradients
    points = jnp.array([[-0.004, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.004, -0.003, 0.0]])
    for dt in (jnp.float64, jnp.float32):
        w = mesh_wall(v, f, radius_max=R, dtype=dt)
        val_grad = jax.jit(jax.vmap(jax.value_and_grad(lambda y: jnp.sum(_hertz_sum(w, y)))))
        val, gr = val_grad(points.astype(dt))
        assert np.all(np.isfinite(np.asarray(gr))) and np.all(np.isfinite(np.asarray(val)))


def test_slots_keep_their_triangle_while_in_reach():
    """A sphere sliding over a finely meshed floor: every triangle it meets keeps one slot from
    the step it comes within reach to the step it leaves."""
    n = 12
    xs = np.linspace(-0.01, 0.01, n + 1)
    vv = np.array([[x, y, 0.0] for y in xs for x in xs])
    k = lambda i, j: j * (n + 1) + i  # noqa: E731
    f = np.array([t for j in range(n) for i in range(n) for t in
                  ([k(i, j), k(i + 1, j), k(i + 1, j + 1)], [k(i, j), k(i + 1, j + 1), k(i, j + 1)])])
    wall = mesh_wall(vv, f, radius_max=R, n_slots=16, material="floor")
    rad = jnp.full((1,), R)
    slots = wall.empty_slots(1)
    where = {}
    assign = jax.jit(lambda s, x: wall.assign_slots(s, x, rad, 0.0))
    for x in np.linspace(-0.006, 0.006, 150):
        slots, need = assign(slots, jnp.array([[x, 0.3 * x, 0.9 * R]]))
        assert int(need) <= 16
        s = np.asarray(slots[0])
        for slot, tri in enumerate(s):
            if tri < wall.n_triangles:
                assert where.setdefault(int(tri), slot) == slot
        for tri in [t for t in where if t not in s]:
            del where[tri]  # left reach: it may come back in any slot
    assert len(where) > 0
    assert assign._cache_size() == 1  # one compile for every position and assignment


def _fold(h=0.05):
    """A V-shaped fold along y: two faces at +-45 degrees meeting at x = 0, z = 0; a sphere at
    (0, 0, 0.99 R sqrt 2) is just inside both faces, each touched inside (not on the crease)."""
    v = np.array([[-h, -h, h], [-h, h, h], [0.0, -h, 0.0], [0.0, h, 0.0], [h, -h, h], [h, h, h]])
    return v, np.array([[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])


def test_slot_overflow_stops_the_run_with_what_to_do():
    # a sphere touching two faces inside them (on a flat mesh's shared edge, which face has it
    # is a matter of round-off)
    v, f = _fold()
    wall = mesh_wall(v, f, radius_max=R, n_slots=1, material="floor")
    params = dem.table5_params(2900.0)
    parts = dem.make_particles(jnp.array([[0.0, 0.0, 0.99 * R * math.sqrt(2.0)]]), radius=R)
    box = dem.Box(lo=(-0.1, -0.1, -0.05), hi=(0.1, 0.1, 0.1), periodic=(False,) * 3)
    cfg = dem.make_config(2e-7, box, parts.radius, params)
    st = dem.init_state(parts, params, cfg, (wall,))  # the priming step counts the need
    with pytest.raises(driver.SlotOverflowError, match="n_slots >= 2"):
        driver._check_slot_overflow(st, (wall,))  # what simulate calls after every chunk


def test_rigid_motion_velocity_is_the_derivative_of_the_pose():
    m = RigidMotion.make(pivot=(0.1, 0.0, 0.2), axis=(0.0, 1.0, 0.0), angular_speed=0.7,
                         velocity=(0.01, 0.0, -0.02), t_start=0.5, duration=2.0, theta0=0.3)
    p = jnp.array([0.15, 0.02, 0.05])
    world = lambda t: m.pose(t)[0] @ p + m.pose(t)[1]  # noqa: E731
    for t in (0.2, 1.0, 3.0):  # waiting, moving, stopped
        fd = (world(t + 1e-6) - world(t - 1e-6)) / 2e-6
        np.testing.assert_allclose(np.asarray(m.point_velocity(world(t), t)), np.asarray(fd),
                                   atol=1e-8)


def test_bad_meshes_are_named():
    v, f = _square()
    with pytest.raises(InputError, match="degenerate triangle.*e.g. 2"):
        check_mesh(np.r_[v, v[:1]], np.r_[f, [[0, 4, 1]]])
    with pytest.raises(InputError, match="repeat an earlier one.*2"):
        check_mesh(v, np.r_[f, [[2, 1, 0]]])
    with pytest.raises(InputError, match="non-manifold"):
        check_mesh(np.r_[v, [[0.0, 0.0, 1.0]]], np.r_[f, [[0, 2, 4]]])
    with pytest.raises(InputError, match="non-finite"):
        check_mesh(np.r_[v[:3], [[np.nan, 0, 0]]], f)


def test_meshes_load_from_stl_and_obj_in_metres_or_with_a_scale(tmp_path):
    from jaxregolith.io.mesh import load_mesh, write_mesh

    v, f = _cube_corner()
    for suffix in (".stl", ".obj"):
        path = tmp_path / f"corner{suffix}"
        write_mesh(path, v * 1e4, f)  # a file in tenths of a millimetre: 100 "m" across
        with pytest.raises(InputError, match="read as metres"):
            load_mesh(path)
        with pytest.raises(InputError, match="positive number of metres"):
            load_mesh(path, scale=-1.0)
        vv, ff = load_mesh(path, scale=1e-4)
        assert len(vv) == len(v) and len(ff) == len(f)  # the STL's corners merged
        tri = np.sort(np.round(vv[ff], 12).reshape(len(ff), -1), axis=0)
        np.testing.assert_allclose(tri, np.sort(np.round(v[f], 12).reshape(len(f), -1), axis=0))
    with pytest.raises(InputError, match="does not exist"):
        load_mesh(tmp_path / "missing.stl")


def test_more_contacts_than_n_active_stops_the_run_and_the_compacted_law_is_exact():
    """A sphere in a concave fold touches both faces: with n_active = 1 the run stops (never a
    silently missed contact); with n_active = 2 the forces equal those of the law over every
    slot (n_active = n_slots)."""
    v, f = _fold()
    params = dem.table5_params(2900.0)
    z = 0.99 * R * math.sqrt(2.0)  # just inside both faces
    parts = dem.make_particles(jnp.array([[0.0, 0.0, z]]), radius=R)
    box = dem.Box(lo=(-0.1, -0.1, -0.05), hi=(0.1, 0.1, 0.1), periodic=(False,) * 3)
    cfg = dem.make_config(2e-7, box, parts.radius, params)
    out = {}
    for k in (1, 2, 8):
        wall = mesh_wall(v, f, radius_max=R, n_slots=8, n_active=k, material="floor")
        st = dem.init_state(parts, params, cfg, (wall,))
        if k == 1:
            with pytest.raises(driver.SlotOverflowError, match="n_active >= 2"):
                driver._check_slot_overflow(st, (wall,))
            continue
        out[k] = dem.simulate(st, params, cfg, (wall,), n_steps=50, chunk=50)
    # the same law over fewer slots: equal to round-off. The two faces' forces may be summed in
    # another order (the compiler's choice): their x parts, +-0.05 N, cancel to 1e-16 N either
    # way and the sphere's x and y, zero by symmetry, are +-1e-22 m; a contact lost or counted
    # twice would differ by the whole 0.05 N
    pos2, pos8 = np.asarray(out[2].state.particles.pos), np.asarray(out[8].state.particles.pos)
    np.testing.assert_allclose(pos2, pos8, rtol=0, atol=4 * np.spacing(np.abs(pos8).max()))
    f2, f8 = np.asarray(out[2].outputs.wall_force), np.asarray(out[8].outputs.wall_force)
    np.testing.assert_allclose(f2, f8, rtol=0, atol=1e-13 * np.abs(f8).max())
    assert out[2].outputs.wall_force[0, 0, 2] < 0  # pushed up by both faces: the fold is pushed down
