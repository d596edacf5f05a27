"""Forces, velocity-Verlet integration, rollouts (scan, chunks, checkpointed gradients), drivers.

Integrator (velocity Verlet as LIGGGHTS' ``fix nve/sphere``; translation and rotation alike)::

    v_{n+1/2} = v_n + dt/2 F_n/m,   w_{n+1/2} = w_n + dt/2 T_n/I
    x_{n+1}   = x_n + dt v_{n+1/2}                       (wrapped in periodic directions)
    F_{n+1}, T_{n+1} = forces(x_{n+1}, v_{n+1/2}, w_{n+1/2})   (+ m g)
    v_{n+1}   = v_{n+1/2} + dt/2 F_{n+1}/m,  w_{n+1} = w_{n+1/2} + dt/2 T_{n+1}/I

Velocity-dependent forces (damping, friction) use the half-step velocities. Frozen particles
(``mobile`` False) are not integrated.

Time step: Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) of the smallest particle.
:func:`suggest_timestep` returns 20% of T_R (EDEM's automatic choice); :func:`check_timestep`
refuses dt > 40% of T_R (the top of the usual 10-40% range) with a ValueError.

Errors are never carried on: a step whose result is not finite records its number in
``DEMState.bad_step``, and :func:`rollout` takes no further step (the later steps of the scan are
skipped by a ``lax.cond`` and their outputs are NaN); :func:`simulate` then redoes the chunk up
to the step before, so that it holds the last finite state, and raises
:class:`DEMDivergenceError` naming the step. (Holding the last finite state inside every step
instead, by a select over the whole state, cost 7% of a float32 step on the benchmark bed.) A neighbour-list overflow is recorded in the pair
list; :func:`simulate` reallocates and redoes the chunk.
"""

from __future__ import annotations

import functools
import math
import pickle
from dataclasses import dataclass, field, replace
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith._validate import check_range, is_concrete
from jaxregolith import _xla
from jaxregolith.dem import neighbors
from jaxregolith.dem.boundaries import Box
from jaxregolith.dem.contact import (
    JKR_D_CRIT,
    ContactGeometry,
    Features,
    contact_law,
    cross,
    hertz_energy,
    jkr_scale,
    safe_norm,
)
from jaxregolith.dem.materials import DEMParams, effective_moduli, pair_material
from jaxregolith.dem.state import OK, DEMState, Particles, mass_and_inertia
from jaxregolith.errors import InputError

__all__ = [
    "DEMConfig",
    "make_config",
    "StepOutput",
    "DEMDivergenceError",
    "rayleigh_time",
    "hertz_contact_time",
    "suggest_timestep",
    "check_timestep",
    "DEFAULT_DT_FRACTION",
    "pair_shards",
    "MAX_DT_FRACTION",
    "init_state",
    "reconfigure",
    "compute_forces",
    "step",
    "rollout",
    "simulate",
    "SimulationResult",
    "energy",
    "save_state",
    "load_state",
    "trace_count",
]

#: Fraction of the Rayleigh time :func:`suggest_timestep` uses (EDEM's automatic step).
DEFAULT_DT_FRACTION = 0.2
#: Largest fraction of the Rayleigh time a run accepts.
MAX_DT_FRACTION = 0.4
#: Pair lists of at least this many slots compute only the shortest prefix of every block,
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

_TRACES = {"step": 0}


def trace_count() -> int:
    """How many times :func:`step` has been traced (for recompilation tests)."""
    return _TRACES["step"]


class DEMDivergenceError(FloatingPointError):
    """A step produced a non-finite state. ``.step`` is its number, ``.state`` the last good one."""

    def __init__(self, message, step, state=None):
        super().__init__(message)
        self.step = step
        self.state = state


