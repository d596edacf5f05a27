"""The direct shear test's platen servo: a proportional-integral controller of the platen's
vertical speed that holds a target normal stress (:class:`PlatenServo`), and its first guess
of the specimen's stiffness (:func:`stiffness_estimate`)."""

from __future__ import annotations

import math

import numpy as np

from jaxregolith.dem.materials import effective_moduli
from jaxregolith.io.materials import Materials

__all__ = ["PlatenServo", "stiffness_estimate"]


class PlatenServo:
    """The platen's controller, updated every servo interval from the mean normal stress of the
    last one: first an approach at a constant speed until the stress reaches half the target
    (the platen starts above the rough top of the specimen), then proportional control,
    ``v = (sigma - target) / (2 k dt_servo)`` -- half of the step that would remove the error
    in one interval for a specimen of stiffness ``k`` = d sigma / d(-z) [Pa/m], estimated from
    each interval's move and stress change (a secant, blended geometrically and limited to a
    factor of two per update), starting from the effective-medium estimate
    ``(E*^2 sigma)^(1/3) / H`` (Hertzian contacts under the confining stress) -- and capped."""

    def __init__(self, target, k0, dt_servo, v_approach, v_cap):
        self.target, self.k, self.dt = target, k0, dt_servo
        self.v_approach, self.v_cap = v_approach, v_cap
        self.engaged = False
        self.prev = None
        self.integral = 0.0

    def velocity(self, z, sig) -> float:
        if self.prev is not None:
            z0, s0 = self.prev
            dz, ds = z - z0, sig - s0
            if abs(ds) > 0.02 * self.target and dz != 0.0 and -ds / dz > 0.0:
                k_meas = -ds / dz
                self.k = float(np.clip(math.sqrt(self.k * k_meas), 0.5 * self.k, 2.0 * self.k))
        self.prev = (z, sig)
        if not self.engaged:
            if sig < 0.5 * self.target:
                return -self.v_approach
            self.engaged = True
        e = sig - self.target
        gain = 1.0 / (2.0 * self.k * self.dt)
        v = (e + 0.1 * (self.integral + e)) * gain
        if abs(v) < self.v_cap:  # anti-windup: no integration while the platen is at its cap
            self.integral += e
        return float(np.clip(v, -self.v_cap, self.v_cap))


def stiffness_estimate(materials: Materials, sigma: float, height: float) -> float:
    """d sigma / d(-z) [Pa/m] of a specimen ``height`` [m] high under ``sigma`` [Pa], to start
    the servo: the effective-medium estimate (E*^2 sigma)^(1/3) / H."""
    p = materials.to_params()
    e_star, _ = effective_moduli(p.particle, p.particle)
    return (float(e_star) ** 2 * sigma) ** (1.0 / 3.0) / height
