"""Torque about the pivot from a wedge reaction, and the per-point model response.

Mechanical torque (the derived alternative to the paper's Eqs 4-6): the reaction F acts on the
tool at the tip, inclined at beta + delta from the vertical (Eqs 2-3: force on the tool
(-H, -V) = -F (sin(beta+delta), cos(beta+delta))), while the tip moves along
(cos theta, sin theta) at radius L. The drive torque that balances it is

    T = L (H cos(theta) + V sin(theta)) = L F sin(beta + delta + theta).

(The resultant's point of application is taken at the tip: the lever arm is the full radius L,
as in the paper's torque. With the default rake law beta = alpha, beta + delta + theta lies in
[delta, 2 alpha + delta], so the torque is non-negative.)
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.excavation import kinematics, mckyes, paper, reece, swick_perumpral
from jaxregolith.excavation.domain import check_inputs
from jaxregolith.excavation.failure_angle import (
    FAILURE_ANGLE_RULES,
    critical_angle,
    critical_bracket,
    rule_angle,
)
from jaxregolith.errors import InputError

MODELS = ("paper", "swick-perumpral", "mckyes", "reece")

# Below this depth the critical failure angle is solved at this depth instead (the force there is
# proportional to d ~ 0, so the value is unaffected; it keeps the objective non-degenerate).
CRITICAL_MIN_DEPTH_M = 1e-4

__all__ = ["MODELS", "ModelConfig", "Response", "mechanical_torque", "response"]


@dataclass(frozen=True)
class ModelConfig:
    """Static (hashable) choices of the analytic engine; not differentiated.

    Attributes:
      model: ``"paper"`` (Eqs 4-6, default), ``"swick-perumpral"`` (Eq 1 + mechanical torque),
        ``"mckyes"`` or ``"reece"`` (their forces + mechanical torque).
      failure_angle: ``"paper"`` (45 + phi/2, default), ``"passive"`` (45 - phi/2) or
        ``"critical"`` (force-minimising; for the paper model, torque-minimising).
      rake_law: ``"entry"`` (beta = alpha, default) or ``"geometric"`` (beta = |theta| with a floor).
      rake_floor_deg: floor of the geometric rake law [deg].
    """

    model: str = "paper"
    failure_angle: str = "paper"
    rake_law: str = "entry"
    rake_floor_deg: float = kinematics.DEFAULT_RAKE_FLOOR_DEG

    def __post_init__(self):
        if self.model not in MODELS:
            raise InputError(f"unknown model {self.model!r}; choose one of {', '.join(MODELS)}")
        if self.failure_angle not in FAILURE_ANGLE_RULES:
            raise InputError(
                f"unknown failure-angle rule {self.failure_angle!r}; choose one of "
                f"{', '.join(FAILURE_ANGLE_RULES)}"
            )
        if self.rake_law not in kinematics.RAKE_LAWS:
            raise InputError(
                f"unknown rake law {self.rake_law!r}; choose one of {', '.join(kinematics.RAKE_LAWS)}"
            )
        if not (0.0 < self.rake_floor_deg <= 45.0):
            raise InputError(
                f"rake_floor_deg = {self.rake_floor_deg:g} is outside the valid range (0, 45] deg"
            )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Response:
    """Model response at one or more sweep points (all arrays of the points' shape).

    ``rake`` [rad] is the rake angle of the configuration's rake law (default ``"entry"``:
    beta = alpha everywhere); ``failure_angle`` [rad] rho; ``theta`` [rad]; ``depth`` [m].

    ``torque`` [N m] is the model's drive torque. ``t1`` is its gravity-dependent part (weight and
    surcharge; for the paper model Eq 5) and ``t2`` its cohesion part (Eq 6); for the force models
    the adhesion and inertia parts make up the rest: torque = t1 + t2 + t_adhesion + t_inertia.
    ``force`` [N] is the wedge reaction (for the paper model: the Eq 1 reaction, for reference),
    with its horizontal and vertical components.
    """

    theta: jax.Array
    depth: jax.Array
    rake: jax.Array
    failure_angle: jax.Array
    torque: jax.Array
    t1: jax.Array
    t2: jax.Array
    t_adhesion: jax.Array
    t_inertia: jax.Array
    force: jax.Array
    horizontal: jax.Array
    vertical: jax.Array


def mechanical_torque(force, rake, external_friction_angle, theta, radius):
    """T = L F sin(beta + delta + theta) [N m] (see the module docstring).

    ``rake`` is beta at each point, whichever rake law produced it (entry: beta = alpha)."""
    return radius * force * jnp.sin(rake + external_friction_angle + theta)


def _reaction(model, soil, width, depth, rake, speed, gravity, rho):
    if model in ("swick-perumpral", "paper"):
        return swick_perumpral.reaction(soil, width, depth, rake, speed, gravity, rho)
    if model == "mckyes":
        return mckyes.force(soil, width, depth, rake, speed, gravity, rho)
    return reece.force(soil, width, depth, rake, gravity, rho)


def _failure_angle(config, soil, tool, depth, rake, speed, gravity):
    phi = soil.friction_angle
    if config.failure_angle != "critical":
        # Not broadcast to the points: a per-set scalar keeps its trigonometry per set.
        return rule_angle(config.failure_angle, phi)
    lo, hi = critical_bracket(rake, phi, soil.external_friction_angle)
    lo, hi = jnp.broadcast_arrays(lo, hi, depth)[:2]
    depth_eff = jnp.maximum(depth, CRITICAL_MIN_DEPTH_M)

    def objective(rho):
        if config.model == "paper":
            return paper.torque(soil, tool.width, tool.radius, depth_eff, rake, gravity, rho).total
        return _reaction(config.model, soil, tool.width, depth_eff, rake, speed, gravity, rho).total

    return critical_angle(objective, lo, hi)


def response(config: ModelConfig, soil, tool, operation, theta) -> Response:
    """Model response at rotation angle(s) ``theta`` [rad] of a sweep.

    Args:
      config: :class:`ModelConfig` (static).
      soil: :class:`jaxregolith.params.Soil`; tool: :class:`~jaxregolith.params.Tool`;
      operation: :class:`~jaxregolith.params.Operation` (entry angle, angular speed, gravity).
        Their leaves are scalars (vmap for batches).
      theta: rotation angle(s) in [-alpha, alpha] [rad], any shape; depth is 0 outside.

    Rake law: ``config.rake_law`` -- ``"entry"`` (default, beta = alpha at every theta) or
    ``"geometric"`` (beta = sqrt(theta^2 + floor^2)). Depth d = L (cos theta - cos alpha), tip
    speed v = omega L, failure angle from ``config.failure_angle``. The paper model's torque is
    Eqs 4-6; the other models' is T = L F sin(beta + delta + theta) (module docstring).

    Returns a :class:`Response`; every field has the shape of ``theta``.

    Out-of-domain traced inputs (angles outside the wedge formulas' domain, see
    :func:`jaxregolith.excavation.swick_perumpral.reaction`) give NaN with zero gradient;
    :func:`jaxregolith.excavation.check_inputs` raises a clear ``ValueError`` for concrete
    inputs instead (this function calls it: concrete out-of-domain input raises).
    """
    check_inputs(config, soil, tool, operation)
    alpha = operation.entry_angle
    g = operation.gravity
    depth = kinematics.depth(theta, alpha, tool.radius)
    if config.rake_law == "entry":
        # beta = alpha along the whole sweep. Kept as the per-set scalar (not broadcast to the
        # points) so that every function of the angles alone (cot beta, sin eta, ...) is computed
        # once per parameter set and only the depth varies per point: this is what makes batched
        # curves and their forward-mode gradients cheap. Broadcast in the returned Response.
        rake = jnp.asarray(alpha)
    else:
        rake = kinematics.rake_angle(theta, alpha, config.rake_law, config.rake_floor_deg)
    speed = kinematics.tip_speed(operation.angular_speed, tool.radius)
    rho = _failure_angle(config, soil, tool, depth, rake, speed, g)
    reaction = _reaction(config.model, soil, tool.width, depth, rake, speed, g, rho)
    delta = soil.external_friction_angle
    if config.model == "paper":
        pt = paper.torque(soil, tool.width, tool.radius, depth, rake, g, rho)
        torque, t1, t2 = pt.total, pt.t1, pt.t2
        t_adh = t_in = jnp.zeros_like(torque)
    else:
        lever = lambda f: mechanical_torque(f, rake, delta, theta, tool.radius)  # noqa: E731
        torque = lever(reaction.total)
        t1 = lever(reaction.weight + reaction.surcharge)
        t2 = lever(reaction.cohesion)
        t_adh = lever(reaction.adhesion)
        t_in = lever(reaction.inertia)
    shape = jnp.shape(depth)
    return Response(
        theta=jnp.broadcast_to(theta, shape),
        depth=depth,
        rake=jnp.broadcast_to(rake, shape),
        failure_angle=jnp.broadcast_to(rho, shape),
        torque=torque,
        t1=t1,
        t2=t2,
        t_adhesion=t_adh,
        t_inertia=t_in,
        force=reaction.total,
        horizontal=reaction.horizontal,
        vertical=reaction.vertical,
    )