@dataclass(frozen=True)
class DEMConfig:
    """Static configuration of a DEM run (hashable; changing it recompiles).

    Attributes:
      dt: time step [s].
      box: :class:`Box`.
      cutoff: largest centre distance at which two particles interact [m]
        (2 R_max, plus the JKR range |delta_c| with cohesion).
      skin: neighbour-list skin [m]; pairs closer than cutoff + skin are listed.
      features: :class:`Features` (which laws are traced).
      pair_blocks: how many blocks the pair list is laid out in, and the force loop run over
        (:class:`~jaxregolith.dem.state.PairList`; used when the list is allocated); 0: chosen
        from the list's capacity when it is allocated (:func:`neighbors.auto_blocks`).
      wall_lists: plane walls without a list of their own test only the particles within
        reach (:func:`neighbors.listed_walls`); False: every particle, every step.
      wall_range: largest gap at which a particle--wall contact acts [m] (the JKR range with
        cohesion, else 0); a wall's list holds the particles closer than skin + wall_range.
      devices: how many of JAX's local devices share the particle--particle force loop
        (:func:`pair_shards`): each computes the forces of a contiguous share of the pair
        list's blocks and the sums are added over them (``jax.shard_map``, ``psum``); the
        rest of the step is computed alike on each. On a CPU the devices are XLA host
        devices, which :func:`jaxregolith.cpu_devices` makes, one per core.
    """

    dt: float
    box: Box
    cutoff: float
    skin: float
    features: Features = field(default_factory=Features)
    pair_blocks: int = 1
    wall_lists: bool = True
    wall_range: float = 0.0
    devices: int = 1

    def __post_init__(self):
        for name in ("dt", "cutoff", "skin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} = {v!r} must be a positive finite number (SI units)")
            object.__setattr__(self, name, float(v))
        if not (isinstance(self.pair_blocks, int) and 0 <= self.pair_blocks <= 64):
            raise InputError(f"pair_blocks = {self.pair_blocks!r} must be an integer in [0, 64] "
                             "(0: automatic)")
        if not (isinstance(self.wall_range, (int, float)) and math.isfinite(self.wall_range)
                and self.wall_range >= 0):
            raise InputError(f"wall_range = {self.wall_range!r} must be a finite number >= 0 [m]")
        object.__setattr__(self, "wall_range", float(self.wall_range))
        object.__setattr__(self, "wall_lists", bool(self.wall_lists))
        if not (isinstance(self.devices, int) and self.devices >= 1):
            raise InputError(f"devices = {self.devices!r} must be an integer >= 1")
        neighbors.cell_grid(self.box, self.list_cutoff)  # raises for too small periodic boxes

    @property
    def list_cutoff(self) -> float:
        return self.cutoff + self.skin

    @property
    def wall_margin(self) -> float:
        """Gap [m] under which a particle is put on a wall's list: skin + wall_range."""
        return self.skin + self.wall_range


def make_config(dt, box: Box, radius, params: DEMParams, *, rolling="none", cohesion="none",
                friction=True, damping=True, skin=None, check_dt=True,
                pair_blocks=None, wall_lists=True, devices=None) -> DEMConfig:
    """Build a :class:`DEMConfig` from concrete radii and parameters.

    The cut-off is 2 R_max (+ the largest JKR range with ``cohesion="jkr"``); the default skin
    is 5% of the largest diameter (chosen by measurement on the benchmark's settled bed of 10k
    spheres, float32, 1000 steps: skin 3% / 5% / 10% of d gave 4.6 / 4.6 / 6.7 CPU s with
    11 / 6 / 3 rebuilds; the list shrinks 34k -> 27k pairs and fewer candidates per cell are
    tested, which outweighs the extra rebuilds; fast flows rebuild more often, pass ``skin``
    then). ``dt`` is checked against the Rayleigh bound
    (:func:`check_timestep`) unless ``check_dt`` is False. ``pair_blocks``: the pair list's
    blocks (:class:`DEMConfig`); default on a CPU backend 0, automatic (one block per
    ~6,400 pair slots, at most 4: :func:`neighbors.auto_blocks`), and 1 on an accelerator,
    where one large kernel is best. ``wall_lists``: plane walls test only the particles
    within reach (:class:`DEMConfig`). ``devices``: how many local devices share the
    particle--particle force loop (:class:`DEMConfig`); default: all of a CPU backend's
    devices (one unless the process asked XLA for more, :func:`jaxregolith.cpu_devices`), 1 on
    an accelerator.
    """
    features = Features(friction=bool(friction), damping=bool(damping), rolling=rolling,
                        cohesion=cohesion)
    radius = np.asarray(radius, np.float64)
    r_max = float(radius.max())
    check_range("radius", radius, 0.0, 10.0, unit="m", lo_open=True)
    cutoff = 2.0 * r_max
    if cohesion == "jkr":
        gamma = float(np.max(np.asarray(params.pp.surface_energy)))
        if not gamma > 0:
            raise InputError(
                f"pp.surface_energy = {gamma:g} J/m^2 must be > 0 with cohesion='jkr' "
                "(use cohesion='none' for no cohesion)"
            )
        e_star, _ = effective_moduli(params.particle, params.particle)
        r_star = 0.5 * r_max
        a0 = float(jkr_scale(r_star, float(e_star), gamma))
        cutoff += 1.01 * abs(JKR_D_CRIT) * a0**2 / r_star
    wall_range = 0.0
    if cohesion == "jkr":
        for wm in params.walls.values():  # particle--wall: R* = R, largest for R_max
            g_w = float(np.max(np.asarray(wm.interaction.surface_energy)))
            if g_w > 0:
                e_w, _ = effective_moduli(params.particle, wm.elastic)
                a_w = float(jkr_scale(r_max, float(e_w), g_w))
                wall_range = max(wall_range, 1.01 * abs(JKR_D_CRIT) * a_w**2 / r_max)
    skin = 0.1 * r_max if skin is None else float(skin)
    if pair_blocks is None:
        pair_blocks = 0 if jax.default_backend() == "cpu" else 1
    if devices is None:
        devices = jax.local_device_count() if jax.default_backend() == "cpu" else 1
    if not (isinstance(devices, int) and 1 <= devices <= jax.local_device_count()):
        raise InputError(f"devices = {devices!r} must be an integer from 1 to the "
                         f"{jax.local_device_count()} local devices")
    cfg = DEMConfig(dt=dt, box=box, cutoff=cutoff, skin=skin, features=features,
                    pair_blocks=pair_blocks, wall_lists=wall_lists, wall_range=wall_range,
                    devices=devices)
    if check_dt:
        check_timestep(dt, params, radius)
    return cfg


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


