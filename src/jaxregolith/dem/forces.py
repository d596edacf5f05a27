"""Contact forces of one configuration: the particle--particle pair loop and the walls.

:func:`compute_forces` evaluates every contact force and torque (with gravity) at given
positions and (half-step) velocities, advancing the contact springs by ``dt_hist``:

* :func:`pair_forces` -- the half pair list, block by block (the list's layout,
  :class:`~jaxregolith.dem.state.PairList`), each block through the pure pair law
  :func:`~jaxregolith.dem.contact.contact_law`, the two ends' sums scattered in one pass;
  shared over ``DEMConfig.devices`` devices (:func:`pair_shards`: a ``shard_map`` whose
  [N, 6] sums are added with ``psum``);
* :func:`wall_forces` -- every wall or body of the ``walls`` tuple
  (:class:`~jaxregolith.dem.boundaries.Wall`), through the same pair law, on the particles
  its list names (or all), with the force and torque the wall receives.

Internally vectors are component-first ([3, P] per pair, [3, N, S] per wall slot).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as Pspec

from jaxregolith.dem import neighbors
from jaxregolith.dem.boundaries import WallContact
from jaxregolith.dem.config import DEMConfig
from jaxregolith.dem.contact import ContactGeometry, contact_law, cross, safe_norm
from jaxregolith.dem.materials import DEMParams, pair_material
from jaxregolith.dem.state import Particles, mass_and_inertia

__all__ = [
    "StepOutput",
    "compute_forces",
    "pair_forces",
    "wall_forces",
    "pair_shards",
    "derived_quantities",
    "PREFIX_MIN_SLOTS",
    "PREFIX_FRACTIONS",
    "PAIR_AXIS",
]

#: among these fractions of it and the whole block, that holds its real pairs
#: (:func:`compute_forces`; a list is allocated at 1.25 x its need, i.e. 0.8 of it real).
#: Measured on the benchmark bed (34k slots, float32, one core, same process): 0.82 alone
#: made a step ~6% faster, (0.82, 0.9) ~4%; the extra branch costs compile time (5.5 s ->
#: 8.3 s with one, 11 s with two), which only long runs of large lists win back, hence the
#: threshold (the CPU-scale excavation's lists are 10-15k slots).
PREFIX_MIN_SLOTS = 16384
PREFIX_FRACTIONS = (0.82,)
#: Name of the mesh axis the particle--particle force loop is shared over (``DEMConfig.devices``).
PAIR_AXIS = "pairs"


class StepOutput(NamedTuple):
    """Per-step measurements (stacked over steps by :func:`rollout`).

    Attributes:
      wall_force: [W, 3] force each wall/body receives from the particles [N].
      wall_torque: [W, 3] torque each wall/body receives about its ``torque_center`` [N m].
      n_contacts: int32, active particle--particle contacts.
      max_overlap: largest particle--particle or particle--wall overlap [m].
      untested_room: [W] for a wall with a ``candidates`` list, the smallest room left to a
        mobile particle *not* on it: its ``slack`` minus how far it has moved from ``ref_pos``
        [m] (inf for walls that test every particle). Negative: an unlisted particle may have
        reached the wall, and the steps must be redone with a longer list.
    """

    wall_force: jax.Array
    wall_torque: jax.Array
    n_contacts: jax.Array
    max_overlap: jax.Array
    untested_room: jax.Array



def pair_shards(config: DEMConfig, pairs) -> int:
    """How many devices share this list's force loop: ``config.devices`` when they divide its
    blocks (each device takes whole blocks) and it has at least
    :data:`neighbors.SHARD_MIN_SLOTS` slots, else 1 (a small list is not shared)."""
    d = config.devices
    if d > 1 and pairs.blocks % d == 0 and pairs.capacity >= neighbors.SHARD_MIN_SLOTS:
        return d
    return 1


@functools.cache
def _pair_mesh(shards: int):
    return jax.sharding.Mesh(np.array(jax.local_devices()[:shards]), (PAIR_AXIS,))


def derived_quantities(particles: Particles, params: DEMParams):
    """(mass [N], moment of inertia [N]) of the particles at the parameters' density."""
    return mass_and_inertia(particles.radius, params.density)


