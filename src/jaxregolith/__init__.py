"""jaxregolith: differentiable lunar-regolith excavation models and a sphere DEM in JAX.

Two engines, both written as pure functions over pytrees so that ``jit``, ``vmap`` and ``grad``
apply:

* :mod:`jaxregolith.excavation` -- the analytic engine: Swick--Perumpral soil reaction, the
  paper's simplified torque (Jin et al., Aerospace 2025, 12(4), 315), McKyes' and Reece's wedge
  equations, and the swing-arm shovel's kinematics.
* :mod:`jaxregolith.dem` -- the particle engine: Hertz--Mindlin spheres with JKR cohesion and
  rolling friction.

Units are SI throughout; angles are radians inside the library and degrees in the CLI and in
CSV files.
"""

__version__ = "0.1.0"

from jaxregolith._xla import cpu_devices  # noqa: E402

__all__ = ["cpu_devices", "__version__"]