# --------------------------------------------------------------------------------------------
# Time step
# --------------------------------------------------------------------------------------------


def rayleigh_time(radius, density, shear_modulus, poisson_ratio):
    """Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s]."""
    return math.pi * radius * jnp.sqrt(density / shear_modulus) / (0.1631 * poisson_ratio + 0.8766)


def hertz_contact_time(r_star, m_star, e_star, v):
    """Duration of an undamped Hertz impact at relative speed v [s] (exact integral).

    t = 2 (delta_max / v) * (2/5) B(2/5, 1/2) with delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^{2/5};
    equals 2.868 (m*^2 / (R* E*^2 v))^{1/5}.
    """
    beta_fn = math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
    d_max = (15.0 * m_star * v**2 / (16.0 * e_star * jnp.sqrt(r_star))) ** 0.4
    return 2.0 * d_max / v * 0.4 * beta_fn


def suggest_timestep(params: DEMParams, radius, fraction: float = DEFAULT_DT_FRACTION) -> float:
    """``fraction`` (default 20%) of the Rayleigh time of the smallest particle [s]."""
    r_min = float(np.min(np.asarray(radius)))
    t_r = rayleigh_time(r_min, float(params.density), float(params.particle.shear_modulus),
                        float(params.particle.poisson_ratio))
    return float(fraction * t_r)


def check_timestep(dt, params: DEMParams, radius, max_fraction: float = MAX_DT_FRACTION) -> None:
    """Raise ValueError if dt exceeds ``max_fraction`` of the smallest particle's Rayleigh time.

    Skipped for traced parameters (inside ``jit``/``grad``).
    """
    if not (is_concrete(params) and is_concrete(radius)):
        return
    t_r = suggest_timestep(params, radius, 1.0)
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt = {dt!r} s must be a positive finite number")
    if dt > max_fraction * t_r:
        raise InputError(
            f"dt = {dt:g} s exceeds the stability bound {max_fraction:g} x Rayleigh time = "
            f"{max_fraction * t_r:g} s (T_R = {t_r:g} s for the smallest particle); use dt <= "
            f"{max_fraction * t_r:g} s, e.g. suggest_timestep() = {DEFAULT_DT_FRACTION * t_r:g} s"
        )


# --------------------------------------------------------------------------------------------
# Forces
# --------------------------------------------------------------------------------------------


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


def _derived(particles: Particles, params: DEMParams):
    m, inertia = mass_and_inertia(particles.radius, params.density)
    return m, inertia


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


