"""Shared fixtures of the calibration tests: JLU-6 medium and synthetic curves."""

import math

import pytest

from jaxregolith import params
from jaxregolith.calibrate.synthetic import synthetic_curves

ANGLES = (25.0, 30.0, 35.0)


@pytest.fixture(scope="session")
def soil():
    return params.soil_preset("medium")


@pytest.fixture(scope="session")
def truth(soil):
    """True parameters in library units, in PARAMETERS order."""
    return {
        "cohesion": float(soil.cohesion),
        "friction_angle": float(soil.friction_angle),
        "density": float(soil.density),
    }


@pytest.fixture(scope="session")
def clean3(soil):
    return synthetic_curves(soil, ANGLES, noise_Nm=0.0)


@pytest.fixture(scope="session")
def noisy3(soil):
    return synthetic_curves(soil, ANGLES, noise_Nm=0.02, seed=7)


def deg(x):
    return math.degrees(x)
