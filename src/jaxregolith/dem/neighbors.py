"""O(N) neighbour search: cell list and a compact half pair list with a skin (one piece: the
build, its block layout and its overflow accounting share one list format).

The pattern is jax-md's (``partition.py``): a non-jitted :func:`allocate` chooses capacities from
the data, a jitted :func:`rebuild` refills a list of fixed capacity, and overflow is reported,
never hidden: a build records how many pair slots (``needed``) and cell slots (``cell_needed``)
it would have used, so ``PairList.overflow`` is exact, and the driver
(:func:`jaxregolith.dem.driver.simulate`) reallocates and redoes the affected steps.

* Cells: side >= cut-off + skin (at least 3 per periodic direction); particles are binned with
  a sort, so the build costs O(N log N) for the sort and O(N) for the candidates (a half
  stencil of 14 cells x ``cell_capacity``); the candidates are compacted by binary searches on
  running counts, not ``jnp.nonzero`` (whose scatter over all candidates dominated).
* Pairs: i < j with |x_j - x_i| < cut-off + skin (or, given the radii and a ``pair_margin``,
  < r_i + r_j + pair_margin: the list of a polydisperse bed then leaves out the pairs that only
  the largest spheres could close), excluding pairs of two frozen particles;
  sorted by (i, j); padding i = j = N. With ``blocks`` > 1 the list is laid out as that many
  equal sorted blocks, each with its share of the pairs and its padding (:func:`_block_layout`):
  the force loop then runs block by block, which is faster on a CPU (the working set of a block
  stays in cache).
* Skin criterion: rebuild when any particle moved more than skin/2 since the last build
  (:func:`needs_rebuild`), which keeps every pair closer than the cut-off in the list.
* Pairs are sorted, and the history looked up, on one integer key i (N + 1) + j where it fits
  (XLA CPU sorts a single key array far faster than a two-key ``lexsort``).
* History follows its pair: :func:`remap_history` finds each new pair's old slot by a
  binary search on the old (sorted) list.
* Walls: a wall that bounds its travel and has no list of its own (a plane, plates, a tool)
  gets one here (:func:`listed_walls`), built with
  the pairs: the mobile particles whose gap to it is under skin + the particle--wall JKR
  range; only those are tested against it until the next build (a settled bed's floor touches
  one layer, and testing every particle against it cost ~10% of a step on the benchmark bed;
  :mod:`.wall_lists`).
  The list stays complete: a build comes before any particle moves skin/2 and before the
  wall travels skin/2 (its ``travel`` bound, summed step by step with each step's walls:
  :func:`add_wall_travel`, so a wall whose speed changes between calls is bounded too;
  :func:`needs_rebuild`). Capacity and overflow as for the pairs.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import _xla
from jaxregolith.dem.boundaries import Box
from jaxregolith.dem.capacity import DENSE_PAIRS_PER_PARTICLE
from jaxregolith.dem.compact import compact_mask as _compact
from jaxregolith.dem.compact import row_cumsum as _row_cumsum  # noqa: F401 (tested here)
from jaxregolith.dem.state import PairList
from jaxregolith.dem.wall_lists import build_wall_list, listed_walls, wall_lists
from jaxregolith.errors import InputError

__all__ = [
    "cell_grid",
    "cell_occupancy",
    "count_pairs",
    "build_pairs",
    "remap_history",
    "rebuild",
    "needs_rebuild",
    "add_wall_travel",
    "allocate",
    "listed_walls",
    "build_wall_list",
]

# Half stencil: the own cell and the 13 neighbour offsets lexicographically after (0, 0, 0).
# Every unordered pair of particles in neighbouring cells is met exactly once (for periodic
# sides of >= 3 cells an offset's negative is a different offset), so the candidate work is
# 14/27 of a full stencil; pairs are then ordered as (min, max).
_OFFSETS = np.array([o for o in itertools.product((-1, 0, 1), repeat=3) if o >= (0, 0, 0)],
                    np.int32)  # [14, 3], row 0 = (0, 0, 0)


def cell_grid(box: Box, list_cutoff: float) -> tuple[int, int, int]:
    """Cells per direction (static). Raises ValueError if a periodic side is under 3 cells."""
    dims = []
    for k in range(3):
        n = int(math.floor(box.length[k] / list_cutoff))
        if box.periodic[k] and n < 3:
            raise InputError(
                f"periodic box side {'xyz'[k]} = {box.length[k]:g} m must be at least 3 x "
                f"(cut-off + skin) = {3 * list_cutoff:g} m"
            )
        dims.append(max(n, 1))
    return tuple(dims)


def _cell_coords(pos, box: Box, dims):
    lo = jnp.asarray(box.lo, pos.dtype)
    size = jnp.asarray([box.length[k] / dims[k] for k in range(3)], pos.dtype)
    c = jnp.floor((pos - lo) / size).astype(jnp.int32)
    return jnp.clip(c, 0, jnp.asarray(dims, jnp.int32) - 1)


def _cell_id(c, dims):
    return (c[..., 0] * dims[1] + c[..., 1]) * dims[2] + c[..., 2]


def cell_occupancy(pos, box: Box, list_cutoff: float):
    """Largest number of particles in one cell (int32 scalar)."""
    dims = cell_grid(box, list_cutoff)
    cid = _cell_id(_cell_coords(pos, box, dims), dims)
    counts = jax.ops.segment_sum(jnp.ones_like(cid), cid, num_segments=math.prod(dims))
    return jnp.max(counts)


_CANDIDATE_ROW_BLOCKS = 2


@functools.lru_cache(maxsize=32)
def _neighbour_cells(dims: tuple, periodic: tuple) -> np.ndarray:
    """Static table [n_cells, 14] of each cell's half-stencil cells (``n_cells``: none there).

    Built once per grid in numpy and embedded as a constant: computing the neighbour cell ids
    from the particles' cell coordinates inside the build let XLA fuse that arithmetic into the
    [N, 14, C] candidate gather and its consumers and redo it for every slot (the table alone
    made the build 1.5x faster on the benchmark bed).
    """
    n_cells = math.prod(dims)
    cc = np.stack(np.meshgrid(*[np.arange(d) for d in dims], indexing="ij"), -1).reshape(-1, 3)
    nc = cc[:, None, :] + _OFFSETS[None, :, :]
    ok = np.ones(nc.shape[:2], bool)
    for k in range(3):
        if periodic[k]:
            nc[..., k] %= dims[k]
        else:
            ok &= (nc[..., k] >= 0) & (nc[..., k] < dims[k])
    ids = (nc[..., 0] * dims[1] + nc[..., 1]) * dims[2] + nc[..., 2]
    return np.where(ok, ids, n_cells).astype(np.int32)


def _candidates(pos, mobile, box: Box, list_cutoff: float, cell_capacity: int,
                radius=None, pair_margin: float | None = None):
    """Candidate mask [N, 14 C], candidate indices and the largest cell occupancy.

    Row i's candidates are the members of its cell with a larger index and all members of the
    13 forward neighbour cells (half stencil); a pair (i, cand) may have cand < i. A pair is
    listed closer than ``list_cutoff``, or with ``radius`` and ``pair_margin`` closer than
    r_i + r_j + ``pair_margin`` (which must not exceed ``list_cutoff``: the cells are sized by
    it).
    """
    per_pair = pair_margin is not None
    if per_pair and radius is None:
        raise InputError("the pair list needs the radii for a per-pair cut-off (pair_margin)")
    n = pos.shape[0]
    dims = cell_grid(box, list_cutoff)
    n_cells = math.prod(dims)
    cid = _cell_id(_cell_coords(pos, box, dims), dims)
    order = jnp.argsort(cid).astype(jnp.int32)
    sorted_cid = cid[order]
    cells = jnp.arange(n_cells + 1, dtype=jnp.int32)  # + one empty cell (index n_cells)
    start = jnp.searchsorted(sorted_cid, cells, side="left").astype(jnp.int32)
    stop = jnp.searchsorted(sorted_cid, cells, side="right").astype(jnp.int32)
    count = stop - start
    slot = start[:, None] + jnp.arange(cell_capacity, dtype=jnp.int32)[None, :]
    members = jnp.where(
        slot < stop[:, None], order[jnp.minimum(slot, n - 1)], jnp.int32(n)
    )  # [n_cells + 1, C]

    table = jnp.asarray(_neighbour_cells(dims, tuple(box.periodic)))
    own = jnp.arange(_OFFSETS.shape[0]) == 0

    def rows(r0, r1):
        """Candidates [r1 - r0, 14 C] of particles r0..r1-1 and their mask."""
        cand = members[table[cid[r0:r1]]]  # [R, 14, C]
        ii = jnp.arange(r0, r1, dtype=jnp.int32)[:, None, None]
        cand = jnp.where(own[None, :, None] & (cand <= ii), jnp.int32(n), cand)
        cand = cand.reshape(r1 - r0, -1)
        valid = cand < n
        js = jnp.where(valid, cand, 0)
        dx = box.displacement(pos[r0:r1, None, :], pos[js])
        d2 = jnp.sum(dx * dx, axis=-1)
        if per_pair:
            reach = jnp.minimum(radius[r0:r1, None] + radius[js] + pair_margin, list_cutoff)
            near = d2 < reach * reach
        else:
            near = d2 < list_cutoff**2
        return valid & near & (mobile[r0:r1, None] | mobile[js]), cand

    # in row blocks (independent, and each block's [R, 14 C] temporaries stay in cache: the
    # build was 17% faster with two blocks on the benchmark bed)
    nb = min(_CANDIDATE_ROW_BLOCKS, n)
    cuts = [n * q // nb for q in range(nb + 1)]
    parts = [rows(r0, r1) for r0, r1 in zip(cuts[:-1], cuts[1:])]
    mask = jnp.concatenate([m for m, _ in parts]) if nb > 1 else parts[0][0]
    cand = jnp.concatenate([c for _, c in parts]) if nb > 1 else parts[0][1]
    return mask, cand, jnp.max(count).astype(jnp.int32)


def count_pairs(pos, mobile, box: Box, list_cutoff: float, cell_capacity: int, radius=None,
                pair_margin: float | None = None):
    """(number of pairs within the list cut-off, largest cell occupancy), int32 scalars."""
    mask, _, occ = _candidates(pos, mobile, box, list_cutoff, cell_capacity, radius, pair_margin)
    return jnp.sum(mask, dtype=jnp.int32), occ


def _key_dtype(n: int):
    """Integer dtype that holds the pair key i (n + 1) + j for i, j <= n, or None."""
    if (n + 1) ** 2 <= np.iinfo(np.int32).max:
        return jnp.int32
    if jax.config.jax_enable_x64:
        return jnp.int64
    return None


def _sort_pairs(i, j, n: int):
    """(i, j) sorted lexicographically.

    By one integer key i (n + 1) + j where it fits (int32 up to N = 46,339, int64 with x64):
    XLA CPU sorts a single key array with no comparator calls, 0.55 ms against 3.5 ms for
    ``lexsort`` at 25k pairs (and the build with it 1.6x faster). Otherwise a two-key sort.
    """
    kd = _key_dtype(n)
    if kd is None:
        return tuple(jax.lax.sort((i, j), num_keys=2))
    m = jnp.asarray(n + 1, kd)
    key = jnp.sort(i.astype(kd) * m + j.astype(kd))
    si = key // m
    return si.astype(jnp.int32), (key - si * m).astype(jnp.int32)


def _block_layout(i, j, needed, blocks: int, n: int):
    """Spread sorted pairs (real ones first) over ``blocks`` blocks of P / blocks slots each.

    Block b holds the sorted pairs [b q, (b + 1) q), q = ceil(count / blocks), then padding, so
    every block is sorted and the blocks follow each other in (i, j) order. Which pairs share a
    block depends on the count only, not on the capacity: a run that reallocated sums the forces
    in the same order as one that did not.
    """
    if blocks == 1:
        return i, j
    capacity = i.shape[0]
    pb = capacity // blocks
    cnt = jnp.minimum(needed, capacity)
    q = (cnt + (blocks - 1)) // blocks
    b = jnp.arange(blocks, dtype=jnp.int32)[:, None]
    s = jnp.arange(pb, dtype=jnp.int32)[None, :]
    src = b * q + s
    ok = (s < q) & (src < cnt)
    src = jnp.minimum(src, capacity - 1)
    pad = jnp.int32(n)
    return jnp.where(ok, i[src], pad).reshape(-1), jnp.where(ok, j[src], pad).reshape(-1)


def build_pairs(pos, mobile, box: Box, list_cutoff: float, cell_capacity: int, capacity: int,
                blocks: int = 1, radius=None, pair_margin: float | None = None):
    """Half pair list (i, j) [capacity] sorted by (i, j), padding N; plus needed and occupancy.

    With ``blocks`` > 1 the list is laid out in that many sorted blocks (:func:`_block_layout`);
    ``radius`` and ``pair_margin``: the per-pair cut-off (:func:`_candidates`).
    """
    n = pos.shape[0]
    if capacity % blocks:
        raise InputError(f"pair capacity {capacity} must be a multiple of blocks = {blocks}")
    mask, cand, occ = _candidates(pos, mobile, box, list_cutoff, cell_capacity, radius,
                                  pair_margin)
    rows, flat_idx, needed = _compact(mask, capacity, cell_capacity)
    keep = jnp.arange(capacity, dtype=jnp.int32) < needed
    other = cand.reshape(-1)[flat_idx]
    i = jnp.where(keep, jnp.minimum(rows, other), jnp.int32(n))
    j = jnp.where(keep, jnp.maximum(rows, other), jnp.int32(n))
    i, j = _sort_pairs(i, j, n)
    i, j = _block_layout(i, j, needed, blocks, n)
    return i, j, needed, occ


def _lex_lower_bound(oi, oj, qi, qj, n: int, lo=None, width: int | None = None):
    """Index of the first (oi, oj) >= (qi, qj) in [lo, lo + width) of a list sorted there
    (default: the whole list); lo + width if there is none."""
    p = oi.shape[0]
    width = p if width is None else width
    kd = _key_dtype(n)
    if kd is not None:  # one comparison per level, on the pair keys
        m = jnp.asarray(n + 1, kd)
        okey = oi.astype(kd) * m + oj.astype(kd)
        qkey = qi.astype(kd) * m + qj.astype(kd)
    lo = jnp.zeros(qi.shape, jnp.int32) if lo is None else lo
    hi = lo + width
    for _ in range(max(1, int(math.ceil(math.log2(width + 1))))):
        go = lo < hi
        mid = (lo + hi) // 2
        mc = jnp.minimum(mid, p - 1)
        if kd is not None:
            less = okey[mc] < qkey
        else:
            mi, mj = oi[mc], oj[mc]
            less = (mi < qi) | ((mi == qi) & (mj < qj))
        lo = jnp.where(go & less, mid + 1, lo)
        hi = jnp.where(go & ~less, mid, hi)
    return lo


def remap_history(old_i, old_j, old_hist: tuple, new_i, new_j, n: int,
                  old_blocks: int = 1) -> tuple:
    """Move per-pair history arrays [3, P_old] from an old list (``old_blocks`` sorted blocks)
    to a new one [3, P_new] (zeros for pairs that are new)."""
    p_old = old_i.shape[0]
    pb = p_old // old_blocks
    if old_blocks == 1:
        lo = None
    else:
        # the block a pair would be in: the last one whose first pair is <= it (empty blocks,
        # all padding, come last and compare greater)
        starts = jnp.arange(old_blocks, dtype=jnp.int32) * pb
        fi, fj = old_i[starts][1:], old_j[starts][1:]
        le = (fi[None, :] < new_i[:, None]) | ((fi[None, :] == new_i[:, None])
                                               & (fj[None, :] <= new_j[:, None]))
        lo = jnp.sum(le, axis=1, dtype=jnp.int32) * pb
    idx = _lex_lower_bound(old_i, old_j, new_i, new_j, n, lo, pb)
    idx_c = jnp.minimum(idx, p_old - 1)
    found = (idx < p_old) & (old_i[idx_c] == new_i) & (old_j[idx_c] == new_j) & (new_i < n)
    return tuple(jnp.where(found, h[:, idx_c], jnp.zeros((), h.dtype)) for h in old_hist)


def rebuild(pairs: PairList, pos, mobile, box: Box, list_cutoff: float, capacity: int | None = None,
            cell_capacity: int | None = None, blocks: int | None = None, *, walls=(),
            radius=None, t=0.0, wall_margin: float = 0.0,
            wall_capacity: tuple | None = None, pair_margin: float | None = None) -> PairList:
    """Rebuild the list at ``pos`` (jittable; capacities and blocks default to the current ones).

    Walls with a list (``wall_capacity`` > 0, default: the current capacities) get theirs
    rebuilt at time ``t`` with gap margin ``wall_margin`` [m] (needs ``radius``). With
    ``pair_margin`` [m] (and ``radius``) pairs are listed closer than r_i + r_j + pair_margin
    instead of ``list_cutoff`` (:attr:`~jaxregolith.dem.config.DEMConfig.pair_margin`).
    """
    n = pos.shape[0]
    capacity = pairs.capacity if capacity is None else capacity
    cell_capacity = pairs.cell_capacity if cell_capacity is None else cell_capacity
    blocks = pairs.blocks if blocks is None else blocks
    wall_capacity = pairs.wall_capacity if wall_capacity is None else tuple(wall_capacity)
    i, j, needed, occ = build_pairs(pos, mobile, box, list_cutoff, cell_capacity, capacity, blocks,
                                    radius, pair_margin)
    tan, rol = remap_history(pairs.i, pairs.j, (pairs.tangential, pairs.rolling), i, j, n,
                             pairs.blocks)
    if any(wall_capacity) and radius is None:
        raise InputError("rebuild: radius is needed to build the wall lists")
    wall_idx, wall_needed = wall_lists(pairs, walls, pos, radius, mobile, t, wall_margin,
                                        wall_capacity)
    return PairList(
        i=i,
        j=j,
        tangential=tan,
        rolling=rol,
        ref_pos=pos,
        needed=jnp.maximum(pairs.needed, needed),
        cell_needed=jnp.maximum(pairs.cell_needed, occ),
        n_builds=pairs.n_builds + 1,
        cell_capacity=cell_capacity,
        blocks=blocks,
        wall_idx=wall_idx,
        wall_needed=wall_needed,
        wall_travel=tuple(jnp.zeros((), pos.dtype) for _ in wall_idx),
    )


def add_wall_travel(pairs: PairList, walls, t0, t1) -> PairList:
    """``pairs`` with each listed wall's travel from ``t0`` to ``t1`` (its ``travel`` bound,
    see :class:`~jaxregolith.dem.boundaries.Wall`) added to ``wall_travel``: a step's share."""
    if len(pairs.wall_travel) != len(pairs.wall_idx):
        raise InputError(f"the pair list has {len(pairs.wall_travel)} wall travels for "
                         f"{len(pairs.wall_idx)} walls (a state from an older version?): make "
                         "the state again with init_state")
    trav = tuple(
        acc + walls[w].travel(t0, t1).astype(acc.dtype) if cap and w < len(walls) else acc
        for w, (cap, acc) in enumerate(zip(pairs.wall_capacity, pairs.wall_travel)))
    return replace(pairs, wall_travel=trav)


