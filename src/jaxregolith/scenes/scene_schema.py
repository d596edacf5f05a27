"""The scene files' schema: every kind's keys with their types and what a value must be, and
how the keys map to the specs' fields (:mod:`.scene_file` reads and writes files with it;
docs/scene-files.md is the same schema for readers)."""

from __future__ import annotations

from dataclasses import dataclass

from jaxregolith.params import GRAVITY_PRESETS
from jaxregolith.scenes.bed import BED_METHODS
from jaxregolith.scenes.penetration import PenetrationSpec
from jaxregolith.scenes.repose import ReposeSpec
from jaxregolith.scenes.scales import SCALES
from jaxregolith.scenes.scene_run import KINDS, STATES, ExcavationCase
from jaxregolith.scenes.shear import ShearSpec
from jaxregolith.scenes.tool_scene import ToolSpec

__all__ = ["SCHEMA", "TOOLS", "KEYS", "Key"]

SCHEMA = 1
#: Tools a scene can name (``tool.type``).
TOOLS = ("paper_shovel", "paper_shovel_mesh")
#: ``tool.type`` -> :attr:`ExcavationCase.tool`
_TOOL_OF_TYPE = {"paper_shovel": "analytic", "paper_shovel_mesh": "mesh"}


@dataclass(frozen=True)
class Key:
    """One key of the schema: its type (``number``, ``int``, ``bool``, ``str``, ``numbers``,
    ``margin``: a number or "off", ``materials``: a path or a table, ``table``: ``sub`` holds
    its keys), what a value must be (said in errors), and whether it is required."""

    type: str
    what: str
    required: bool = False
    choices: tuple = ()
    sub: dict | None = None


def _choice(*choices, what=None):
    return Key("str", what or "one of " + ", ".join(f'"{c}"' for c in choices), choices=choices)


_COMMON = {
    "schema": Key("int", f"the schema this jaxregolith reads, {SCHEMA}"),
    "kind": Key("str", "one of " + ", ".join(f'"{k}"' for k in KINDS), True, KINDS),
    "scale": _choice(*SCALES),
    "materials": Key("materials", "a materials file's path (relative to the scene file) or a "
                                  "[materials] table"),
}
_GRAVITY = {
    "gravity": _choice(*GRAVITY_PRESETS, what='"earth" or "moon" (a number goes in gravity_m_s2)'),
    "gravity_m_s2": Key("number", "a number in m/s^2"),
}
_DENSITY = {"bulk_density_kg_m3": Key("number", "a number in kg/m^3"),
            "state": _choice(*STATES, what='"loose", "medium" or "dense" (Table 2)')}
_SEED = {"seed": Key("int", "an integer (the pour's random seed)")}
_REPS = {"replicates": Key("int", "an integer >= 1 (pours from seed, seed + 1, ...)")}


def _num(what):
    return Key("number", f"a number {what}")


def _table(**sub):
    return Key("table", "a table of keys", sub=sub)


#: Every kind's keys (dotted names for tables' keys: ``bed.bulk_density_kg_m3``).
KEYS = {
    "excavation": {
        **_COMMON, **_GRAVITY, "dt_fraction": _num("(of the Rayleigh time)"), **_REPS,
        "bed": _table(bulk_density_kg_m3=Key("number", "a number in kg/m^3", True),
                      method=_choice(*BED_METHODS), **_SEED,
                      sized_for_entry_angle_deg=_num("in deg"), length_m=_num("in m"),
                      width_m=_num("in m"), height_m=_num("in m"),
                      mean_diameter_m=_num("in m")),
        "tool": _table(type=_choice(*TOOLS), width_m=_num("in m"), length_m=_num("in m"),
                       radius_m=_num("in m"), push_height_m=_num("in m")),
        "motion": _table(entry_angle_deg=Key("number", "a number in deg", True),
                         angular_speed_deg_s=_num("in deg/s")),
        "culling": _table(margin_d=Key("margin", 'a number of mean diameters >= 0, or "off"')),
        "output": _table(checkpoint_every_samples=Key("int", "an integer >= 1 (samples)"),
                         snapshots=Key("bool", "true or false")),
    },
    "shear": {**_COMMON, **_DENSITY, "normal_stresses_Pa": Key("numbers", "a list of numbers in Pa"),
              "box_width_d": _num("of largest particle diameters"),
              "inertial_number": _num(""), "travel_fraction": _num("(of the box width)"),
              **_REPS, **_SEED},
    "penetration": {**_COMMON, **_DENSITY, **_GRAVITY, "max_depth_m": _num("in m"),
                    "cone_diameter_m": _num("in m"), "cone_angle_deg": _num("in deg"),
                    "shaft_diameter_m": _num("in m"), "speed_m_s": _num("in m/s"),
                    "cell_width_cones": _num("of cone base diameters"), **_REPS, **_SEED},
    "repose": {**_COMMON, **_GRAVITY, "cylinder_diameter_d": _num("of largest particle diameters"),
               "fill_ratio": _num("(fill height over the tube's diameter)"),
               "lift_speed_m_s": _num("in m/s"), **_SEED},
    "tool": {
        **_COMMON, **_GRAVITY,
        "bed": _table(bulk_density_kg_m3=Key("number", "a number in kg/m^3", True), **_SEED,
                      sized_for_entry_angle_deg=_num("in deg (the excavation bed of that angle)")),
        "tool": _table(file=Key("path", "a mesh file's path (STL, OBJ, PLY; relative to the "
                                        "scene file)", True),
                       scale=_num("in metres per file unit (1e-3 for millimetres)"),
                       offset_m=Key("numbers", "three numbers in m (x, y in the bed, z above "
                                               "its surface)")),
        "motion": _table(pivot_m=Key("numbers", "three numbers in m, in the file's frame"),
                         axis=Key("numbers", "three numbers (the rotation's axis)"),
                         angular_speed_deg_s=_num("in deg/s"),
                         velocity_m_s=Key("numbers", "three numbers in m/s"),
                         wait_s=_num("in s (after the bed has relaxed)"),
                         duration_s=Key("number", "a number in s", True)),
        "output": _table(samples=Key("int", "an integer >= 1 (sample intervals)")),
    },
}

