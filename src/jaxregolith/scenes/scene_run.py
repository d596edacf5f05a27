"""What one run of a DEM command is, as one object, and the one function that runs it.

A command line (``dem excavate``, ``dem shear``, ``dem penetrate``, ``dem repose``) and a scene
file (:mod:`.scene_file`, ``dem run``) both build a :class:`SceneSpec`; :func:`run_scene` runs
it and writes the command's files. There is no second way in: an option and a file key that
mean the same thing end in the same field, so a scene written by ``--write-scene`` runs exactly
what the options would have run (and, for the excavation, resumes the same checkpoint: the
:class:`~.excavation.ExcavationScene` it builds is the one ``make_scene`` builds from the
options, field for field).

The lab tests' specs are the library's own (:class:`~.shear.ShearSpec`,
:class:`~.penetration.PenetrationSpec`, :class:`~.repose.ReposeSpec`), as is a user's tool's
(:class:`~.tool_scene.ToolSpec`, kind ``tool``); the excavation's is
:class:`ExcavationCase`, the inputs of :func:`~.workflow.run_one`, because
:class:`~.excavation.ExcavationScene` is derived from them (bed size, time step, skin) and a
file should hold what a user chooses, not what follows from it.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace

from jaxregolith._validate import check_range
from jaxregolith.dem.config import MAX_DT_FRACTION
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials
from jaxregolith.params import gravity_preset, read_table
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.penetration import PenetrationSpec, run_penetration
from jaxregolith.scenes.penetration_files import write_penetration_outputs
from jaxregolith.scenes.replicates import run_replicates
from jaxregolith.scenes.repose import ReposeSpec, run_repose
from jaxregolith.scenes.repose_files import write_repose_outputs
from jaxregolith.scenes.shear import ShearSpec, run_shear
from jaxregolith.scenes.shear_files import write_shear_outputs
from jaxregolith.scenes.shovel import paper_dimensions
from jaxregolith.scenes.tool_scene import ToolSpec, run_tool_scene
from jaxregolith.scenes.workflow import run_one

__all__ = ["ExcavationCase", "SceneSpec", "KINDS", "run_scene", "state_bulk_density",
           "STATES", "EARTH"]

#: Earth's gravity [m/s^2] (the excavation's and the lab tests' default).
EARTH = gravity_preset("earth")
#: Table 2's JLU-6 states.
STATES = ("loose", "medium", "dense")


def state_bulk_density(state: str) -> float:
    """The bulk density [kg/m^3] of a JLU-6 state of Table 2 (loose 1290, medium 1350, dense
    1430): what ``--state`` and a scene file's ``state`` mean."""
    rows = {r["state"]: float(r["bulk_density_kg_m3"]) for r in read_table("table2_bulk_density")}
    if state not in rows:
        raise InputError(f"state = {state!r} is not a state of Table 2; choose one of "
                         f"{', '.join(rows)}")
    return rows[state]


def _round_deg(rad: float) -> float:
    """Radians -> degrees rounded to 1e-9 deg, so that 10 deg/s is written as 10.0 and reads
    back as the same radians."""
    return round(math.degrees(rad), 9)


