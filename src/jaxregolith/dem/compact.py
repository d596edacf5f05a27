"""Compacting a boolean mask into a fixed-length list of its True positions, for the pair
list's build (:mod:`.neighbors`): running counts and binary searches instead of
``jnp.nonzero``, whose scatter over every candidate dominated the build."""

from __future__ import annotations

import math

import jax.numpy as jnp

__all__ = ["row_cumsum", "compact_mask"]


def row_cumsum(x, block: int):
    """Inclusive running sum along axis 1 of an int32 [N, B * block] array.

    Unrolled in two levels (within each block of ``block`` columns, then over the block
    totals): XLA's CPU ``cumsum`` is a reduce-window whose cost grows with the row length
    (2.3 ms vs 0.8 ms for this at [10000, 84], the pair list's candidate rows).
    """
    n, c = x.shape
    if block < 1 or c % block:
        return jnp.cumsum(x, axis=1, dtype=jnp.int32)
    y = x.reshape(n, c // block, block)
    cols = [y[:, :, 0]]
    for k in range(1, block):
        cols.append(cols[-1] + y[:, :, k])
    within = jnp.stack(cols, -1)  # inclusive within each block
    tot = within[:, :, -1]
    offs = [jnp.zeros_like(tot[:, 0])]
    for k in range(1, c // block):
        offs.append(offs[-1] + tot[:, k - 1])
    return (within + jnp.stack(offs, -1)[:, :, None]).reshape(n, c)


def compact_mask(mask, capacity: int, block: int = 0):
    """Row-major positions of the first ``capacity`` True entries of ``mask`` [N, C].

    Returns (row [capacity], flat index row * C + col [capacity], number of True entries).
    Equivalent to ``jnp.nonzero(mask, size=capacity)`` but without its scatter over all N C
    entries (~5x faster at N C = 2.4e6): slot k finds its row by a binary search on the row
    counts and its column by a binary search on that row's running count. ``block`` (a divisor
    of C, e.g. the cell capacity) selects the unrolled running count (:func:`row_cumsum`).
    """
    n, c = mask.shape
    within = row_cumsum(mask.astype(jnp.int32), block)  # inclusive running count per row
    cum = jnp.cumsum(within[:, -1], dtype=jnp.int32)  # inclusive row ends
    k = jnp.arange(capacity, dtype=jnp.int32)
    r = jnp.minimum(jnp.searchsorted(cum, k, side="right").astype(jnp.int32), n - 1)
    rank = k - (cum[r] - within[r, -1]) + 1  # 1-based rank of slot k within row r
    flat = within.reshape(-1)
    lo = jnp.zeros_like(k)
    hi = jnp.full_like(k, c - 1)
    for _ in range(max(1, int(math.ceil(math.log2(max(c, 2)))))):
        mid = (lo + hi) // 2
        ge = flat[r * c + mid] >= rank
        hi = jnp.where(ge, mid, hi)
        lo = jnp.where(ge, lo, mid + 1)
    return r, r * c + lo, cum[-1]
