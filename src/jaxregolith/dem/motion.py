"""Prescribed rigid motions of tools: a rotation about a pivot, a translation, a wait.

:class:`RigidMotion` moves a body (a mesh tool, :mod:`.mesh_wall`) from its pose as given (the
vertices' coordinates) by ``theta(tau) = theta0 + omega tau`` about ``axis`` through ``pivot``
and by ``velocity tau``, with ``tau = clip(t - t_start, 0, duration)``: it waits until
``t_start``, moves for ``duration`` and then stays. A world point of the body is::

    y(t) = pivot + velocity tau + R(axis, theta) (p - pivot)

and its velocity ``velocity + omega axis x (y - pivot - velocity tau)`` while it moves, 0 before
and after. Any other pytree with ``pose(t) -> (R [3, 3], c [3])`` (``y = R p + c``),
``angular_velocity(t) -> [3]`` and ``point_velocity(y [..., 3], t) -> [..., 3]`` can drive a
mesh tool too (a scene's own schedule, say).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

__all__ = ["RigidMotion", "rotation_matrix"]


def rotation_matrix(axis, angle):
    """Rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues' formula)."""
    k = axis
    kx = jnp.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], dtype=k.dtype)
    eye = jnp.eye(3, dtype=k.dtype)
    return eye * jnp.cos(angle) + jnp.sin(angle) * kx + (1.0 - jnp.cos(angle)) * jnp.outer(k, k)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RigidMotion:
    """Rotation about ``pivot`` and ``axis`` plus a translation (module docstring).

    Attributes (SI units, radians): pivot [3] m; axis [3] (normalised here); angular_speed
    rad/s; velocity [3] m/s; t_start s (the wait); duration s (inf: no end); theta0 rad (the
    rotation already applied at t = 0).
    """

    pivot: jax.Array
    axis: jax.Array
    angular_speed: jax.Array
    velocity: jax.Array
    t_start: jax.Array
    duration: jax.Array
    theta0: jax.Array

    @classmethod
    def make(cls, *, pivot=(0.0, 0.0, 0.0), axis=(0.0, 1.0, 0.0), angular_speed=0.0,
             velocity=(0.0, 0.0, 0.0), t_start=0.0, duration=float("inf"), theta0=0.0,
             dtype=None) -> "RigidMotion":
        dt = dtype or jax.dtypes.canonicalize_dtype(jnp.float64)
        ax = jnp.asarray(axis, dt)
        ax = ax / jnp.sqrt(jnp.sum(ax * ax))
        a = lambda x: jnp.asarray(x, dt)  # noqa: E731
        return cls(a(pivot), ax, a(angular_speed), a(velocity), a(t_start), a(duration),
                   a(theta0))

    def _tau(self, t):
        return jnp.clip(t - self.t_start, 0.0, self.duration)

    def moving(self, t):
        """True while the body moves (``t_start <= t < t_start + duration``)."""
        return (t >= self.t_start) & (t < self.t_start + self.duration)

    def angle(self, t):
        return self.theta0 + self.angular_speed * self._tau(t)

    def pose(self, t):
        """(R [3, 3], c [3]) with world = R p + c."""
        rot = rotation_matrix(self.axis, self.angle(t))
        centre = self.pivot + self.velocity * self._tau(t)
        return rot, centre - rot @ self.pivot

    def angular_velocity(self, t):
        return jnp.where(self.moving(t), self.angular_speed, 0.0) * self.axis

    def point_velocity(self, y, t):
        """Velocity [..., 3] of the body's points now at ``y`` [..., 3]."""
        on = self.moving(t)
        centre = self.pivot + self.velocity * self._tau(t)
        w = self.angular_velocity(t)
        r = y - centre
        rot = jnp.stack([w[1] * r[..., 2] - w[2] * r[..., 1], w[2] * r[..., 0] - w[0] * r[..., 2],
                         w[0] * r[..., 1] - w[1] * r[..., 0]], axis=-1)
        return jnp.where(on, 1.0, 0.0) * self.velocity + rot