def compute_forces(particles: Particles, pairs, wall_tangential, wall_rolling, params: DEMParams,
                   config: DEMConfig, walls, t, derived, dt_hist):
    """All contact forces and torques, with gravity, for one configuration.

    Internally vectors are component-first ([3, P] per pair, [3, N, S] per wall slot).

    Args:
      particles: positions/velocities to evaluate at (velocities: the half-step ones).
      pairs: :class:`PairList` (its histories are the previous step's).
      wall_tangential, wall_rolling: per-wall history tuples ([3, N, S] each).
      params, config, walls: the scene. t: time [s]. derived: (mass [N], inertia [N]).
      dt_hist: time step used to advance the springs (0: evaluate without advancing).

    Returns: (force [N,3], torque [N,3], (tangential [3,P], rolling [3,P]),
      (wall_tangential, wall_rolling), StepOutput).
    """
    features = config.features
    box = config.box
    radius, mobile = particles.radius, particles.mobile
    pos_t, vel_t, omega_t = particles.pos.T, particles.vel.T, particles.omega.T  # [3, N]
    n = radius.shape[0]
    dtype = radius.dtype
    mass, _ = derived
    epsd = features.rolling == "epsd"
    rolling_on = features.rolling != "none"

    # ---- particle--particle -----------------------------------------------------------------
    def block_forces(i, j, xi, m_roll, pts):
        """[N, 6] force and torque sums of one block of pairs, its new histories and stats.
        ``pts``: the particle arrays and the pair material (arguments, not closed over, so
        that they enter a ``shard_map`` as its inputs)."""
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
        if epsd:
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
        if rolling_on:
            tau_i = tau_i + res.torque_r
            tau_j = tau_j - res.torque_r
        summed = _pair_sum(f, tau_i, tau_j, i, j, n)
        return (summed, res.tangential, res.rolling, jnp.sum(res.active, dtype=jnp.int32),
                jnp.max(jnp.where(res.active, delta, 0.0)))

    # Block by block (the list's layout, PairList.blocks): the blocks are independent, and on a
    # CPU each block's working set stays in cache (neighbors.auto_blocks gives the measurements).
    mat = pair_material(params.particle, params.particle, params.pp)
    shards = pair_shards(config, pairs)

    def pair_forces(length, i_all, j_all, tan_all, rol_all, pts, nb):
        """The particle--particle sums over the first ``length`` slots of each of the ``nb``
        blocks of these list arrays (the later slots must be padding: their new histories
        are zero)."""
        pb = i_all.shape[0] // nb
        blocks = [block_forces(i_all[b * pb:b * pb + length], j_all[b * pb:b * pb + length],
                               tan_all[:, b * pb:b * pb + length],
                               rol_all[:, b * pb:b * pb + length], pts) for b in range(nb)]
        # pairwise (b0 + b1) + (b2 + b3): the order a device share's sum and the psum over
        # the shares give, so that runs over 1 and 2 devices add in the same order (they agree
        # to the last bits; XLA may still contract the two programs' arithmetic differently)
        sums = [blk[0] for blk in blocks]
        while len(sums) > 1:
            sums = [sums[k] + sums[k + 1] if k + 1 < len(sums) else sums[k]
                    for k in range(0, len(sums), 2)]
        summed = sums[0]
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
        return summed, new_tan, new_rol, n_contacts, max_overlap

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
                which, [functools.partial(pair_forces, ln, nb=nb) for ln in lengths], *args)
        else:
            res = pair_forces(pb, *args, nb=nb)
        if shards == 1:
            return res
        summed, new_tan, new_rol, n_contacts, max_overlap = res
        return (jax.lax.psum(summed, PAIR_AXIS), new_tan, new_rol,
                jax.lax.psum(n_contacts, PAIR_AXIS),
                # a diagnostic; pmax has no derivative rule
                jax.lax.pmax(jax.lax.stop_gradient(max_overlap), PAIR_AXIS))

    list_arrays = (pairs.i, pairs.j, pairs.tangential, pairs.rolling,
                   (pos_t, vel_t, omega_t, radius, mass, mobile, mat))
    if shards == 1:
        summed, new_tan, new_rol, n_contacts, max_overlap = list_forces(*list_arrays)
    else:
        # Each of ``shards`` devices takes a contiguous share of the blocks; the force sums are
        # added over the devices, the new histories stay with their device's share.
        from jax.sharding import PartitionSpec as Pspec

        rows, cols = Pspec(PAIR_AXIS), Pspec(None, PAIR_AXIS)
        summed, new_tan, new_rol, n_contacts, max_overlap = jax.shard_map(
            list_forces, mesh=_pair_mesh(shards), in_specs=(rows, rows, cols, cols, Pspec()),
            out_specs=(Pspec(), cols, cols, Pspec(), Pspec()),
        )(*list_arrays)
    force, torque = summed[:, :3], summed[:, 3:]

    # ---- walls and bodies -------------------------------------------------------------------
    wall_f, wall_t, new_wt, new_wr, untested = [], [], [], [], []
    wall_caps = pairs.wall_capacity
    for w, wall in enumerate(walls):
        cand = getattr(wall, "candidates", None)
        engine_list = cand is None and w < len(wall_caps) and wall_caps[w] > 0
        if engine_list:  # the pair list's list of this wall: complete by construction
            cand = pairs.wall_idx[w]
        if cand is None:  # every particle is tested against this wall
            sel, pos_w, rad_w, mass_w, mob_w = None, particles.pos, radius, mass, mobile
            vel_w, omega_w = vel_t, omega_t
            hist_t, hist_r = wall_tangential[w], wall_rolling[w]
            untested.append(jnp.asarray(jnp.inf, dtype))
        else:  # only the listed particles (padding: index >= N)
            in_list = cand < n
            sel = jnp.where(in_list, cand, 0)
            pos_w, rad_w, mass_w = particles.pos[sel], radius[sel], mass[sel]
            mob_w = mobile[sel] & in_list
            vel_w, omega_w = vel_t[:, sel], omega_t[:, sel]
            hist_t, hist_r = wall_tangential[w][:, sel], wall_rolling[w][:, sel]
            if engine_list:
                untested.append(jnp.asarray(jnp.inf, dtype))
            else:
                tested = jnp.zeros(n + 1, bool).at[cand].set(True, mode="drop")[:n]
                moved = safe_norm(
                    box.displacement(jnp.asarray(wall.ref_pos, dtype), particles.pos), axis=-1)
                room = jnp.where(mobile & ~tested, jnp.asarray(wall.slack, dtype) - moved,
                                 jnp.inf)
                untested.append(jnp.min(room))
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
        inertia_rw = 1.4 * m_b * r_b**2 if epsd else r_b
        wgeom = ContactGeometry(normal, wc.overlap, wvalid, vw_rel, ww_rel, r_b, m_b, inertia_rw)
        wres = contact_law(wgeom, wmat, hist_t, hist_r, dt_hist, features)
        fw = wres.force  # on the particles [3, N, S]
        tw = cross(lever, fw)
        if rolling_on:
            tw = tw + wres.torque_r
        if sel is None:
            force = force + jnp.sum(fw, axis=2).T
            torque = torque + jnp.sum(tw, axis=2).T
            new_wt.append(wres.tangential)
            new_wr.append(wres.rolling)
        else:  # padding rows carry zero force (mob_w False) and are dropped from the histories
            force = force.at[sel].add(jnp.sum(fw, axis=2).T)
            torque = torque.at[sel].add(jnp.sum(tw, axis=2).T)
            # unlisted particles cannot touch the wall: their histories are reset
            new_wt.append(jnp.zeros_like(wall_tangential[w]).at[:, cand].set(
                wres.tangential, mode="drop"))
            new_wr.append(jnp.zeros_like(wall_rolling[w]).at[:, cand].set(
                wres.rolling, mode="drop"))
        center = jnp.asarray(wall.torque_center, dtype)
        wall_f.append(-jnp.sum(fw, axis=(1, 2)))
        body_t = -jnp.sum(cross(point - center[:, None, None], fw), axis=(1, 2))
        if rolling_on:
            body_t = body_t - jnp.sum(wres.torque_r, axis=(1, 2))
        wall_t.append(body_t)
        max_overlap = jnp.maximum(max_overlap, jnp.max(jnp.where(wres.active, wc.overlap, 0.0)))

    g = jnp.asarray(params.gravity, dtype)
    force = force + jnp.where(mobile[:, None], mass[:, None] * g, 0.0)
    if walls:
        wf, wt, us = jnp.stack(wall_f), jnp.stack(wall_t), jnp.stack(untested)
    else:
        wf = wt = jnp.zeros((0, 3), dtype)
        us = jnp.zeros((0,), dtype)
    out = StepOutput(wf, wt, n_contacts, max_overlap, us)
    return force, torque, (new_tan, new_rol), (tuple(new_wt), tuple(new_wr)), out


