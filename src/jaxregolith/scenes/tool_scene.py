"""A scene of kind ``tool``: a user's CAD mesh moved through a settled bed, and its files.

:class:`ToolSpec` says everything the run needs (what a ``kind = "tool"`` scene file holds,
docs/scene-files.md): the bed (the excavation's settled bed at a scale, bulk density, seed and the
entry angle it is sized for), the mesh file with its unit (``mesh_scale``, metres per file unit)
and where its origin goes (``offset_m``: x and y in the bed, z above the bed's surface), the
motion (a rotation about ``pivot_m`` -- in the file's frame, metres -- and ``axis`` at
``angular_speed_deg_s``, a translation at ``velocity_m_s``, a wait after the bed has relaxed,
a duration) and the number of sample intervals. :func:`run_tool_scene` runs it with
:func:`~.tool_dig.dig_with_mesh` and writes ``tool.csv`` (per interval: time, rotation angle,
the drive torque about the axis, torque and force on the tool), ``tool.png``, a VTK snapshot of
the bed at the end and ``summary.json`` (every parameter it ran with). A tool run is short and is
not checkpointed: an interrupted one is run again.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from jaxregolith import __version__
from jaxregolith._validate import check_range
from jaxregolith.dem.motion import RigidMotion
from jaxregolith.errors import InputError
from jaxregolith.io import vtk
from jaxregolith.io.materials import Materials
from jaxregolith.io.mesh import load_mesh
from jaxregolith.params import gravity_preset
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.scales import get_scale, scale_materials
from jaxregolith.scenes.tool_dig import dig_with_mesh
from jaxregolith.scenes.workflow import check_out_dir, git_commit

__all__ = ["ToolSpec", "run_tool_scene"]

EARTH = gravity_preset("earth")


def _vec(name, v, unit_vector=False):
    a = np.asarray(v, np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} = {v!r} must be three finite numbers", parameter=name)
    if unit_vector and not np.linalg.norm(a) > 0:
        raise InputError(f"{name} = {v!r} must not be zero (the rotation's axis)", parameter=name)
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class ToolSpec:
    """A user's tool dug through a bed (module docstring; SI units, degrees where named)."""

    mesh_file: str
    scale: str = "tiny"
    bulk_density_kg_m3: float = 1524.0
    gravity_m_s2: float = EARTH
    seed: int = 0
    bed_entry_angle_deg: float = 10.0
    mesh_scale: float = 1.0
    offset_m: tuple = (0.0, 0.0, 0.0)
    pivot_m: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, -1.0, 0.0)
    angular_speed_deg_s: float = 0.0
    velocity_m_s: tuple = (0.0, 0.0, 0.0)
    wait_s: float = 0.0
    duration_s: float = 0.1
    samples: int = 10
    materials: Materials | None = None

    @property
    def mats(self) -> Materials:
        return self.materials or scale_materials(self.scale)

    def validate(self) -> "ToolSpec":
        get_scale(self.scale)
        check_range("bulk_density", self.bulk_density_kg_m3, 500.0, 3000.0, unit="kg/m^3")
        check_range("gravity", self.gravity_m_s2, 0.0, 100.0, unit="m/s^2")
        check_range("mesh_scale", self.mesh_scale, 0.0, 1e3, lo_open=True,
                    hint="metres per file unit: 1e-3 for a file in millimetres")
        check_range("angular_speed", self.angular_speed_deg_s, -3600.0, 3600.0, unit="deg/s")
        check_range("wait_s", self.wait_s, 0.0, 100.0, unit="s")
        check_range("duration_s", self.duration_s, 0.0, 100.0, unit="s", lo_open=True)
        if isinstance(self.samples, bool) or not (isinstance(self.samples, int)
                                                  and self.samples >= 1):
            raise InputError(f"samples = {self.samples!r} must be an integer >= 1",
                             parameter="samples")
        for name in ("offset_m", "pivot_m", "velocity_m_s"):
            _vec(name, getattr(self, name))
        _vec("axis", self.axis, unit_vector=True)
        self.bed_scene()
        load_mesh(self.mesh_file, scale=self.mesh_scale)
        return self

    def bed_scene(self) -> ex.ExcavationScene:
        """The excavation scene whose bed (and laws, time step, relaxation) the tool digs."""
        return ex.make_scene(self.bed_entry_angle_deg, self.bulk_density_kg_m3,
                             self.gravity_m_s2, self.scale, seed=self.seed,
                             materials=self.materials)

    def to_record(self) -> dict:
        d = asdict(self)
        d["materials"] = self.mats.to_dict()
        return d


