"""Kinematics of the swing-arm sampling shovel (Jin et al. 2025, Section 2.1, Figures 1-2).

Frame: x horizontal in the digging direction, z up, origin on the undisturbed surface below the
pivot. The pivot sits at height ``L cos(alpha)`` above the surface, so the tip (on a circle of
radius ``L`` about the pivot) touches the surface at the entry angle ``alpha``. The rotation angle
``theta`` runs from ``-alpha`` (entry) through 0 (deepest point) to ``+alpha`` (exit):

    tip(theta) = (L sin(theta), L cos(alpha) - L cos(theta))
    d(theta)   = L (cos(theta) - cos(alpha)),   d_max = L (1 - cos(alpha))
    v          = omega L                         (tip speed)

The tip moves along ``(cos(theta), sin(theta))``: forward and down before the lowest point,
forward and up after it.

Rake-angle laws (the paper's ambiguity: Table 1 gives one rake range, 20-40 deg, while the plate's
inclination changes along the sweep):

* ``"entry"`` (default, the one Table 1 implies): the rake angle stays equal to the entry angle,
  ``beta(theta) = alpha``, and depth carries the shape of the curve. Table 1's rake range 20-40 deg
  is the range of entry angles.
* ``"geometric"``: the local inclination of the cutting plate, ``|theta|``, which passes through 0 at
  the lowest point where ``cot(beta)`` and ``1/sin(beta)`` are singular. It is regularised as
  ``beta = sqrt(theta^2 + beta_floor^2)`` (smooth, >= beta_floor, default floor 5 deg), so values
  and gradients are finite everywhere.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxregolith.errors import InputError

RAKE_LAWS = ("entry", "geometric")
DEFAULT_RAKE_FLOOR_DEG = 5.0

__all__ = [
    "RAKE_LAWS",
    "DEFAULT_RAKE_FLOOR_DEG",
    "rotation_grid",
    "depth",
    "max_depth",
    "tip_position",
    "tip_speed",
    "rake_angle",
    "swept_area",
    "swept_volume",
]


def rotation_grid(entry_angle, n_points: int):
    """``n_points`` rotation angles evenly spaced on [-alpha, alpha] [rad], shape ``(n_points,)``.

    ``entry_angle`` is a scalar; the grid is differentiable with respect to it.
    """
    if n_points < 2:
        raise InputError(f"n_points = {n_points} is outside the valid range [2, inf)")
    entry_angle = jnp.asarray(entry_angle)
    u = jnp.linspace(-1.0, 1.0, n_points, dtype=entry_angle.dtype)
    return u * entry_angle


def depth(theta, entry_angle, radius):
    """Tool depth d(theta) = L (cos(theta) - cos(alpha)) [m], clipped at 0 outside the sweep."""
    return jnp.maximum(radius * (jnp.cos(theta) - jnp.cos(entry_angle)), 0.0)


def max_depth(entry_angle, radius):
    """Deepest point of the sweep, d_max = L (1 - cos(alpha)) [m]."""
    return radius * (1.0 - jnp.cos(entry_angle))


def tip_position(theta, entry_angle, radius):
    """Tip (x, z) [m] in the surface frame, stacked on the last axis."""
    x = radius * jnp.sin(theta)
    z = radius * (jnp.cos(entry_angle) - jnp.cos(theta))
    return jnp.stack([x, z], axis=-1)


def tip_speed(angular_speed, radius):
    """Tip speed v = omega L [m/s]."""
    return angular_speed * radius


def rake_angle(theta, entry_angle, law: str = "entry", floor_deg: float = DEFAULT_RAKE_FLOOR_DEG):
    """Rake (digging) angle beta(theta) [rad] under the named law (see the module docstring)."""
    if law == "entry":
        return jnp.broadcast_to(jnp.asarray(entry_angle), jnp.shape(theta)).astype(
            jnp.result_type(theta, entry_angle)
        )
    if law == "geometric":
        if not floor_deg > 0.0:
            raise InputError(f"rake_floor_deg = {floor_deg} is outside the valid range (0, 45]")
        floor = math.radians(floor_deg)
        return jnp.sqrt(theta * theta + floor * floor)
    raise InputError(f"unknown rake law {law!r}; choose one of {', '.join(RAKE_LAWS)}")


def swept_area(entry_angle, radius):
    """Area [m^2] between the undisturbed surface and the tip's arc: a circular segment,
    A = L^2 (2 alpha - sin(2 alpha)) / 2."""
    return 0.5 * radius * radius * (2.0 * entry_angle - jnp.sin(2.0 * entry_angle))


def swept_volume(entry_angle, radius, width):
    """Volume [m^3] the tool's width sweeps below the surface: w * swept_area."""
    return width * swept_area(entry_angle, radius)