def step(state: DEMState, params: DEMParams, config: DEMConfig, walls=(), derived=None):
    """Advance one time step (pure; jit it or scan it). Returns (new state, StepOutput).

    If the result is not finite, the returned state's ``bad_step`` is set to this step's number
    (:func:`rollout` then stops stepping; :func:`simulate` recovers the last finite state).

    ``derived`` = (mass, inertia) may be passed to avoid recomputing it every step.
    """
    _TRACES["step"] += 1
    dt = config.dt
    p = state.particles
    if derived is None:
        derived = _derived(p, params)
    m, inertia = derived
    mob = p.mobile[:, None]
    v_half = jnp.where(mob, p.vel + (0.5 * dt) * p.force / m[:, None], p.vel)
    w_half = jnp.where(mob, p.omega + (0.5 * dt) * p.torque / inertia[:, None], p.omega)
    x = jnp.where(mob, p.pos + dt * v_half, p.pos)
    x = config.box.wrap(x)

    pairs = state.pairs
    t = (state.step + 1).astype(x.dtype) * dt
    pairs = jax.lax.cond(
        neighbors.needs_rebuild(pairs, x, p.mobile, config.box, config.skin, walls, t),
        lambda pl: neighbors.rebuild(pl, x, p.mobile, config.box, config.list_cutoff,
                                     walls=walls, radius=p.radius, t=t,
                                     wall_margin=config.wall_margin),
        lambda pl: pl,
        pairs,
    )
    moved = replace(p, pos=x, vel=v_half, omega=w_half)
    force, torque, (tan, rol), (wtan, wrol), out = compute_forces(
        moved, pairs, state.wall_tangential, state.wall_rolling, params, config, walls, t,
        derived, dt,
    )
    v_new = jnp.where(mob, v_half + (0.5 * dt) * force / m[:, None], p.vel)
    w_new = jnp.where(mob, w_half + (0.5 * dt) * torque / inertia[:, None], p.omega)
    new_p = replace(p, pos=x, vel=v_new, omega=w_new, force=force, torque=torque)
    new = DEMState(
        particles=new_p,
        pairs=replace(pairs, tangential=tan, rolling=rol),
        wall_tangential=wtan,
        wall_rolling=wrol,
        step=state.step + 1,
        bad_step=state.bad_step,
    )
    finite = (jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(v_new))
              & jnp.all(jnp.isfinite(w_new)) & jnp.all(jnp.isfinite(force))
              & jnp.all(jnp.isfinite(torque)))
    good = finite & (state.bad_step == OK)
    bad_step = jnp.where(good | (state.bad_step != OK), state.bad_step, state.step + 1)
    return replace(new, bad_step=bad_step), out


