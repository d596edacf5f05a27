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

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.excavation import kinematics
from jaxregolith.excavation.domain import check_inputs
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

    theta_i = alpha (2 i / (n_points - 1) - 1), depth d_i = L (cos theta_i - cos alpha), rake from
    ``config.rake_law`` (default ``"entry"``: beta = alpha), failure angle from
    ``config.failure_angle``; the torque is the model's (see :func:`response`).

    Args:
      config: :class:`ModelConfig` (static).
      soil, tool, operation: parameter pytrees with scalar leaves (vmap for batches).
      n_points: number of rotation angles, >= 2 (static). Odd counts include theta = 0.

    Pure and jit/vmap/grad-friendly. Returns a :class:`~jaxregolith.excavation.torque.Response`
    whose arrays have shape ``(n_points,)`` (torque [N m], depth [m], angles [rad], force [N]).

    Concrete (non-traced) input outside the domain raises :func:`check_inputs`' ``InputError``
    (e.g. an entry angle of 120 deg or -30 deg); traced input there gives NaN with zero gradient.
    """
    check_inputs(config, soil, tool, operation)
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
