"""Rigid tools of revolution: a profile of segments in the (r, z) half-plane turned about a
vertical axis, translating at a constant velocity (a cone penetrometer, a lifting cylinder).

:class:`Revolved` is a wall (the engine's :class:`~jaxregolith.dem.boundaries.Wall` protocol)
with one slot per profile segment. The closest point of a surface of revolution to a sphere
centre lies in the centre's meridian plane, so each slot is the closest point on its segment in
the (r, z) half-plane (the clamped projection), turned back to 3-D: exact for every sphere, and
continuous across the segments' shared vertices, where only the first segment keeps a contact
(:func:`~jaxregolith.dem.plates.first_of_shared`). On the axis (r = 0) the radial direction is
undefined; it is taken as +x there, with values and gradients finite (double where).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.boundaries import WallContact, translation_travel
from jaxregolith.dem.plates import first_of_shared
from jaxregolith.errors import InputError

__all__ = ["Revolved", "cone_penetrometer", "cone_tip", "cylinder"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Revolved:
    """A profile of ``K`` segments revolved about the vertical axis through ``axis_point``.

    Attributes:
      r0, z0, r1, z1: [K] the segments' ends in the tool frame [m] (r >= 0 from the axis, z
        up from ``axis_point``).
      axis_point: [3] the frame's origin at t = 0 [m].
      velocity: [3] the tool's velocity [m/s].
      torque_center: [3] point the reported torque is taken about [m].
      material: static key into ``params.walls``.
    """

    r0: jax.Array
    z0: jax.Array
    r1: jax.Array
    z1: jax.Array
    axis_point: jax.Array
    velocity: jax.Array = (0.0, 0.0, 0.0)
    torque_center: jax.Array = (0.0, 0.0, 0.0)
    material: str = field(default="tool", metadata=dict(static=True))
    candidates: jax.Array | None = None
    ref_pos: jax.Array | None = None
    slack: jax.Array | None = None

    @property
    def n_slots(self) -> int:
        return int(np.shape(self.r0)[0])

    def origin(self, t):
        return jnp.asarray(self.axis_point) + jnp.asarray(self.velocity) * t

    def travel(self, t0, t1):
        """How far the tool moves between ``t0`` and ``t1`` [m] (the engine's wall lists)."""
        return translation_travel(self.velocity, t0, t1)

    def contacts(self, pos, radius, t) -> WallContact:
        dtype = pos.dtype
        vel = jnp.asarray(self.velocity, dtype)
        o = jnp.asarray(self.axis_point, dtype) + vel * t
        d = pos - o                                              # [N, 3]
        rho2 = d[:, 0] ** 2 + d[:, 1] ** 2
        on_axis = rho2 <= 0.0
        rho = jnp.where(on_axis, 0.0, jnp.sqrt(jnp.where(on_axis, 1.0, rho2)))
        safe = jnp.where(on_axis, 1.0, rho)
        er = jnp.stack([jnp.where(on_axis, 1.0, d[:, 0] / safe),
                        jnp.where(on_axis, 0.0, d[:, 1] / safe)], axis=-1)  # [N, 2]
        r0, z0, r1, z1 = (jnp.asarray(a, dtype) for a in (self.r0, self.z0, self.r1, self.z1))
        sr, sz = r1 - r0, z1 - z0                                # [K]
        len2 = sr * sr + sz * sz
        s = ((rho[:, None] - r0) * sr + (d[:, 2:3] - z0) * sz) / len2
        s = jnp.clip(s, 0.0, 1.0)                                # [N, K]
        rc = r0 + s * sr
        zc = z0 + s * sz
        cp = jnp.concatenate([o[:2] + rc[..., None] * er[:, None, :],
                              (o[2] + zc)[..., None]], axis=-1)  # [N, K, 3]
        w = cp - pos[:, None, :]
        sq = jnp.sum(w * w, axis=-1)
        ok = sq > 0
        dist = jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)
        # where a centre lies on the surface: the segment's normal in the meridian plane
        nr, nz = -sz, sr
        nn = jnp.sqrt(nr * nr + nz * nz)
        n_geo = jnp.concatenate([(nr / nn)[None, :, None] * er[:, None, :],
                                 jnp.broadcast_to((nz / nn)[None, :, None], rc.shape + (1,))],
                                axis=-1)
        normal = jnp.where(ok[..., None], w / jnp.where(ok, dist, 1.0)[..., None], n_geo)
        shape = w.shape
        tol = 1e-9 * jnp.max(jnp.abs(jnp.concatenate([r0, r1, z0, z1]))) + 1e-15
        return WallContact(
            normal=normal,
            overlap=radius[:, None] - dist,
            point=cp,
            velocity=jnp.broadcast_to(vel, shape),
            angular_velocity=jnp.zeros(shape, dtype),
            valid=first_of_shared(cp, tol),
        )