def needs_rebuild(pairs: PairList, pos, mobile, box: Box, skin: float):
    """True when a mobile particle moved more than skin/2 since the last build, or a listed
    wall travelled more than skin/2 (``wall_travel``, summed by :func:`add_wall_travel`)."""
    d = box.displacement(pairs.ref_pos, pos)
    d2 = jnp.where(mobile, jnp.sum(d * d, axis=-1), 0.0)
    out = jnp.max(d2) > (0.5 * skin) ** 2
    for cap, trav in zip(pairs.wall_capacity, pairs.wall_travel):
        if cap:
            out = out | (trav > 0.5 * skin)
    return out


_count_jit = _xla.jit(count_pairs, static_argnums=(2, 3, 4, 6))
_occ_jit = _xla.jit(cell_occupancy, static_argnums=(1, 2))
_rebuild_jit = _xla.jit(rebuild, static_argnums=(3, 4, 5, 6, 7),
                        static_argnames=("wall_margin", "wall_capacity", "pair_margin"))
_wall_count_jit = _xla.jit(
    lambda walls, pos, radius, mobile, t, margin: tuple(
        build_wall_list(w, pos, radius, mobile, t, margin, 1)[1] for w in walls),
    static_argnums=(5,))


#: Lists of fewer slots are not shared over devices (``DEMConfig.devices``): their force loop
#: is too short to pay for the devices' synchronisation (an all-reduce of the [N, 6] sums).
SHARD_MIN_SLOTS = 8192