def _pair_sum(f, tau_i, tau_j, i, j, n):
    """[N, 6] sums of (f, tau_i) over the pairs' i sides and (-f, tau_j) over their j sides.

    One scatter of the [2P, 6] update rows (both ends' rows one after the other) into an
    [N + 1, 6] buffer (padding slots add into row N). One scatter, not one per end: with two,
    XLA fused the whole contact law into each scatter's update operand and so computed it
    twice per step (profiled: 2 x 1.35 ms of a 4.8 ms float32 step on the benchmark bed; one
    scatter made the step 23% faster). The updates are materialised first
    (``optimization_barrier``) and scattered as rows of 6 contiguous numbers: XLA's CPU
    scatter is a loop over the update rows, and on the benchmark bed (2 cores, float32, 1000
    steps, same process, bit-identical results) rows made the step 5-17% faster than the
    component-first [6, N + 1] scatter (3.44-3.69e6 -> 3.83-4.02e6 particle-steps/s; a
    scatter alone: 0.20 -> 0.15 ms for 17k rows, one core).
    """
    upd = jnp.concatenate([jnp.concatenate([f, tau_i]), jnp.concatenate([-f, tau_j])], axis=1).T
    upd = jax.lax.optimization_barrier(upd)
    out = jnp.zeros((n + 1, 6), f.dtype).at[jnp.concatenate([i, j])].add(upd)
    return out[:n]


def _block_forces(box, features, n, i, j, xi, m_roll, pts, dt_hist):
    """[N, 6] force and torque sums of one block of pairs, its new histories and stats.
    ``pts``: the particle arrays and the pair material (arguments, not closed over, so that
    they enter a ``shard_map`` as its inputs)."""
    pos_t, vel_t, omega_t, radius, mass, mobile, mat = pts
    valid = i < n
    i_s = jnp.where(valid, i, 0)
    j_s = jnp.where(valid, j, 0)
    dx = box.displacement(pos_t[:, i_s], pos_t[:, j_s], axis=0)
    dist = safe_norm(dx)
    nrm = dx / jnp.where(dist > 0, dist, 1.0)
    ri, rj = radius[i_s], radius[j_s]
    delta = ri + rj - dist
    mi, mj = mass[i_s], mass[j_s]
    mob_i, mob_j = mobile[i_s], mobile[j_s]
    m_star = jnp.where(mob_i & mob_j, mi * mj / (mi + mj), jnp.where(mob_i, mi, mj))
    r_star = ri * rj / (ri + rj)
    li = ri - 0.5 * delta
    lj = rj - 0.5 * delta
    wi, wj = omega_t[:, i_s], omega_t[:, j_s]
    # omega_i x (li n) + omega_j x (lj n) = (li omega_i + lj omega_j) x n
    v_rel = vel_t[:, i_s] - vel_t[:, j_s] + cross(li * wi + lj * wj, nrm)
    if features.rolling == "epsd":
        ai, aj = mi * ri**2, mj * rj**2
        inertia_r = 1.4 * ai * aj / (ai + aj)
    else:
        inertia_r = r_star
    geom = ContactGeometry(nrm, delta, valid, v_rel, wi - wj, r_star, m_star, inertia_r)
    res = contact_law(geom, mat, xi, m_roll, dt_hist, features)
    f = res.force
    if features.friction:
        nxf = cross(nrm, f)
        tau_i = li * nxf
        tau_j = lj * nxf
    else:
        tau_i = tau_j = jnp.zeros_like(f)
    if features.rolling != "none":
        tau_i = tau_i + res.torque_r
        tau_j = tau_j - res.torque_r
    summed = _pair_sum(f, tau_i, tau_j, i, j, n)
    return (summed, res.tangential, res.rolling, jnp.sum(res.active, dtype=jnp.int32),
            jnp.max(jnp.where(res.active, delta, 0.0)))


