"""Candidate lists of plane walls, built with the pair list (:mod:`.neighbors`).

A plane wall with no list of its own (``candidates`` None) is tested only against the mobile
particles whose gap to it is under ``wall_margin`` = skin + the particle--wall JKR range
(``DEMConfig.wall_margin``), listed at every neighbour build; a settled bed's floor touches one
layer, and testing every particle against it cost ~10% of a step on the benchmark bed. The
list stays complete because a build comes before any particle moves skin/2 and, for a moving
plane, before the plane moves skin/2 along its normal (:func:`.neighbors.needs_rebuild`).
Capacities and overflow counts as for the pairs.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxregolith.dem.boundaries import Plane
from jaxregolith.dem.state import PairList

__all__ = ["listed_walls", "build_wall_list", "wall_lists"]


def listed_walls(walls) -> tuple:
    """Which walls get an engine-made candidate list: :class:`Plane` walls without one of
    their own (``candidates`` None). Other walls (tools, bodies) test every particle or use
    the list their scene gives them."""
    return tuple(isinstance(w, Plane) and w.candidates is None for w in walls)


def build_wall_list(wall, pos, radius, mobile, t, margin, capacity: int):
    """Indices [capacity] of the mobile particles whose gap to ``wall`` at time ``t`` is under
    ``margin`` (padding N), and how many there are (int32; > capacity: overflow)."""
    n = pos.shape[0]
    overlap = wall.contacts(pos, radius, t).overlap  # [N, S]
    near = mobile & jnp.any(overlap > -margin, axis=1)
    idx = jnp.nonzero(near, size=capacity, fill_value=n)[0].astype(jnp.int32)
    return idx, jnp.sum(near, dtype=jnp.int32)


def wall_lists(pairs: PairList, walls, pos, radius, mobile, t, margin, wall_capacity):
    """(wall_idx, wall_needed) for ``walls`` with the capacities ``wall_capacity`` (0: none)."""
    idx, needed = [], []
    for w, cap in enumerate(wall_capacity):
        old_need = pairs.wall_needed[w] if w < len(pairs.wall_needed) else jnp.int32(0)
        if cap and w < len(walls):
            i, cnt = build_wall_list(walls[w], pos, radius, mobile, t, margin, cap)
            idx.append(i)
            needed.append(jnp.maximum(old_need, cnt))
        else:
            idx.append(jnp.zeros((0,), jnp.int32))
            needed.append(jnp.asarray(old_need, jnp.int32))
    return tuple(idx), tuple(needed)
