"""Parameter pytrees of the analytic engine, and presets loaded from the shipped data tables.

Every field is a JAX array (or a Python float) leaf, so a parameter set can be differentiated,
vmapped over and passed through ``jit``. Static choices (which model, which failure-angle rule,
which rake law) are *not* here: they are hashable configuration passed separately.

Units: SI. Angles are in **radians** inside the library (the CLI and CSV files use degrees).

Presets come from ``data/tables`` (the paper's Tables 1-3), never retyped in code:

* :func:`soil_preset` -- JLU-6 ``loose``/``medium``/``dense``: density from Table 2, cohesion and
  internal friction angle from Table 3, soil-tool friction angle from Table 1.
* :func:`shovel_preset` -- the paper's swing-arm shovel (Table 1: w, l, L).
* :func:`gravity_preset` -- ``earth`` (9.8 m/s^2) and ``moon`` (1.633 m/s^2) from Table 1.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache

import jax
import jax.numpy as jnp

from jaxregolith._data import data_path
from jaxregolith._validate import check_range, check_range_deg
from jaxregolith.errors import InputError

__all__ = [
    "Soil",
    "Tool",
    "Operation",
    "read_table",
    "soil_preset",
    "shovel_preset",
    "gravity_preset",
    "resolve_gravity",
    "default_angular_speed",
    "SOIL_PRESETS",
    "GRAVITY_PRESETS",
]

SOIL_PRESETS = ("loose", "medium", "dense")
GRAVITY_PRESETS = ("earth", "moon")


def _astype(obj, dtype):
    """Cast every leaf to ``dtype`` (default: JAX's default float, float64 when x64 is enabled).
    ``dtype=float``: Python floats, the values exactly as written whatever JAX's default float
    is (what scene geometry and cache keys are built from: a float32 round trip would make them
    depend on ``jax_enable_x64``)."""
    if dtype is float:
        return replace(obj, **{f.name: float(getattr(obj, f.name)) for f in fields(obj)})
    if dtype is None:
        dtype = jax.dtypes.canonicalize_dtype(jnp.float64)
    return replace(obj, **{f.name: jnp.asarray(getattr(obj, f.name), dtype) for f in fields(obj)})


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Soil:
    """Soil parameters of the wedge models.

    Attributes:
      cohesion: soil cohesion c [Pa].
      friction_angle: internal friction angle phi [rad].
      density: bulk density gamma [kg/m^3] (the paper's "specific mass"; gravity enters as g*gamma).
      external_friction_angle: soil-tool friction angle delta [rad].
      adhesion: soil-tool adhesion C_a [Pa] (not given in the paper; 0 unless fitted).
      surcharge: surcharge q on the surface as mass per area [kg/m^2] (0 by default).
    """

    cohesion: jax.Array
    friction_angle: jax.Array
    density: jax.Array
    external_friction_angle: jax.Array
    adhesion: jax.Array = 0.0
    surcharge: jax.Array = 0.0

    def astype(self, dtype) -> "Soil":
        return _astype(self, dtype)

    def validate(self) -> "Soil":
        """Raise ``ValueError`` naming the parameter if a concrete value is out of its domain."""
        check_range("cohesion", self.cohesion, 0.0, 1e6, unit="Pa")
        check_range_deg("friction_angle", self.friction_angle, 0.0, 60.0)
        check_range("density", self.density, 0.0, 2e4, unit="kg/m^3", lo_open=True)
        check_range_deg("external_friction_angle", self.external_friction_angle, 0.0, 60.0)
        check_range("adhesion", self.adhesion, 0.0, 1e6, unit="Pa")
        check_range("surcharge", self.surcharge, 0.0, 1e5, unit="kg/m^2")
        return self


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Tool:
    """The swing-arm sampling shovel's geometry (Table 1).

    Attributes:
      width: tool width w [m].
      length: tool (plate) length l [m].
      radius: digging radius L, pivot to tip [m].
    """

    width: jax.Array
    length: jax.Array
    radius: jax.Array

    def astype(self, dtype) -> "Tool":
        return _astype(self, dtype)

    def validate(self) -> "Tool":
        check_range("width", self.width, 0.0, 10.0, unit="m", lo_open=True)
        check_range("length", self.length, 0.0, 10.0, unit="m", lo_open=True)
        check_range("radius", self.radius, 0.0, 10.0, unit="m", lo_open=True)
        return self


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Operation:
    """How the shovel is driven.

    Attributes:
      entry_angle: entry (penetration) angle alpha [rad]; the sweep is theta in [-alpha, alpha].
      angular_speed: shovel angular speed omega [rad/s]; tip speed v = omega * L.
      gravity: gravitational acceleration g [m/s^2].
    """

    entry_angle: jax.Array
    angular_speed: jax.Array
    gravity: jax.Array

    def astype(self, dtype) -> "Operation":
        return _astype(self, dtype)

    def validate(self) -> "Operation":
        check_range_deg("entry_angle", self.entry_angle, 0.0, 90.0, lo_open=True, hi_open=True)
        check_range("angular_speed", self.angular_speed, 0.0, 100.0, unit="rad/s")
        check_range("gravity", self.gravity, 0.0, 100.0, unit="m/s^2")
        return self


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------


@lru_cache(maxsize=None)
def read_table(name: str) -> tuple[dict[str, str], ...]:
    """Rows of ``data/tables/<name>.csv`` as dicts of strings (lines starting with ``#`` skipped)."""
    path = data_path("tables", f"{name}.csv")
    with path.open(newline="") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    return tuple(csv.DictReader(lines))


def _table1(quantity: str) -> float:
    for row in read_table("table1_model_parameters"):
        if row["quantity"] == quantity:
            if row["value_min"] != row["value_max"]:
                raise KeyError(f"Table 1 gives a range for {quantity}, not one value")
            return float(row["value_min"])
    raise KeyError(f"Table 1 has no row {quantity!r}")


def _row(table: str, state: str) -> dict[str, str]:
    for row in read_table(table):
        if row["state"] == state:
            return row
    raise KeyError(state)


def soil_preset(name: str, dtype=None) -> Soil:
    """JLU-6 soil state ``loose``, ``medium`` or ``dense`` (Tables 1-3 of the paper).

    Density: Table 2 (1290/1350/1430 kg/m^3). Cohesion and internal friction angle: Table 3
    (0.25/0.50/1.15 kPa; 26.2/27.4/25.9 deg). Soil-tool friction angle: Table 1 (32 deg).
    Adhesion and surcharge: 0 (not given).
    """
    if name not in SOIL_PRESETS:
        raise InputError(f"unknown soil preset {name!r}; choose one of {', '.join(SOIL_PRESETS)}")
    dens = _row("table2_bulk_density", name)
    shear = _row("table3_direct_shear", name)
    soil = Soil(
        cohesion=float(shear["cohesion_kPa"]) * 1e3,
        friction_angle=math.radians(float(shear["internal_friction_angle_deg"])),
        density=float(dens["bulk_density_kg_m3"]),
        external_friction_angle=math.radians(_table1("external_friction_angle")),
        adhesion=0.0,
        surcharge=0.0,
    )
    return soil.astype(dtype)


def shovel_preset(dtype=None) -> Tool:
    """The paper's sampling shovel (Table 1): w = 0.04 m, l = 0.145 m, L = 0.205 m."""
    tool = Tool(
        width=_table1("tool_width"),
        length=_table1("tool_length"),
        radius=_table1("digging_radius"),
    )
    return tool.astype(dtype)


def gravity_preset(name: str) -> float:
    """Gravitational acceleration [m/s^2] of ``earth`` (9.8) or ``moon`` (1.633), from Table 1."""
    if name == "earth":
        return _table1("earth_gravity")
    if name == "moon":
        return _table1("lunar_gravity")
    raise InputError(f"unknown gravity preset {name!r}; choose earth, moon or a value in m/s^2")


def resolve_gravity(spec: str | float) -> float:
    """``'earth'``, ``'moon'`` or a number (m/s^2, as float or string) -> m/s^2."""
    if isinstance(spec, (int, float)):
        value = float(spec)
    else:
        key = spec.strip().lower()
        if key in GRAVITY_PRESETS:
            return gravity_preset(key)
        try:
            value = float(key)
        except ValueError:
            raise InputError(
                f"gravity {spec!r} is neither a preset (earth, moon) nor a number in m/s^2"
            ) from None
    check_range("gravity", value, 0.0, 100.0, unit="m/s^2")
    return value


def default_angular_speed() -> float:
    """The tests' shovel speed, 10 deg/s (Section 3.1; Table 5's digging speed), in rad/s."""
    return math.radians(10.0)