def _make(segments, axis_point, velocity, material, torque_center, dtype):
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    seg = np.asarray(segments, float)
    if seg.ndim != 2 or seg.shape[1] != 4 or np.any(seg[:, [0, 2]] < 0):
        raise InputError("a revolved profile is a list of segments (r0, z0, r1, z1) with r >= 0")
    if np.any(np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) <= 0):
        raise InputError("a revolved profile's segments must have a positive length")
    a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    tc = axis_point if torque_center is None else torque_center
    return Revolved(a(seg[:, 0]), a(seg[:, 1]), a(seg[:, 2]), a(seg[:, 3]), a(axis_point),
                    velocity=a(velocity), torque_center=a(tc), material=material)


def _cone_segments(base_diameter, cone_angle_deg, shaft_diameter):
    rb, rs = 0.5 * base_diameter, 0.5 * shaft_diameter
    if not (0 < rs <= rb and 0 < cone_angle_deg < 180):
        raise InputError(f"cone penetrometer: need 0 < shaft diameter <= base diameter and a "
                         f"cone angle in (0, 180) deg; got base {base_diameter:g} m, shaft "
                         f"{shaft_diameter:g} m, {cone_angle_deg:g} deg")
    h = rb / math.tan(math.radians(0.5 * cone_angle_deg))  # cone height
    segments = [(0.0, 0.0, rb, h)]
    if rs < rb:
        segments.append((rb, h, rs, h))
    return segments, h


def cone_tip(base_diameter: float, cone_angle_deg: float, shaft_diameter: float, *,
             tip=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), material="tool",
             dtype=None) -> Revolved:
    """A penetrometer's cone without its shaft, tip at ``tip`` [m] (at t = 0), pointing down:
    the cone (``cone_angle_deg`` included angle, ``base_diameter``) and, where the shaft is
    thinner, the flat ring between the cone's base and the shaft. Slots: cone, ring."""
    segments, _ = _cone_segments(base_diameter, cone_angle_deg, shaft_diameter)
    return _make(segments, tip, velocity, material, None, dtype)


def cone_penetrometer(base_diameter: float, cone_angle_deg: float, shaft_diameter: float,
                      shaft_length: float, *, tip=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                      material="tool", dtype=None) -> Revolved:
    """:func:`cone_tip` and its shaft (``shaft_diameter``, ``shaft_length`` above the cone's
    base) as one wall. Slots: cone, ring (where the shaft is thinner), shaft."""
    if not shaft_length > 0:
        raise InputError(f"cone penetrometer: the shaft length must be positive; got "
                         f"{shaft_length:g} m")
    segments, h = _cone_segments(base_diameter, cone_angle_deg, shaft_diameter)
    rs = 0.5 * shaft_diameter
    segments.append((rs, h, rs, h + shaft_length))
    return _make(segments, tip, velocity, material, None, dtype)


def cylinder(diameter: float, z_bottom: float, z_top: float, *, centre_xy=(0.0, 0.0),
             velocity=(0.0, 0.0, 0.0), material="tool", dtype=None) -> Revolved:
    """An open tube (the wall only) of ``diameter`` from ``z_bottom`` to ``z_top`` [m] about
    the vertical axis through ``centre_xy``, moving at ``velocity``."""
    if not (diameter > 0 and z_top > z_bottom):
        raise InputError(f"cylinder: need a positive diameter and z_top > z_bottom; got "
                         f"{diameter:g} m, [{z_bottom:g}, {z_top:g}] m")
    r = 0.5 * diameter
    return _make([(r, 0.0, r, z_top - z_bottom)], (centre_xy[0], centre_xy[1], z_bottom),
                 velocity, material, None, dtype)
