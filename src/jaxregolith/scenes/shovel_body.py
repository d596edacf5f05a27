"""The swing-arm scoop as a rigid body with prescribed motion, for the DEM engine's walls.

The engine knows walls only through its ``Wall`` protocol; this scene-side module builds the
paper's shovel on it. :class:`ShovelBody` implements the engine's ``Wall`` protocol
(:mod:`jaxregolith.dem.boundaries`): for every particle it reports one contact slot per plate of
the swing-arm scoop (cutting plate, pushing plate, two side plates, see
:mod:`jaxregolith.scenes.shovel`) with the normal, the signed overlap, the contact point on the
plate and the plate's rigid-body velocity there. The engine applies its pair laws with the
particle--tool material ``params.walls[material]`` (Table 5's particle--scoop coefficients) and
returns the force and the torque about ``torque_center`` (the pivot) that the body receives.

Prescribed motion: ``theta(t) = max(theta_park, -alpha + omega (t - t_start))`` about the pivot
axis (parallel to y); the body's angular velocity is ``(0, -omega, 0)`` while it turns and zero
while it is parked at ``theta_park`` (<= -alpha, chosen by the scene so that the parked scoop
touches no particle: the rough surface stands above its mean height, where the tip enters at
``t = t_start``).

Periodic boxes: the scoop itself is not periodic. Particle positions are taken to the minimum
image about the pivot along the periodic directions (``period`` > 0), so the box must be longer
than the scoop's reach in the soil (the scene checks that).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from jaxregolith.dem.boundaries import WallContact, minimum_image
from jaxregolith.dem.plates import first_of_shared
from jaxregolith.scenes import shovel as _sh

__all__ = ["ShovelBody"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ShovelBody:
    """The swing-arm scoop as a wall-like rigid body (engine ``Wall`` protocol).

    Attributes:
      shovel: :class:`jaxregolith.scenes.shovel.Shovel` (geometry, pivot, alpha, omega).
      t_start: simulation time [s] at which the tip enters the surface (theta = -alpha).
      period: [3] box periods [m] along periodic directions, 0 along the others.
      theta_park: rotation [rad] the scoop waits at before it starts turning (default: none).
      approach_speedup: before ``t_start`` the scoop swings from ``theta_park`` towards the
        entry angle this many times faster than ``omega`` (it is in the air, grazing peaks).
      material: static key into ``params.walls`` (default ``"tool"``).
      candidates, ref_pos, slack: optional list of the only particles the engine tests against
        the scoop (the engine's ``Wall.candidates``); None: all. The excavation scene lists the
        particles near the volume the scoop sweeps in each stretch of the run.
    """

    shovel: _sh.Shovel
    t_start: jax.Array
    period: jax.Array
    theta_park: jax.Array = -jnp.inf
    approach_speedup: jax.Array = 1.0
    material: str = field(default="tool", metadata=dict(static=True))
    candidates: jax.Array | None = None
    ref_pos: jax.Array | None = None
    slack: jax.Array | None = None

    n_slots = _sh.N_PLATES

    @property
    def torque_center(self):
        return self.shovel.pivot

    def _rate(self, t):
        return jnp.where(t < self.t_start, self.approach_speedup, 1.0) * self.shovel.angular_speed

    def theta(self, t):
        """Rotation angle [rad] at simulation time ``t``."""
        free = -self.shovel.entry_angle + self._rate(t) * (t - self.t_start)
        return jnp.maximum(free, self.theta_park)

    def turning(self, t):
        """True while the scoop turns (after it leaves its parking angle)."""
        free = -self.shovel.entry_angle + self._rate(t) * (t - self.t_start)
        return free > self.theta_park

    def travel(self, t0, t1):
        """A bound on how far a point of the scoop moves between ``t0`` and ``t1`` [m]: the
        rotation's arc at the digging radius, the plates' largest distance from the pivot axis
        (the engine's wall lists)."""
        return self.shovel.radius * jnp.abs(self.theta(t1) - self.theta(t0))

    def unwrap(self, pos):
        """Minimum image of ``pos`` about the pivot along the periodic directions."""
        return self.shovel.pivot + minimum_image(pos - self.shovel.pivot, self.period)

    def contacts(self, pos, radius, t) -> WallContact:
        sh = self.shovel
        theta = self.theta(t)
        x = self.unwrap(pos)
        q = _sh.to_local(sh, theta, x)
        cp = _sh.from_local(sh, theta, _sh.closest_points(sh, q))          # [N, P, 3]
        d = cp - x[:, None, :]                                              # centre -> plate
        sq = jnp.sum(d * d, axis=-1)
        ok = sq > 0
        dist = jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)
        n_geo = -(_sh.from_local(sh, theta, _sh.plate_normals_local(sh, q)) - sh.pivot)
        normal = jnp.where(ok[..., None], d / jnp.where(ok, dist, 1.0)[..., None], n_geo)
        on = self.turning(t)
        scale = jnp.where(on, self._rate(t) / sh.angular_speed, 0.0)
        vel = scale * _sh.point_velocity(sh, theta, cp)
        omega = jnp.zeros_like(pos).at[:, 1].set(-scale * sh.angular_speed)
        # the contact point is reported in the particle's own periodic image
        point = cp + (pos - x)[:, None, :]
        return WallContact(
            normal=normal,
            overlap=radius[:, None] - dist,
            point=point,
            velocity=vel,
            angular_velocity=jnp.broadcast_to(omega[:, None, :], normal.shape),
            valid=first_of_shared(cp, 1e-9 * sh.radius),
        )
