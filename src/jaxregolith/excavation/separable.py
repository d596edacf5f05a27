"""The paper model's torque as a polynomial in depth, for fits that need it per sweep, not per point.

With the paper's torque (Eqs 4-6), the entry rake law (beta = alpha along the sweep) and a
closed-form failure-angle rule (rho = 45 +- phi/2, a function of phi alone), every angle of the
wedge is constant along a sweep and only the depth d(theta) varies. Eqs 5-6 are then

    T1 = (3 g gamma d / 2)(cot beta + cot rho) sin(phi + rho) * 2 w d L / sin(eta)  =  k2 d^2
    T2 = c cos(phi) / (2 sin rho)                              * 2 w d L / sin(eta)  =  k1 d

so the torque of the whole sweep is T(theta) = k2 d(theta)^2 + k1 d(theta) with two coefficients
per sweep, k2 = T1(d = 1 m) [N m / m^2] and k1 = T2(d = 1 m) [N m / m]. Calibration uses this to
evaluate Eqs 4-6 once per curve instead of once per sample, and to write the least-squares
normal equations in a few per-sweep depth moments.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.errors import InputError
from jaxregolith.excavation import paper
from jaxregolith.excavation.failure_angle import rule_angle
from jaxregolith.excavation.torque import ModelConfig

__all__ = ["DepthCoefficients", "is_separable", "depth_coefficients"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DepthCoefficients:
    """T(theta) = ``k2`` d(theta)^2 + ``k1`` d(theta) along one sweep.

    Attributes:
      k2: T1 at unit depth [N m / m^2] (weight term: depth, density, gravity).
      k1: T2 at unit depth [N m / m] (cohesion term).
    """

    k2: jax.Array
    k1: jax.Array


def is_separable(config: ModelConfig) -> bool:
    """True when the model's torque along a sweep is ``k2 d^2 + k1 d`` with per-sweep
    coefficients: the paper's model with the ``"entry"`` rake law and the ``"paper"`` or
    ``"passive"`` failure-angle rule (the ``"critical"`` angle depends on depth only through a
    scale, but is found by a search; the geometric rake law varies along the sweep)."""
    return (
        config.model == "paper"
        and config.rake_law == "entry"
        and config.failure_angle in ("paper", "passive")
    )


def depth_coefficients(config: ModelConfig, soil, tool, operation) -> DepthCoefficients:
    """The coefficients ``(k2, k1)`` of the sweep described by ``operation`` (see the module
    docstring): the library's own :func:`jaxregolith.excavation.paper.torque` at unit depth.

    Leaves may be scalars or share a batch shape (the formulas broadcast); pure and
    jit/vmap/grad-friendly. Outside the wedge formulas' domain both are NaN with zero gradient,
    like the torque itself. Raises :class:`~jaxregolith.errors.InputError` for a configuration
    that is not separable (:func:`is_separable`).
    """
    if not is_separable(config):
        raise InputError(
            f"the torque of {config} is not k2 d^2 + k1 d along the sweep: depth coefficients "
            "need model 'paper', rake_law 'entry' and failure_angle 'paper' or 'passive'"
        )
    alpha = jnp.asarray(operation.entry_angle)
    rho = rule_angle(config.failure_angle, soil.friction_angle)
    pt = paper.torque(
        soil, tool.width, tool.radius, jnp.ones_like(alpha), alpha, operation.gravity, rho
    )
    return DepthCoefficients(k2=pt.t1, k1=pt.t2)
