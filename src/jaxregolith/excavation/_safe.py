"""Gradient-safe helpers: evaluate formulas only where they are defined (the double-where trick).

``jnp.where(valid, f(x), fill)`` alone still differentiates ``f`` at the invalid points, and a NaN
there poisons the gradient of the valid ones. So the input is first replaced by a harmless value
where invalid, ``f`` is evaluated on that, and the result is masked again.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

# Smallest margin [rad] kept between the wedge angle eta = beta + phi + rho + delta and 180 deg, and
# between the failure-plane angle and 0 or 90 deg.
ANGLE_MARGIN = math.radians(0.5)


def safe_angle(valid, angle, fallback):
    """``angle`` where ``valid``, else ``fallback`` (a value at which every formula is finite)."""
    return jnp.where(valid, angle, fallback)


def mask_invalid(valid, value):
    """``value`` where ``valid``, NaN elsewhere (the documented out-of-domain result)."""
    return jnp.where(valid, value, jnp.nan)


def wedge_valid(rake, friction_angle, failure_angle, external_friction_angle):
    """Domain of the wedge formulas: 0 < beta < 90 deg, 0 < rho < 90 deg, eta < 180 deg - margin."""
    eta = rake + friction_angle + failure_angle + external_friction_angle
    return (
        (rake > 0.0)
        & (rake < 0.5 * math.pi)
        & (failure_angle > ANGLE_MARGIN)
        & (failure_angle < 0.5 * math.pi - ANGLE_MARGIN)
        & (eta < math.pi - ANGLE_MARGIN)
    )
