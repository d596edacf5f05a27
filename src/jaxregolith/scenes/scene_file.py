"""Scenes as files: one TOML file says everything a run of a DEM command needs.

``jaxregolith dem run SCENE.toml --out DIR`` runs it and writes the files of the command it
stands for; ``dem excavate|shear|penetrate|repose ... --write-scene FILE`` writes the scene its
options describe, running nothing. Both build a :class:`~.scene_run.SceneSpec` that
:func:`~.scene_run.run_scene` runs: one path, so a file and its options run the same thing.

TOML (``tomllib``; written with ``tomli-w``), SI units with the unit in the key's name, degrees
(radians inside). An unknown key (the nearest valid one suggested), a wrong type, a missing
required key or a value out of range (the library's own checks: ``make_scene``, the lab specs'
``validate``) is an :class:`~jaxregolith.errors.InputError` naming the file and the dotted key.
Top-level keys go above the first ``[table]`` (TOML puts a key below a header into that table).

Every kind: ``schema = 1`` (optional, the only schema so far), ``kind`` (required:
``excavation``, ``shear``, ``penetration``, ``repose``), ``scale = "cpu"`` (``cpu``, ``paper``,
``tiny``: :mod:`.scales`), ``materials`` (a materials file's path relative to the scene file,
or an inline ``[materials]`` table, in :mod:`jaxregolith.io.materials`'s schema; default
Table 5 at the scale). Gravity, where a kind has it: ``gravity = "earth"`` or ``"moon"``
(Table 1: 9.8, 1.633 m/s^2), or a number as ``gravity_m_s2`` (not both; default Earth).

``kind = "excavation"`` (``dem excavate``; :class:`~.scene_run.ExcavationCase`)::

    dt_fraction = 0.3            # time step / smallest particle's Rayleigh time, (0, 0.4];
                                 #   default the scale's (paper 0.2, cpu 0.3, tiny 0.25)
    [bed]
    bulk_density_kg_m3 = 1524.0  # required, [500, 3000] (Table 6: 1314, 1524, 1787)
    method = "paper"             # paper (particle density set, packing kept) | compaction
    seed = 0                     # the pour's random seed (integer)
    sized_for_entry_angle_deg = 35.0  # optional: a bed sized for a larger entry angle
    length_m = 0.3               # recorded, not chosen: the bed's size and particle size
    width_m = 0.1                #   follow from the scale and the entry angle; a value other
    height_m = 0.075             #   than the scene's is an error (omit them, or keep what
    mean_diameter_m = 0.003      #   --write-scene wrote)
    [tool]
    type = "paper_shovel"        # paper_shovel (exact plates) | paper_shovel_mesh (the same
                                 #   scoop as a triangle mesh: the mesh tool's check)
    width_m = 0.04               # recorded: Table 1's shovel (shovel.paper_dimensions) and its
    length_m = 0.145             #   0.05 m pushing plate; other values are an error, only the
    radius_m = 0.205             #   paper's shovel is supported
    push_height_m = 0.05
    [motion]
    entry_angle_deg = 25.0       # required, alpha in [1, 45] (Table 6's digging angles
                                 #   30/50/70 deg are the sweep 2 alpha: 15/25/35)
    angular_speed_deg_s = 10.0   # (0, 5730]; default the scale's (10; tiny 60)
    [culling]
    margin_d = 5.0               # mean diameters >= 0, or "off" (every particle simulated)
    [output]
    checkpoint_every_samples = 5 # integer >= 1 (1-degree samples)
    snapshots = true             # VTK snapshots at entry, middle and exit

``kind = "shear"`` (``dem shear``; :class:`~.shear.ShearSpec`), the keys mirror the options:
``bulk_density_kg_m3`` or ``state`` (``loose``/``medium``/``dense``, Table 2; one is required),
``normal_stresses_Pa = [100.0, 300.0, 700.0, 1500.0]``, ``box_width_d = 10.0`` (largest
diameters, [10, 100]), ``inertial_number = 0.001`` ((0, 0.01]), ``travel_fraction = 0.15``
((0, 0.3]), ``replicates = 1``, ``seed = 0``.

``kind = "penetration"`` (``dem penetrate``; :class:`~.penetration.PenetrationSpec`):
``bulk_density_kg_m3`` or ``state`` (one required), ``max_depth_m = 0.125``,
``cone_diameter_m = 0.02027``, ``cone_angle_deg = 30.0``, ``shaft_diameter_m = 0.01588``,
``speed_m_s = 0.03`` (ASABE S313.3), ``cell_width_cones = 6.0``, gravity, ``replicates = 1``,
``seed = 0``.

``kind = "repose"`` (``dem repose``; :class:`~.repose.ReposeSpec`):
``cylinder_diameter_d = 12.0`` (largest diameters, [6, 100]), ``fill_ratio = 1.5`` ([0.5, 4]),
``lift_speed_m_s = 0.01``, gravity, ``seed = 0``.

``kind = "tool"`` (a user's mesh moved through a bed; :class:`~.tool_scene.ToolSpec`):
``[bed]`` ``bulk_density_kg_m3`` (required), ``seed = 0``, ``sized_for_entry_angle_deg = 10``;
``[tool]`` ``file`` (required; relative to the scene file), ``scale = 1`` (metres per file unit),
``offset_m = [0, 0, 0]`` (x, y in the bed, z above its surface); ``[motion]``
``pivot_m = [0, 0, 0]`` (file frame), ``axis = [0, -1, 0]``, ``angular_speed_deg_s = 0``,
``velocity_m_s = [0, 0, 0]``, ``wait_s = 0``, ``duration_s`` (required); ``[output]``
``samples = 10``; gravity; ``scale = "tiny"``.

docs/scene-files.md has the same schema with examples; ``scenes/`` at the repository root
ships Table 6's and the lab tests' scenes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
import os
import tomllib
from pathlib import Path

import tomli_w

from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials, read_materials
from jaxregolith.params import GRAVITY_PRESETS, gravity_preset
from jaxregolith.scenes.scales import scale_materials
from jaxregolith.scenes.scene_run import EARTH, ExcavationCase, SceneSpec, state_bulk_density
from jaxregolith.scenes.scene_schema import (_COMMON, _FIELDS, _PARAMS, _SPECS, _TOOL_OF_TYPE,
                                             KEYS, SCHEMA, TOOLS, Key)
from jaxregolith.scenes.tool_scene import ToolSpec

__all__ = ["read_scene", "write_scene", "scene_from_dict", "scene_to_dict", "SCHEMA", "KEYS",
           "TOOLS"]

class _Reader:
    """Checks a parsed file against :data:`KEYS`; every error names ``source`` and the key."""

    def __init__(self, source: str, kind: str):
        self.source, self.kind = source, kind

    def error(self, key, value, what) -> InputError:
        return InputError(f"{self.source}: {key} = {value!r} is not allowed; give {what}",
                          parameter=key, value=value, valid_range=what)

    def walk(self, d: dict, schema: dict, prefix: str = "") -> dict:
        """The file's values by dotted key, converted (floats, ints, ...)."""
        for k in d:
            if k not in schema:
                raise self._unknown(prefix, k, schema)
        out = {}
        for k, key in schema.items():
            name = prefix + k
            if key.type == "table":
                v = d.get(k, {})
                if not isinstance(v, dict):
                    raise self.error(name, v, "a table of keys, [" + name + "]")
                out.update(self.walk(v, key.sub, name + "."))
            elif k in d:
                out[name] = self.value(name, d[k], key)
            elif key.required:
                raise InputError(f"{self.source}: missing key {name} ({key.what})")
        return out

    def _unknown(self, prefix, k, schema) -> InputError:
        msg = f"{self.source}: unknown key {prefix}{k}"
        near = difflib.get_close_matches(k, list(schema), n=1, cutoff=0.6)
        elsewhere = [n for n in _dotted(KEYS[self.kind]) if n.rsplit(".", 1)[-1] == k]
        if near:
            msg += f" (did you mean {prefix}{near[0]}?)"
        elif elsewhere and "." not in elsewhere[0]:
            msg += (f" ({k} is a top-level key: put it above the first [table], TOML puts a key "
                    "below a header into that table)")
        elif elsewhere:
            msg += f" (it belongs in [{elsewhere[0].rsplit('.', 1)[0]}]: {elsewhere[0]})"
        else:
            msg += f" (allowed{' in [' + prefix[:-1] + ']' if prefix else ''}: {', '.join(schema)})"
        return InputError(f"{msg}; kind = {self.kind}")

    def value(self, name, v, key: Key):
        t = key.type
        if t in ("number", "margin") and _is_number(v):
            return float(v)
        if t == "margin" and v == "off":
            return None
        if (t == "int" and isinstance(v, int) and not isinstance(v, bool)) or (
                t == "bool" and isinstance(v, bool)):
            return v
        if t == "str" and isinstance(v, str):
            if v in key.choices:
                return v
            near = difflib.get_close_matches(v, key.choices, n=1, cutoff=0.5)
            raise self.error(name, v, key.what + (f' (did you mean "{near[0]}"?)' if near else ""))
        if t == "numbers" and isinstance(v, list) and v and all(_is_number(x) for x in v):
            return tuple(float(x) for x in v)
        if t == "materials" and isinstance(v, (str, dict)):
            return v
        if t == "path" and isinstance(v, str) and v:
            return v
        raise self.error(name, v, key.what)

    @contextlib.contextmanager
    def keys_of(self):
        """Re-raise the library's range errors with this file's name and key."""
        try:
            yield
        except InputError as exc:
            key = _PARAMS[self.kind].get(getattr(exc, "parameter", None) or "")
            if key is None or exc.valid_range is None:
                raise InputError(f"{self.source}: {exc}") from None
            hint = f" ({exc.hint})" if exc.hint else ""
            raise InputError(f"{self.source}: {key} = {exc.value:g} is outside the valid range "
                             f"{exc.valid_range}{hint}", parameter=key, value=exc.value,
                             valid_range=exc.valid_range, hint=exc.hint) from None


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _dotted(schema: dict, prefix: str = ""):
    for k, key in schema.items():
        if key.type == "table":
            yield from _dotted(key.sub, prefix + k + ".")
        else:
            yield prefix + k


