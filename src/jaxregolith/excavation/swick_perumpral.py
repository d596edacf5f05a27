"""Swick--Perumpral total soil reaction on a cutting blade (Jin et al. 2025, Eqs 1-3).

Eq 1, with beta the rake angle, phi the internal friction angle, rho the failure-plane angle,
delta the soil-tool friction angle and eta = beta + phi + rho + delta::

    F_T = [ -C_a cos(beta+phi+rho)/sin(beta)
            + (g gamma d / 2)(cot beta + cot rho) sin(phi+rho)
            + g q (cot beta + cot rho) sin(phi+rho)
            + c cos(phi) / sin(rho)
            + gamma v^2 sin(beta) cos(phi) / sin(beta+rho) ] * w d / sin(eta)

The minus sign on the adhesion term is lost in the paper's typesetting; it follows from the wedge
force balance (Swick & Perumpral 1988) and adds force since beta + phi + rho > 90 deg here.
Eqs 2-3: H = F_T sin(beta + delta) (horizontal, opposing the motion), V = F_T cos(beta + delta)
(vertical, downward on the tool).

gamma is a mass density [kg/m^3]: gravity enters only through g*gamma, the inertia term has no g.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.excavation._safe import mask_invalid, safe_angle, wedge_valid

__all__ = ["Reaction", "reaction"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Reaction:
    """Soil reaction on the blade [N]; the five components sum to ``total``."""

    total: jax.Array
    horizontal: jax.Array
    vertical: jax.Array
    adhesion: jax.Array
    weight: jax.Array
    surcharge: jax.Array
    cohesion: jax.Array
    inertia: jax.Array


def reaction(soil, width, depth, rake, speed, gravity, failure_angle) -> Reaction:
    """Swick--Perumpral reaction F_T and its components H, V (Eqs 1-3).

    Args:
      soil: :class:`jaxregolith.params.Soil` (c [Pa], phi [rad], gamma [kg/m^3], delta [rad],
        C_a [Pa], q [kg/m^2]); leaves broadcast against ``depth``.
      width: tool width w [m].
      depth: tool depth d [m] (>= 0).
      rake: rake angle beta [rad] (any rake law: the curve functions pass beta = alpha for the
        default "entry" law, or the geometric law's beta(theta)).
      speed: tool speed v [m/s].
      gravity: g [m/s^2].
      failure_angle: failure-plane angle rho [rad].

    Returns:
      :class:`Reaction` broadcast to the inputs' shape. Outside the formula's domain
      (beta not in (0, 90) deg, rho not in (0.5, 89.5) deg, or eta >= 179.5 deg) every field is NaN
      and its gradient is zero, so in-domain points of a batch keep finite gradients.
    """
    phi = soil.friction_angle
    delta = soil.external_friction_angle
    valid = wedge_valid(rake, phi, failure_angle, delta)
    beta = safe_angle(valid, rake, 0.5)
    rho = safe_angle(valid, failure_angle, 0.8)
    phi_s = safe_angle(valid, phi, 0.4)
    delta_s = safe_angle(valid, delta, 0.4)

    eta = beta + phi_s + rho + delta_s
    scale = width * depth / jnp.sin(eta)
    geom = (1.0 / jnp.tan(beta) + 1.0 / jnp.tan(rho)) * jnp.sin(phi_s + rho)
    adhesion = -soil.adhesion * jnp.cos(beta + phi_s + rho) / jnp.sin(beta) * scale
    weight = 0.5 * gravity * soil.density * depth * geom * scale
    surcharge = gravity * soil.surcharge * geom * scale
    cohesion = soil.cohesion * jnp.cos(phi_s) / jnp.sin(rho) * scale
    inertia = soil.density * speed**2 * jnp.sin(beta) * jnp.cos(phi_s) / jnp.sin(beta + rho) * scale
    total = adhesion + weight + surcharge + cohesion + inertia
    horizontal = total * jnp.sin(beta + delta_s)
    vertical = total * jnp.cos(beta + delta_s)
    fields = (total, horizontal, vertical, adhesion, weight, surcharge, cohesion, inertia)
    return Reaction(*(mask_invalid(valid, f) for f in fields))
