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

* :func:`with_contact` -- the engine parameters with some particle--particle values replaced
  (differentiably);
* :func:`advance` -- the dig forward to the start of a sample interval (the sweep's own loop:
  the scoop's candidate lists, a stretch redone when they were short);
* :class:`TorqueWindow` -- the window's mean torque and its gradient.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.integrate import rollout
from jaxregolith.dem.state import OK
from jaxregolith.errors import InputError
from jaxregolith.scenes.dig import Rig

__all__ = ["CONTACT_NAMES", "with_contact", "advance", "TorqueWindow"]

#: The particle--particle parameters a window can be differentiated with respect to.
CONTACT_NAMES = ("surface_energy", "static_friction", "rolling_friction", "restitution")


def with_contact(params, names, values):
    """``params`` with ``params.pp.<name>`` = ``values[k]`` for each of ``names`` (arrays:
    jit-, grad- and vmap-able)."""
    bad = [n for n in names if n not in CONTACT_NAMES]
    if bad:
        raise InputError(f"contact parameter(s) {', '.join(map(repr, bad))} unknown: choose "
                         f"from {', '.join(CONTACT_NAMES)}", parameter="names")
    pp = replace(params.pp, **{n: values[k] for k, n in enumerate(names)})
    return replace(params, pp=pp)


def advance(rig: Rig, state, params, samples: int):
    """The dig's state after the relaxation, the approach (``state`` None: from the bed) and
    ``samples`` sample intervals, at ``params``."""
    if state is None:
        state = rig.initial_state()
        if rig.n_relax + rig.n_approach:
            state = rig.lists.simulate(state, params, rig.cfg, rig.walls,
                                       rig.n_relax + rig.n_approach, rig.theta_park,
                                       -rig.scene.entry_angle).state
    for k in range(samples):
        th0 = rig.theta(k)
        state = rig.lists.simulate(state, params, rig.cfg, rig.walls, rig.seg, th0,
                                   rig.theta(k + 1)).state
    return state


def _mean_torque(state, params, cfg, walls, names, values, n_steps, every):
    p = with_contact(params, names, values)
    final, out = rollout(state, p, cfg, walls, n_steps=n_steps, checkpoint_every=every)
    # the scoop is wall 1; its torque about the pivot's y axis, as the sweep records it
    return jnp.mean(out.wall_torque[:, 1, 1]), (final.pairs.overflow, jnp.min(out.untested_room),
                                                 final.bad_step)


_value = jax.jit(_mean_torque, static_argnames=("cfg", "names", "n_steps", "every"))
_value_and_grad = jax.jit(jax.value_and_grad(_mean_torque, argnums=5, has_aux=True),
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

    def function(self):
        """The window's mean torque as a pure JAX function of the values (no checks of the
        lists: for ``jax.test_util.check_grads`` and composition; :meth:`value` checks)."""
        def f(x):
            return _mean_torque(*self._args(x))[0]
        return f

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
