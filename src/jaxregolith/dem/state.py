"""Dynamic state of a DEM scene, as pytrees of arrays.

* :class:`Particles` -- positions, velocities, angular velocities, radii, the ``mobile`` mask and
  the forces/torques of the last evaluation (velocity Verlet needs them).
* :class:`PairList` -- the compact half neighbour list (i < j) with the contact history of each
  pair (Mindlin spring, EPSD rolling spring); its capacities are part of the pytree structure
  (shapes and a static field), so a reallocated list recompiles, a same-shaped one does not.
* :class:`DEMState` -- particles, pair list, particle--wall histories, step counter and error
  status.

Masses and moments of inertia are *derived* from the radii and the particle density parameter
(m = rho 4/3 pi R^3, I = 2/5 m R^2; see :func:`mass_and_inertia`) rather than stored, so that a
gradient with respect to ``params.density`` reaches every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp
from jaxregolith.errors import InputError

__all__ = [
    "Particles",
    "PairList",
    "DEMState",
    "make_particles",
    "mass_and_inertia",
    "sort_by_cell",
    "OK",
]

#: ``DEMState.bad_step`` when no error occurred.
OK = -1


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Particles:
    """N spheres.

    Attributes:
      pos: [N, 3] centres [m]. vel: [N, 3] [m/s]. omega: [N, 3] angular velocity [rad/s].
      radius: [N] [m]. mobile: [N] bool; frozen particles (False) are not integrated (they keep
        their position and velocity), still exert contacts, and frozen--frozen pairs are never
        listed. force: [N, 3] total force of the last evaluation [N] (incl. gravity).
      torque: [N, 3] total torque of the last evaluation [N m].
    """

    pos: jax.Array
    vel: jax.Array
    omega: jax.Array
    radius: jax.Array
    mobile: jax.Array
    force: jax.Array
    torque: jax.Array

    @property
    def n(self) -> int:
        return self.pos.shape[0]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PairList:
    """Compact half pair list with history; padding slots hold i = j = N.

    Entries are sorted lexicographically by (i, j) with i < j (within each block), so histories
    can be found again by binary search after a rebuild (:func:`jaxregolith.dem.neighbors.remap_history`).

    Attributes:
      i, j: [P] int32 particle indices (P: pair capacity).
      tangential: [3, P] Mindlin spring xi [m] of each pair (component-first).
      rolling: [3, P] EPSD rolling spring torque [N m] of each pair.
      ref_pos: [N, 3] positions at the last build [m] (skin criterion).
      needed: int32, the largest number of pairs any build in this run needed (> P: overflow).
      cell_needed: int32, the largest cell occupancy seen (> cell_capacity: overflow).
      n_builds: int32, number of builds so far.
      cell_capacity: static int, particles per cell.
      blocks: static int, the list is laid out in this many equal blocks, each sorted by (i, j)
        with its padding at its end, and the blocks in (i, j) order (1: one sorted list).
      wall_idx: one int32 array per wall: the mobile particles within reach of that wall at
        the last build (padding N; capacity = its length), tested against it until the next
        build; length 0: the wall has no such list (every particle is tested, or the wall
        brings its own ``candidates``). See :func:`jaxregolith.dem.neighbors.listed_walls`.
      wall_needed: one int32 per wall, the most particles any build of its list found.
      wall_travel: one scalar per wall [m]: how far the wall has travelled since the last
        build, summed step by step from each step's walls (their ``travel`` bound), so a wall
        whose speed changes between calls (a servo-driven platen) is still bounded; a listed
        wall that reaches skin/2 triggers a rebuild.
    """

    i: jax.Array
    j: jax.Array
    tangential: jax.Array
    rolling: jax.Array
    ref_pos: jax.Array
    needed: jax.Array
    cell_needed: jax.Array
    n_builds: jax.Array
    cell_capacity: int = field(default=8, metadata=dict(static=True))
    blocks: int = field(default=1, metadata=dict(static=True))
    wall_idx: tuple = ()
    wall_needed: tuple = ()
    wall_travel: tuple = ()

    @property
    def capacity(self) -> int:
        return self.i.shape[0]

    @property
    def wall_capacity(self) -> tuple:
        """Capacity of each wall's list (0: the wall has none)."""
        return tuple(int(a.shape[0]) for a in self.wall_idx)

    @property
    def overflow(self):
        """Bool array: some build needed more pair, cell or wall-list slots than there are."""
        ov = (self.needed > self.capacity) | (self.cell_needed > self.cell_capacity)
        for cap, need in zip(self.wall_capacity, self.wall_needed):
            if cap:
                ov = ov | (need > cap)
        return ov


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DEMState:
    """Everything that changes during a run.

    Attributes:
      particles: :class:`Particles`.
      pairs: :class:`PairList`.
      wall_tangential: tuple (one per wall) of [3, N, S] particle--wall Mindlin springs [m].
      wall_rolling: tuple (one per wall) of [3, N, S] particle--wall EPSD springs [N m].
      step: int32 steps taken; time = step * dt.
      bad_step: int32, the first step whose result was not finite (:data:`OK` = -1 if none);
        a rollout takes no step after it (the state stays that step's result), and
        :func:`~jaxregolith.dem.simulate` recovers the last finite state.
      wall_slots: tuple (one per wall) of [N, S] int32, the triangle each contact slot holds,
        for walls whose slots remember their triangle (a mesh,
        :class:`~jaxregolith.dem.mesh_wall.MeshWall`); a [0] array for the others.
      wall_slot_needed: tuple (one per wall) of int32, the most triangles any particle had
        within reach so far (> S: the wall's slots overflowed, the driver raises).
    """

    particles: Particles
    pairs: PairList
    wall_tangential: tuple
    wall_rolling: tuple
    step: jax.Array
    bad_step: jax.Array
    wall_slots: tuple = ()
    wall_slot_needed: tuple = ()

    def replace(self, **kw) -> "DEMState":
        return replace(self, **kw)


