"""Cell list and half pair list: exactness against brute force, overflow, history remap."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.dem import neighbors
from jaxregolith.dem.capacity import DENSE_PAIRS_PER_PARTICLE, ladder_capacity
from jaxregolith.dem.boundaries import Box

BOX = Box((0.0, 0.0, 0.0), (0.02, 0.02, 0.015), (True, True, False))
CUT = 3.3e-3


def _random(n=300, seed=0):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0, 0, -0.002], [0.02, 0.02, 0.017], (n, 3))  # some outside in z
    return jnp.asarray(pos)


def _brute(pos, mobile, box, cut):
    pos = np.asarray(pos)
    mobile = np.asarray(mobile)
    d = pos[None, :, :] - pos[:, None, :]
    L = np.asarray(box.length)
    for k in range(3):
        if box.periodic[k]:
            d[..., k] -= L[k] * np.round(d[..., k] / L[k])
    close = np.sum(d * d, -1) < cut**2
    close &= np.triu(np.ones_like(close), 1).astype(bool)
    close &= mobile[:, None] | mobile[None, :]
    return {(int(a), int(b)) for a, b in zip(*np.nonzero(close))}


def _listed(pl, n):
    i, j = np.asarray(pl.i), np.asarray(pl.j)
    return {(int(a), int(b)) for a, b in zip(i, j) if a < n}


@pytest.mark.parametrize("blocks", [1, 3])
def test_pair_list_equals_brute_force_periodic(blocks):
    pos = _random()
    n = pos.shape[0]
    mobile = jnp.ones(n, bool)
    pl = neighbors.allocate(pos, mobile, BOX, CUT, blocks=blocks)
    assert not bool(pl.overflow) and pl.blocks == blocks and pl.capacity % blocks == 0
    assert _listed(pl, n) == _brute(pos, np.ones(n, bool), BOX, CUT)
    i, j = np.asarray(pl.i), np.asarray(pl.j)
    assert np.all((i < j) | (i == n))
    # each block: sorted by (i, j), its share of the pairs (ceil(count / blocks), the last one
    # the rest), padding at its end; the real pairs of all blocks in turn: sorted
    pb = pl.capacity // blocks
    count = int(np.sum(i < n))
    q = -(-count // blocks)
    real = []
    for b in range(blocks):
        keys = list(zip(i[b * pb:(b + 1) * pb], j[b * pb:(b + 1) * pb]))
        assert keys == sorted(keys)
        k = int(np.sum(i[b * pb:(b + 1) * pb] < n))
        assert k == min(q, max(count - b * q, 0))
        real += keys[:k]
    assert real == sorted(real) and len(real) == count


def test_capacity_rounded_up_to_blocks():
    pos = _random()
    pl = neighbors.allocate(pos, jnp.ones(pos.shape[0], bool), BOX, CUT, capacity=5, blocks=4)
    assert pl.capacity == 8 and bool(pl.overflow)
    with pytest.raises(ValueError, match="blocks = 0 must be an integer >= 1"):
        neighbors.allocate(pos, jnp.ones(pos.shape[0], bool), BOX, CUT, blocks=0)


def test_auto_blocks_follow_the_capacity():
    assert [neighbors.auto_blocks(c) for c in (16, 3200, 9600, 12800, 19200, 25536, 10**6)] == \
        [1, 1, 2, 2, 3, 4, 4]
    pos = _random()
    pl = neighbors.allocate(pos, jnp.ones(pos.shape[0], bool), BOX, CUT, blocks="auto")
    assert pl.blocks == 1  # a few hundred slots
    pl = neighbors.allocate(pos, jnp.ones(pos.shape[0], bool), BOX, CUT, blocks="auto",
                            capacity=20_000)
    assert pl.blocks == 3 and pl.capacity == 20_001


def test_ladder_rungs_and_the_dense_floor_of_a_measured_capacity():
    """Lists grow to rungs round(floor sqrt(2)^k) holding 1.25 x the need; a list measured at a
    sparse lattice (no pairs yet) gets room for a dense packing of its mobile particles."""
    rungs = [round(16 * 2 ** (k / 2)) for k in range(30)]
    for need in (0, 1, 12, 13, 100, 181, 5000):
        cap = ladder_capacity(need, 1.25, 16)
        assert cap in rungs and cap >= 1.25 * need
        smaller = [r for r in rungs if r < cap]
        assert not smaller or smaller[-1] < 1.25 * max(need, 16)
    assert ladder_capacity(100) == 128 and ladder_capacity(103) == 181
    # a doubling ladder without room (the excavation's per-stretch lists): the power of two
    # that holds the size exactly
    for size in (1, 64, 65, 600, 1024, 1025, 3000):
        cap = ladder_capacity(size, growth=1.0, floor=8, per_doubling=1)
        assert cap == max(8, 1 << (size - 1).bit_length())
    with pytest.raises(ValueError, match="per_doubling"):
        ladder_capacity(10, per_doubling=0)
    g = np.arange(4) * 0.01
    pos = jnp.asarray(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + 0.005)
    box = Box((0, 0, 0), (0.04, 0.04, 0.04), (True, True, True))
    mobile = np.arange(64) < 40
    pl = neighbors.allocate(pos, jnp.asarray(mobile), box, 0.002)    # spacing 5 x the cutoff
    assert int(pl.needed) == 0
    assert pl.capacity == math.ceil(DENSE_PAIRS_PER_PARTICLE * 40 * 1.25)


def test_frozen_pairs_excluded():
    pos = _random(seed=1)
    n = pos.shape[0]
    mobile = np.arange(n) % 3 == 0
    pl = neighbors.allocate(pos, jnp.asarray(mobile), BOX, CUT)
    listed = _listed(pl, n)
    assert listed == _brute(pos, mobile, BOX, CUT)
    assert all(mobile[a] or mobile[b] for a, b in listed)


def test_per_pair_reach_equals_brute_force_and_lists_fewer():
    """A polydisperse set with a per-pair margin lists exactly the pairs closer than
    r_i + r_j + margin (a subset of the global cut-off's list), and a rebuild keeps it so."""
    pos = _random(seed=2)
    n = pos.shape[0]
    rng = np.random.default_rng(3)
    radius = rng.uniform(0.8e-3, 1.5e-3, n)            # 2 r_max + margin = CUT
    margin = CUT - 2 * radius.max()
    mobile = np.arange(n) % 4 != 0
    pl = neighbors.allocate(pos, jnp.asarray(mobile), BOX, CUT, radius=jnp.asarray(radius),
                            pair_margin=margin, blocks=2)
    p = np.asarray(pos)
    d = p[None, :, :] - p[:, None, :]
    for k in range(2):
        d[..., k] -= 0.02 * np.round(d[..., k] / 0.02)
    close = np.sqrt(np.sum(d * d, -1)) < radius[:, None] + radius[None, :] + margin
    close &= np.triu(np.ones_like(close), 1).astype(bool) & (mobile[:, None] | mobile[None, :])
    want = {(int(a), int(b)) for a, b in zip(*np.nonzero(close))}
    every = _brute(pos, mobile, BOX, CUT)
    assert _listed(pl, n) == want and want < every and len(want) < 0.8 * len(every)
    again = jax.jit(neighbors.rebuild, static_argnums=(3, 4),
                    static_argnames=("pair_margin",))(
        pl, pos, jnp.asarray(mobile), BOX, CUT, radius=jnp.asarray(radius), pair_margin=margin)
    assert _listed(again, n) == want
    with pytest.raises(Exception, match="radii"):
        neighbors.count_pairs(pos, jnp.asarray(mobile), BOX, CUT, 8, None, margin)


def test_overflow_is_flagged_not_silent():
    pos = _random()
    mobile = jnp.ones(pos.shape[0], bool)
    full = neighbors.allocate(pos, mobile, BOX, CUT)
    small = neighbors.allocate(pos, mobile, BOX, CUT, capacity=5)
    assert bool(small.overflow) and int(small.needed) == int(full.needed)
    cells = neighbors.allocate(pos, mobile, BOX, CUT, cell_capacity=1)
    assert bool(cells.overflow) and int(cells.cell_needed) > 1


@pytest.mark.parametrize("old_blocks,new_blocks", [(1, 1), (3, 3), (1, 4), (4, 2)])
def test_history_follows_pair_across_rebuild(old_blocks, new_blocks):
    pos = _random(seed=2)
    n = pos.shape[0]
    mobile = jnp.ones(n, bool)
    pl = neighbors.allocate(pos, mobile, BOX, CUT, blocks=old_blocks)
    i, j = np.asarray(pl.i), np.asarray(pl.j)
    hist = np.where(i < n, i * 1000.0 + j, 0.0)
    tan = jnp.asarray(np.stack([hist, -hist, 2 * hist]))
    pl = pl.__class__(**{**pl.__dict__, "tangential": tan})
    moved = pos + 1e-4  # shifts the pair set a little (and wraps nothing important)
    rebuild = jax.jit(neighbors.rebuild, static_argnums=(3, 4, 5, 6, 7))
    cap = -(-(pl.capacity + 7) // new_blocks) * new_blocks
    new = rebuild(pl, moved, mobile, BOX, CUT, cap, None, new_blocks)
    assert new.blocks == new_blocks
    assert _listed(new, n) == _brute(moved, np.ones(n, bool), BOX, CUT)
    ni, nj = np.asarray(new.i), np.asarray(new.j)
    t = np.asarray(new.tangential)
    old = set(zip(i[i < n].tolist(), j[i < n].tolist()))
    for k in range(len(ni)):
        if ni[k] >= n:
            assert np.all(t[:, k] == 0)
        elif (ni[k], nj[k]) in old:
            assert t[0, k] == ni[k] * 1000.0 + nj[k] and t[2, k] == 2 * t[0, k]
        else:
            assert np.all(t[:, k] == 0)


def test_too_small_periodic_box_raises():
    with pytest.raises(ValueError, match="periodic box side x"):
        neighbors.cell_grid(Box((0, 0, 0), (0.005, 0.02, 0.02), (True, True, False)), CUT)


@pytest.mark.parametrize("shape,block", [((7, 84), 6), ((5, 14), 1), ((3, 30), 30), ((4, 10), 3)])
def test_row_cumsum_equals_numpy(shape, block):
    x = np.random.default_rng(1).integers(0, 2, shape).astype(np.int32)
    got = np.asarray(neighbors._row_cumsum(jnp.asarray(x), block))
    np.testing.assert_array_equal(got, np.cumsum(x, axis=1))


def test_compact_equals_nonzero():
    mask = np.random.default_rng(2).random((50, 14 * 4)) < 0.1
    rows, flat, needed = neighbors._compact(jnp.asarray(mask), 400, 4)
    r_ref, c_ref = np.nonzero(mask)
    k = int(needed)
    assert k == r_ref.size
    np.testing.assert_array_equal(np.asarray(rows)[:k], r_ref)
    np.testing.assert_array_equal(np.asarray(flat)[:k], r_ref * mask.shape[1] + c_ref)


@pytest.mark.parametrize("n", [300, 46_339, 100_000])
@pytest.mark.parametrize("two_key", [False, True])
def test_pair_sort_and_search_equal_numpy(n, two_key, monkeypatch):
    """The pair sort and the history search, on one integer key (int32 up to N = 46,339, int64
    beyond with x64) and on the two-key fallback, against numpy's lexsort/searchsorted."""
    if two_key:
        monkeypatch.setattr(neighbors, "_key_dtype", lambda n: None)
    else:
        assert neighbors._key_dtype(n) == (jnp.int32 if n <= 46_339 else jnp.int64)
    rng = np.random.default_rng(n)
    p = 2000
    a = rng.integers(0, n, p)
    b = rng.integers(0, n, p)
    i, j = np.minimum(a, b).astype(np.int32), np.maximum(a, b).astype(np.int32)
    i[-50:] = j[-50:] = n  # padding
    i[:20] = n - 1  # large indices, where an overflowing key would wrap
    j[:20] = n - 1 - np.arange(20) % 3
    si, sj = neighbors._sort_pairs(jnp.asarray(i), jnp.asarray(j), n)
    order = np.lexsort((j, i))
    np.testing.assert_array_equal(np.asarray(si), i[order])
    np.testing.assert_array_equal(np.asarray(sj), j[order])
    # lower bound of queries (some present, some absent) in the sorted list
    qi = np.concatenate([i[:300], rng.integers(0, n, 300)]).astype(np.int32)
    qj = np.concatenate([j[:300], rng.integers(0, n, 300)]).astype(np.int32)
    got = neighbors._lex_lower_bound(si, sj, jnp.asarray(qi), jnp.asarray(qj), n)
    keys = i[order].astype(np.int64) * (n + 1) + j[order]
    want = np.searchsorted(keys, qi.astype(np.int64) * (n + 1) + qj, side="left")
    np.testing.assert_array_equal(np.asarray(got), want)
