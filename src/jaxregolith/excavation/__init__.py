"""The analytic excavation engine: wedge models of the soil reaction and the shovel torque.

Models (each a pure function of pytree parameters; jit, vmap and grad apply):

* ``"paper"`` -- the paper's simplified torque T = T1 + T2 (Jin et al. 2025, Eqs 4-6), as printed;
* ``"swick-perumpral"`` -- Eq 1's reaction F_T with H, V (Eqs 2-3) and the mechanical torque
  T = L F sin(beta + delta + theta);
* ``"mckyes"`` -- McKyes' universal earthmoving equation, same torque projection;
* ``"reece"`` -- Reece's fundamental earthmoving equation, same torque projection.

Failure-plane angle: ``"paper"`` 45 + phi/2 (default), ``"passive"`` 45 - phi/2, ``"critical"``
(force-minimising, implicit derivatives). Rake law: ``"entry"`` beta = alpha (default) or
``"geometric"``. See :mod:`~jaxregolith.excavation.kinematics` for the shovel's path.

Typical use::

    from jaxregolith import params
    from jaxregolith.excavation import ModelConfig, torque_curve, summarize
    soil, tool = params.soil_preset("medium"), params.shovel_preset()
    op = params.Operation(entry_angle=math.radians(30), angular_speed=math.radians(10),
                          gravity=params.gravity_preset("earth"))
    curve = torque_curve(ModelConfig(), soil, tool, op, 201)
"""

from jaxregolith.excavation import kinematics, mckyes, paper, reece, swick_perumpral
from jaxregolith.excavation.curve import (
    DEFAULT_POINTS,
    Summary,
    check_inputs,
    summarize,
    torque_curve,
)
from jaxregolith.excavation.failure_angle import FAILURE_ANGLE_RULES, critical_angle
from jaxregolith.excavation.kinematics import RAKE_LAWS
from jaxregolith.excavation.torque import (
    MODELS,
    ModelConfig,
    Response,
    mechanical_torque,
    response,
)

__all__ = [
    "DEFAULT_POINTS",
    "FAILURE_ANGLE_RULES",
    "MODELS",
    "RAKE_LAWS",
    "ModelConfig",
    "Response",
    "Summary",
    "check_inputs",
    "critical_angle",
    "kinematics",
    "mckyes",
    "mechanical_torque",
    "paper",
    "reece",
    "response",
    "summarize",
    "swick_perumpral",
    "torque_curve",
]
