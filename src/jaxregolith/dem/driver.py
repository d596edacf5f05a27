"""The driver around the pure core: chunked runs with the safety net, progress, checkpoints.

:func:`simulate` runs :func:`~jaxregolith.dem.integrate.rollout` in jitted chunks
(:data:`rollout_jit`) and handles what a pure function cannot: a neighbour- or wall-list
overflow is reallocated and the chunk redone; a non-finite step raises
:class:`DEMDivergenceError` with the last finite state; a tqdm bar shows progress; the state
can be saved after every chunk (:func:`save_state` / :func:`load_state`).
"""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith import _xla
from jaxregolith.dem import neighbors
from jaxregolith.dem.capacity import ladder_capacity
from jaxregolith.dem.config import DEMConfig, check_timestep
from jaxregolith.dem.forces import ACTIVE_OVERFLOW, StepOutput
from jaxregolith.dem.integrate import _list_args, rollout
from jaxregolith.dem.materials import DEMParams
from jaxregolith.dem.state import OK, DEMState
from jaxregolith.errors import InputError

__all__ = [
    "DEMDivergenceError",
    "grow_lists",
    "SlotOverflowError",
    "SimulationResult",
    "simulate",
    "rollout_jit",
    "save_state",
    "load_state",
    "state_to_arrays",
    "state_from_arrays",
]


class DEMDivergenceError(FloatingPointError):
    """A step produced a non-finite state. ``.step`` is its number, ``.state`` the last good one."""

    def __init__(self, message, step, state=None):
        super().__init__(message)
        self.step = step
        self.state = state



#: :func:`~jaxregolith.dem.integrate.rollout` compiled with the engine's XLA options
#: (:func:`jaxregolith.dem.compiler_options`); ``config``, ``n_steps`` and
#: ``checkpoint_every`` are static. :func:`simulate` runs it chunk by chunk; its
#: ``_cache_size()`` counts the compiles (one per shape and configuration).
rollout_jit = _xla.jit(rollout, static_argnames=("config", "n_steps", "checkpoint_every"))


class SimulationResult(NamedTuple):
    """What :func:`simulate` returns.

    Attributes:
      state: final :class:`DEMState`. outputs: StepOutput of numpy arrays, stacked over all
      steps. reallocations: how many times the pair/cell capacity was grown.
    """

    state: DEMState
    outputs: StepOutput
    reallocations: int


def grow_lists(state: DEMState, new: DEMState, config: DEMConfig, walls=(),
               growth: float = 1.25) -> DEMState:
    """``state`` with its pair, cell and wall lists reallocated to hold what the run from it to
    ``new`` (which overflowed) needed, x ``growth``; the contact histories carried over. The
    run is then redone from the returned state (:func:`simulate` does so for every chunk)."""
    wneed = [int(x) for x in new.pairs.wall_needed]
    # to the rung of the ladder that holds need x growth: a list that keeps growing
    # (a settling pour) recompiles the step for a few rungs, not for every need
    cap = max(state.pairs.capacity,
              ladder_capacity(int(new.pairs.needed), growth, 16))
    ccap = max(state.pairs.cell_capacity,
               int(math.ceil(int(new.pairs.cell_needed) * growth)))
    wcap = tuple(max(c, ladder_capacity(w, growth, 32)) if c else 0
                 for c, w in zip(state.pairs.wall_capacity, wneed))
    largs = _list_args(config, walls if any(wcap) else None, state.particles,
                       t=float(state.step) * config.dt, wall_capacity=wcap)
    # the blocks are chosen again for the grown capacity (a bed poured from a
    # sparse lattice started with a list of one block, and kept it)
    pairs = neighbors.allocate(state.particles.pos, state.particles.mobile,
                               config.box, config.list_cutoff, old=state.pairs,
                               capacity=cap, cell_capacity=ccap,
                               blocks=config.pair_blocks or "auto",
                               devices=config.devices, **largs)
    return replace(state, pairs=pairs)


