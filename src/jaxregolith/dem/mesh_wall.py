"""A triangle-mesh wall with a prescribed rigid motion: a CAD tool in the engine.

:class:`MeshWall` is a wall of the engine (:class:`~jaxregolith.dem.boundaries.Wall`) with
*slots that remember their triangle*: each particle has ``n_slots`` contact slots, and slot
``s`` holds one triangle id (or none) from step to step. The engine keeps the slots in the
state (``DEMState.wall_slots``) and, every step, calls :meth:`MeshWall.slot_contacts`
(:meth:`MeshWall.assign_slots`, then the contacts from the same closest points):

1. a slot keeps its triangle while the particle is within reach of it (its surface distance
   below ``radius + reach``), so the Mindlin and rolling springs of a lasting contact stay
   with their triangle, as LIGGGHTS' per-triangle contact history does;
2. the triangles newly within reach -- the candidates are the triangles listed in the
   particle's cell of a grid over the mesh (:class:`~jaxregolith.dem.mesh.MeshGrid`), so the
   cost is in contacts, not particles x triangles -- take the free slots in order;
3. ``needed`` counts the triangles within reach; more than ``n_slots`` is an overflow, which
   the driver reports (never silent): build the wall with more slots.

A slot that changes triangle starts with zero springs.

**Counting a contact once.** Where triangles meet, a sphere near a shared edge or vertex finds
that feature on every triangle around it. A contact whose closest point is on an edge or a
vertex is dropped when another slot of the same particle holds a triangle whose contact
feature contains it (an edge inside a face, a vertex inside an edge or face: that triangle is
at least as close), or the same feature on a triangle of lower id, or a closer contact on a
coplanar triangle (a flat region meshed with many triangles is one surface, whose closest point
is the one contact); and any two contacts of one
particle at the same point (within sqrt(eps) radii: a shared edge that rounding put inside
both faces) count once, on the lower triangle id. So a flat mesh pushes
exactly as a plane, the force is continuous as a sphere slides over a convex edge or vertex
(edge contact when beyond both faces, face contact otherwise), and a concave corner pushes from
both faces. (Crossing from one triangle's face to its neighbour's, the springs restart on the
new triangle, as in LIGGGHTS.)

Periodic boxes: positions are taken to the minimum image about the mesh's centre, or a point
the caller names (``period`` > 0 along periodic directions); the tool itself is not periodic,
and every particle it can touch must lie within half a period of that point.

Everything is a pure, differentiable function of the positions (a centre exactly on the
surface takes the triangle's normal; no NaN at edges or vertices, in value or gradient).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.boundaries import WallContact, minimum_image
from jaxregolith.dem.mesh import FACE, build_grid, check_mesh, closest_point, feature_vertices
from jaxregolith.dem.motion import RigidMotion
from jaxregolith.errors import InputError

__all__ = ["MeshWall", "mesh_wall", "carry_springs"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MeshWall:
    """A rigid triangle mesh moving as ``motion`` (build it with :func:`mesh_wall`).

    Attributes:
      tri: [F + 1, 3, 3] each triangle's vertices in the body frame [m] (row F: a far-away
        point, the empty slot's triangle). faces: [F + 1, 3] vertex ids (row F: -3, -4, -5).
      normals: [F + 1, 3] unit normals (v1 - v0) x (v2 - v0) / |.|.
      centre: [3] the point, in the body frame [m], periodic images are taken about (the
        particles' minimum image about where it is now): the mesh's centre, or a point whose
        distance to every particle the tool can touch stays below half the period (the
        shovel's pivot).
      grid_origin: [3], grid_cell: cell size [m], grid_cells: [cells, C] triangle ids.
      motion: :class:`~jaxregolith.dem.motion.RigidMotion` (or any pytree with its methods).
      period: [3] box periods [m] along periodic directions, 0 along the others.
      reach: [m] how far beyond touching a triangle stays in a slot (covers JKR's range and a
        step's motion; the grid's padding is ``r_max + reach``).
      torque_center: [3] point the reported torque is taken about [m].
      grid_dims: static (3 ints). n_slots: static, slots per particle. n_active: static, the
        most slots of a particle in contact at once (the contact law runs on these only; more
        stops the run, as a slot overflow does). material: static key
        into ``params.walls``. candidates, ref_pos, slack: optional particle list (the
        engine's ``Wall.candidates``).
    """

    tri: jax.Array
    faces: jax.Array
    normals: jax.Array
    centre: jax.Array
    grid_origin: jax.Array
    grid_cell: jax.Array
    grid_cells: jax.Array
    motion: RigidMotion
    period: jax.Array
    reach: jax.Array
    torque_center: jax.Array
    grid_dims: tuple = field(default=(1, 1, 1), metadata=dict(static=True))
    n_slots: int = field(default=8, metadata=dict(static=True))
    n_active: int = field(default=4, metadata=dict(static=True))
    material: str = field(default="tool", metadata=dict(static=True))
    candidates: jax.Array | None = None
    ref_pos: jax.Array | None = None
    slack: jax.Array | None = None

    def carry_springs(self, wc, hist_t, hist_r, radius):
        """:func:`carry_springs` (the engine calls it before the contact laws)."""
        return carry_springs(wc, hist_t, hist_r, radius)

    @property
    def n_triangles(self) -> int:
        return int(self.tri.shape[0]) - 1

    def empty_slots(self, n: int):
        """[n, n_slots] int32: no triangle in any slot."""
        return jnp.full((n, self.n_slots), self.n_triangles, jnp.int32)

    def _body_coords(self, pos, t):
        rot, c = self.motion.pose(t)
        centre_w = rot @ self.centre + c
        x = centre_w + minimum_image(pos - centre_w, self.period)
        return x, (x - c) @ rot, rot, c

    def _distance(self, q, ids):
        """Surface distance [..., S] from body-frame centres q [..., 3] to triangles ``ids``."""
        t = self.tri[ids]                                                  # [N, S, 3, 3]
        cp, region = closest_point(q[:, None, :], t[..., 0, :], t[..., 1, :], t[..., 2, :])
        d2 = jnp.sum((cp - q[:, None, :]) ** 2, axis=-1)
        return d2, cp, region

    def assign_slots(self, prev, pos, radius, t):
        """The slots' triangles at time ``t`` (module docstring). ``prev`` [N, S] int32.

        Returns (slots [N, S] int32, needed: the most triangles any particle had within reach).
        """
        _, q, _, _ = self._body_coords(pos, t)
        slots, needed, _ = self._assign(prev, q, radius)
        return slots, needed

    def slot_contacts(self, prev, pos, radius, t):
        """:meth:`assign_slots` and :meth:`contacts` in one pass (what the engine calls each
        step): the closest points found while assigning are the contacts' own, not found
        twice. Returns (slots, needed, WallContact)."""
        body = self._body_coords(pos, t)
        slots, needed, geom = self._assign(prev, body[1], radius)
        return slots, needed, self._contacts(pos, radius, t, slots, body, geom)

    def _assign(self, prev, q, radius):
        """Slots, need, and the slots' (d2, closest point, region) in the body frame."""
        f = self.n_triangles
        reach2 = (radius + self.reach) ** 2                                 # [N]
        dims = jnp.asarray(self.grid_dims, jnp.int32)
        ijk = jnp.floor((q - self.grid_origin) / self.grid_cell).astype(jnp.int32)
        inside = jnp.all((ijk >= 0) & (ijk < dims), axis=1)
        ijk = jnp.clip(ijk, 0, dims - 1)
        flat = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        cand = jnp.where(inside[:, None], self.grid_cells[flat], f)         # [N, C]
        # every triangle within reach of a particle is listed in the particle's cell (the
        # grid pads each triangle's box by r_max + reach), so the candidates' closest points
        # are the only ones needed: a slot keeps its triangle if it is a candidate within reach
        d2_c, cp_c, reg_c = self._distance(q, cand)
        near = (cand < f) & (d2_c < reach2[:, None])                        # [N, C]
        held = ((prev[:, :, None] == cand[:, None, :]) & near[:, None, :]
                & (prev < f)[:, :, None])                                   # [N, S, C]
        keep = jnp.any(held, axis=2)
        kept = jnp.where(keep, prev, f)
        is_new = near & ~jnp.any(held, axis=1)
        free = kept == f
        rank_new = jnp.cumsum(is_new, axis=1) - 1
        rank_free = jnp.cumsum(free, axis=1) - 1
        match = (free[:, :, None] & is_new[:, None, :]
                 & (rank_free[:, :, None] == rank_new[:, None, :]))         # [N, S, C]
        filled = jnp.any(match, axis=2)
        # each slot's candidate (kept or filled: at most one per slot), gathered by index
        sel = held | match                                                  # [N, S, C]
        occupied = keep | filled
        src = jnp.argmax(sel, axis=2).astype(jnp.int32)                     # [N, S]
        fill = jnp.take_along_axis(cand, src, axis=1)
        slots = jnp.where(filled, fill, kept).astype(jnp.int32)
        needed = jnp.max(jnp.sum(near, axis=1), initial=0)

        def pick(xc, xf):
            """The slots' values of a candidate array (the empty slot's: ``xf``, what
            _distance gives for triangle F, its far vertex in region 4)."""
            extra = (1,) * (xc.ndim - 2)
            got = jnp.take_along_axis(xc, src.reshape(src.shape + extra), axis=1)
            return jnp.where(occupied.reshape(occupied.shape + extra), got, xf)

        cp_far = jnp.broadcast_to(self.tri[f, 0], q.shape[:1] + (self.n_slots, 3))
        d2_far = jnp.sum((cp_far - q[:, None, :]) ** 2, axis=-1)
        d2 = pick(d2_c, d2_far)
        cp_b = pick(cp_c, cp_far)
        region = pick(reg_c, jnp.full(slots.shape, 4, reg_c.dtype)).astype(reg_c.dtype)
        return slots, needed.astype(jnp.int32), (d2, cp_b, region)

    def contacts(self, pos, radius, t, slots=None) -> WallContact:
        """The contacts of the slots' triangles (``slots`` [N, S]; None: none assigned)."""
        if slots is None:
            slots = self.empty_slots(pos.shape[0])
        body = self._body_coords(pos, t)
        return self._contacts(pos, radius, t, slots, body, self._distance(body[1], slots))

    def _contacts(self, pos, radius, t, slots, body, geom) -> WallContact:
        f = self.n_triangles
        x, q, rot, c = body
        d2, cp_b, region = geom
        occupied = slots < f
        cp = cp_b @ rot.T + c                                              # world [N, S, 3]
        d = cp - x[:, None, :]
        ok = d2 > 0
        dist = jnp.where(ok, jnp.sqrt(jnp.where(ok, d2, 1.0)), 0.0)
        n_geo = -(self.normals[slots] @ rot.T)
        normal = jnp.where(ok[..., None], d / jnp.where(ok, dist, 1.0)[..., None], n_geo)
        fv = feature_vertices(self.faces, slots, region)                   # [N, S, 3]
        size = jnp.sum(fv >= 0, axis=-1)
        inside = jnp.all((fv[:, :, None, :, None] == fv[:, None, :, None, :]).any(-1)
                         | (fv[:, :, None, :] < 0), axis=-1)               # [N, s, s']: s in s'
        bigger = size[:, None, :] > size[:, :, None]
        same_lower = (size[:, None, :] == size[:, :, None]) & (slots[:, None, :] < slots[:, :, None])
        other = occupied[:, None, :] & ~jnp.eye(self.n_slots, dtype=bool)[None]
        dominated = jnp.any(other & inside & (bigger | same_lower), axis=2)
        lower = slots[:, None, :] < slots[:, :, None]
        # a flat region of many triangles is one surface: of the contacts on coplanar
        # triangles only the closest counts (a face's point is its plane's closest point)
        n_b = self.normals[slots]                                          # body frame
        off = jnp.sum((cp_b[:, :, None, :] - cp_b[:, None, :, :]) * n_b[:, None, :, :], -1)
        eps = jnp.sqrt(jnp.finfo(q.dtype).eps)
        tol = eps * radius
        parallel = jnp.abs(jnp.sum(n_b[:, :, None, :] * n_b[:, None, :, :], -1)) >= 1.0 - eps
        coplanar = parallel & (jnp.abs(off) <= tol[:, None, None])
        closer = (d2[:, None, :] < d2[:, :, None]) | ((d2[:, None, :] == d2[:, :, None]) & lower)
        dominated = (dominated | jnp.any(other & coplanar & closer, axis=2)) & (region != FACE)
        # the same point found on two triangles (a shared edge or vertex that rounding put
        # in both faces' regions): counted once, on the lower triangle id
        gap2 = jnp.sum((cp_b[:, :, None, :] - cp_b[:, None, :, :]) ** 2, axis=-1)
        dominated = dominated | jnp.any(other & lower & (gap2 <= (tol * tol)[:, None, None]),
                                        axis=2)
        omega = self.motion.angular_velocity(t)
        return WallContact(
            normal=normal,
            overlap=radius[:, None] - dist,
            point=cp + (pos - x)[:, None, :],
            velocity=self.motion.point_velocity(cp, t),
            angular_velocity=jnp.broadcast_to(omega, normal.shape),
            valid=occupied & ~dominated,
        )


def carry_springs(wc: WallContact, hist_t, hist_r, radius, tol_r: float = 0.5):
    """Let a contact that moves onto a neighbouring triangle keep its springs.

    A slot that holds springs ([3, N, S] ``hist_t``/``hist_r``, nonzero) but whose contact is
    no longer valid (it passed to another triangle's face, or became a shared edge that is
    counted on the other triangle) hands them to the slot of the same particle that has just
    become valid with no springs, if their contact points are within ``tol_r`` radii (the
    contact moved continuously; each pair matched both ways). So one physical contact keeps
    one history across the mesh's edges: a flat mesh then pushes as a plane to round-off.
    """
    held = jnp.any(hist_t != 0, axis=0) | jnp.any(hist_r != 0, axis=0)        # [N, S]
    orphan = held & ~wc.valid
    fresh = wc.valid & ~held
    gap2 = jnp.sum((wc.point[:, :, None, :] - wc.point[:, None, :, :]) ** 2, axis=-1)
    tol2 = (tol_r * radius)[:, None, None] ** 2
    ok = fresh[:, :, None] & orphan[:, None, :] & (gap2 < tol2)              # [N, s, s']
    big = jnp.asarray(jnp.inf, gap2.dtype)
    g = jnp.where(ok, gap2, big)
    best_from = jnp.argmin(g, axis=2)                                         # s -> s'
    best_to = jnp.argmin(g, axis=1)                                           # s' -> s
    s_idx = jnp.arange(g.shape[1])
    mutual = (jnp.take_along_axis(best_to, best_from, axis=1) == s_idx[None, :])
    take = jnp.any(ok, axis=2) & mutual                                       # [N, s]
    src = best_from
    t_in = jnp.take_along_axis(hist_t, jnp.broadcast_to(src[None], hist_t.shape), axis=2)
    r_in = jnp.take_along_axis(hist_r, jnp.broadcast_to(src[None], hist_r.shape), axis=2)
    return (jnp.where(take[None], t_in, hist_t), jnp.where(take[None], r_in, hist_r))


def mesh_wall(vertices, faces, *, motion: RigidMotion | None = None, radius_max: float,
              reach: float | None = None, n_slots: int = 8, n_active: int = 4,
              material: str = "tool",
              torque_center=None, period=(0.0, 0.0, 0.0), image_center=None,
              cell: float | None = None, dtype=None, name: str = "mesh") -> MeshWall:
    """Build a :class:`MeshWall` from ``vertices`` [V, 3] (metres, the pose at t = 0) and
    ``faces`` [F, 3] (checked by :func:`~jaxregolith.dem.mesh.check_mesh`).

    ``radius_max``: the largest particle radius [m] (pads the grid). ``reach`` [m]: default
    a quarter of ``radius_max``. ``motion``: default at rest. ``torque_center``: default the
    motion's pivot. ``cell``: the grid's cell [m] (default ``radius_max + reach``).
    ``image_center``: the body-frame point periodic images are taken about (default: the
    mesh's bounding-box centre; see :class:`MeshWall`).
    """
    dt = dtype or jax.dtypes.canonicalize_dtype(jnp.float64)
    v = np.asarray(vertices, np.float64)
    fc = np.asarray(faces, np.int64)
    check_mesh(v, fc, name=name)
    if not (np.isfinite(radius_max) and radius_max > 0):
        raise InputError(f"{name}: radius_max = {radius_max!r} must be a positive length [m]")
    reach = 0.25 * radius_max if reach is None else float(reach)
    if not (np.isfinite(reach) and reach > 0):
        raise InputError(f"{name}: reach = {reach!r} must be a positive length [m]")
    if int(n_slots) < 1:
        raise InputError(f"{name}: n_slots = {n_slots} must be >= 1")
    if int(n_active) < 1:
        raise InputError(f"{name}: n_active = {n_active} must be >= 1")
    grid = build_grid(v, fc, radius_max + reach, cell=cell)
    far = v.min(axis=0) - 1e3 * (1.0 + np.ptp(v, axis=0).max())
    tri = np.concatenate([v[fc], np.broadcast_to(far, (1, 3, 3))], axis=0)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm[:-1] /= np.linalg.norm(nrm[:-1], axis=1, keepdims=True)
    nrm[-1] = (0.0, 0.0, 1.0)
    faces_p = np.concatenate([fc, [[-3, -4, -5]]]).astype(np.int32)
    motion = motion or RigidMotion.make(dtype=dt)
    center = motion.pivot if torque_center is None else jnp.asarray(torque_center, dt)
    a = lambda x: jnp.asarray(x, dt)  # noqa: E731
    return MeshWall(tri=a(tri), faces=jnp.asarray(faces_p), normals=a(nrm),
                    centre=a(0.5 * (v.min(0) + v.max(0)) if image_center is None
                             else image_center), grid_origin=a(grid.origin),
                    grid_cell=a(grid.cell), grid_cells=jnp.asarray(grid.cells), motion=motion,
                    period=a(period), reach=a(reach), torque_center=center,
                    grid_dims=grid.dims, n_slots=int(n_slots),
                    n_active=min(int(n_active), int(n_slots)), material=material)