def _skipped_output(walls, dtype) -> StepOutput:
    """The outputs of a step :func:`rollout` skipped after a non-finite one (NaN; 0 contacts)."""
    w = len(walls)
    nan = jnp.asarray(jnp.nan, dtype)
    return StepOutput(jnp.full((w, 3), nan), jnp.full((w, 3), nan), jnp.int32(0), nan,
                      jnp.full((w,), nan))


def init_state(particles: Particles, params: DEMParams, config: DEMConfig, walls=(), *,
               pair_capacity: int | None = None, cell_capacity: int | None = None,
               wall_capacity: tuple | None = None) -> DEMState:
    """Allocate the pair list and histories and evaluate the initial forces (not jitted).

    ``pair_capacity``/``cell_capacity``/``wall_capacity`` (one per wall; 0 for a wall with no
    engine list): fixed capacities (default: measured x 1.25). Too small ones are legal:
    :func:`simulate` grows them on overflow.
    """
    pairs = neighbors.allocate(particles.pos, particles.mobile, config.box, config.list_cutoff,
                               capacity=pair_capacity, cell_capacity=cell_capacity,
                               blocks=config.pair_blocks or "auto", devices=config.devices,
                               **_wall_args(config, walls, particles, wall_capacity=wall_capacity))
    n = particles.n
    dtype = particles.pos.dtype
    wt = tuple(jnp.zeros((3, n, w.n_slots), dtype) for w in walls)
    state = DEMState(particles, pairs, wt, wt, jnp.int32(0), jnp.int32(OK))
    return _prime_jit(state, params, config, tuple(walls))


def reconfigure(state: DEMState, params: DEMParams, config: DEMConfig, walls=()) -> DEMState:
    """Carry ``state`` into another configuration or laws (not jitted): the neighbour and wall
    lists are reallocated for ``config`` at the state's positions, each pair keeping its
    contact history, the particle--wall histories are kept, and the forces are evaluated under
    ``params``. E.g. to continue a settled bed in float32 (cast the state's arrays first) or
    with JKR switched on."""
    p = state.particles
    t = float(state.step) * config.dt
    pairs = neighbors.allocate(p.pos, p.mobile, config.box, config.list_cutoff, old=state.pairs,
                               blocks=config.pair_blocks or "auto", devices=config.devices,
                               **_wall_args(config, walls, p, t=t))
    walls = tuple(walls)
    if len(state.wall_tangential) != len(walls):
        n = p.n
        wt = tuple(jnp.zeros((3, n, w.n_slots), p.pos.dtype) for w in walls)
        state = replace(state, wall_tangential=wt, wall_rolling=wt)
    return _prime_jit(replace(state, pairs=pairs), params, config, walls)


def _wall_args(config: DEMConfig, walls, particles, t=0.0, wall_capacity=None) -> dict:
    """The wall-list arguments of :func:`neighbors.allocate` for this scene."""
    if not config.wall_lists:
        return {}
    return dict(walls=tuple(walls), radius=particles.radius, t=t,
                wall_margin=config.wall_margin, wall_capacity=wall_capacity)


def _prime(state: DEMState, params, config, walls):
    p = state.particles
    derived = _derived(p, params)
    force, torque, _, _, _ = compute_forces(
        p, state.pairs, state.wall_tangential, state.wall_rolling, params, config, walls,
        state.step.astype(p.pos.dtype) * config.dt, derived, 0.0,
    )
    return replace(state, particles=replace(p, force=force, torque=torque))


_prime_jit = _xla.jit(_prime, static_argnums=(2,))


# --------------------------------------------------------------------------------------------
# Rollouts
# --------------------------------------------------------------------------------------------