def auto_blocks(capacity: int, devices: int = 1) -> int:
    """Pair-list blocks for a CPU: one per ~6,400 slots, from 1 to 4; with ``devices`` > 1
    and at least :data:`SHARD_MIN_SLOTS` slots, rounded up to a multiple of ``devices`` (each
    device takes whole blocks).

    Measured on the benchmark bed (25.5k slots, one core): 4 blocks made the float32 step 14%
    and the float64 step 27% faster than 1 (2 blocks: 12%; 8 blocks: slower again); on a
    1,000-sphere bed (1.4k slots) 4 blocks made a reverse-mode rollout 20% slower.
    """
    blocks = int(min(4, max(1, round(capacity / 6400))))
    if devices > 1 and capacity >= SHARD_MIN_SLOTS:
        blocks = -(-blocks // devices) * devices
    return blocks


def allocate(pos, mobile, box: Box, list_cutoff: float, *, old: PairList | None = None,
             capacity: int | None = None, cell_capacity: int | None = None,
             growth: float = 1.25, blocks: int | None = None, walls=(), radius=None,
             t=0.0, wall_margin: float = 0.0, wall_capacity: tuple | None = None,
             devices: int = 1, pair_margin: float | None = None) -> PairList:
    """Allocate (not jitted) a pair list at ``pos`` with room to spare, carrying ``old``'s history.

    Capacities not given are measured at ``pos`` and multiplied by ``growth`` (jax-md's 1.25);
    the pair capacity measured is at least
    :data:`~jaxregolith.dem.capacity.DENSE_PAIRS_PER_PARTICLE` per mobile particle.
    A given capacity is used as is, rounded up to a multiple of ``blocks`` (a too-small one
    overflows at the first build and the driver grows it). ``blocks``: how many blocks the
    force loop splits the pairs into (default: ``old``'s, else 1; ``"auto"``:
    :func:`auto_blocks` of the capacity, for ``devices`` sharing the force loop; see
    :func:`jaxregolith.dem.make_config`).

    ``pair_margin`` (with ``radius``): pairs are listed closer than r_i + r_j + pair_margin
    (:func:`rebuild`).

    ``walls``: the scene's walls; those :func:`listed_walls` picks get a list of the particles
    within ``wall_margin`` [m] of them at time ``t`` (needs ``radius``), with capacities
    ``wall_capacity`` (one per wall, 0 for an unlisted one; default: measured x ``growth``,
    at least 32).
    """
    pos = jnp.asarray(pos)
    n = pos.shape[0]
    dtype = pos.dtype
    if cell_capacity is None:
        occ = int(_occ_jit(pos, box, list_cutoff))
        cell_capacity = max(4, int(math.ceil(occ * growth)) + 1)
    if blocks is None:
        blocks = 1 if old is None else old.blocks
    if capacity is None:
        cnt, _ = _count_jit(pos, mobile, box, list_cutoff, cell_capacity,
                            None if radius is None else jnp.asarray(radius, dtype), pair_margin)
        # at least a dense packing's pairs for the mobile particles: a bed poured from a sparse
        # lattice starts with almost none and would otherwise grow (and recompile) several times
        n_mobile = n if mobile is None else int(np.sum(np.asarray(mobile)))
        capacity = max(16, int(math.ceil(max(int(cnt), DENSE_PAIRS_PER_PARTICLE * n_mobile)
                                         * growth)))
    if blocks == "auto":
        blocks = auto_blocks(int(capacity), devices)
    if not (isinstance(blocks, int) and blocks >= 1):
        raise InputError(f"blocks = {blocks!r} must be an integer >= 1 or 'auto'")
    capacity = -(-int(capacity) // blocks) * blocks
    walls = tuple(walls)
    listed = listed_walls(walls)
    if wall_capacity is None:
        wall_capacity = (0,) * len(walls)
        if any(listed):
            if radius is None:
                raise InputError("allocate: radius is needed to list particles near walls")
            counts = _wall_count_jit(walls, pos, jnp.asarray(radius, dtype), mobile,
                                     jnp.asarray(t, dtype), float(wall_margin))
            wall_capacity = tuple(max(32, int(math.ceil(int(c) * growth))) if ok else 0
                                  for c, ok in zip(counts, listed))
    wall_capacity = tuple(int(c) for c in wall_capacity)
    if len(wall_capacity) != len(walls):
        raise InputError(f"wall_capacity {wall_capacity} must give one capacity per wall "
                         f"({len(walls)} walls)")
    if old is None:
        old = PairList(
            i=jnp.full((1,), n, jnp.int32),
            j=jnp.full((1,), n, jnp.int32),
            tangential=jnp.zeros((3, 1), dtype),
            rolling=jnp.zeros((3, 1), dtype),
            ref_pos=pos,
            needed=jnp.int32(0),
            cell_needed=jnp.int32(0),
            n_builds=jnp.int32(0),
            cell_capacity=cell_capacity,
            blocks=1,
        )
    # a fresh allocation forgets the overflow counters of the old list
    old = replace(old, needed=jnp.int32(0), cell_needed=jnp.int32(0),
                  wall_needed=tuple(jnp.int32(0) for _ in walls),
                  wall_travel=tuple(jnp.zeros((), dtype) for _ in walls))
    return _rebuild_jit(old, pos, mobile, box, list_cutoff, capacity, cell_capacity, blocks,
                        walls=walls, radius=None if radius is None else jnp.asarray(radius, dtype),
                        t=jnp.asarray(t, dtype), wall_margin=float(wall_margin),
                        wall_capacity=wall_capacity, pair_margin=pair_margin)
