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


def safe_wedge_angles(soil, rake, failure_angle):
    """The wedge formulas' angles with out-of-domain points replaced by harmless values.

    Returns ``(valid, beta, rho, phi, delta)``: ``valid`` marks the points inside the domain
    (:func:`wedge_valid`); the four angles equal the inputs there and a fixed in-domain set
    (beta = 0.5, rho = 0.8, phi = delta = 0.4 rad) elsewhere, so every formula evaluated on them is
    finite and its gradient at the valid points is not poisoned (mask the result with
    :func:`mask_invalid`).
    """
    phi = soil.friction_angle
    delta = soil.external_friction_angle
    valid = wedge_valid(rake, phi, failure_angle, delta)
    return (
        valid,
        safe_angle(valid, rake, 0.5),
        safe_angle(valid, failure_angle, 0.8),
        safe_angle(valid, phi, 0.4),
        safe_angle(valid, delta, 0.4),
    )