def rollout(state: DEMState, params: DEMParams, config: DEMConfig, walls=(), n_steps: int = 1,
            checkpoint_every: int | None = None):
    """``n_steps`` steps with ``lax.scan``; returns (final state, StepOutput stacked [n_steps]).

    After a non-finite step (``bad_step`` != OK) the remaining steps are skipped: the final
    state is that step's non-finite result and the skipped steps' outputs are NaN.
    :func:`simulate` recovers the last finite state and raises.

    With ``checkpoint_every = k`` the scan is nested (n_steps/k chunks of k steps, each chunk
    wrapped in ``jax.checkpoint``), so reverse mode stores n_steps/k states plus one chunk's
    residuals: memory O(n/k + k), O(sqrt n) for k ~ sqrt n, at the cost of one extra forward.
    ``n_steps`` must then be a multiple of k.
    """
    walls = tuple(walls)
    derived = _derived(state.particles, params)

    def body(s, _):
        # after a non-finite step nothing more is computed: the state stays the first
        # non-finite one (bad_step names it) and the outputs are NaN
        return jax.lax.cond(
            s.bad_step == OK,
            lambda s: step(s, params, config, walls, derived),
            lambda s: (s, _skipped_output(walls, s.particles.pos.dtype)),
            s,
        )

    if checkpoint_every is None or checkpoint_every >= n_steps:
        return jax.lax.scan(body, state, None, length=n_steps)
    k = int(checkpoint_every)
    n_outer, rem = divmod(n_steps, k)
    if k < 1 or rem:
        raise InputError(
            f"n_steps = {n_steps} must be a multiple of checkpoint_every = {checkpoint_every} (>= 1)"
        )

    @jax.checkpoint
    def chunk(s):
        return jax.lax.scan(body, s, None, length=k)

    def outer(s, _):
        return chunk(s)

    final, outs = jax.lax.scan(outer, state, None, length=n_outer)
    outs = jax.tree_util.tree_map(lambda a: a.reshape((n_steps,) + a.shape[2:]), outs)
    return final, outs


_rollout_jit = _xla.jit(rollout, static_argnames=("config", "n_steps", "checkpoint_every"))


class SimulationResult(NamedTuple):
    """What :func:`simulate` returns.

    Attributes:
      state: final :class:`DEMState`. outputs: StepOutput of numpy arrays, stacked over all
      steps. reallocations: how many times the pair/cell capacity was grown.
    """

    state: DEMState
    outputs: StepOutput
    reallocations: int


def simulate(state: DEMState, params: DEMParams, config: DEMConfig, walls=(), n_steps: int = 1,
             *, chunk: int = 1000, progress: bool = False, checkpoint_path=None,
             on_chunk: Callable[[DEMState, StepOutput], Any] | None = None,
             max_reallocations: int = 20, growth: float = 1.25) -> SimulationResult:
    """Run ``n_steps`` in jitted chunks of ``chunk`` steps, with the safety net around them.

    * Overflow: if a chunk's pair list or cell list overflowed, its capacities are grown to the
      measured need x ``growth``, the list is reallocated at the chunk's start state (history
      carried over) and the chunk is redone. The result equals a run with enough capacity.
    * Divergence: a non-finite step raises :class:`DEMDivergenceError` naming the step.
    * ``progress``: a tqdm bar over steps. ``checkpoint_path``: the state is saved there
      (:func:`save_state`) after every chunk. ``on_chunk(state, outputs)``: called per chunk.

    Parameters and dt are validated first (ValueError naming the offending value).
    """
    if n_steps < 0 or chunk < 1:
        raise InputError(f"n_steps = {n_steps} must be >= 0 and chunk = {chunk} >= 1")
    params.validate()
    check_timestep(config.dt, params, state.particles.radius)
    walls = tuple(walls)
    for w in walls:
        if w.material not in params.walls:
            raise InputError(
                f"wall material {w.material!r} is not in params.walls (have: "
                f"{', '.join(params.walls) or 'none'})"
            )
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, unit="step", desc="DEM")
    outs = []
    reallocs = 0
    done = 0
    try:
        while done < n_steps:
            k = min(chunk, n_steps - done)
            new, out = _rollout_jit(state, params, config, walls, n_steps=k)
            if bool(new.pairs.overflow):
                wneed = [int(x) for x in new.pairs.wall_needed]
                if reallocs >= max_reallocations:
                    raise RuntimeError(
                        f"neighbour list still overflows after {reallocs} reallocations "
                        f"(needs {int(new.pairs.needed)} pairs, {int(new.pairs.cell_needed)} per "
                        f"cell, {wneed} on the wall lists)"
                    )
                reallocs += 1
                cap = max(state.pairs.capacity,
                          int(math.ceil(int(new.pairs.needed) * growth)))
                ccap = max(state.pairs.cell_capacity,
                           int(math.ceil(int(new.pairs.cell_needed) * growth)))
                wcap = tuple(max(c, int(math.ceil(w * growth))) if c else 0
                             for c, w in zip(state.pairs.wall_capacity, wneed))
                wargs = _wall_args(config, walls, state.particles,
                                   t=float(state.step) * config.dt, wall_capacity=wcap)
                if not any(wcap):
                    wargs = {}
                # the blocks are chosen again for the grown capacity (a bed poured from a
                # sparse lattice started with a list of one block, and kept it)
                pairs = neighbors.allocate(state.particles.pos, state.particles.mobile,
                                           config.box, config.list_cutoff, old=state.pairs,
                                           capacity=cap, cell_capacity=ccap,
                                           blocks=config.pair_blocks or "auto",
                                           devices=config.devices, **wargs)
                state = replace(state, pairs=pairs)
                continue  # redo this chunk from its start state
            bad = int(new.bad_step)
            if bad != OK:
                # redo the chunk up to the step before the bad one: the last finite state
                last = state
                m = bad - 1 - int(state.step)
                if m > 0:
                    last, _ = _rollout_jit(state, params, config, walls, n_steps=m)
                raise DEMDivergenceError(
                    f"the state became non-finite at step {bad} (t = {bad * config.dt:g} s); "
                    f"the last finite state is kept. Reduce dt (now {config.dt:g} s) or check "
                    "the parameters and the initial overlaps",
                    step=bad,
                    state=last,
                )
            state = new
            done += k
            outs.append(jax.tree_util.tree_map(np.asarray, out))
            if bar is not None:
                bar.update(k)
            if checkpoint_path is not None:
                save_state(checkpoint_path, state)
            if on_chunk is not None:
                on_chunk(state, out)
    finally:
        if bar is not None:
            bar.close()
    if outs:
        outputs = StepOutput(*[np.concatenate(x, axis=0) for x in zip(*outs)])
    else:
        outputs = None
    return SimulationResult(state, outputs, reallocs)


