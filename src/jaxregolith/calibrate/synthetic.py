"""Synthetic torque curves: the model's curve for stated parameters plus stated Gaussian noise.

Used for the shipped example data (``scripts/make_ground_tests.py``), the tests and the
benchmark. Honest by construction: every curve carries the parameters and noise it was made with.
"""

from __future__ import annotations

import math
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from jaxregolith import params
from jaxregolith.calibrate.curves import TorqueCurve
from jaxregolith.excavation import ModelConfig, check_inputs, response
from jaxregolith.errors import InputError

__all__ = ["synthetic_curve", "synthetic_curves"]


def synthetic_curve(
    soil: params.Soil,
    entry_angle_deg: float,
    *,
    gravity: float | str = "earth",
    n_points: int = 200,
    noise_Nm: float = 0.0,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    config: ModelConfig = ModelConfig(),
    tool: params.Tool | None = None,
    angular_speed: float | None = None,
    label: str = "",
) -> TorqueCurve:
    """The model's torque at ``n_points`` angles evenly spread over [-alpha, alpha], plus i.i.d.
    N(0, noise_Nm^2) noise from ``rng`` (or ``np.random.default_rng(seed)``)."""
    if n_points < 2:
        raise InputError(f"n_points = {n_points} is outside the valid range [2, inf)")
    if not noise_Nm >= 0:
        raise InputError(f"noise_Nm = {noise_Nm} is outside the valid range [0, inf)")
    tool = tool or params.shovel_preset()
    g = params.resolve_gravity(gravity)
    omega = params.default_angular_speed() if angular_speed is None else angular_speed
    alpha = math.radians(entry_angle_deg)
    op = params.Operation(entry_angle=alpha, angular_speed=omega, gravity=g)
    soil64, tool64, op64 = soil.astype(None), tool.astype(None), op.astype(None)
    check_inputs(config, soil64, tool64, op64)
    theta = np.linspace(-alpha, alpha, n_points)
    t = np.asarray(response(config, soil64, tool64, op64, jnp.asarray(theta)).torque, np.float64)
    if noise_Nm > 0:
        rng = rng if rng is not None else np.random.default_rng(seed)
        t = t + noise_Nm * rng.standard_normal(n_points)
    return TorqueCurve(
        theta=theta,
        torque=t,
        entry_angle=alpha,
        gravity=g,
        angular_speed=omega,
        tool=tool,
        external_friction_angle=float(soil.external_friction_angle),
        truth={
            "cohesion": float(soil.cohesion),
            "friction_angle": float(soil.friction_angle),
            "density": float(soil.density),
        },
        label=label or f"synthetic alpha={entry_angle_deg:g}",
        source="synthetic",
    )


def synthetic_curves(
    soil: params.Soil,
    entry_angles_deg: Sequence[float],
    gravities: Sequence[float | str] | None = None,
    *,
    noise_Nm: float = 0.0,
    seed: int = 0,
    **kw,
) -> list[TorqueCurve]:
    """One synthetic curve per (entry angle, gravity) pair, noise from one seeded generator."""
    gravities = list(gravities) if gravities is not None else ["earth"] * len(entry_angles_deg)
    if len(gravities) != len(entry_angles_deg):
        raise InputError("give one gravity per entry angle")
    rng = np.random.default_rng(seed)
    return [
        synthetic_curve(soil, a, gravity=g, noise_Nm=noise_Nm, rng=rng, **kw)
        for a, g in zip(entry_angles_deg, gravities)
    ]
