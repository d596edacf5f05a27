"""Velocity-Verlet stepping and rollouts: the pure core of the engine (no I/O, no printing).

Integrator (velocity Verlet as LIGGGHTS' ``fix nve/sphere``; translation and rotation alike)::

    v_{n+1/2} = v_n + dt/2 F_n/m,   w_{n+1/2} = w_n + dt/2 T_n/I
    x_{n+1}   = x_n + dt v_{n+1/2}                       (wrapped in periodic directions)
    F_{n+1}, T_{n+1} = forces(x_{n+1}, v_{n+1/2}, w_{n+1/2})   (+ m g)
    v_{n+1}   = v_{n+1/2} + dt/2 F_{n+1}/m,  w_{n+1} = w_{n+1/2} + dt/2 T_{n+1}/I

Velocity-dependent forces (damping, friction) use the half-step velocities. Frozen particles
(``mobile`` False) are not integrated. Forces: :mod:`.forces`.

Errors are never carried on: a step whose result is not finite records its number in
``DEMState.bad_step``, and :func:`rollout` takes no further step (the later steps of the scan are
skipped by a ``lax.cond`` and their outputs are NaN); the driver (:func:`.driver.simulate`)
then redoes the chunk up to the step before, so that it holds the last finite state, and raises
:class:`~jaxregolith.dem.driver.DEMDivergenceError` naming the step. (Holding the last finite
state inside every step instead, by a select over the whole state, cost 7% of a float32 step on
the benchmark bed.) A neighbour-list overflow is recorded in the pair list; the driver
reallocates and redoes the chunk.

:func:`init_state` and :func:`reconfigure` allocate lists (not jitted); :func:`step` and
:func:`rollout` are pure and jittable; :func:`energy` is the validation's energy budget.
"""

from __future__ import annotations

from dataclasses import replace

import jax
import jax.numpy as jnp

from jaxregolith import _xla
from jaxregolith.dem import neighbors
from jaxregolith.dem.config import DEMConfig
from jaxregolith.dem.contact import hertz_energy, safe_norm
from jaxregolith.dem.forces import StepOutput, compute_forces, derived_quantities
from jaxregolith.dem.materials import DEMParams, effective_moduli
from jaxregolith.dem.state import OK, DEMState, Particles
from jaxregolith.errors import InputError

__all__ = [
    "init_state",
    "reconfigure",
    "step",
    "rollout",
    "energy",
]


def step(state: DEMState, params: DEMParams, config: DEMConfig, walls=(), derived=None):
    """Advance one time step (pure; jit it or scan it). Returns (new state, StepOutput).

    If the result is not finite, the returned state's ``bad_step`` is set to this step's number
    (:func:`rollout` then stops stepping; :func:`simulate` recovers the last finite state).

    ``derived`` = (mass, inertia) may be passed to avoid recomputing it every step.
    """
    dt = config.dt
    p = state.particles
    _check_slots(state, walls)
    if derived is None:
        derived = derived_quantities(p, params)
    m, inertia = derived
    mob = p.mobile[:, None]
    v_half = jnp.where(mob, p.vel + (0.5 * dt) * p.force / m[:, None], p.vel)
    w_half = jnp.where(mob, p.omega + (0.5 * dt) * p.torque / inertia[:, None], p.omega)
    x = jnp.where(mob, p.pos + dt * v_half, p.pos)
    x = config.box.wrap(x)

    t = (state.step + 1).astype(x.dtype) * dt
    pairs = neighbors.add_wall_travel(state.pairs, walls, t - dt, t)
    pairs = jax.lax.cond(
        neighbors.needs_rebuild(pairs, x, p.mobile, config.box, config.skin),
        lambda pl: neighbors.rebuild(pl, x, p.mobile, config.box, config.list_cutoff,
                                     walls=walls, radius=p.radius, t=t,
                                     wall_margin=config.wall_margin,
                                     pair_margin=config.pair_margin),
        lambda pl: pl,
        pairs,
    )
    moved = replace(p, pos=x, vel=v_half, omega=w_half)
    force, torque, (tan, rol), (wtan, wrol, wslots, wneed), out = compute_forces(
        moved, pairs, state.wall_tangential, state.wall_rolling, params, config, walls, t,
        derived, dt, wall_slots=state.wall_slots,
    )
    wneed = tuple(jnp.maximum(a, b) for a, b in zip(state.wall_slot_needed, wneed))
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
        wall_slots=wslots,
        wall_slot_needed=wneed,
    )
    finite = (jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(v_new))
              & jnp.all(jnp.isfinite(w_new)) & jnp.all(jnp.isfinite(force))
              & jnp.all(jnp.isfinite(torque)))
    good = finite & (state.bad_step == OK)
    bad_step = jnp.where(good | (state.bad_step != OK), state.bad_step, state.step + 1)
    return replace(new, bad_step=bad_step), out