#: The file's keys -> the spec's fields (a key left out takes the field's default: one place).
_FIELDS = {
    "excavation": {"scale": "scale", "bed.bulk_density_kg_m3": "bulk_density_kg_m3",
                   "bed.method": "method", "bed.seed": "seed",
                   "bed.sized_for_entry_angle_deg": "bed_entry_angle_deg",
                   "motion.entry_angle_deg": "entry_angle_deg",
                   "motion.angular_speed_deg_s": "angular_speed_deg_s",
                   "dt_fraction": "dt_fraction", "culling.margin_d": "cull_margin_d",
                   "output.checkpoint_every_samples": "checkpoint_every_samples",
                   "output.snapshots": "snapshots", "gravity_m_s2": "gravity_m_s2"},
    "shear": {"scale": "scale", "bulk_density_kg_m3": "bulk_density",
              "normal_stresses_Pa": "normal_stresses", "box_width_d": "width_d",
              "inertial_number": "inertial_number", "travel_fraction": "travel_fraction",
              "seed": "seed"},
    "penetration": {"scale": "scale", "bulk_density_kg_m3": "bulk_density",
                    "max_depth_m": "max_depth", "cone_diameter_m": "base_diameter",
                    "cone_angle_deg": "cone_angle_deg", "shaft_diameter_m": "shaft_diameter",
                    "speed_m_s": "speed", "cell_width_cones": "width_cones",
                    "gravity_m_s2": "gravity", "seed": "seed"},
    "repose": {"scale": "scale", "cylinder_diameter_d": "cylinder_d", "fill_ratio": "fill_ratio",
               "lift_speed_m_s": "lift_speed", "gravity_m_s2": "gravity", "seed": "seed"},
    "tool": {"scale": "scale", "bed.bulk_density_kg_m3": "bulk_density_kg_m3", "bed.seed": "seed",
             "bed.sized_for_entry_angle_deg": "bed_entry_angle_deg", "tool.file": "mesh_file",
             "tool.scale": "mesh_scale", "tool.offset_m": "offset_m", "motion.pivot_m": "pivot_m",
             "motion.axis": "axis", "motion.angular_speed_deg_s": "angular_speed_deg_s",
             "motion.velocity_m_s": "velocity_m_s", "motion.wait_s": "wait_s",
             "motion.duration_s": "duration_s", "output.samples": "samples",
             "gravity_m_s2": "gravity_m_s2"},
}
_SPECS = {"excavation": ExcavationCase, "shear": ShearSpec, "penetration": PenetrationSpec,
          "repose": ReposeSpec, "tool": ToolSpec}
#: Range errors' parameter names (``check_range``'s) -> the file's keys.
_PARAMS = {
    "excavation": {"entry_angle": "motion.entry_angle_deg", "bulk_density": "bed.bulk_density_kg_m3",
                   "bed_entry_angle": "bed.sized_for_entry_angle_deg", "gravity": "gravity_m_s2",
                   "angular_speed": "motion.angular_speed_deg_s", "dt_fraction": "dt_fraction",
                   "cull_margin_d": "culling.margin_d",
                   "checkpoint_every_samples": "output.checkpoint_every_samples",
                   "replicates": "replicates"},
    **{k: {**{f: key for key, f in m.items()}, "normal_stress": "normal_stresses_Pa",
           "box_width_d": "box_width_d", "replicates": "replicates"}
       for k, m in _FIELDS.items() if k != "excavation"},
}
_PARAMS["tool"].update({"bulk_density": "bed.bulk_density_kg_m3", "gravity": "gravity_m_s2",
                        "entry_angle": "bed.sized_for_entry_angle_deg",
                        "mesh_scale": "tool.scale", "angular_speed": "motion.angular_speed_deg_s"})
