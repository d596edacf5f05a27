"""Torque curves over the shovel's whole sweep, their summaries, and input checks."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith._validate import is_concrete
from jaxregolith.excavation import kinematics
from jaxregolith.excavation._safe import ANGLE_MARGIN
from jaxregolith.excavation.torque import ModelConfig, Response, response

__all__ = ["Summary", "torque_curve", "summarize", "check_inputs", "DEFAULT_POINTS"]

DEFAULT_POINTS = 201


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Summary:
    """Scalars of one sweep.

    Attributes:
      peak_torque: maximum torque over the sweep [N m].
      peak_rotation: rotation angle at the peak [rad].
      max_depth: L (1 - cos alpha) [m].
      work: integral of T d(theta) over the sweep (trapezoid rule on the curve's grid) [J].
      swept_volume: w L^2 (2 alpha - sin 2 alpha) / 2 [m^3], the soil below the surface the tool
        passes through.
      swept_mass: density * swept_volume [kg].
    """

    peak_torque: jax.Array
    peak_rotation: jax.Array
    max_depth: jax.Array
    work: jax.Array
    swept_volume: jax.Array
    swept_mass: jax.Array


def torque_curve(config: ModelConfig, soil, tool, operation, n_points: int = DEFAULT_POINTS):
    """The model's response on ``n_points`` rotation angles evenly spaced on [-alpha, alpha].

    Pure and jit/vmap/grad-friendly (``config`` and ``n_points`` are static). Returns a
    :class:`~jaxregolith.excavation.torque.Response` whose arrays have shape ``(n_points,)``.
    """
    theta = kinematics.rotation_grid(operation.entry_angle, n_points)
    return response(config, soil, tool, operation, theta)


def summarize(curve: Response, soil, tool, operation) -> Summary:
    """Peak torque, depth, work and swept volume/mass of a curve from :func:`torque_curve`."""
    i = jnp.argmax(curve.torque, axis=-1)
    peak = jnp.take_along_axis(curve.torque, i[..., None], axis=-1)[..., 0]
    peak_rot = jnp.take_along_axis(curve.theta, i[..., None], axis=-1)[..., 0]
    work = jnp.trapezoid(curve.torque, curve.theta, axis=-1)
    volume = kinematics.swept_volume(operation.entry_angle, tool.radius, tool.width)
    return Summary(
        peak_torque=peak,
        peak_rotation=peak_rot,
        max_depth=kinematics.max_depth(operation.entry_angle, tool.radius),
        work=work,
        swept_volume=volume,
        swept_mass=soil.density * volume,
    )


def check_inputs(config: ModelConfig, soil, tool, operation) -> None:
    """Raise ``ValueError`` naming the parameter, its value and the valid range, for concrete
    inputs outside the documented domain. Traced inputs are not checked (see ``response``).

    Domain: each pytree's own ranges (``Soil.validate`` etc.), entry angle in (0, 90) deg, and a
    wedge angle eta = beta + phi + rho + delta below 180 deg - 0.5 deg over the whole sweep.
    """
    soil.validate()
    tool.validate()
    operation.validate()
    if not is_concrete((soil, operation)):
        return
    alpha = np.asarray(operation.entry_angle, np.float64)
    phi = np.asarray(soil.friction_angle, np.float64)
    delta = np.asarray(soil.external_friction_angle, np.float64)
    if config.rake_law == "entry":
        beta_max = alpha
    else:
        beta_max = np.sqrt(alpha**2 + math.radians(config.rake_floor_deg) ** 2)
    limit = math.pi - ANGLE_MARGIN
    if config.failure_angle == "paper":
        rho = 0.25 * math.pi + 0.5 * phi
        what = "rake + 1.5 * friction_angle + external_friction_angle + 45 deg"
    elif config.failure_angle == "passive":
        rho = 0.25 * math.pi - 0.5 * phi
        what = "rake + 0.5 * friction_angle + external_friction_angle + 45 deg"
    else:
        rho = 4.0 * ANGLE_MARGIN  # the smallest angle the critical search needs room for
        what = "rake + friction_angle + external_friction_angle (+ 2 deg bracket)"
    eta = beta_max + phi + rho + delta
    if np.any(eta >= limit):
        worst = float(np.max(eta))
        raise ValueError(
            f"wedge angle eta = {what} = {math.degrees(worst):.2f} deg is outside the valid range "
            f"(0, {math.degrees(limit):.1f}) deg: reduce the entry angle, friction_angle or "
            "external_friction_angle"
        )
    if config.rake_law == "entry" and np.any(alpha >= 0.5 * math.pi):
        raise ValueError("entry_angle must be below 90 deg with the entry rake law")
