"""Forward-mode derivatives of a DEM stretch with respect to particle--particle contact
parameters: what the excavation's (:mod:`.dig_gradient`) and the direct shear test's
(:mod:`.shear_gradient`) sensitivities are built from.

* :func:`with_contact` -- the engine parameters with some particle--particle values replaced
  (differentiably);
* :func:`stretch` -- ``n_steps`` steps from a state and, with a tangent (the state's
  derivative with respect to each parameter), the derivative of an observable of every step
  and the final state's tangent: forward mode, one tangent per parameter (``vmap`` of
  ``jax.jvp``), carried from one stretch to the next or restarted at zero.
"""

from __future__ import annotations

from dataclasses import replace

import jax
import jax.numpy as jnp

from jaxregolith import _xla
from jaxregolith.dem.integrate import rollout
from jaxregolith.errors import InputError

__all__ = ["CONTACT_NAMES", "HORIZON_STEPS", "MAX_REALLOCATIONS", "with_contact",
           "float_leaves", "zero_tangent", "stretch", "stretch_jit"]

#: The particle--particle parameters a stretch can be differentiated with respect to.
CONTACT_NAMES = ("surface_energy", "static_friction", "rolling_friction", "restitution")
#: The default estimator's truncation horizon [steps]: the tangent restarts this often
#: (chosen from benchmarks/dem_gradient_quality.py's curves of the dig,
#: docs/dem-gradients.md; the shear test uses it too).
HORIZON_STEPS = 100
#: A stretch whose lists overflowed is redone with grown lists at most this often.
MAX_REALLOCATIONS = 20


def with_contact(params, names, values):
    """``params`` with ``params.pp.<name>`` = ``values[k]`` for each of ``names`` (arrays:
    jit-, grad- and vmap-able)."""
    bad = [n for n in names if n not in CONTACT_NAMES]
    if bad:
        raise InputError(f"contact parameter(s) {', '.join(map(repr, bad))} unknown: choose "
                         f"from {', '.join(CONTACT_NAMES)}", parameter="names")
    pp = replace(params.pp, **{n: values[k] for k, n in enumerate(names)})
    return replace(params, pp=pp)


def float_leaves(tree):
    """(the inexact leaves of ``tree``, a function putting such leaves back into it)."""
    leaves, tdef = jax.tree.flatten(tree)
    mask = [jnp.issubdtype(jnp.result_type(x), jnp.inexact) for x in leaves]

    def put(floats):
        it = iter(floats)
        return tdef.unflatten([next(it) if m else x for x, m in zip(leaves, mask)])

    return [x for x, m in zip(leaves, mask) if m], put


def zero_tangent(state, names):
    """No dependence of ``state`` on the parameters ``names`` (yet): the tangent a stretch
    starts or restarts from (None without names)."""
    return (None if not names else
            [jnp.zeros((len(names),) + f.shape, f.dtype) for f in float_leaves(state)[0]])


def stretch(state, tangent, params, cfg, walls, names, values, n_steps, observe):
    """``n_steps`` steps from ``state`` with ``walls``: ``observe(outputs)`` (a module-level
    function of the stacked :class:`~jaxregolith.dem.StepOutput`, an array per step) and,
    when ``tangent`` (the state's derivative with respect to each of ``names``, a leading axis
    of one per name) is given, its derivative [P, ...] and the final state's tangent.

    Returns (observed, d_observed or None, final tangent or None, (final state, pair-list
    overflow, the smallest untested room of the wall lists, bad step))."""
    fl, put = float_leaves(state)

    def run(fl, x):
        final, out = rollout(put(fl), with_contact(params, names, x), cfg, walls,
                             n_steps=n_steps)
        aux = (final, final.pairs.overflow, jnp.min(out.untested_room), final.bad_step)
        return (float_leaves(final)[0], observe(out)), aux

    if tangent is None:
        (_, seen), aux = run(fl, values)
        return seen, None, None, aux

    def along(t_fl, t_x):
        return jax.jvp(run, (fl, values), (t_fl, t_x), has_aux=True)

    eye = jnp.eye(len(names), dtype=values.dtype)
    (_, seen), (t_final, t_seen), aux = jax.vmap(along, out_axes=(None, 0, None))(tangent, eye)
    return seen, t_seen, t_final, aux


# compiled with the engine's options (jaxregolith._xla), as its own rollouts are
stretch_jit = _xla.jit(stretch, static_argnames=("cfg", "names", "n_steps", "observe"))
