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
    """``state`` with the pair, cell and wall lists that overflowed in the run from it to
    ``new`` reallocated to hold what it needed, x ``growth`` (the others keep their length);
    the contact histories carried over. The run is then redone from the returned state
    (:func:`simulate` does so for every chunk)."""
    old = state.pairs
    wneed = [int(x) for x in new.pairs.wall_needed]
    # Only a list that overflowed grows (a pair list regrown to its need x growth because the
    # scoop's list overflowed made a CPU-scale dig's step 28 % longer), to the rung of the
    # ladder that holds need x growth: a list that keeps growing (a settling pour, the soil
    # filling a scoop) recompiles the step for a few rungs, not for every need. Wall lists
    # take a doubling ladder: a scoop's list grows ~8x over a dig, and each rung is a compile
    # of the step and a redone chunk.
    need, cneed = int(new.pairs.needed), int(new.pairs.cell_needed)
    cap = old.capacity if need <= old.capacity else max(
        old.capacity, ladder_capacity(need, growth, 16))
    ccap = old.cell_capacity if cneed <= old.cell_capacity else max(
        old.cell_capacity, int(math.ceil(cneed * growth)))
    wcap = tuple(c if (not c or w <= c) else max(c, ladder_capacity(w, growth, 32,
                                                                   per_doubling=1))
                 for c, w in zip(old.wall_capacity, wneed))
    largs = _list_args(config, walls if any(wcap) else None, state.particles,
                       t=float(state.step) * config.dt, wall_capacity=wcap)
    # the blocks are chosen again for the grown capacity (a bed poured from a
    # sparse lattice started with a list of one block, and kept it)
    pairs = neighbors.allocate(state.particles.pos, state.particles.mobile,
                               config.box, config.list_cutoff, old=state.pairs,
                               capacity=cap, cell_capacity=ccap,
                               blocks=config.pair_blocks or "auto",
                               devices=config.devices, **largs)
    # the redone chunk starts from arrays placed as the step gives them back (``new`` came out
    # of it), so that the chunk after it runs the same compiled step
    return _placed_like(replace(state, pairs=pairs), new)


def _placed_like(new, like):
    """``new``'s arrays on the shardings of ``like``'s (the same pytree but for its lists'
    lengths). The lists a rebuild allocates come out on one device, the step gives them back
    shared over the pair axis, and a step compiled for the one is compiled again for the other
    (the CPU-scale dig compiled its step twice for every growth of the scoop's list, ~6 s a
    compile)."""
    new_leaves, treedef = jax.tree.flatten(new)
    like_leaves = jax.tree.leaves(like)
    if len(like_leaves) != len(new_leaves):
        return new
    out = []
    for a, b in zip(new_leaves, like_leaves):
        sharding = getattr(b, "sharding", None)
        if isinstance(a, jax.Array) and sharding is not None and a.ndim == b.ndim:
            try:
                a = jax.device_put(a, sharding)
            except ValueError:  # a length the sharding cannot divide: left where it is
                pass
        out.append(a)
    return jax.tree.unflatten(treedef, out)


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
