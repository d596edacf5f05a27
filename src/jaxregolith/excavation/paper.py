"""The paper's simplified excavation torque (Jin et al. 2025, Eqs 4-6), as printed.

Our reading (the paper's copy prints "cos beta" where Eq 1 has
cot beta, and we read cot beta)::

    T  = T1 + T2
    T1 = (3 g gamma d / 2)(cot beta + cot rho) sin(phi + rho) * 2 w d L / sin(eta)
    T2 = c cos(phi) / (2 sin rho)                              * 2 w d L / sin(eta)

with eta = phi + delta + beta + rho. T2 is exactly the cohesion part of Eq 1 times the lever arm L;
T1 is six times the weight part of Eq 1 times L. The factors 3 and 2 are kept as printed (they may
hide a typesetting loss); :func:`jaxregolith.excavation.torque.mechanical_torque` is the derived
alternative. T1 carries depth and density (oc g gamma d^2), T2 cohesion (oc c d, independent of g).
Adhesion, surcharge and inertia are not part of the paper's torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.excavation._safe import mask_invalid, safe_wedge_angles

__all__ = ["PaperTorque", "torque"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PaperTorque:
    """The paper's torque [N m] and its split: ``total = t1 + t2``."""

    total: jax.Array
    t1: jax.Array
    t2: jax.Array


def torque(soil, width, radius, depth, rake, gravity, failure_angle) -> PaperTorque:
    """Eqs 4-6: T = T1 (depth, density, gravity) + T2 (cohesion) [N m].

    Args: as :func:`jaxregolith.excavation.swick_perumpral.reaction`, plus ``radius`` (digging
    radius L [m]); ``rake`` is beta from whichever rake law the caller uses (the paper's reading,
    the default "entry" law, is beta = alpha). Out-of-domain points give NaN with zero gradient
    (same domain as Eq 1). Shapes broadcast; returns :class:`PaperTorque` [N m].
    """
    valid, beta, rho, phi_s, delta_s = safe_wedge_angles(soil, rake, failure_angle)

    lever = 2.0 * width * depth * radius / jnp.sin(phi_s + delta_s + beta + rho)
    t1 = (
        1.5
        * gravity
        * soil.density
        * depth
        * (1.0 / jnp.tan(beta) + 1.0 / jnp.tan(rho))
        * jnp.sin(phi_s + rho)
        * lever
    )
    t2 = soil.cohesion * jnp.cos(phi_s) / (2.0 * jnp.sin(rho)) * lever
    return PaperTorque(
        total=mask_invalid(valid, t1 + t2), t1=mask_invalid(valid, t1), t2=mask_invalid(valid, t2)
    )
