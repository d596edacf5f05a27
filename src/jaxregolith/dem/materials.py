"""Differentiable material parameters of the sphere DEM, and the paper's Table 5 preset.

Everything here is a pytree of arrays (frozen dataclasses registered with
``jax.tree_util.register_dataclass``), so it can be differentiated, vmapped and passed through
``jit``. Which contact laws are *on* is static configuration (:class:`jaxregolith.dem.DEMConfig`),
kept apart from these values.

Parameters are given per pair type:

* particle--particle: :attr:`DEMParams.particle` (elastic solid), :attr:`DEMParams.density`,
  :attr:`DEMParams.pp` (restitution, friction, rolling friction, surface energy);
* particle--wall (and later particle--tool): ``DEMParams.walls[name]``, a :class:`WallMaterial`
  (the wall's elastic solid and the particle--wall :class:`Interaction`). A wall geometry names
  its material by a static string (``Plane(material="floor")``).

Effective properties (LIGGGHTS ``global_properties.cpp``; DEM-Engine ``DEMHelperKernels.cuh``)::

    E = 2 G (1 + nu)
    1/E* = (1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j
    1/G* = 2 (2 - nu_i)(1 + nu_i)/E_i + 2 (2 - nu_j)(1 + nu_j)/E_j
    beta = ln e / sqrt(ln^2 e + pi^2)

Units: SI (Pa, kg/m^3, J/m^2, m/s^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith._validate import check_range
from jaxregolith.params import read_table, resolve_gravity
from jaxregolith.errors import InputError

__all__ = [
    "Elastic",
    "Interaction",
    "WallMaterial",
    "DEMParams",
    "PairMaterial",
    "effective_moduli",
    "restitution_beta",
    "pair_material",
    "table5_params",
    "TABLE5_DENSITIES",
]

TABLE5_DENSITIES = (2500.0, 2900.0, 3400.0)


def _cast(tree, dtype):
    """Every leaf as ``dtype`` (None: JAX's default float; ``float``: Python floats, exact
    whatever JAX's default float is, as :func:`jaxregolith.params._astype`)."""
    if dtype is float:
        return jax.tree_util.tree_map(float, tree)
    if dtype is None:
        dtype = jax.dtypes.canonicalize_dtype(jnp.float64)
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), tree)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Elastic:
    """An isotropic elastic solid.

    Attributes:
      shear_modulus: G [Pa].
      poisson_ratio: nu [-], in [0, 0.5].
    """

    shear_modulus: jax.Array
    poisson_ratio: jax.Array

    @property
    def youngs_modulus(self):
        """E = 2 G (1 + nu) [Pa]."""
        return 2.0 * self.shear_modulus * (1.0 + self.poisson_ratio)

    def validate(self, prefix: str = "") -> "Elastic":
        check_range(f"{prefix}shear_modulus", self.shear_modulus, 0.0, 1e13, unit="Pa", lo_open=True)
        check_range(f"{prefix}poisson_ratio", self.poisson_ratio, 0.0, 0.5)
        return self


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Interaction:
    """Contact parameters of one pair type (particle--particle or particle--wall).

    Attributes:
      restitution: coefficient of restitution e [-], in (0, 1] (1: no normal damping).
      static_friction: Coulomb friction coefficient mu_s [-].
      rolling_friction: rolling friction coefficient mu_r [-] (dimensionless, multiplies R*).
      surface_energy: JKR surface energy Gamma [J/m^2] (EDEM's definition; used when cohesion is
        ``"jkr"``).
      rolling_damping: EPSD viscous rolling damping ratio eta_r [-] (LIGGGHTS
        ``coefficientRollingViscousDamping``; used only by ``rolling="epsd"``).
    """

    restitution: jax.Array
    static_friction: jax.Array
    rolling_friction: jax.Array
    surface_energy: jax.Array = 0.0
    rolling_damping: jax.Array = 0.0

    def validate(self, prefix: str = "") -> "Interaction":
        check_range(f"{prefix}restitution", self.restitution, 0.0, 1.0, lo_open=True)
        check_range(f"{prefix}static_friction", self.static_friction, 0.0, 10.0)
        check_range(f"{prefix}rolling_friction", self.rolling_friction, 0.0, 10.0)
        check_range(f"{prefix}surface_energy", self.surface_energy, 0.0, 1e3, unit="J/m^2")
        check_range(f"{prefix}rolling_damping", self.rolling_damping, 0.0, 10.0)
        return self


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class WallMaterial:
    """Material of a wall or body, and its interaction with the particles."""

    elastic: Elastic
    interaction: Interaction

    def validate(self, prefix: str = "") -> "WallMaterial":
        self.elastic.validate(prefix)
        self.interaction.validate(prefix)
        return self


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DEMParams:
    """All differentiable parameters of a DEM scene.

    Attributes:
      particle: the particles' elastic solid.
      density: particle (solid) density rho [kg/m^3]; masses are derived from it and the radii
        at every step (m = rho 4/3 pi R^3, I = 2/5 m R^2), so gradients w.r.t. density flow.
      pp: particle--particle interaction.
      walls: wall material name -> :class:`WallMaterial` (keys are static).
      gravity: gravitational acceleration vector [m/s^2], shape [3] (any direction).
    """

    particle: Elastic
    density: jax.Array
    pp: Interaction
    walls: dict = field(default_factory=dict)
    gravity: jax.Array = (0.0, 0.0, -9.81)

    def astype(self, dtype) -> "DEMParams":
        """Cast every leaf to ``dtype`` (default: JAX's default float)."""
        return _cast(self, dtype)

    def validate(self) -> "DEMParams":
        """Raise ``ValueError`` naming the parameter if a concrete value is out of its domain."""
        self.particle.validate("particle.")
        check_range("density", self.density, 0.0, 1e5, unit="kg/m^3", lo_open=True)
        self.pp.validate("pp.")
        for name, wm in self.walls.items():
            wm.validate(f"walls[{name!r}].")
        check_range("gravity", self.gravity, -1e3, 1e3, unit="m/s^2")
        shape = np.shape(np.asarray(self.gravity))
        if shape != (3,):
            raise InputError(f"gravity must be a 3-vector in m/s^2, got shape {shape}")
        return self