def _gravity(r: _Reader, v: dict) -> float:
    """A preset's name or a number with its unit: two keys, so that each has one type."""
    if "gravity" in v and "gravity_m_s2" in v:
        raise InputError(f"{r.source}: gravity and gravity_m_s2 both given; give one")
    if "gravity" in v:
        return gravity_preset(v["gravity"])
    return v.get("gravity_m_s2", EARTH)


def _materials(r: _Reader, v: dict, base: Path, scale: str) -> Materials:
    """The materials file's reader either way (one schema, one set of checks); a path is the
    scene file's, so that a scene and its materials can move together."""
    m = v.get("materials")
    if m is None:
        return scale_materials(scale)
    if isinstance(m, dict):
        return Materials.from_dict(m, source=f"{r.source} [materials]")
    path = Path(m) if Path(m).is_absolute() else base / m
    try:
        return read_materials(path)
    except InputError as exc:
        raise InputError(f"{r.source}: materials = {m!r}: {exc}") from None


def _excavation(r: _Reader, v: dict, base: Path) -> SceneSpec:
    """The case, resolved as the options' is (so the two compare equal), and the recorded
    values checked against the scene: a value the code cannot honour is an error, not ignored."""
    v = {**v, "gravity_m_s2": _gravity(r, v)}
    kw = {f: v[k] for k, f in _FIELDS["excavation"].items() if k in v}
    kw["tool"] = _TOOL_OF_TYPE[v.get("tool.type", "paper_shovel")]
    case = ExcavationCase(**kw, materials=_materials(r, v, base, v.get("scale", "cpu")))
    with r.keys_of():
        case = case.resolved()
        recorded = case.recorded()
    for key, actual in ((f"{t}.{k}", x) for t, sub in recorded.items() for k, x in sub.items()):
        if key in v and not math.isclose(v[key], actual, rel_tol=1e-6, abs_tol=1e-9):
            why = ("only the paper's shovel is supported (Table 1; the 0.05 m pushing plate is "
                   "the scenes')" if key.startswith("tool.") else "the bed's size and particles "
                   "follow from the scale and the entry angle")
            whose = "its" if key.startswith("tool.") else "this scene's"
            raise InputError(f"{r.source}: {key} = {v[key]:g} m cannot be chosen: {why}, and "
                             f"{whose} {key} is {actual!r} m; remove the key or give that value")
    with r.keys_of():
        return SceneSpec(case, replicates=v.get("replicates", 1))


