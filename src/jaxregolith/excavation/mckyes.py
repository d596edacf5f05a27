"""McKyes' universal earthmoving equation (McKyes 1985, *Soil Cutting and Tillage*), flat surface.

With D = cos(beta + delta) + sin(beta + delta) cot(rho + phi)::

    P = w d [ g gamma d (cot beta + cot rho) / (2 D)
              + g q (cot beta + cot rho) / D
              + c (1 + cot rho cot(rho + phi)) / D
              + C_a (1 - cot beta cot(rho + phi)) / D
              + gamma v^2 (tan rho + cot(rho + phi)) / ((1 + tan rho cot beta) D) ]

P acts at delta to the blade normal, so H = P sin(beta + delta), V = P cos(beta + delta).

Note (checked symbolically and in the tests): since D = sin(eta) / sin(rho + phi), each term equals
the corresponding Swick--Perumpral term, so on the same inputs and the same failure angle the two
equations give the same force; they differ only when each picks its own critical angle, and in
how they are written. Evaluated here in McKyes' own form, as an independent check.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxregolith.excavation._safe import mask_invalid, safe_angle, wedge_valid
from jaxregolith.excavation.swick_perumpral import Reaction

__all__ = ["force"]


def force(soil, width, depth, rake, speed, gravity, failure_angle) -> Reaction:
    """McKyes' P with its components [N]; arguments as for Swick--Perumpral's ``reaction`` (``rake``: beta
    from any rake law, the default "entry" law giving beta = alpha)."""
    phi = soil.friction_angle
    delta = soil.external_friction_angle
    valid = wedge_valid(rake, phi, failure_angle, delta)
    beta = safe_angle(valid, rake, 0.5)
    rho = safe_angle(valid, failure_angle, 0.8)
    phi_s = safe_angle(valid, phi, 0.4)
    delta_s = safe_angle(valid, delta, 0.4)

    cot_rp = 1.0 / jnp.tan(rho + phi_s)
    cot_b = 1.0 / jnp.tan(beta)
    cot_r = 1.0 / jnp.tan(rho)
    D = jnp.cos(beta + delta_s) + jnp.sin(beta + delta_s) * cot_rp
    wd = width * depth
    weight = wd * gravity * soil.density * depth * (cot_b + cot_r) / (2.0 * D)
    surcharge = wd * gravity * soil.surcharge * (cot_b + cot_r) / D
    cohesion = wd * soil.cohesion * (1.0 + cot_r * cot_rp) / D
    adhesion = wd * soil.adhesion * (1.0 - cot_b * cot_rp) / D
    inertia = (
        wd * soil.density * speed**2 * (jnp.tan(rho) + cot_rp) / ((1.0 + jnp.tan(rho) * cot_b) * D)
    )
    total = weight + surcharge + cohesion + adhesion + inertia
    horizontal = total * jnp.sin(beta + delta_s)
    vertical = total * jnp.cos(beta + delta_s)
    fields = (total, horizontal, vertical, adhesion, weight, surcharge, cohesion, inertia)
    return Reaction(*(mask_invalid(valid, f) for f in fields))