def effective_moduli(a: Elastic, b: Elastic):
    """Effective Young's and shear moduli (E*, G*) [Pa] of two solids (Hertz, Mindlin)."""
    ea, eb = a.youngs_modulus, b.youngs_modulus
    na, nb = a.poisson_ratio, b.poisson_ratio
    e_star = 1.0 / ((1.0 - na**2) / ea + (1.0 - nb**2) / eb)
    g_star = 1.0 / (2.0 * (2.0 - na) * (1.0 + na) / ea + 2.0 * (2.0 - nb) * (1.0 + nb) / eb)
    return e_star, g_star


def restitution_beta(e):
    """beta = ln e / sqrt(ln^2 e + pi^2) (<= 0; 0 for e = 1). ``e`` in (0, 1]."""
    le = jnp.log(e)
    return le / jnp.sqrt(le * le + math.pi**2)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PairMaterial:
    """Material constants a pair law needs, derived from two solids and their interaction.

    Scalars (or arrays broadcasting against the pair arrays).

    Attributes:
      e_star: E* [Pa]. g_star: G* [Pa]. beta: damping factor from restitution [-].
      mu_s, mu_r: static and rolling friction [-]. gamma: surface energy [J/m^2].
      eta_r: EPSD rolling damping ratio [-].
    """

    e_star: jax.Array
    g_star: jax.Array
    beta: jax.Array
    mu_s: jax.Array
    mu_r: jax.Array
    gamma: jax.Array
    eta_r: jax.Array


def pair_material(a: Elastic, b: Elastic, inter: Interaction) -> PairMaterial:
    """The :class:`PairMaterial` of solids ``a`` and ``b`` interacting through ``inter``."""
    e_star, g_star = effective_moduli(a, b)
    return PairMaterial(
        e_star=e_star,
        g_star=g_star,
        beta=restitution_beta(inter.restitution),
        mu_s=inter.static_friction,
        mu_r=inter.rolling_friction,
        gamma=inter.surface_energy,
        eta_r=inter.rolling_damping,
    )


# --------------------------------------------------------------------------------------------
# Table 5 preset
# --------------------------------------------------------------------------------------------


def _t5(group: str, quantity: str) -> str:
    for row in read_table("table5_dem_parameters"):
        if row["group"] == group and row["quantity"] == quantity:
            return row["value_si"]
    raise KeyError(f"Table 5 has no row {group}/{quantity}")


def table5_params(density: float = 2900.0, gravity="earth", dtype=None) -> DEMParams:
    """The paper's EDEM parameters (Table 5, our SI reading; see ``data/README.md``).

    Particles: G = 1.35e7 Pa (printed "GPa", read as Pa), nu = 0.39, density one of
    2500/2900/3400 kg/m^3. Particle--particle: e = 0.84, mu_s = 0.75, mu_r = 0.6,
    Gamma = 0.1 J/m^2. Walls: ``"tool"`` (the scoop: G = 1e8 Pa, nu = 0.5; particle--scoop
    e = 0.5, mu_s = 0.5, mu_r = 0.5, Gamma = 0.1 J/m^2) and ``"floor"``: Table 5 gives no floor
    material, so the floor uses the scoop's values.

    Args:
      density: particle density [kg/m^3], one of Table 5's levels.
      gravity: ``"earth"`` (9.8), ``"moon"`` (1.633), a magnitude in m/s^2 (pointing -z), or a
        3-vector.
      dtype: leaf dtype (default: JAX's default float; ``float``: exact Python floats).
    """
    levels = tuple(float(v) for v in _t5("particle", "density").split(";"))
    if float(density) not in levels:
        raise InputError(
            f"density = {density:g} kg/m^3 is not a Table 5 level; choose one of "
            + ", ".join(f"{v:g}" for v in levels)
        )
    if isinstance(gravity, (str, int, float)):
        g = (0.0, 0.0, -resolve_gravity(gravity))
    else:
        g = tuple(float(v) for v in gravity)
    gamma = float(_t5("model", "surface_energy"))
    scoop = WallMaterial(
        elastic=Elastic(float(_t5("scoop", "shear_modulus")), float(_t5("scoop", "poisson_ratio"))),
        interaction=Interaction(
            restitution=float(_t5("particle_scoop", "restitution")),
            static_friction=float(_t5("particle_scoop", "static_friction")),
            rolling_friction=float(_t5("particle_scoop", "rolling_friction")),
            surface_energy=gamma,
        ),
    )
    params = DEMParams(
        particle=Elastic(
            float(_t5("particle", "shear_modulus")), float(_t5("particle", "poisson_ratio"))
        ),
        density=float(density),
        pp=Interaction(
            restitution=float(_t5("particle_particle", "restitution")),
            static_friction=float(_t5("particle_particle", "static_friction")),
            rolling_friction=float(_t5("particle_particle", "rolling_friction")),
            surface_energy=gamma,
        ),
        walls={"floor": scoop, "tool": scoop},
        gravity=g,
    )
    return params.astype(dtype)
