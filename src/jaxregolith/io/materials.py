"""DEM materials as data: a file every DEM command reads (``--materials FILE``), and its schema.

A materials file holds every parameter of :class:`jaxregolith.dem.DEMParams` except gravity
(which belongs to the scene), in SI units with the unit in each key's name. TOML (read with the
standard library's ``tomllib``, written with ``tomli-w``) or JSON (by the suffix ``.json``)::

    schema = 1
    name = "table5, cpu scale"          # optional: where the values come from

    [particle]                          # the particles' solid
    shear_modulus_Pa = 3375000.0
    poisson_ratio = 0.39
    density_kg_m3 = 2900.0              # particle (solid) density; see below

    [particle_particle]                 # the particle--particle contact
    restitution = 0.84                  # (0, 1]
    static_friction = 0.75              # Coulomb mu_s
    rolling_friction = 0.6              # mu_r (multiplies R*)
    surface_energy_J_m2 = 0.2           # JKR Gamma
    rolling_damping = 0.3               # EPSD viscous ratio (EPSD rolling only)

    [walls.tool]                        # one table per wall material the scenes name
    shear_modulus_Pa = 1e8              # the wall's solid ...
    poisson_ratio = 0.5
    restitution = 0.5                   # ... and its contact with the particles
    static_friction = 0.5
    rolling_friction = 0.5
    surface_energy_J_m2 = 0.2
    rolling_damping = 0.3

    [walls.floor]
    ...

Every key is required, none other is allowed. The valid ranges are
:meth:`jaxregolith.dem.DEMParams.validate`'s (one place); a value outside them, a missing or
unknown key, a value of the wrong type or a non-finite number is an
:class:`~jaxregolith.errors.InputError` naming the file, the key, the value and what is allowed.

``particle.density_kg_m3`` is the density the particles are given; a scene that reaches its
bulk density by the particle density at constant packing (the excavation scene's
``method="paper"``) pours the bed at it and then sets the particle density to the bulk density
over the pour's solid fraction.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import tomli_w

from jaxregolith.dem.materials import DEMParams, Elastic, Interaction, WallMaterial
from jaxregolith.errors import InputError

__all__ = ["Solid", "Contact", "Wall", "Materials", "read_materials", "write_materials",
           "SCHEMA"]

SCHEMA = 1

# file key -> DEMParams field name (the unit is in the file's key only)
_SOLID = {"shear_modulus_Pa": "shear_modulus", "poisson_ratio": "poisson_ratio"}
_CONTACT = {"restitution": "restitution", "static_friction": "static_friction",
            "rolling_friction": "rolling_friction", "surface_energy_J_m2": "surface_energy",
            "rolling_damping": "rolling_damping"}


@dataclass(frozen=True)
class Solid:
    """An elastic solid: shear modulus [Pa], Poisson ratio [-]."""

    shear_modulus_Pa: float
    poisson_ratio: float


@dataclass(frozen=True)
class Contact:
    """One pair type's contact parameters (see :class:`jaxregolith.dem.Interaction`)."""

    restitution: float
    static_friction: float
    rolling_friction: float
    surface_energy_J_m2: float
    rolling_damping: float


@dataclass(frozen=True)
class Wall:
    """A wall material: its solid and its contact with the particles."""

    solid: Solid
    contact: Contact