def _blocks_forces(block, length, nb, i_all, j_all, tan_all, rol_all, pts):
    """The sums over the first ``length`` slots of each of the ``nb`` blocks of these list
    arrays (the later slots must be padding: their new histories are zero)."""
    pb = i_all.shape[0] // nb
    dtype = tan_all.dtype
    blocks = [block(i_all[b * pb:b * pb + length], j_all[b * pb:b * pb + length],
                    tan_all[:, b * pb:b * pb + length], rol_all[:, b * pb:b * pb + length], pts)
              for b in range(nb)]
    # pairwise (b0 + b1) + (b2 + b3): the order a device share's sum and the psum over the
    # shares give, so that runs over 1 and 2 devices add in the same order (they agree to the
    # last bits; XLA may still contract the two programs' arithmetic differently)
    sums = [blk[0] for blk in blocks]
    while len(sums) > 1:
        sums = [sums[k] + sums[k + 1] if k + 1 < len(sums) else sums[k]
                for k in range(0, len(sums), 2)]
    if length < pb:
        pad = jnp.zeros((3, pb - length), dtype)
        tan = [jnp.concatenate([blk[1], pad], axis=1) for blk in blocks]
        rol = [jnp.concatenate([blk[2], pad], axis=1) for blk in blocks]
    else:
        tan, rol = [blk[1] for blk in blocks], [blk[2] for blk in blocks]
    new_tan = tan[0] if nb == 1 else jnp.concatenate(tan, axis=1)
    new_rol = rol[0] if nb == 1 else jnp.concatenate(rol, axis=1)
    n_contacts = sum(blk[3] for blk in blocks[1:]) + blocks[0][3]
    max_overlap = jnp.max(jnp.stack([blk[4] for blk in blocks]))
    return sums[0], new_tan, new_rol, n_contacts, max_overlap