def _lab(r: _Reader, v: dict, base: Path) -> SceneSpec:
    """The lab spec from the keys given (the others: the spec's defaults, as the options')."""
    v = dict(v)
    if "state" in v:
        if "bulk_density_kg_m3" in v:
            raise InputError(f"{r.source}: bulk_density_kg_m3 and state both given; give one")
        v["bulk_density_kg_m3"] = state_bulk_density(v.pop("state"))
    elif "bulk_density_kg_m3" in _FIELDS[r.kind] and "bulk_density_kg_m3" not in v:
        raise InputError(f"{r.source}: missing key bulk_density_kg_m3 (a number in kg/m^3; or "
                         'state = "loose", "medium" or "dense", Table 2)')
    if "gravity" in KEYS[r.kind]:
        v["gravity_m_s2"] = _gravity(r, v)
    kw = {f: v[k] for k, f in _FIELDS[r.kind].items() if k in v}
    spec = _SPECS[r.kind](**kw, materials=_materials(r, v, base, v.get("scale", "cpu")))
    with r.keys_of():
        return SceneSpec(spec.validate(), replicates=v.get("replicates", 1))


def _tool(r: _Reader, v: dict, base: Path) -> SceneSpec:
    """A user's tool: the mesh's path is the scene file's (a scene and its mesh move together)."""
    v = {**v, "gravity_m_s2": _gravity(r, v)}
    m = v["tool.file"]
    v["tool.file"] = str(Path(m) if Path(m).is_absolute() else base / m)
    if "output.samples" in v and v["output.samples"] < 1:
        raise r.error("output.samples", v["output.samples"], KEYS["tool"]["output"].sub["samples"].what)
    kw = {f: v[k] for k, f in _FIELDS["tool"].items() if k in v}
    spec = ToolSpec(**kw, materials=_materials(r, v, base, v.get("scale", "tiny")))
    with r.keys_of():  # the mesh's own errors name its file
        return SceneSpec(spec.validate())


