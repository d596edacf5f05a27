"""Flat rectangular plates moving together: finite walls for boxes and test rigs.

:class:`Plates` is a wall (the engine's :class:`~jaxregolith.dem.boundaries.Wall` protocol) made of
``K`` rectangles that share one constant velocity, one slot per rectangle: the halves of a
shear box (four side plates each), a penetrometer's guide, a container. A sphere touches a plate
from either side; its contact is with the closest point of the rectangle (the face, or an edge
or a corner: the clamp of its in-plane coordinates), so the force is continuous across the
edges. Where two plates meet, a sphere beyond their common edge has the same closest point on
both: only the first plate keeps that contact (:func:`first_of_shared`), or the force would be
counted twice. Values and gradients are finite everywhere (a centre exactly on a plate takes
the plate's normal).

``z_centres`` restricts the plates to the spheres whose centre height lies in ``[lo, hi)``: the
two halves of a split box then each confine their own half of the specimen, and a sphere that
straddles the joint is held by the half its centre is in -- the ideal joint of a shear box,
whose halves push only on the soil they hold (a real box leaves a small gap for that), so that
the force on the moving half is the force the soil carries across the shear plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.boundaries import WallContact, translation_travel
from jaxregolith.errors import InputError

__all__ = ["Plates", "first_of_shared", "box_sides"]


def first_of_shared(cp, tol):
    """[N, S] bool: False for a slot whose closest point coincides (within ``tol`` [m]) with an
    earlier slot's. ``cp``: [N, S, 3] closest points, one per slot."""
    p = cp.shape[1]
    cols = [jnp.ones(cp.shape[:1], bool)]
    for k in range(1, p):
        d2 = jnp.sum((cp[:, :k, :] - cp[:, k:k + 1, :]) ** 2, axis=-1)  # [N, k]
        cols.append(~jnp.any(d2 <= tol * tol, axis=1))
    return jnp.stack(cols, axis=1)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Plates:
    """``K`` rectangles moving with one constant velocity.

    Attributes:
      center: [K, 3] centres at t = 0 [m].
      u, v: [K, 3] orthonormal in-plane axes of each rectangle.
      half: [K, 2] half extents along ``u`` and ``v`` [m].
      velocity: [3] velocity of every plate [m/s].
      torque_center: [3] point the reported torque is taken about [m].
      material: static key into ``params.walls``.
      z_centres: [2] the plates act on spheres whose centre height is in ``[lo, hi)`` [m]
        (None: on every sphere).
    """

    center: jax.Array
    u: jax.Array
    v: jax.Array
    half: jax.Array
    velocity: jax.Array = (0.0, 0.0, 0.0)
    torque_center: jax.Array = (0.0, 0.0, 0.0)
    material: str = field(default="floor", metadata=dict(static=True))
    z_centres: jax.Array | None = None
    candidates: jax.Array | None = None
    ref_pos: jax.Array | None = None
    slack: jax.Array | None = None

    @property
    def n_slots(self) -> int:
        return int(np.shape(self.center)[0])

    def travel(self, t0, t1):
        """How far the plates move between ``t0`` and ``t1`` [m] (the engine's wall lists)."""
        return translation_travel(self.velocity, t0, t1)

    def contacts(self, pos, radius, t) -> WallContact:
        dtype = pos.dtype
        vel = jnp.asarray(self.velocity, dtype)
        c = jnp.asarray(self.center, dtype) + vel * t          # [K, 3]
        u = jnp.asarray(self.u, dtype)
        v = jnp.asarray(self.v, dtype)
        half = jnp.asarray(self.half, dtype)
        d = pos[:, None, :] - c[None, :, :]                     # [N, K, 3]
        a = jnp.clip(jnp.sum(d * u, axis=-1), -half[:, 0], half[:, 0])
        b = jnp.clip(jnp.sum(d * v, axis=-1), -half[:, 1], half[:, 1])
        cp = c + a[..., None] * u + b[..., None] * v            # closest points [N, K, 3]
        w = cp - pos[:, None, :]                                # centre -> plate
        sq = jnp.sum(w * w, axis=-1)
        ok = sq > 0
        dist = jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)
        n_plate = jnp.cross(u, v)                               # [K, 3]
        normal = jnp.where(ok[..., None], w / jnp.where(ok, dist, 1.0)[..., None],
                           jnp.broadcast_to(n_plate, w.shape))
        shape = w.shape
        tol = 1e-9 * jnp.max(half)
        valid = first_of_shared(cp, tol)
        if self.z_centres is not None:
            zc = jnp.asarray(self.z_centres, dtype)
            own = (pos[:, 2] >= zc[0]) & (pos[:, 2] < zc[1])
            valid = valid & own[:, None]
        return WallContact(
            normal=normal,
            overlap=radius[:, None] - dist,
            point=cp,
            velocity=jnp.broadcast_to(vel, shape),
            angular_velocity=jnp.zeros(shape, dtype),
            valid=valid,
        )


def box_sides(lo, hi, z0: float, z1: float, *, velocity=(0.0, 0.0, 0.0), material="floor",
              z_centres=None, dtype=None) -> Plates:
    """The four vertical side plates of the box ``[lo, hi]`` (x, y corners [m]) between heights
    ``z0`` and ``z1`` [m]: x = lo, x = hi, y = lo, y = hi (in that slot order); ``z_centres``:
    see :class:`Plates`."""
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    (x0, y0), (x1, y1) = lo, hi
    if not (x1 > x0 and y1 > y0 and z1 > z0):
        raise InputError(f"box sides: need lo < hi and z0 < z1, got lo = {lo}, hi = {hi}, "
                         f"z = [{z0}, {z1}] m")
    xm, ym, zm = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1)
    hx, hy, hz = 0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * (z1 - z0)
    ex, ey, ez = np.eye(3)
    center = np.array([[x0, ym, zm], [x1, ym, zm], [xm, y0, zm], [xm, y1, zm]])
    u = np.array([ey, ey, ex, ex])
    v = np.array([ez, ez, ez, ez])
    half = np.array([[hy, hz], [hy, hz], [hx, hz], [hx, hz]])
    a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return Plates(a(center), a(u), a(v), a(half), velocity=a(velocity),
                  torque_center=a([xm, ym, zm]), material=material,
                  z_centres=None if z_centres is None else a(z_centres))