@dataclass(frozen=True)
class Materials:
    """Every material parameter of a DEM scene, as plain floats (hashable: a scene can hold it).

    ``walls`` is a tuple of ``(name, Wall)`` in the order the file gives them.
    """

    particle: Solid
    density_kg_m3: float
    particle_particle: Contact
    walls: tuple
    name: str = ""

    def cohesion_law(self, law: str = "jkr") -> str:
        """``law`` where any contact has a surface energy, else ``"none"``: a scene switches
        JKR off at trace time when the materials have no cohesion."""
        gammas = [self.particle_particle.surface_energy_J_m2] + [
            w.contact.surface_energy_J_m2 for _, w in self.walls]
        return law if max(gammas) > 0 else "none"

    def wall(self, name: str) -> Wall:
        for n, w in self.walls:
            if n == name:
                return w
        raise InputError(f"no wall material {name!r} (have: {', '.join(n for n, _ in self.walls)})")

    def with_contact(self, *, surface_energy_J_m2=None, static_friction=None,
                     rolling_friction=None) -> "Materials":
        """The common micro-parameters changed: static and rolling friction of the
        particle--particle contact, and the surface energy of every contact (particle--particle
        and particle--wall: the scenes give the tool the particles' surface energy)."""
        pp = self.particle_particle
        if static_friction is not None:
            pp = replace(pp, static_friction=float(static_friction))
        if rolling_friction is not None:
            pp = replace(pp, rolling_friction=float(rolling_friction))
        walls = self.walls
        if surface_energy_J_m2 is not None:
            g = float(surface_energy_J_m2)
            pp = replace(pp, surface_energy_J_m2=g)
            walls = tuple((n, replace(w, contact=replace(w.contact, surface_energy_J_m2=g)))
                          for n, w in walls)
        out = replace(self, particle_particle=pp, walls=walls)
        _check(out, None)
        return out

    def with_particle_contact(self, values: dict) -> "Materials":
        """The particle--particle contact with some values replaced, named as the engine's
        :class:`~jaxregolith.dem.Interaction` names them (``surface_energy``,
        ``static_friction``, ...); the walls' contacts unchanged. Checked as a file is."""
        key = {v: k for k, v in _CONTACT.items()}
        bad = [n for n in values if n not in key]
        if bad:
            raise InputError(f"particle-particle parameter(s) {', '.join(map(repr, bad))} "
                             f"unknown: choose from {', '.join(key)}", parameter="names")
        pp = replace(self.particle_particle, **{key[n]: float(v) for n, v in values.items()})
        out = replace(self, particle_particle=pp)
        _check(out, None)
        return out

    def particle_contact(self, name: str) -> float:
        """A particle--particle value by its engine name (``surface_energy``, ...)."""
        key = {v: k for k, v in _CONTACT.items()}
        if name not in key:
            raise InputError(f"particle-particle parameter {name!r} unknown: choose from "
                             f"{', '.join(key)}", parameter="names")
        return float(getattr(self.particle_particle, key[name]))

    def to_params(self, *, density=None, gravity=(0.0, 0.0, -9.81), dtype=None) -> DEMParams:
        """The engine's :class:`~jaxregolith.dem.DEMParams` (``density``: the particle density
        [kg/m^3] to use instead of the file's; ``gravity``: a 3-vector [m/s^2])."""
        p = DEMParams(
            particle=_elastic(self.particle),
            density=float(self.density_kg_m3 if density is None else density),
            pp=_interaction(self.particle_particle),
            walls={n: WallMaterial(_elastic(w.solid), _interaction(w.contact))
                   for n, w in self.walls},
            gravity=tuple(float(g) for g in gravity),
        )
        return p.astype(dtype)

    @staticmethod
    def from_params(p: DEMParams, name: str = "") -> "Materials":
        """The materials of a (concrete) :class:`~jaxregolith.dem.DEMParams`."""
        def solid(e):
            return Solid(float(e.shear_modulus), float(e.poisson_ratio))

        def contact(i):
            return Contact(float(i.restitution), float(i.static_friction),
                           float(i.rolling_friction), float(i.surface_energy),
                           float(i.rolling_damping))

        return Materials(solid(p.particle), float(p.density), contact(p.pp),
                         tuple((n, Wall(solid(w.elastic), contact(w.interaction)))
                               for n, w in p.walls.items()), name)

    def to_dict(self) -> dict:
        """The file's layout (what :func:`write_materials` writes, and summaries record)."""
        out = {"schema": SCHEMA}
        if self.name:
            out["name"] = self.name
        out["particle"] = {**asdict(self.particle), "density_kg_m3": self.density_kg_m3}
        out["particle_particle"] = asdict(self.particle_particle)
        out["walls"] = {n: {**asdict(w.solid), **asdict(w.contact)} for n, w in self.walls}
        return out

    @staticmethod
    def from_dict(d: dict, source: str = "materials") -> "Materials":
        """Read and check the file's layout (``source`` names the file in errors)."""
        where = _Where(source)
        where.keys("", d, required={"schema", "particle", "particle_particle", "walls"},
                   optional={"name"})
        if d["schema"] != SCHEMA or isinstance(d["schema"], bool):
            raise where.error("schema", d["schema"], f"the schema this jaxregolith reads, {SCHEMA}")
        name = d.get("name", "")
        if not isinstance(name, str):
            raise where.error("name", name, "a string")
        part = where.table("particle", d["particle"])
        where.keys("particle.", part, required=set(_SOLID) | {"density_kg_m3"})
        solid = Solid(*(where.number(f"particle.{k}", part[k]) for k in _SOLID))
        density = where.number("particle.density_kg_m3", part["density_kg_m3"])
        pp = where.table("particle_particle", d["particle_particle"])
        where.keys("particle_particle.", pp, required=set(_CONTACT))
        contact = Contact(*(where.number(f"particle_particle.{k}", pp[k]) for k in _CONTACT))
        walls_d = where.table("walls", d["walls"])
        if not walls_d:
            raise where.error("walls", walls_d, "at least one wall material table, e.g. [walls.tool]")
        walls = []
        for n, w in walls_d.items():
            w = where.table(f"walls.{n}", w)
            where.keys(f"walls.{n}.", w, required=set(_SOLID) | set(_CONTACT))
            walls.append((n, Wall(Solid(*(where.number(f"walls.{n}.{k}", w[k]) for k in _SOLID)),
                                  Contact(*(where.number(f"walls.{n}.{k}", w[k])
                                            for k in _CONTACT)))))
        m = Materials(solid, density, contact, tuple(walls), name)
        _check(m, source)
        return m