def mass_and_inertia(radius, density):
    """Sphere mass m = rho 4/3 pi R^3 [kg] and moment of inertia I = 2/5 m R^2 [kg m^2], [N]."""
    m = density * (4.0 / 3.0 * math.pi) * radius**3
    return m, 0.4 * m * radius**2


def make_particles(pos, radius, vel=None, omega=None, mobile=None) -> Particles:
    """Build :class:`Particles`; the dtype of ``pos`` is used throughout.

    Args:
      pos: [N, 3] centres [m]. radius: [N] or scalar [m]. vel, omega: [N, 3] (default 0).
      mobile: [N] bool (default all True).
    """
    pos = jnp.asarray(pos)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InputError(f"pos must have shape [N, 3], got {pos.shape}")
    if not jnp.issubdtype(pos.dtype, jnp.floating):
        raise InputError(f"pos must be a floating array, got dtype {pos.dtype}")
    dtype = pos.dtype
    n = pos.shape[0]
    radius = jnp.broadcast_to(jnp.asarray(radius, dtype), (n,))
    zeros = jnp.zeros((n, 3), dtype)
    vel = zeros if vel is None else jnp.asarray(vel, dtype)
    omega = zeros if omega is None else jnp.asarray(omega, dtype)
    mobile = jnp.ones((n,), bool) if mobile is None else jnp.asarray(mobile, bool)
    for name, arr, shape in (("vel", vel, (n, 3)), ("omega", omega, (n, 3)), ("mobile", mobile, (n,))):
        if arr.shape != shape:
            raise InputError(f"{name} must have shape {shape}, got {arr.shape}")
    return Particles(pos, vel, omega, radius, mobile, zeros, zeros)


def sort_by_cell(particles: Particles, box, cell_size: float) -> tuple[Particles, jax.Array]:
    """Reorder particles by spatial cell (x fastest) for memory locality of pair gathers.

    Call before building the state (not during a run). Returns (sorted particles, order) with
    ``sorted.pos == particles.pos[order]``; ``jnp.argsort(order)`` undoes it.
    """
    pos = particles.pos
    lo = jnp.asarray(box.lo, pos.dtype)
    dims = [max(1, int(L // cell_size)) for L in box.length]
    c = jnp.floor((pos - lo) / jnp.asarray([L / d for L, d in zip(box.length, dims)], pos.dtype))
    c = jnp.clip(c.astype(jnp.int32), 0, jnp.asarray(dims, jnp.int32) - 1)
    key = (c[:, 2] * dims[1] + c[:, 1]) * dims[0] + c[:, 0]
    order = jnp.argsort(key, stable=True)
    return jax.tree_util.tree_map(lambda a: a[order], particles), order
