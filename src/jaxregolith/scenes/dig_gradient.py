"""The excavation torque over a window of the sweep as a differentiable function of the DEM's
particle--particle contact parameters (issue 14, item 1): the truncated-window estimator.

A dig's torque depends on the contact parameters through the whole history of the bed, and
that history is chaotic: the derivative of one trajectory's torque grows without bound with
the time it is taken over (docs/dem-gradients.md; shared/notes/dem-calibration.md). The
estimator here differentiates only the last stretch: the dig is run forward (at the
parameters) to the start of a window, and the mean scoop torque over the next ``window_steps``
steps is a pure function of the parameters *from that state*, differentiated in reverse mode
through a checkpointed rollout (:func:`jaxregolith.dem.rollout`, ``checkpoint_every``). What
the window leaves out -- how the parameters changed the state it starts from -- is the
estimator's bias; :mod:`benchmarks.dem_gradient_quality` measures it against central finite
differences of the ensemble mean.

* :func:`~.tangent.with_contact` (from :mod:`.tangent`, with the forward-mode stretch) -- the
  engine parameters with some particle--particle values replaced (differentiably);
* :func:`advance` -- the dig forward to the start of a sample interval (the sweep's own loop:
  the scoop's candidate lists, a stretch redone when they were short);
* :class:`TorqueWindow` -- the window's mean torque and its gradient (reverse mode, one list);
* :func:`torque_along` -- the torque at every step of a window of any length and its
  forward-mode derivative, with the tangent restarted every :data:`HORIZON_STEPS` steps (the
  default estimator, chosen from the measured curves) or never.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import _xla
from jaxregolith.dem.driver import grow_lists
from jaxregolith.dem.integrate import rollout
from jaxregolith.dem.state import OK
from jaxregolith.errors import InputError
from jaxregolith.scenes.dig import Rig
from jaxregolith.scenes.tangent import (CONTACT_NAMES, HORIZON_STEPS,  # noqa: F401
                                        MAX_REALLOCATIONS, stretch_jit, with_contact,
                                        zero_tangent)

__all__ = ["CONTACT_NAMES", "HORIZON_STEPS", "with_contact", "advance", "TorqueWindow",
           "TorqueSensitivity", "torque_along"]

def advance(rig: Rig, state, params, samples: int):
    """The dig's state after the relaxation, the approach (``state`` None: from the bed) and
    ``samples`` sample intervals, at ``params``."""
    if state is None:
        state = rig.entered(params)
    for k in range(samples):
        state = rig.interval(state, k, params).state
    return state


def _mean_torque(state, params, cfg, walls, names, values, n_steps, every):
    p = with_contact(params, names, values)
    final, out = rollout(state, p, cfg, walls, n_steps=n_steps, checkpoint_every=every)
    # the scoop is wall 1; its torque about the pivot's y axis, as the sweep records it
    return jnp.mean(out.wall_torque[:, 1, 1]), (final.pairs.overflow, jnp.min(out.untested_room),
                                                 final.bad_step)


# compiled with the engine's options (jaxregolith._xla), as its own rollouts are: the same
# step's arithmetic, and the same optimization level where JAXREGOLITH_XLA_OPT_LEVEL sets one
_value = _xla.jit(_mean_torque, static_argnames=("cfg", "names", "n_steps", "every"))
_value_and_grad = _xla.jit(jax.value_and_grad(_mean_torque, argnums=5, has_aux=True),
                           static_argnames=("cfg", "names", "n_steps", "every"))


@dataclass
class TorqueWindow:
    """The mean scoop torque [N m] over ``n_steps`` steps from ``state`` (the start of sample
    interval ``sample`` of ``rig``'s sweep) as a function of the particle--particle
    parameters ``names``; the other parameters are ``params``'.

    ``checkpoint_every`` (a divisor of ``n_steps``): reverse mode keeps one state per that many
    steps (memory ~ n/k + k states). The window's scoop and floor lists are those of the
    interval; a window whose lists or pair list fell short raises (never a silent answer).
    """

    rig: Rig
    state: object
    params: object
    sample: int
    n_steps: int
    names: tuple = ("surface_energy", "static_friction", "rolling_friction")
    checkpoint_every: int | None = None

    def __post_init__(self):
        self.names = tuple(self.names)
        with_contact(self.params, self.names, [0.0] * len(self.names))  # names checked
        if not (isinstance(self.n_steps, int) and self.n_steps >= 1):
            raise InputError(f"n_steps = {self.n_steps!r} must be an integer >= 1",
                             parameter="n_steps")
        th0 = self.rig.theta(self.sample)
        th1 = th0 + self.rig.scene.angular_speed * self.n_steps * self.rig.dt
        self.walls = self.rig.lists.walls(self.rig.walls, self.state.particles.pos, th0, th1)

    def x0(self) -> jnp.ndarray:
        """The parameters' values in ``params`` (the point the window was run at)."""
        return jnp.stack([jnp.asarray(getattr(self.params.pp, n)) for n in self.names])

    def _args(self, x):
        x = jnp.asarray(x, self.state.particles.pos.dtype)
        if x.shape != (len(self.names),):
            raise InputError(f"values of shape {x.shape}: give one per name {self.names}",
                             parameter="x")
        return (self.state, self.params, self.rig.cfg, self.walls, self.names, x,
                self.n_steps, self.checkpoint_every)

    @staticmethod
    def _checked(aux):
        overflow, room, bad = (np.asarray(a) for a in aux)
        if bool(overflow):
            raise RuntimeError("the window's pair or wall list overflowed: start it from a "
                               "state whose lists have room (advance one more interval)")
        if float(room) < 0.0:
            raise RuntimeError("a particle outside the scoop's list could have reached it in "
                               "the window: take a shorter window")
        if int(bad) != OK:
            raise RuntimeError(f"the window diverged at step {int(bad)}")

    def value(self, x) -> float:
        """The window's mean torque [N m] at parameter values ``x``."""
        v, aux = _value(*self._args(x))
        self._checked(aux)
        return float(v)

    def value_and_grad(self, x):
        """(mean torque [N m], its gradient [N m per unit of each parameter]) at ``x``."""
        (v, aux), g = _value_and_grad(*self._args(x))
        self._checked(aux)
        return float(v), np.asarray(g)


# ---------------------------------------------------------------------------------------------
# Forward mode along the dig: every window's gradient from one run
# ---------------------------------------------------------------------------------------------


def _scoop_torque(out):
    """The scoop (wall 1)'s torque about the pivot's y axis at each step, as the sweep
    records it."""
    return out.wall_torque[:, 1, 1]


@dataclass(frozen=True)
class TorqueSensitivity:
    """The scoop torque [N m] at each of ``n_steps`` steps from a start state (``torque``
    [n]) and, with forward mode, its derivative with respect to the parameters ``names``
    *with the start state held fixed* (``d_torque`` [n, P]; None without): the truncated
    window's derivative, for every window from that start at once (:meth:`window`);
    ``final`` is the state after the last step."""

    names: tuple
    torque: np.ndarray
    d_torque: np.ndarray | None
    dt: float
    stretches: int
    final: object

    def window(self, n_steps: int):
        """(mean torque over the first ``n_steps`` steps, its gradient [P] or None)."""
        if not (isinstance(n_steps, int) and 1 <= n_steps <= self.torque.size):
            raise InputError(f"window of {n_steps!r} steps: choose 1 to {self.torque.size}",
                             parameter="n_steps")
        g = None if self.d_torque is None else self.d_torque[:n_steps].mean(axis=0)
        return float(self.torque[:n_steps].mean()), g


def torque_along(rig: Rig, state, params, sample: int, n_steps: int, names=None, *,
                 horizon: int | None = HORIZON_STEPS,
                 stretch_steps: int | None = None) -> TorqueSensitivity:
    """The scoop torque at each step of the ``n_steps`` steps from ``state`` (the start of
    sample interval ``sample`` of ``rig``'s sweep), and, when ``names`` are given, its
    derivative with respect to those particle--particle parameters from that state.

    The window is run in stretches of ``horizon`` steps (with ``horizon=None``:
    ``stretch_steps``, default one sample interval), each
    with the scoop's and the floor's lists taken from the state at its start (redone with a
    wider margin when they were short, as the sweep does): a window may run to the end of the
    dig. The derivative is forward mode (one tangent per parameter, carried across the
    stretches): it costs about 1 + P forward runs and no stored states, and gives every
    window's gradient from this start (:meth:`TorqueSensitivity.window`). A stretch whose pair
    list overflowed is redone with grown lists where the tangent is zero (at the start, and
    at every restart); elsewhere (a window without restarts) it raises, as one that diverged.

    ``horizon`` (the default estimator, :data:`HORIZON_STEPS`): the tangent is set to zero
    every ``horizon`` steps, so each step's derivative holds only the dependence on the
    parameters through the steps since its stretch began (truncated windows restarted along
    the run): bounded, with a small spread from pour to pour, but blind to the dependence
    through the older history (its bias, docs/dem-gradients.md). ``horizon=None``: never
    restarted, the plain truncated window's derivative, which grows like exp(t / 3.9 ms) on
    the tiny dig (chaos) and is meaningless past a few hundred steps.
    """
    if horizon is not None and stretch_steps is not None:
        raise InputError("stretch_steps is the stretch of a window without restarts: give it "
                         "with horizon=None (with a horizon the stretches are the horizon)",
                         parameter="stretch_steps")
    restart = horizon is not None
    stretch = horizon if restart else (rig.seg if stretch_steps is None else stretch_steps)
    name = "horizon" if restart else "stretch_steps"
    for name, v in (("n_steps", n_steps), (name, stretch)):
        if not (isinstance(v, int) and v >= 1):
            raise InputError(f"{name} = {v!r} must be an integer >= 1", parameter=name)
    names = None if names is None else tuple(names)
    if names is not None:
        with_contact(params, names, [0.0] * len(names))  # names checked
    dtype = state.particles.pos.dtype
    x = jnp.zeros(0, dtype) if names is None else jnp.stack(
        [jnp.asarray(getattr(params.pp, n), dtype) for n in names])
    def zero(state):
        return zero_tangent(state, names)

    tangent = zero(state)
    torques, d_torques, done, k = [], [], 0, 0
    while done < n_steps:
        n = min(stretch, n_steps - done)
        if restart:
            tangent = zero(state)
        th0 = rig.theta(sample) + rig.scene.angular_speed * done * rig.dt
        th1 = th0 + rig.scene.angular_speed * n * rig.dt
        for _ in range(MAX_REALLOCATIONS + 1):
            def run(w, state=state, tangent=tangent, n=n):
                out = stretch_jit(state, tangent, params, rig.cfg, w, names or (), x, n,
                                  _scoop_torque)
                return out, out[3][2]

            (torque, t_torque, t_final, aux), w = rig.lists.stretch(
                rig.walls, state.particles.pos, th0, th1, run)
            if not (bool(aux[1]) and (restart or k == 0)):
                break
            # the pair or wall list overflowed where the tangent is zero (a restart, the
            # start): the lists are grown, as the sweep grows them, and the stretch redone
            state = grow_lists(state, aux[0], rig.cfg, w)
            tangent = zero(state)
        final = aux[0]
        TorqueWindow._checked(aux[1:])  # the redo above leaves no particle unlisted
        torques.append(np.asarray(torque))
        if names is not None:
            d_torques.append(np.asarray(t_torque).T)
            tangent = t_final
        state, done, k = final, done + n, k + 1
    return TorqueSensitivity(names, np.concatenate(torques),
                             None if names is None else np.concatenate(d_torques),
                             float(rig.dt), k, state)