def run_tool_scene(spec: ToolSpec, out, *, progress: bool = True, command=None,
                   bed_cache=None) -> dict:
    """Run ``spec`` and write its files into ``out``; returns the summary. The bed is read
    from ``bed_cache`` (a folder of cached beds; default ``out/checkpoint``), or poured there."""
    spec.validate()
    out = check_out_dir(out)
    scene = spec.bed_scene()
    out.mkdir(parents=True, exist_ok=True)
    bed = prepare_bed(scene, cache_dir=bed_cache or out / "checkpoint", progress=progress)
    v, f = load_mesh(spec.mesh_file, scale=spec.mesh_scale)
    shift = np.asarray(spec.offset_m) + np.array([0.0, 0.0, bed.surface_z])
    v = v + shift
    pivot = np.asarray(spec.pivot_m) + shift
    axis = np.asarray(spec.axis) / np.linalg.norm(spec.axis)
    start = scene.relax_time + spec.wait_s
    motion = RigidMotion.make(pivot=pivot, axis=axis,
                              angular_speed=math.radians(spec.angular_speed_deg_s),
                              velocity=spec.velocity_m_s, t_start=start,
                              duration=spec.duration_s)
    params = ex.scene_params(scene, bed.particle_density)
    res = dig_with_mesh(bed, params, v, f, motion, duration_s=spec.wait_s + spec.duration_s,
                        samples=spec.samples, settle_s=scene.relax_time, torque_center=pivot,
                        rolling=scene.rolling,
                        cohesion=scene.materials.cohesion_law(scene.cohesion),
                        dt_fraction=scene.dt_fraction, progress=progress)
    drive = res.drive_torque_Nm(axis)
    cmd = command or " ".join(["jaxregolith"] + sys.argv[1:])
    with open(out / "tool.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith tool dig (synthetic DEM data); mesh = {spec.mesh_file}; "
                 f"command = {cmd}\n# torque about the pivot {pivot.tolist()} m; drive torque = "
                 f"-(torque . axis), axis {axis.tolist()}; force and torque on the tool\n")
        w = csv.writer(fh)
        w.writerow(["time_s", "rotation_deg", "drive_torque_Nm", "torque_x_Nm", "torque_y_Nm",
                    "torque_z_Nm", "force_x_N", "force_y_N", "force_z_N"])
        for k in range(res.time_s.size):
            w.writerow([repr(float(x)) for x in (res.time_s[k], res.angle_deg[k], drive[k],
                                                 *res.torque_Nm[k], *res.force_N[k])])
    _plot(out / "tool.png", res, drive, spec)
    (out / "snapshots").mkdir(exist_ok=True)
    vtk.write_particles(out / "snapshots" / "end.vtu", res.final_pos, bed.radius)
    summary = {"peak_drive_torque_Nm": float(drive.max()),
               "work_J": res.work_J(axis) if spec.angular_speed_deg_s else 0.0,
               "peak_force_N": float(np.linalg.norm(res.force_N, axis=1).max()),
               "particles": res.particles, "triangles": int(len(f)), "steps": res.steps,
               "dt_s": res.dt_s, "wall_s": res.wall_s, "pivot_m": pivot.tolist(),
               "surface_z_m": bed.surface_z, "bulk_density_kg_m3": bed.bulk_density,
               "spec": spec.to_record(), "command": cmd, "jaxregolith_version": __version__,
               "commit": git_commit()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _plot(path, res, drive, spec: ToolSpec) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    if spec.angular_speed_deg_s:
        ax.plot(res.angle_deg, drive, "o-")
        ax.set_xlabel("rotation from the file's pose [deg]")
        ax.set_ylabel("drive torque about the pivot [N m]")
    else:
        ax.plot(res.time_s, np.linalg.norm(res.force_N, axis=1), "o-")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("force on the tool [N]")
    ax.set_title(f"{Path(spec.mesh_file).name} in the {spec.scale} bed, "
                 f"{spec.bulk_density_kg_m3:g} kg/m$^3$")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
