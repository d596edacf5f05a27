"""Reece's fundamental earthmoving equation (Reece 1964), flat surface, quasi-static.

    F = w (g gamma d^2 N_gamma + c d N_c + g q d N_q + C_a d N_a)

with eta = delta + beta + phi + rho::

    N_gamma = (cot beta + cot rho) sin(phi + rho) / (2 sin eta)
    N_c     = cos(phi) / (sin rho sin eta)
    N_q     = (cot beta + cot rho) sin(phi + rho) / sin eta
    N_a     = -cos(beta + phi + rho) / (sin beta sin eta)

These N-factors are the Swick--Perumpral wedge's; Reece has no inertia term. (The notes list
N_q without the geometric factor (cot beta + cot rho); the wedge balance with a surcharge load
q g (cot beta + cot rho) d on the wedge's top surface gives it, as Eq 1 does, and we use that.)
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxregolith.excavation._safe import mask_invalid, safe_angle, wedge_valid
from jaxregolith.excavation.swick_perumpral import Reaction

__all__ = ["force", "n_factors"]


def n_factors(rake, friction_angle, failure_angle, external_friction_angle):
    """Reece's (N_gamma, N_c, N_q, N_a), dimensionless; assumes in-domain angles."""
    beta, phi, rho, delta = rake, friction_angle, failure_angle, external_friction_angle
    sin_eta = jnp.sin(delta + beta + phi + rho)
    geom = (1.0 / jnp.tan(beta) + 1.0 / jnp.tan(rho)) * jnp.sin(phi + rho)
    n_gamma = geom / (2.0 * sin_eta)
    n_c = jnp.cos(phi) / (jnp.sin(rho) * sin_eta)
    n_q = geom / sin_eta
    n_a = -jnp.cos(beta + phi + rho) / (jnp.sin(beta) * sin_eta)
    return n_gamma, n_c, n_q, n_a


def force(soil, width, depth, rake, gravity, failure_angle) -> Reaction:
    """Reece's F with its components [N]; arguments as for Swick--Perumpral's ``reaction`` (``rake``: beta
    from any rake law, the default "entry" law giving beta = alpha) but
    without a speed (Reece has no inertia term: the ``inertia`` field is 0)."""
    phi = soil.friction_angle
    delta = soil.external_friction_angle
    valid = wedge_valid(rake, phi, failure_angle, delta)
    beta = safe_angle(valid, rake, 0.5)
    rho = safe_angle(valid, failure_angle, 0.8)
    phi_s = safe_angle(valid, phi, 0.4)
    delta_s = safe_angle(valid, delta, 0.4)
    n_gamma, n_c, n_q, n_a = n_factors(beta, phi_s, rho, delta_s)
    weight = width * gravity * soil.density * depth**2 * n_gamma
    cohesion = width * soil.cohesion * depth * n_c
    surcharge = width * gravity * soil.surcharge * depth * n_q
    adhesion = width * soil.adhesion * depth * n_a
    inertia = jnp.zeros_like(weight)
    total = weight + cohesion + surcharge + adhesion
    horizontal = total * jnp.sin(beta + delta_s)
    vertical = total * jnp.cos(beta + delta_s)
    fields = (total, horizontal, vertical, adhesion, weight, surcharge, cohesion, inertia)
    return Reaction(*(mask_invalid(valid, f) for f in fields))
