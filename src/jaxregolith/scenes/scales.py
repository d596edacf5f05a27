"""The scales a DEM scene can run at, and the materials each scale gives Table 5.

One table for every scene (the excavation and, later, the virtual lab tests): how coarse the
particles are against the paper's 3 mm spheres, how the moduli and the surface energy follow,
and the time step and skin that go with them.

* ``paper``: Table 5 as read in data/README.md (mean diameter 3 mm, G = 1.35e7 Pa,
  Gamma = 0.1 J/m^2), dt = 20 % of the Rayleigh time.
* ``cpu``: coarse-grained x 2 (mean diameter 6 mm); surface energy x 2, so the bulk cohesion,
  which scales as Gamma / R, is kept; shear modulus / 4 (overlaps stay below 1 % of the radius
  under the bed's own weight and the tool's loads, and the time step doubles); dt = 30 % of
  the Rayleigh time; skin half the largest radius.
* ``fine``: the cpu scale's rules at coarse-graining x 1.5 (mean diameter 4.5 mm), in the same
  bed: the cpu scale's accuracy reference (2.4x the particles, 1.33x the steps;
  docs/performance.md, "the particle scale").
* ``tiny``: coarse-grained x 5/3 with the cpu scale's material rules, dt = 25 %: for tests.

Every scale uses the EPSD rolling model's viscous ratio 0.3 (not in the paper; see
docs/dem-contact-laws.md). :func:`scale_materials` writes these changes out as a
:class:`~jaxregolith.io.materials.Materials`, which ``jaxregolith dem materials`` saves as a
file for a user to read and edit.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxregolith.dem.materials import table5_params
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Contact, Materials, Wall

__all__ = ["Scale", "SCALES", "PAPER_RADIUS", "get_scale", "scale_materials", "PRESETS"]

#: Mean particle radius of the paper's bed [m] (Table 5's 1.5 mm read as the radius).
PAPER_RADIUS = 1.5e-3
#: EPSD rolling friction's viscous damping ratio (LIGGGHTS coefficientRollingViscousDamping).
ROLLING_DAMPING = 0.3
#: Material presets ``scale_materials`` knows.
PRESETS = ("table5",)


@dataclass(frozen=True)
class Scale:
    """How a scale changes the paper's particles and materials.

    Attributes:
      name: the scale's name.
      coarse_graining: particle radius over the paper's (1.5 mm) [-].
      shear_divisor: the particles' shear modulus is Table 5's divided by this [-].
      dt_fraction: time step over the smallest particle's Rayleigh time [-].
      skin_r: neighbour skin in largest radii (None: the engine's default).
    """

    name: str
    coarse_graining: float
    shear_divisor: float
    dt_fraction: float
    skin_r: float | None

    @property
    def radius_mean(self) -> float:
        """Mean particle radius [m]."""
        return self.coarse_graining * PAPER_RADIUS


SCALES = {
    "paper": Scale("paper", 1.0, 1.0, 0.2, None),
    "cpu": Scale("cpu", 2.0, 4.0, 0.3, 0.5),
    "fine": Scale("fine", 1.5, 4.0, 0.3, 0.5),
    "tiny": Scale("tiny", 5.0 / 3.0, 4.0, 0.25, 0.5),
}


def get_scale(name: str) -> Scale:
    if name not in SCALES:
        raise InputError(f"scale = {name!r} is not a scale; choose one of {', '.join(SCALES)}")
    return SCALES[name]


def scale_materials(scale: str = "cpu", preset: str = "table5") -> Materials:
    """The preset's materials at ``scale``: Table 5 (particle density 2900 kg/m^3, the middle
    level) with the scale's shear modulus and surface energy (module docstring). The floor
    uses the scoop's values (Table 5 gives no floor material)."""
    if preset not in PRESETS:
        raise InputError(f"materials preset = {preset!r} is not known; choose one of "
                         f"{', '.join(PRESETS)}")
    s = get_scale(scale)
    base = Materials.from_params(table5_params(2900.0, dtype=float))  # exact, x64 or not
    gamma = s.coarse_graining * base.particle_particle.surface_energy_J_m2
    pp = Contact(**{**base.particle_particle.__dict__, "surface_energy_J_m2": gamma,
                    "rolling_damping": ROLLING_DAMPING})
    tool = base.wall("tool")
    tool = Wall(tool.solid, Contact(**{**tool.contact.__dict__, "surface_energy_J_m2": gamma,
                                       "rolling_damping": ROLLING_DAMPING}))
    solid = type(base.particle)(base.particle.shear_modulus_Pa / s.shear_divisor,
                                base.particle.poisson_ratio)
    name = (f"{preset} (Table 5, SI reading), {scale} scale: radius x {s.coarse_graining:g}, "
            f"shear modulus / {s.shear_divisor:g}, surface energy x {s.coarse_graining:g}; "
            f"EPSD rolling damping {ROLLING_DAMPING:g} (not in the paper); the floor uses the "
            "scoop's values")
    return Materials(solid, base.density_kg_m3, pp, (("floor", tool), ("tool", tool)), name)
