"""The failure-plane angle rho: the paper's rule, the passive rule, or the force-minimising angle.

* ``"paper"`` (default): rho = 45 deg + phi/2, as Table 1 fixes it (the Rankine active angle).
* ``"passive"``: rho = 45 deg - phi/2, the Rankine passive angle that cutting produces.
* ``"critical"``: the rho that minimises the model's force (or the paper model's torque), as
  classical wedge theory (Swick-Perumpral, McKyes) takes it. Found inside the function by
  bisection on d(objective)/d(rho) over a bracket where the formula is defined, and differentiated
  by the implicit function theorem through :func:`jax.lax.custom_root` (not by unrolling the
  bisection), so first and second derivatives are exact for the solved angle.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxregolith.excavation._safe import ANGLE_MARGIN
from jaxregolith.errors import InputError

FAILURE_ANGLE_RULES = ("paper", "passive", "critical")

# Bisection iterations: enough to reach machine precision of the bracket in float64
# (2^-60 * 90 deg ~ 1e-16 rad); float32 converges earlier and the extra iterations are no-ops.
BISECTION_ITERATIONS = 60

__all__ = ["FAILURE_ANGLE_RULES", "rule_angle", "critical_angle", "critical_bracket"]


def rule_angle(rule: str, friction_angle):
    """rho [rad] for the closed-form rules ``"paper"`` and ``"passive"``."""
    if rule == "paper":
        return 0.25 * math.pi + 0.5 * friction_angle
    if rule == "passive":
        return 0.25 * math.pi - 0.5 * friction_angle
    raise InputError(
        f"unknown failure-angle rule {rule!r}; choose one of {', '.join(FAILURE_ANGLE_RULES)}"
    )


def critical_bracket(rake, friction_angle, external_friction_angle):
    """Bracket (lo, hi) [rad] of rho on which the wedge formulas are defined:
    rho in (margin, 90 deg - margin) and beta + phi + rho + delta < 180 deg - margin."""
    lo = jnp.full_like(rake, 2.0 * ANGLE_MARGIN)
    hi = jnp.minimum(
        0.5 * math.pi - 2.0 * ANGLE_MARGIN,
        math.pi - 2.0 * ANGLE_MARGIN - rake - friction_angle - external_friction_angle,
    )
    return lo, hi


def critical_angle(objective, lo, hi):
    """The rho in [lo, hi] minimising ``objective`` elementwise, with implicit derivatives.

    Args:
      objective: ``rho -> value``, elementwise over an array of candidate angles (it may close over
        traced parameters; derivatives with respect to them flow through the implicit function
        theorem: d rho*/dp = -(d^2 f/d rho dp) / (d^2 f/d rho^2)).
      lo, hi: the bracket, arrays of the same shape. The objective must be unimodal on it (true for
        the wedge models: the force grows without bound at both ends). Where the bracket is empty
        the result is meaningless; callers mask such points as out of domain.

    Returns:
      rho*, same shape as ``lo``.
    """

    def slope(rho):
        return jax.grad(lambda r: jnp.sum(objective(r)))(rho)

    def solve(f, x0):
        del x0

        def body(_, bounds):
            a, b = bounds
            mid = 0.5 * (a + b)
            rising = f(mid) > 0.0
            return jnp.where(rising, a, mid), jnp.where(rising, mid, b)

        a, b = jax.lax.fori_loop(0, BISECTION_ITERATIONS, body, (lo, hi))
        return 0.5 * (a + b)

    def tangent_solve(g, y):
        # The Jacobian of the slope in rho is diagonal (each angle has its own objective).
        curvature = g(jnp.ones_like(y))
        safe = jnp.where(curvature == 0.0, 1.0, curvature)
        return jnp.where(curvature == 0.0, 0.0, y / safe)

    return jax.lax.custom_root(slope, 0.5 * (lo + hi), solve, tangent_solve)