def pair_forces(particles: Particles, pairs, params: DEMParams, config: DEMConfig, derived,
                dt_hist):
    """The particle--particle contacts of the pair list.

    Block by block (the list's layout, ``PairList.blocks``): the blocks are independent, and
    on a CPU each block's working set stays in cache (:func:`neighbors.auto_blocks` gives the
    measurements). Shared over :func:`pair_shards` devices when the list is large.

    Returns: (force [N, 3], torque [N, 3], new tangential springs [3, P], new rolling springs
    [3, P], active contacts (int32), largest overlap [m]).
    """
    features, box = config.features, config.box
    radius, mobile = particles.radius, particles.mobile
    n = radius.shape[0]
    mass, _ = derived
    mat = pair_material(params.particle, params.particle, params.pp)
    shards = pair_shards(config, pairs)
    block = functools.partial(_block_forces, box, features, n, dt_hist=dt_hist)

    def list_forces(i_all, j_all, tan_all, rol_all, pts):
        """The sums over these list arrays (all of the list, or one device's share of it)."""
        nb = pairs.blocks // shards
        pb = i_all.shape[0] // nb
        # Padding is most of the list's spare capacity (a list is allocated 25% larger than
        # its need), and a padding slot costs what a pair does. In a large list a block's real
        # pairs are a prefix of it (neighbors._block_layout), so only the shortest of
        # PREFIX_FRACTIONS of every block that holds them is computed (a lax.switch between
        # compiled lengths; the result is the same as over the whole list, bit for bit in the
        # measurements).
        lengths = sorted({min(pb, int(math.ceil(f * pb))) for f in PREFIX_FRACTIONS} | {pb})
        args = (i_all, j_all, tan_all, rol_all, pts)
        if pairs.capacity >= PREFIX_MIN_SLOTS and len(lengths) > 1:
            per_block = -(-jnp.sum(i_all < n, dtype=jnp.int32) // nb)  # real pairs per block
            which = sum((per_block > ln).astype(jnp.int32) for ln in lengths[:-1])
            res = jax.lax.switch(
                which, [functools.partial(_blocks_forces, block, ln, nb) for ln in lengths],
                *args)
        else:
            res = _blocks_forces(block, pb, nb, *args)
        if shards == 1:
            return res
        summed, new_tan, new_rol, n_contacts, max_overlap = res
        return (jax.lax.psum(summed, PAIR_AXIS), new_tan, new_rol,
                jax.lax.psum(n_contacts, PAIR_AXIS),
                # a diagnostic; pmax has no derivative rule
                jax.lax.pmax(jax.lax.stop_gradient(max_overlap), PAIR_AXIS))

    pts = (particles.pos.T, particles.vel.T, particles.omega.T, radius, mass, mobile, mat)
    list_arrays = (pairs.i, pairs.j, pairs.tangential, pairs.rolling, pts)
    if shards == 1:
        summed, new_tan, new_rol, n_contacts, max_overlap = list_forces(*list_arrays)
    else:
        # Each of ``shards`` devices takes a contiguous share of the blocks; the force sums are
        # added over the devices, the new histories stay with their device's share.
        rows, cols = Pspec(PAIR_AXIS), Pspec(None, PAIR_AXIS)
        summed, new_tan, new_rol, n_contacts, max_overlap = jax.shard_map(
            list_forces, mesh=_pair_mesh(shards), in_specs=(rows, rows, cols, cols, Pspec()),
            out_specs=(Pspec(), cols, cols, Pspec(), Pspec()),
        )(*list_arrays)
    return summed[:, :3], summed[:, 3:], new_tan, new_rol, n_contacts, max_overlap


#: ``needed`` at or above this marks a particle with more contacts than a wall's ``n_active``
#: (the count is ``needed - ACTIVE_OVERFLOW``; the driver reports it).
ACTIVE_OVERFLOW = 1 << 20


def _compact(wc, hist_t, hist_r, k: int):
    """The ``k`` first valid slots of each particle ([N, S] -> [N, k]), their histories, a
    function putting [3, N, k] results back into [3, N, S] (zeros elsewhere) and the most
    valid slots any particle had."""
    s = wc.valid.shape[1]
    slot = jnp.arange(s, dtype=jnp.int32)
    rank = jnp.where(wc.valid, 0, s).astype(jnp.int32) + slot[None, :]
    order = jnp.argsort(rank, axis=1)[:, :k].astype(jnp.int32)                      # [N, k]
    take = lambda x: jnp.take_along_axis(  # noqa: E731
        x, order.reshape(order.shape + (1,) * (x.ndim - 2)), axis=1)
    taken = WallContact(*[take(x) for x in wc])
    h_take = lambda h: jnp.take_along_axis(h, order[None], axis=2)  # noqa: E731
    onehot = order[:, :, None] == slot[None, None, :]                                 # [N, k, S]

    def back(h):
        return jnp.sum(jnp.where(onehot[None], h[..., None], 0.0), axis=2)

    active = jnp.max(jnp.sum(wc.valid, axis=1), initial=0).astype(jnp.int32)
    return taken, h_take(hist_t), h_take(hist_r), back, active


def wall_forces(particles: Particles, pairs, wall, w: int, hist_t, hist_r, params: DEMParams,
                config: DEMConfig, t, derived, dt_hist, force, torque, slots=None):
    """The contacts of wall number ``w`` of the scene (any :class:`Wall`), added to the
    particles' ``force`` and ``torque`` [N, 3] (added in place of a separate sum: a listed
    wall scatters into them directly).

    The particles tested are the wall's own ``candidates`` (a scene's list), the engine's list
    for it (``pairs.wall_idx[w]``), or all. ``hist_t``/``hist_r``: its [3, N, S] histories.
    ``slots``: for a wall whose slots remember their triangle (it has ``assign_slots``, e.g.
    :class:`~jaxregolith.dem.mesh_wall.MeshWall`), the previous step's [N, S] assignment; a
    slot that changes triangle starts with zero springs.

    Returns: (force [N, 3] and torque [N, 3] with the wall's contacts added, new histories
    (tangential, rolling) [3, N, S], force [3] and torque [3] about ``wall.torque_center`` the
    wall receives, largest overlap [m], ``untested_room`` [m] (see :class:`StepOutput`),
    (new slots [N, S] or None, the most triangles a particle had within reach or None)).
    """
    features, box = config.features, config.box
    radius, mobile = particles.radius, particles.mobile
    vel_t, omega_t = particles.vel.T, particles.omega.T
    n = radius.shape[0]
    dtype = radius.dtype
    mass, _ = derived
    wall_caps = pairs.wall_capacity
    cand = getattr(wall, "candidates", None)
    engine_list = cand is None and w < len(wall_caps) and wall_caps[w] > 0
    if engine_list:  # the pair list's list of this wall: complete by construction
        cand = pairs.wall_idx[w]
    untested = jnp.asarray(jnp.inf, dtype)
    if cand is None:  # every particle is tested against this wall
        sel, pos_w, rad_w, mass_w, mob_w = None, particles.pos, radius, mass, mobile
        vel_w, omega_w = vel_t, omega_t
    else:  # only the listed particles (padding: index >= N)
        in_list = cand < n
        sel = jnp.where(in_list, cand, 0)
        pos_w, rad_w, mass_w = particles.pos[sel], radius[sel], mass[sel]
        mob_w = mobile[sel] & in_list
        vel_w, omega_w = vel_t[:, sel], omega_t[:, sel]
        hist_t, hist_r = hist_t[:, sel], hist_r[:, sel]
        if not engine_list:
            tested = jnp.zeros(n + 1, bool).at[cand].set(True, mode="drop")[:n]
            moved = safe_norm(
                box.displacement(jnp.asarray(wall.ref_pos, dtype), particles.pos), axis=-1)
            room = jnp.where(mobile & ~tested, jnp.asarray(wall.slack, dtype) - moved, jnp.inf)
            untested = jnp.min(room)
    slotted = slots is not None and hasattr(wall, "assign_slots")
    back = None  # set when the contacts are compacted: puts their springs back into the slots
    if slotted:
        prev = slots if sel is None else slots[sel]
        new_slots, needed, wc = wall.slot_contacts(prev, pos_w, rad_w, t)
        same = (new_slots == prev)[None]
        hist_t, hist_r = jnp.where(same, hist_t, 0.0), jnp.where(same, hist_r, 0.0)
        hist_t, hist_r = wall.carry_springs(wc, hist_t, hist_r, rad_w)
        n_active = getattr(wall, "n_active", None)
        if n_active is not None and n_active < wall.n_slots:
            # the contact law only for the slots in contact, at most n_active a particle
            # (valid slots first, in slot order); the others hold no springs
            wc, hist_t, hist_r, back, active = _compact(wc, hist_t, hist_r, n_active)
            needed = jnp.where(active > n_active, ACTIVE_OVERFLOW + active, needed)
        if sel is not None:  # unlisted particles hold no triangle
            new_slots = jnp.full_like(slots, wall.n_triangles).at[cand].set(new_slots,
                                                                           mode="drop")
    else:
        new_slots = needed = None
        wc = wall.contacts(pos_w, rad_w, t)
    wm = params.walls[wall.material]
    wmat = pair_material(params.particle, wm.elastic, wm.interaction)
    normal = jnp.moveaxis(wc.normal, -1, 0)  # [3, N, S]
    point = jnp.moveaxis(wc.point, -1, 0)
    lever = point - pos_w.T[:, :, None]
    shape = wc.overlap.shape
    r_b = jnp.broadcast_to(rad_w[:, None], shape)
    m_b = jnp.broadcast_to(mass_w[:, None], shape)
    wv = jnp.broadcast_to(omega_w[:, :, None], (3,) + shape)
    vw_rel = vel_w[:, :, None] + cross(wv, lever) - jnp.moveaxis(wc.velocity, -1, 0)
    ww_rel = wv - jnp.moveaxis(wc.angular_velocity, -1, 0)
    wvalid = wc.valid & mob_w[:, None]
    inertia_rw = 1.4 * m_b * r_b**2 if features.rolling == "epsd" else r_b
    wgeom = ContactGeometry(normal, wc.overlap, wvalid, vw_rel, ww_rel, r_b, m_b, inertia_rw)
    wres = contact_law(wgeom, wmat, hist_t, hist_r, dt_hist, features)
    fw = wres.force  # on the particles [3, N, S]
    tw = cross(lever, fw)
    if features.rolling != "none":
        tw = tw + wres.torque_r
    f_sum, t_sum = jnp.sum(fw, axis=2).T, jnp.sum(tw, axis=2).T
    new_t, new_r = wres.tangential, wres.rolling
    if back is not None:  # the compacted contacts' springs back into their slots
        new_t, new_r = back(new_t), back(new_r)
    if sel is None:
        force, torque = force + f_sum, torque + t_sum
    else:  # padding rows carry zero force (mob_w False) and are dropped from the histories
        force = force.at[sel].add(f_sum)
        torque = torque.at[sel].add(t_sum)
        # unlisted particles cannot touch the wall: their histories are reset
        s_w = new_t.shape[2]
        new_t = jnp.zeros((3, n, s_w), dtype).at[:, cand].set(new_t, mode="drop")
        new_r = jnp.zeros((3, n, s_w), dtype).at[:, cand].set(new_r, mode="drop")
    center = jnp.asarray(wall.torque_center, dtype)
    body_f = -jnp.sum(fw, axis=(1, 2))
    body_t = -jnp.sum(cross(point - center[:, None, None], fw), axis=(1, 2))
    if features.rolling != "none" and features.wall_rolling_torque:
        body_t = body_t - jnp.sum(wres.torque_r, axis=(1, 2))
    max_overlap = jnp.max(jnp.where(wres.active, wc.overlap, 0.0))
    return (force, torque, (new_t, new_r), body_f, body_t, max_overlap, untested,
            (new_slots, needed))


def compute_forces(particles: Particles, pairs, wall_tangential, wall_rolling, params: DEMParams,
                   config: DEMConfig, walls, t, derived, dt_hist, wall_slots=()):
    """All contact forces and torques, with gravity, for one configuration.

    Args:
      particles: positions/velocities to evaluate at (velocities: the half-step ones).
      pairs: :class:`PairList` (its histories are the previous step's).
      wall_tangential, wall_rolling: per-wall history tuples ([3, N, S] each).
      params, config, walls: the scene. t: time [s]. derived: (mass [N], inertia [N]).
      dt_hist: time step used to advance the springs (0: evaluate without advancing).
      wall_slots: per-wall slot assignments (``DEMState.wall_slots``; () or a wall's entry of
        shape [0]: the wall does not keep one).

    Returns: (force [N,3], torque [N,3], (tangential [3,P], rolling [3,P]),
      (wall_tangential, wall_rolling, wall_slots, wall_slot_needed), StepOutput); a wall
      without slots has [0]-shaped entries in the last two.
    """
    dtype = particles.radius.dtype
    force, torque, new_tan, new_rol, n_contacts, max_overlap = pair_forces(
        particles, pairs, params, config, derived, dt_hist)
    wall_f, wall_t, new_wt, new_wr, untested, new_ws, new_wn = [], [], [], [], [], [], []
    for w, wall in enumerate(walls):
        prev = wall_slots[w] if w < len(wall_slots) and wall_slots[w].ndim == 2 else None
        force, torque, (ht, hr), body_f, body_t, ov, room, (ws, wn) = wall_forces(
            particles, pairs, wall, w, wall_tangential[w], wall_rolling[w], params, config, t,
            derived, dt_hist, force, torque, slots=prev)
        new_wt.append(ht)
        new_wr.append(hr)
        new_ws.append(jnp.zeros((0,), jnp.int32) if ws is None else ws)
        new_wn.append(jnp.int32(0) if wn is None else wn)
        wall_f.append(body_f)
        wall_t.append(body_t)
        untested.append(room)
        max_overlap = jnp.maximum(max_overlap, ov)
    mass, _ = derived
    g = jnp.asarray(params.gravity, dtype)
    force = force + jnp.where(particles.mobile[:, None], mass[:, None] * g, 0.0)
    if walls:
        wf, wt, us = jnp.stack(wall_f), jnp.stack(wall_t), jnp.stack(untested)
    else:
        wf = wt = jnp.zeros((0, 3), dtype)
        us = jnp.zeros((0,), dtype)
    out = StepOutput(wf, wt, n_contacts, max_overlap, us)
    return (force, torque, (new_tan, new_rol),
            (tuple(new_wt), tuple(new_wr), tuple(new_ws), tuple(new_wn)), out)
