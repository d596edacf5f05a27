"""Candidate lists of walls, built with the pair list (:mod:`.neighbors`).

A wall that bounds its motion (``travel``: planes, plates, a scene's rigid tool) and has no list
of its own (``candidates`` None) is tested only against the mobile particles whose gap to it is
under ``wall_margin`` = skin + the particle--wall JKR range (``DEMConfig.wall_margin``), listed
at every neighbour build; a settled bed's floor touches one layer, and testing every particle
against it cost ~10% of a step on the benchmark bed. The list stays complete because a build
comes before any particle moves skin/2 and before the wall travels skin/2
(:func:`.neighbors.needs_rebuild`): a gap closes by less than the skin between builds.
Capacities and overflow counts as for the pairs.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxregolith.dem.state import PairList

__all__ = ["listed_walls", "build_wall_list", "wall_lists"]


def listed_walls(walls) -> tuple:
    """Which walls get an engine-made candidate list: those that bound their motion (a
    ``travel`` method: planes, plates, the scenes' rigid tools) and have no list of their own
    (``candidates`` None). A wall whose slots keep their own assignment (``assign_slots``: a
    mesh wall, with its own cell grid) tests every particle or its scene's list."""
    return tuple(hasattr(w, "travel") and getattr(w, "candidates", None) is None
                 and not hasattr(w, "assign_slots") for w in walls)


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