@dataclass(frozen=True)
class ExcavationCase:
    """One excavation run as its user chooses it (degrees, kg/m^3, m/s^2; what ``dem excavate``
    takes). ``cull_margin_d``: culling margin in mean diameters, None: every particle
    simulated. ``bed_entry_angle_deg``: size the bed for this (larger) entry angle (one bed for
    a study); None: the scene's. ``angular_speed_deg_s``, ``dt_fraction``: None takes the
    scale's (:meth:`resolved` fills them in, so that a written file shows them).
    ``materials``: None is Table 5 at the scale. ``checkpoint_every_samples``, ``snapshots``:
    what :func:`~.workflow.run_one` saves. ``tool``: ``"analytic"`` or ``"mesh"`` (the paper's
    shovel as a triangle mesh, :class:`~.excavation.ExcavationScene`). ``approach_speedup``:
    how many times faster than the dig the parked scoop turns to the entry angle (1: the
    ground test's single speed; the benchmarks' knob)."""

    entry_angle_deg: float
    bulk_density_kg_m3: float
    gravity_m_s2: float = EARTH
    scale: str = "cpu"
    method: str = "paper"
    seed: int = 0
    cull_margin_d: float | None = ex.DEFAULT_CULL_MARGIN_D
    bed_entry_angle_deg: float | None = None
    angular_speed_deg_s: float | None = None
    dt_fraction: float | None = None
    materials: Materials | None = None
    checkpoint_every_samples: int = 5
    snapshots: bool = True
    tool: str = "analytic"
    approach_speedup: float = 1.0

    def _overrides(self) -> dict:
        """The :class:`~.excavation.ExcavationScene` fields this case sets beyond
        ``make_scene``'s arguments, range-checked (``check_range``'s errors name the field)."""
        out = {} if self.tool == "analytic" else {"tool": self.tool}
        if self.angular_speed_deg_s is not None:
            # Shovel.validate's range, (0, 100] rad/s, shown in deg/s
            check_range("angular_speed", math.radians(self.angular_speed_deg_s), 0.0, 100.0,
                        unit="deg/s", lo_open=True, to_display=math.degrees)
            out["angular_speed"] = math.radians(self.angular_speed_deg_s)
        if self.dt_fraction is not None:
            check_range("dt_fraction", self.dt_fraction, 0.0, MAX_DT_FRACTION, lo_open=True,
                        hint="of the smallest particle's Rayleigh time; the engine's "
                             "stability bound")
            out["dt_fraction"] = float(self.dt_fraction)
        if self.approach_speedup != 1.0:  # make_scene checks its range
            out["approach_speedup"] = float(self.approach_speedup)
        return out

    def scene(self) -> ex.ExcavationScene:
        """The scene :func:`~.workflow.run_one` runs (every input checked here)."""
        if self.cull_margin_d is not None:
            check_range("cull_margin_d", self.cull_margin_d, 0.0, math.inf,
                        hint="mean particle diameters; or no culling")
        every = self.checkpoint_every_samples
        if isinstance(every, bool) or not isinstance(every, int):
            raise InputError(f"checkpoint_every_samples = {every!r} must be an integer")
        check_range("checkpoint_every_samples", every, 1, math.inf, hint="1-degree samples")
        return ex.make_scene(self.entry_angle_deg, self.bulk_density_kg_m3, self.gravity_m_s2,
                             self.scale, method=self.method, seed=self.seed,
                             cull_margin_d=self.cull_margin_d,
                             bed_entry_angle_deg=self.bed_entry_angle_deg,
                             materials=self.materials, **self._overrides())

    def resolved(self) -> "ExcavationCase":
        """This case with the scale's defaults written in (angular speed, time step fraction,
        materials): the same scene, every value shown. Checks every input."""
        sc = self.scene()
        return replace(self, angular_speed_deg_s=_round_deg(sc.angular_speed),
                       dt_fraction=sc.dt_fraction, materials=sc.materials,
                       entry_angle_deg=float(self.entry_angle_deg),
                       bulk_density_kg_m3=float(self.bulk_density_kg_m3),
                       gravity_m_s2=float(self.gravity_m_s2))

    def recorded(self) -> dict:
        """What follows from the case and cannot be chosen, by scene-file table: the bed's size
        and particles (from the scale and the entry angle) and the tool (the paper's shovel)."""
        scene, tool = self.scene(), paper_dimensions()
        return {"bed": {"length_m": scene.bed.length, "width_m": scene.bed.width,
                        "height_m": scene.bed.height, "mean_diameter_m": 2 * scene.bed.radius_mean},
                "tool": {"width_m": tool.width, "length_m": tool.length, "radius_m": tool.radius,
                         "push_height_m": scene.push_height}}

    def run_one_kwargs(self) -> dict:
        """:func:`~.workflow.run_one`'s arguments (less ``out``, ``progress``, ``command``)."""
        return {"entry_angle_deg": self.entry_angle_deg, "bulk_density": self.bulk_density_kg_m3,
                "gravity": self.gravity_m_s2, "scale": self.scale, "method": self.method,
                "cull_margin_d": self.cull_margin_d, "seed": self.seed,
                "bed_entry_angle_deg": self.bed_entry_angle_deg, "snapshots": self.snapshots,
                "checkpoint_every_samples": self.checkpoint_every_samples,
                "materials": self.materials, "scene_overrides": self._overrides()}