# --------------------------------------------------------------------------------------------
# Energy and checkpoints
# --------------------------------------------------------------------------------------------


def energy(state: DEMState, params: DEMParams, config: DEMConfig, walls=()):
    """Energies [J]: kinetic, rotational, gravitational (-m g.x), Hertz elastic, total.

    The elastic term is the Hertz potential 8/15 E* sqrt(R*) delta^{5/2} of particle--particle
    and particle--wall contacts (tangential springs and JKR are not included).
    """
    p = state.particles
    m, inertia = _derived(p, params)
    mob = p.mobile
    kin = 0.5 * jnp.sum(jnp.where(mob, m * jnp.sum(p.vel**2, -1), 0.0))
    rot = 0.5 * jnp.sum(jnp.where(mob, inertia * jnp.sum(p.omega**2, -1), 0.0))
    g = jnp.asarray(params.gravity, p.pos.dtype)
    pot = -jnp.sum(jnp.where(mob, m * (p.pos @ g), 0.0))
    n = p.n
    i, j = state.pairs.i, state.pairs.j
    valid = i < n
    i_s, j_s = jnp.where(valid, i, 0), jnp.where(valid, j, 0)
    d = safe_norm(config.box.displacement(p.pos[i_s], p.pos[j_s]), axis=-1)
    delta = jnp.where(valid, p.radius[i_s] + p.radius[j_s] - d, 0.0)
    r_star = p.radius[i_s] * p.radius[j_s] / (p.radius[i_s] + p.radius[j_s])
    e_pp, _ = effective_moduli(params.particle, params.particle)
    el = jnp.sum(hertz_energy(delta, r_star, e_pp))
    t = state.step.astype(p.pos.dtype) * config.dt
    for wall in walls:
        wc = wall.contacts(p.pos, p.radius, t)
        wm = params.walls[wall.material]
        e_w, _ = effective_moduli(params.particle, wm.elastic)
        ov = jnp.where(wc.valid & mob[:, None], wc.overlap, 0.0)
        el = el + jnp.sum(hertz_energy(ov, p.radius[:, None], e_w))
    return {"kinetic": kin, "rotational": rot, "potential": pot, "elastic": el,
            "total": kin + rot + pot + el}


def save_state(path, state: DEMState) -> None:
    """Write a state to ``path`` (numpy arrays and the pytree structure, via pickle)."""
    leaves, treedef = jax.tree_util.tree_flatten(state)
    with open(path, "wb") as fh:
        pickle.dump({"treedef": treedef, "leaves": [np.asarray(x) for x in leaves]}, fh)


def load_state(path) -> DEMState:
    """Read a state written by :func:`save_state` (only load files you wrote yourself)."""
    with open(path, "rb") as fh:
        blob = pickle.load(fh)
    return jax.tree_util.tree_unflatten(blob["treedef"], [jnp.asarray(x) for x in blob["leaves"]])
