"""Torque curves over the shovel's whole sweep, their summaries, and input checks.

Rake law: every function here uses the rake law of its :class:`ModelConfig` --
``"entry"`` (default: beta = alpha along the whole sweep) or ``"geometric"``
(beta = sqrt(theta^2 + floor^2), see :mod:`~jaxregolith.excavation.kinematics`).

Out-of-domain input: :func:`check_inputs` raises ``ValueError`` for concrete values; traced values
whose angles leave the wedge formulas' domain (rake beta not in (0, 90) deg, failure angle not in
(0.5, 89.5) deg, eta = beta + phi + rho + delta >= 179.5 deg -- e.g. an entry angle >= 90 deg or too
large friction angles) give NaN at those points with a zero gradient, so the in-domain points of a
batch keep their finite gradients. The other parameters (c, gamma, g, C_a, q) are not masked when
traced: the formulas are polynomial in them and extrapolate (finite) outside their ranges.
"""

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
from jaxregolith.errors import InputError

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

    theta_i = alpha (2 i / (n_points - 1) - 1), depth d_i = L (cos theta_i - cos alpha), rake from
    ``config.rake_law`` (default ``"entry"``: beta = alpha), failure angle from
    ``config.failure_angle``; the torque is the model's (see :func:`response`).

    Args:
      config: :class:`ModelConfig` (static).
      soil, tool, operation: parameter pytrees with scalar leaves (vmap for batches).
      n_points: number of rotation angles, >= 2 (static). Odd counts include theta = 0.

    Pure and jit/vmap/grad-friendly. Returns a :class:`~jaxregolith.excavation.torque.Response`
    whose arrays have shape ``(n_points,)`` (torque [N m], depth [m], angles [rad], force [N]).
    """
    theta = kinematics.rotation_grid(operation.entry_angle, n_points)
    return response(config, soil, tool, operation, theta)


def summarize(curve: Response, soil, tool, operation) -> Summary:
    """Peak torque, depth, work and swept volume/mass of a curve from :func:`torque_curve`.

    peak = max_i T_i [N m] (on the curve's grid) and its rotation angle [rad];
    d_max = L (1 - cos alpha) [m]; work W = integral of T d(theta) over [-alpha, alpha] [J],
    trapezoid rule on the curve's grid (error O(n^-2)); swept volume V = w L^2 (2 alpha -
    sin 2 alpha) / 2 [m^3]; swept mass = gamma V [kg]. The kinematic quantities do not depend
    on the rake law; peak and work are those of the curve, i.e. of the rake law it was computed
    with (``ModelConfig.rake_law``, default ``"entry"``: beta = alpha).

    Works on a batch too: ``curve`` arrays ``(..., n)`` with parameter leaves ``(...)``.
    """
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
    wedge angle eta = beta + phi + rho + delta below 180 deg - 0.5 deg over the whole sweep, with
    the largest rake of ``config.rake_law`` (entry: alpha; geometric: sqrt(alpha^2 + floor^2)).
    Leaves may be arrays (a batch): every entry is checked.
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
        raise InputError(
            f"wedge angle eta = {what} = {math.degrees(worst):.2f} deg is outside the valid range "
            f"(0, {math.degrees(limit):.1f}) deg: reduce the entry angle, friction_angle or "
            "external_friction_angle"
        )
    if np.any(beta_max >= 0.5 * math.pi):
        # The rake must stay below 90 deg at every point. With the entry law beta = alpha (and
        # Operation.validate already requires alpha < 90 deg); the geometric law's
        # sqrt(alpha^2 + floor^2) reaches 90 deg before alpha does.
        worst = float(np.max(alpha))
        limit_deg = math.degrees(math.sqrt((0.5 * math.pi) ** 2 - math.radians(
            config.rake_floor_deg if config.rake_law == "geometric" else 0.0) ** 2))
        raise InputError(
            f"entry_angle = {math.degrees(worst):g} deg is outside the valid range "
            f"(0, {limit_deg:.4g}) deg for the {config.rake_law} rake law (the rake angle must "
            "stay below 90 deg)"
        )
