"""Boundaries: the (partly periodic) box, and wall-like contact geometry.

The box is static configuration (:class:`Box`). Walls are pytrees that produce
:class:`WallContact` batches: for every particle, ``S`` contact slots with a normal, an overlap,
a contact point and the wall's velocity there. The engine feeds those slots into the same pair
laws as particle--particle contacts (:func:`jaxregolith.dem.contact.contact_law`) with the
particle--wall material ``params.walls[wall.material]`` and a per-particle, per-slot history,
and returns the force and torque each wall receives. :class:`Plane` is the one built-in wall;
a triangle mesh or an analytic tool is another class with the same three members
(``n_slots``, ``material``, ``contacts``) -- see the ``dem`` package docstring.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.contact import safe_sqrt
from jaxregolith.errors import InputError

__all__ = ["Box", "WallContact", "Wall", "Plane", "floor", "minimum_image", "translation_travel"]


def _image(c, length, xp=jnp):
    """The minimum image c - L round(c / L) of a displacement component along a period L."""
    return c - length * xp.round(c / length)


def minimum_image(d, period):
    """Minimum-image displacements ``d`` [..., 3] for a box of ``period`` [3] (the box lengths,
    0 along directions that are not periodic); NumPy arrays in, NumPy out (float64 host-side
    geometry), else JAX. :meth:`Box.displacement` is the static-configuration form."""
    xp = np if isinstance(d, np.ndarray) else jnp
    per = xp.asarray(period, dtype=d.dtype)
    on = per > 0
    return xp.where(on, _image(d, xp.where(on, per, 1.0), xp), d)


@dataclass(frozen=True)
class Box:
    """The simulation box [m] (static, hashable).

    Attributes:
      lo, hi: corners (3-tuples of floats). In periodic directions the box is the period; in
        the others it bounds the cell grid (particles outside still interact correctly, they are
        only binned into the edge cells).
      periodic: 3-tuple of bools. The paper's bed: ``(True, True, False)``.
    """

    lo: tuple = (0.0, 0.0, 0.0)
    hi: tuple = (1.0, 1.0, 1.0)
    periodic: tuple = (True, True, False)

    def __post_init__(self):
        object.__setattr__(self, "lo", tuple(float(v) for v in self.lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in self.hi))
        object.__setattr__(self, "periodic", tuple(bool(v) for v in self.periodic))
        if len(self.lo) != 3 or len(self.hi) != 3 or len(self.periodic) != 3:
            raise InputError("Box lo, hi and periodic must each have 3 entries (x, y, z)")
        for k in range(3):
            if not self.hi[k] > self.lo[k]:
                raise InputError(
                    f"Box side {'xyz'[k]}: hi = {self.hi[k]:g} m must exceed lo = {self.lo[k]:g} m"
                )

    @property
    def length(self) -> tuple:
        return tuple(h - l for h, l in zip(self.hi, self.lo))

    @property
    def period(self) -> tuple:
        """Box lengths along the periodic directions, 0 along the others (:func:`minimum_image`)."""
        return tuple(s if p else 0.0 for s, p in zip(self.length, self.periodic))

    def displacement(self, xi, xj, axis: int = -1):
        """Minimum-image displacement x_j - x_i (periodic directions wrapped).

        ``axis``: the component axis, -1 for [..., 3] (default) or 0 for [3, ...].
        """
        dx = xj - xi
        if not any(self.periodic):
            return dx
        cols = []
        for k in range(3):
            c = dx[k] if axis == 0 else dx[..., k]
            if self.periodic[k]:
                c = _image(c, self.length[k])
            cols.append(c)
        return jnp.stack(cols, axis=axis)

    def wrap(self, x, axis: int = -1):
        """Map positions into [lo, hi) along the periodic directions (component ``axis``)."""
        if not any(self.periodic):
            return x
        cols = []
        for k in range(3):
            c = x[k] if axis == 0 else x[..., k]
            if self.periodic[k]:
                # c - L floor(c / L), not jnp.mod: XLA's CPU remainder is ~40x slower (measured
                # 0.66 ms vs 15 us for 31k float32 values); the where keeps [lo, hi) when the
                # product rounds up to L
                length = self.length[k]
                c = c - self.lo[k]
                c = c - length * jnp.floor(c / length)
                c = self.lo[k] + jnp.where(c >= length, c - length, c)
            cols.append(c)
        return jnp.stack(cols, axis=axis)


def translation_travel(velocity, t0, t1):
    """How far [m] a body translating at the constant ``velocity`` [3] moves between ``t0``
    and ``t1``: the ``travel`` of a wall that only translates (:class:`Wall`)."""
    dtype = jnp.result_type(t0, t1)
    v = jnp.asarray(velocity, dtype)
    return safe_sqrt(jnp.sum(v * v)) * jnp.abs(t1 - t0)


class WallContact(NamedTuple):
    """Candidate contacts of N particles with one wall, ``S`` slots per particle.

    Attributes:
      normal: [N, S, 3] unit normal from the particle centre towards the wall.
      overlap: [N, S] overlap delta = R - distance [m] (> 0 in contact; with JKR, contacts act
        down to delta_c < 0, so report the signed value also when slightly apart).
      point: [N, S, 3] contact point on the wall surface [m].
      velocity: [N, S, 3] wall velocity at the contact point [m/s].
      angular_velocity: [N, S, 3] wall angular velocity [rad/s] (rolling friction).
      valid: [N, S] bool, the slot holds a real candidate.
    """

    normal: jax.Array
    overlap: jax.Array
    point: jax.Array
    velocity: jax.Array
    angular_velocity: jax.Array
    valid: jax.Array


class Wall(Protocol):
    """What the engine needs from a wall or a rigid body (a pytree).

    * ``n_slots`` (static int): contact slots per particle (a plane: 1; a tool: its choice).
    * ``material`` (static str): key into ``params.walls``.
    * ``torque_center`` ([3] array): the point the reported torque is taken about.
    * ``contacts(pos [N,3], radius [N], t) -> WallContact``: pure, differentiable.
    * optional ``candidates`` ([K] int32 array or None): the only particles the engine tests
      against this wall (indices >= N are padding), with ``ref_pos`` ([N, 3], positions when
      the list was made) and ``slack`` ([N] m, how far each particle may move from there
      before it could touch the wall). The engine reports the smallest room left to an
      unlisted particle (``StepOutput.untested_room``, < 0: the list was too short, redo the
      steps) and resets the histories of unlisted particles.
    * optional ``travel(t0, t1) -> scalar``: a bound [m] on how far any point of the wall's
      surface moves between times ``t0`` and ``t1``. A wall that has it and no ``candidates``
      of its own gets the engine's list (:func:`~jaxregolith.dem.wall_lists.listed_walls`):
      the particles within skin + contact range of it, made with the pair list, which is
      rebuilt before the wall travels skin/2.
    """

    n_slots: int
    material: str
    torque_center: jax.Array

    def contacts(self, pos, radius, t) -> WallContact: ...


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Plane:
    """An infinite plane wall moving with constant velocity.

    The particles live on the side ``normal`` points to; the plane passes through
    ``point + velocity t`` at time t.

    Attributes:
      point: [3] a point of the plane at t = 0 [m].
      normal: [3] normal pointing into the particles' side (normalised internally).
      velocity: [3] wall velocity [m/s] (default 0).
      torque_center: [3] point the reported torque is taken about [m] (default origin).
      material: static key into ``params.walls``.
      candidates, ref_pos, slack: optional list of the only particles tested against the plane,
        with their positions when listed and how far they may move (see :class:`Wall`); None:
        all.
    """

    point: jax.Array
    normal: jax.Array
    velocity: jax.Array = (0.0, 0.0, 0.0)
    torque_center: jax.Array = (0.0, 0.0, 0.0)
    material: str = field(default="floor", metadata=dict(static=True))
    candidates: jax.Array | None = None
    ref_pos: jax.Array | None = None
    slack: jax.Array | None = None

    n_slots = 1

    def travel(self, t0, t1):
        """How far the plane moves along its normal between ``t0`` and ``t1`` [m] (its motion
        within itself changes no distance)."""
        dtype = jnp.result_type(t0, t1)
        nrm = jnp.asarray(self.normal, dtype)
        speed = jnp.abs(jnp.dot(jnp.asarray(self.velocity, dtype), nrm)) / safe_sqrt(
            jnp.sum(nrm * nrm))
        return speed * jnp.abs(t1 - t0)

    def contacts(self, pos, radius, t) -> WallContact:
        dtype = pos.dtype
        point = jnp.asarray(self.point, dtype)
        normal = jnp.asarray(self.normal, dtype)
        normal = normal / safe_sqrt(jnp.sum(normal * normal))
        vel = jnp.asarray(self.velocity, dtype)
        origin = point + vel * t
        dist = (pos - origin) @ normal  # [N], signed distance of the centres
        n_out = jnp.broadcast_to(-normal, pos.shape)
        contact_point = pos - dist[:, None] * normal
        return WallContact(
            normal=n_out[:, None, :],
            overlap=(radius - dist)[:, None],
            point=contact_point[:, None, :],
            velocity=jnp.broadcast_to(vel, pos.shape)[:, None, :],
            angular_velocity=jnp.zeros_like(pos)[:, None, :],
            valid=jnp.ones(pos.shape[:1] + (1,), bool),
        )


def floor(z: float = 0.0, material: str = "floor", dtype=None) -> Plane:
    """A horizontal floor at height ``z`` [m] with the particles above it."""
    dt = dtype or jax.dtypes.canonicalize_dtype(jnp.float64)
    return Plane(
        point=jnp.asarray([0.0, 0.0, z], dt),
        normal=jnp.asarray([0.0, 0.0, 1.0], dt),
        velocity=jnp.zeros(3, dt),
        torque_center=jnp.zeros(3, dt),
        material=material,
    )


__all__.append("floor")