_CASES = {ExcavationCase: "excavation", ShearSpec: "shear", PenetrationSpec: "penetration",
          ReposeSpec: "repose", ToolSpec: "tool"}
#: The scene kinds, in the order the docs list them.
KINDS = tuple(_CASES.values())


@dataclass(frozen=True)
class SceneSpec:
    """One run of a DEM command: the case (its kind follows from its type) and, for the lab
    tests that repeat pours, the number of replicates."""

    case: ExcavationCase | ShearSpec | PenetrationSpec | ReposeSpec | ToolSpec
    replicates: int = 1

    def __post_init__(self):
        if type(self.case) not in _CASES:
            raise TypeError(f"not a scene case: {type(self.case).__name__}")
        if isinstance(self.replicates, bool) or not (
                isinstance(self.replicates, int) and self.replicates >= 1):
            raise InputError(f"replicates = {self.replicates!r} must be an integer >= 1",
                             parameter="replicates")
        if self.replicates != 1 and self.kind not in ("excavation", "shear", "penetration"):
            raise InputError(f"replicates = {self.replicates}: a {self.kind} scene runs once")

    @property
    def kind(self) -> str:
        return _CASES[type(self.case)]

    def validate(self) -> "SceneSpec":
        """Check every input (the excavation's through ``make_scene``, the lab tests' through
        their spec's ``validate``); returns self."""
        if self.kind == "excavation":
            self.case.scene()
        else:
            self.case.validate()
        return self


def run_scene(scene: SceneSpec, out, *, progress: bool = True, command=None, workers=None,
              scheduler=None) -> dict:
    """Run ``scene`` and write its command's files into ``out``; returns the summary dict
    (what the command's ``summary.json`` holds). ``command``: the command line the files
    record (default: this process's). Inputs are checked before anything is written.
    An excavation's replicates and a lab test's runs are tasks (:func:`~.tasks.run_tasks`:
    ``workers`` local processes, default one per core, or the Dask ``scheduler`` at that
    address)."""
    t0 = time.perf_counter()
    c = scene.validate().case
    if scene.kind == "excavation" and scene.replicates > 1:
        cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
        return run_replicates(c.run_one_kwargs(), out, scene.replicates, workers=workers,
                              scheduler=scheduler, progress=progress, command=cmd)
    if scene.kind == "excavation":
        return run_one(out=out, progress=progress, command=command, **c.run_one_kwargs())
    if scene.kind == "shear":
        result = run_shear(c, out, replicates=scene.replicates, progress=progress,
                           workers=workers, scheduler=scheduler)
        return write_shear_outputs(out, result, command=command,
                                   wall_s=time.perf_counter() - t0)
    if scene.kind == "tool":
        return run_tool_scene(c, out, progress=progress, command=command)
    if scene.kind == "penetration":
        runs = run_penetration(c, out, replicates=scene.replicates, progress=progress,
                               workers=workers, scheduler=scheduler)
        return write_penetration_outputs(out, c, runs, command=command,
                                         wall_s=time.perf_counter() - t0)
    result = run_repose(c, progress=progress)
    return write_repose_outputs(out, c, result, command=command)