def simulate(state: DEMState, params: DEMParams, config: DEMConfig, walls=(), n_steps: int = 1,
             *, chunk: int = 1000, progress: bool = False, checkpoint_path=None,
             on_chunk: Callable[[DEMState, StepOutput], Any] | None = None,
             max_reallocations: int = 20, growth: float = 1.25) -> SimulationResult:
    """Run ``n_steps`` in jitted chunks of ``chunk`` steps, with the safety net around them.

    * Overflow: if a chunk's pair list or cell list overflowed, its capacities are grown to the
      measured need x ``growth`` (the pair and wall lists to the rung of
      :func:`~jaxregolith.dem.capacity.ladder_capacity` holding it), the list is reallocated
      at the chunk's start state (history carried over) and the chunk is redone. The result
      equals a run with enough capacity.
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
        bar = tqdm(total=n_steps, unit="step", desc="DEM")
    outs = []
    reallocs = 0
    done = 0
    try:
        while done < n_steps:
            k = min(chunk, n_steps - done)
            new, out = rollout_jit(state, params, config, walls, n_steps=k)
            if bool(new.pairs.overflow):
                wneed = [int(x) for x in new.pairs.wall_needed]
                if reallocs >= max_reallocations:
                    raise RuntimeError(
                        f"neighbour list still overflows after {reallocs} reallocations "
                        f"(needs {int(new.pairs.needed)} pairs, {int(new.pairs.cell_needed)} per "
                        f"cell, {wneed} on the wall lists)"
                    )
                reallocs += 1
                state = grow_lists(state, new, config, walls, growth)
                continue  # redo this chunk from its start state
            _check_slot_overflow(new, walls)
            bad = int(new.bad_step)
            if bad != OK:
                # redo the chunk up to the step before the bad one: the last finite state
                last = state
                m = bad - 1 - int(state.step)
                if m > 0:
                    last, _ = rollout_jit(state, params, config, walls, n_steps=m)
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


class SlotOverflowError(RuntimeError):
    """A particle was within reach of more triangles of a mesh wall than it has slots."""


def _check_slot_overflow(state: DEMState, walls) -> None:
    """Never silent: a mesh wall's slots that overflowed stop the run with what to do."""
    for w, (wall, need) in enumerate(zip(walls, state.wall_slot_needed)):
        if hasattr(wall, "assign_slots") and int(need) >= ACTIVE_OVERFLOW:
            raise SlotOverflowError(
                f"wall {w} ({type(wall).__name__}): a particle touched "
                f"{int(need) - ACTIVE_OVERFLOW} triangles at once, more than its n_active = "
                f"{wall.n_active}; some contacts were missed. Build the wall with n_active >= "
                f"{int(need) - ACTIVE_OVERFLOW}")
        if hasattr(wall, "assign_slots") and int(need) > wall.n_slots:
            raise SlotOverflowError(
                f"wall {w} ({type(wall).__name__}): a particle was within reach of {int(need)} "
                f"triangles at once, more than its n_slots = {wall.n_slots}; some contacts "
                f"were missed. Build the wall with n_slots >= {int(need)} (or a coarser mesh)")


def state_to_arrays(state: DEMState) -> dict:
    """The state as plain NumPy arrays and its pytree structure (picklable)."""
    leaves, treedef = jax.tree_util.tree_flatten(state)
    return {"treedef": treedef, "leaves": [np.asarray(x) for x in leaves]}


def state_from_arrays(blob: dict) -> DEMState:
    """Inverse of :func:`state_to_arrays`."""
    return jax.tree_util.tree_unflatten(blob["treedef"], [jnp.asarray(x) for x in blob["leaves"]])


def save_state(path, state: DEMState) -> None:
    """Write a state to ``path`` (:func:`state_to_arrays`, via pickle)."""
    with open(path, "wb") as fh:
        pickle.dump(state_to_arrays(state), fh)


def load_state(path) -> DEMState:
    """Read a state written by :func:`save_state` (only load files you wrote yourself)."""
    with open(path, "rb") as fh:
        return state_from_arrays(pickle.load(fh))