def _check_slots(state: DEMState, walls) -> None:
    """A wall whose slots remember their triangle needs its slots in the state (trace time)."""
    ok = len(state.wall_slots) == len(walls) and len(state.wall_slot_needed) == len(walls)
    for w, wall in enumerate(walls):
        if hasattr(wall, "assign_slots") and not (ok and state.wall_slots[w].ndim == 2):
            raise InputError(
                f"wall {w} ({type(wall).__name__}) keeps its contact slots in the state, and "
                "this state has none for it: make the state with init_state(..., walls) or "
                "carry it over with reconfigure(state, params, config, walls)")
    if not ok and walls:
        raise InputError(f"the state has slots for {len(state.wall_slots)} walls, the scene "
                         f"{len(walls)}: carry it over with reconfigure(state, params, config, "
                         "walls)")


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
                               **_list_args(config, walls, particles, wall_capacity=wall_capacity))
    n = particles.n
    dtype = particles.pos.dtype
    wt = tuple(jnp.zeros((3, n, w.n_slots), dtype) for w in walls)
    state = DEMState(particles, pairs, wt, wt, jnp.int32(0), jnp.int32(OK), *_slots(walls, n))
    return _prime_jit(state, params, config, tuple(walls))


def _slots(walls, n: int) -> tuple:
    """Empty slot assignments and counts for ``walls`` (:attr:`DEMState.wall_slots`)."""
    slots = tuple(w.empty_slots(n) if hasattr(w, "assign_slots") else jnp.zeros((0,), jnp.int32)
                  for w in walls)
    return slots, tuple(jnp.int32(0) for _ in walls)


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
                               **_list_args(config, walls, p, t=t))
    walls = tuple(walls)
    if len(state.wall_tangential) != len(walls):
        n = p.n
        wt = tuple(jnp.zeros((3, n, w.n_slots), p.pos.dtype) for w in walls)
        state = replace(state, wall_tangential=wt, wall_rolling=wt)
    if len(state.wall_slots) != len(walls) or any(
            s.shape != (_slots((w,), p.n)[0][0]).shape for s, w in zip(state.wall_slots, walls)):
        ws, wn = _slots(walls, p.n)
        state = replace(state, wall_slots=ws, wall_slot_needed=wn)
    return _prime_jit(replace(state, pairs=pairs), params, config, walls)


def _list_args(config: DEMConfig, walls, particles, t=0.0, wall_capacity=None) -> dict:
    """The list arguments of :func:`neighbors.allocate` for this scene: the radii and the
    per-pair margin, and the walls' lists (none with ``walls`` None or ``config.wall_lists``
    off)."""
    base = dict(radius=particles.radius, pair_margin=config.pair_margin)
    if walls is None or not config.wall_lists:
        return base
    return dict(base, walls=tuple(walls), t=t, wall_margin=config.wall_margin,
                wall_capacity=wall_capacity)


def _prime(state: DEMState, params, config, walls):
    p = state.particles
    derived = derived_quantities(p, params)
    force, torque, _, (_, _, slots, need), _ = compute_forces(
        p, state.pairs, state.wall_tangential, state.wall_rolling, params, config, walls,
        state.step.astype(p.pos.dtype) * config.dt, derived, 0.0, wall_slots=state.wall_slots,
    )
    # a mesh wall's slots are assigned here too, so the first step starts from these forces
    need = tuple(jnp.maximum(a, b) for a, b in zip(state.wall_slot_needed, need))
    return replace(state, particles=replace(p, force=force, torque=torque), wall_slots=slots,
                   wall_slot_needed=need)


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
    derived = derived_quantities(state.particles, params)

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



def energy(state: DEMState, params: DEMParams, config: DEMConfig, walls=()):
    """Energies [J]: kinetic, rotational, gravitational (-m g.x), Hertz elastic, total.

    The elastic term is the Hertz potential 8/15 E* sqrt(R*) delta^{5/2} of particle--particle
    and particle--wall contacts (tangential springs and JKR are not included).
    """
    p = state.particles
    m, inertia = derived_quantities(p, params)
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
    for w, wall in enumerate(walls):
        if hasattr(wall, "assign_slots"):
            wc = wall.contacts(p.pos, p.radius, t, state.wall_slots[w])
        else:
            wc = wall.contacts(p.pos, p.radius, t)
        wm = params.walls[wall.material]
        e_w, _ = effective_moduli(params.particle, wm.elastic)
        ov = jnp.where(wc.valid & mob[:, None], wc.overlap, 0.0)
        el = el + jnp.sum(hertz_energy(ov, p.radius[:, None], e_w))
    return {"kinetic": kin, "rotational": rot, "potential": pot, "elastic": el,
            "total": kin + rot + pot + el}

