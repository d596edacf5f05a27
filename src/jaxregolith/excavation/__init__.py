"""The analytic excavation engine: wedge models of the soil reaction and the shovel torque.

Models (each a pure function of pytree parameters; jit, vmap and grad apply):

* ``"paper"`` -- the paper's simplified torque T = T1 + T2 (Jin et al. 2025, Eqs 4-6), as printed;
* ``"swick-perumpral"`` -- Eq 1's reaction F_T with H, V (Eqs 2-3) and the mechanical torque
  T = L F sin(beta + delta + theta);
* ``"mckyes"`` -- McKyes' universal earthmoving equation, same torque projection;
* ``"reece"`` -- Reece's fundamental earthmoving equation, same torque projection.

Failure-plane angle: ``"paper"`` 45 + phi/2 (default), ``"passive"`` 45 - phi/2, ``"critical"``
(force-minimising, implicit derivatives). Rake law: ``"entry"`` beta = alpha (default) or
``"geometric"``. See :mod:`~jaxregolith.excavation.kinematics` for the shovel's path,
:mod:`~jaxregolith.excavation.domain` for where the models apply (formula domain, the tool's
geometry, the paper's tested ranges) and :mod:`~jaxregolith.excavation.separable` for the paper
model's torque as k2 d^2 + k1 d along a sweep (what calibration fits per curve).

Typical use::

    from jaxregolith import params
    from jaxregolith.excavation import ModelConfig, torque_curve, summarize
    soil, tool = params.soil_preset("medium"), params.shovel_preset()
    op = params.Operation(entry_angle=math.radians(30), angular_speed=math.radians(10),
                          gravity=params.gravity_preset("earth"))
    curve = torque_curve(ModelConfig(), soil, tool, op, 201)
"""

from jaxregolith.excavation import domain, kinematics, mckyes, paper, reece, swick_perumpral
from jaxregolith.excavation.curve import DEFAULT_POINTS, Summary, summarize, torque_curve
from jaxregolith.excavation.domain import (
    ANGLE_MARGIN,
    check_geometry,
    check_inputs,
    max_entry_angle,
    max_friction_angle,
    paper_test_range,
    extrapolation_notes,
)
from jaxregolith.excavation.failure_angle import FAILURE_ANGLE_RULES, critical_angle, rule_angle
from jaxregolith.excavation.kinematics import RAKE_LAWS
from jaxregolith.excavation.torque import (
    MODELS,
    ModelConfig,
    Response,
    mechanical_torque,
    response,
)
from jaxregolith.excavation.separable import DepthCoefficients, depth_coefficients, is_separable

__all__ = [
    "ANGLE_MARGIN",
    "DEFAULT_POINTS",
    "DepthCoefficients",
    "FAILURE_ANGLE_RULES",
    "MODELS",
    "RAKE_LAWS",
    "ModelConfig",
    "Response",
    "Summary",
    "check_geometry",
    "check_inputs",
    "critical_angle",
    "depth_coefficients",
    "domain",
    "is_separable",
    "kinematics",
    "max_entry_angle",
    "max_friction_angle",
    "mckyes",
    "mechanical_torque",
    "paper",
    "reece",
    "response",
    "rule_angle",
    "summarize",
    "swick_perumpral",
    "paper_test_range",
    "extrapolation_notes",
    "torque_curve",
]