def scene_from_dict(d: dict, source: str = "scene", base=".") -> SceneSpec:
    """The :class:`~.scene_run.SceneSpec` of a parsed scene file (``source`` names it in
    errors; ``base``: the folder a materials path is relative to). Every input is checked."""
    if not isinstance(d, dict):
        raise InputError(f"{source}: the top level must be a table of keys")
    if "kind" not in d:
        raise InputError(f"{source}: missing key kind ({_COMMON['kind'].what})")
    kind = _Reader(source, "excavation").value("kind", d["kind"], _COMMON["kind"])
    r = _Reader(source, kind)
    v = r.walk(d, KEYS[kind])
    if v.get("schema", SCHEMA) != SCHEMA:
        raise r.error("schema", v["schema"], _COMMON["schema"].what)
    return {"excavation": _excavation, "tool": _tool}.get(kind, _lab)(r, v, Path(base))


def read_scene(path) -> SceneSpec:
    """Read and check a scene file (TOML)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"scene file {path} is a directory, not a file")
    if not path.is_file():
        raise InputError(f"scene file {path} does not exist")
    try:
        d = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"scene file {path} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"scene file {path} is not valid TOML: {exc}") from None
    return scene_from_dict(d, source=str(path), base=path.parent)


def _gravity_dict(g: float) -> dict:
    for name in GRAVITY_PRESETS:
        if g == gravity_preset(name):
            return {"gravity": name}
    return {"gravity_m_s2": g}


def scene_to_dict(scene: SceneSpec) -> dict:
    """The file's layout of ``scene`` (every value written out, materials inline). A spec
    field the schema has no key for must hold its default (else an InputError: the file
    could not say it)."""
    c, kind = scene.case, scene.kind
    head = {"schema": SCHEMA, "kind": kind, "scale": c.scale}
    if kind == "excavation":
        c = c.resolved()
        rec = c.recorded()
        bed = {"bulk_density_kg_m3": c.bulk_density_kg_m3, "method": c.method, "seed": c.seed}
        if c.bed_entry_angle_deg is not None:
            bed["sized_for_entry_angle_deg"] = float(c.bed_entry_angle_deg)
        reps = {"replicates": scene.replicates} if scene.replicates != 1 else {}
        return {**head, **_gravity_dict(c.gravity_m_s2), "dt_fraction": c.dt_fraction, **reps,
                "bed": {**bed, **rec["bed"]}, "tool": {"type": {t: k for k, t in _TOOL_OF_TYPE.items()}[c.tool], **rec["tool"]},
                "motion": {"entry_angle_deg": c.entry_angle_deg,
                           "angular_speed_deg_s": c.angular_speed_deg_s},
                "culling": {"margin_d": "off" if c.cull_margin_d is None else c.cull_margin_d},
                "output": {"checkpoint_every_samples": c.checkpoint_every_samples,
                           "snapshots": c.snapshots},
                "materials": c.materials.to_dict()}
    if kind == "tool":
        return {**head, **_gravity_dict(c.gravity_m_s2),
                "bed": {"bulk_density_kg_m3": c.bulk_density_kg_m3, "seed": c.seed,
                        "sized_for_entry_angle_deg": c.bed_entry_angle_deg},
                "tool": {"file": str(c.mesh_file), "scale": c.mesh_scale,
                         "offset_m": list(c.offset_m)},
                "motion": {"pivot_m": list(c.pivot_m), "axis": list(c.axis),
                           "angular_speed_deg_s": c.angular_speed_deg_s,
                           "velocity_m_s": list(c.velocity_m_s), "wait_s": c.wait_s,
                           "duration_s": c.duration_s},
                "output": {"samples": c.samples}, "materials": c.mats.to_dict()}
    fields = _FIELDS[kind]
    named = set(fields.values()) | {"materials"}  # the lab specs' fields a file can say
    for f in dataclasses.fields(c):
        if f.name not in named and getattr(c, f.name) != f.default:
            raise InputError(f"{type(c).__name__}.{f.name} = {getattr(c, f.name)!r}: a scene "
                             "file has no key for it (only its default can be written)")
    body = {k: getattr(c, f) for k, f in fields.items() if k not in head}
    if "normal_stresses_Pa" in body:
        body["normal_stresses_Pa"] = [float(s) for s in body["normal_stresses_Pa"]]
    if "gravity_m_s2" in body:
        body.update(_gravity_dict(body.pop("gravity_m_s2")))
    if kind in ("shear", "penetration"):
        body["replicates"] = scene.replicates
    return {**head, **body, "materials": c.mats.to_dict()}


def write_scene(path, scene: SceneSpec, command: str | None = None) -> Path:
    """Write ``scene`` as a scene file (atomically); ``command`` is named in its header."""
    path = Path(path)
    d = scene_to_dict(scene)
    lines = [f"# jaxregolith scene file (schema {SCHEMA}), kind {scene.kind}"
             + (f", written by: {command}" if command else ""),
             "# Run it with: jaxregolith dem run THIS_FILE --out DIR. Keys, units and defaults: "
             "docs/scene-files.md.",
             "# [materials] is the full materials set (jaxregolith.io.materials; delete the "
             "table for Table 5 at the scale)."]
    if scene.kind == "excavation":
        lines.append("# [bed] length_m ... mean_diameter_m and [tool] are recorded, not chosen: "
                     "they follow from the scale and the entry angle, and the paper's shovel.")
    text = "\n".join(lines) + "\n\n" + tomli_w.dumps(d)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