def _check(m: Materials, source) -> None:
    """The engine's ranges (:meth:`DEMParams.validate`, one place), reported with the file's
    keys and, when known, the file's name."""
    try:
        m.to_params().validate()
    except InputError as exc:
        if getattr(exc, "parameter", None) is None:
            raise
        key = _file_key(exc.parameter)
        where = f"{source}: " if source else ""
        raise InputError(f"{where}{key} = {exc.value:g} is outside the valid range "
                         f"{exc.valid_range}", parameter=key, value=exc.value,
                         valid_range=exc.valid_range) from None


def _file_key(parameter: str) -> str:
    """The engine's parameter name (``pp.static_friction``, ``walls['tool'].shear_modulus``)
    as the materials file's key."""
    inv = {**{v: k for k, v in _SOLID.items()}, **{v: k for k, v in _CONTACT.items()}}
    if parameter == "density":
        return "particle.density_kg_m3"
    m = re.fullmatch(r"walls\['([^']*)'\]\.(\w+)", parameter)
    if m:
        return f"walls.{m.group(1)}.{inv.get(m.group(2), m.group(2))}"
    head, _, field = parameter.partition(".")
    table = {"pp": "particle_particle"}.get(head, head)
    return f"{table}.{inv.get(field, field)}"


class _Where:
    """Error messages that name the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def error(self, key, value, allowed) -> InputError:
        return InputError(f"{self.source}: {key} = {value!r} is not allowed; give {allowed}",
                          parameter=key, value=value, valid_range=allowed)

    def keys(self, prefix, d, required, optional=frozenset()):
        missing = sorted(required - set(d))
        if missing:
            raise InputError(f"{self.source}: missing key {prefix}{missing[0]} (required: "
                             f"{', '.join(prefix + k for k in sorted(required))})")
        unknown = sorted(set(d) - required - set(optional))
        if unknown:
            raise InputError(f"{self.source}: unknown key {prefix}{unknown[0]} (allowed: "
                             f"{', '.join(prefix + k for k in sorted(required | set(optional)))})")

    def table(self, key, value) -> dict:
        if not isinstance(value, dict):
            raise self.error(key, value, "a table of keys")
        return value

    def number(self, key, value) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, value, "a number")
        if not math.isfinite(value):
            raise self.error(key, value, "a finite number")
        return float(value)


def _elastic(s: Solid) -> Elastic:
    return Elastic(s.shear_modulus_Pa, s.poisson_ratio)


def _interaction(c: Contact) -> Interaction:
    return Interaction(c.restitution, c.static_friction, c.rolling_friction,
                       c.surface_energy_J_m2, c.rolling_damping)


def read_materials(path) -> Materials:
    """Read a materials file (TOML, or JSON by the suffix ``.json``)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"materials file {path} is a directory, not a file")
    if not path.is_file():
        raise InputError(f"materials file {path} does not exist")
    try:
        raw = path.read_bytes()
        if path.suffix.lower() == ".json":
            d = json.loads(raw.decode("utf-8"))
        else:
            d = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"materials file {path} is not UTF-8 text") from None
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise InputError(f"materials file {path} is not valid {kind}: {exc}") from None
    if not isinstance(d, dict):
        raise InputError(f"materials file {path}: the top level must be a table of keys")
    return Materials.from_dict(d, source=str(path))


def write_materials(path, materials: Materials) -> Path:
    """Write ``materials`` (TOML, or JSON by the suffix ``.json``), atomically."""
    path = Path(path)
    d = materials.to_dict()
    if path.suffix.lower() == ".json":
        text = json.dumps(d, indent=2) + "\n"
    else:
        text = ("# jaxregolith DEM materials (schema 1): SI units, the unit in each key's name; "
                "see jaxregolith.io.materials\n" + tomli_w.dumps(d))
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
