"""Write notebooks/05_own_tool.ipynb (a user's own tool, from a CAD mesh, in the DEM).

Run ``python scripts/make_notebook_own_tool.py`` after editing the cells below; the tests
execute the notebook in quick mode (``JAXREGOLITH_QUICK=1``: two degrees of rotation on the
shipped tiny bed).
"""

from __future__ import annotations

from notebook_cells import write_notebook

CELLS = [
    ("markdown", """# Your own tool in the DEM: a CAD mesh dug through a settled bed

A sampler designer's scoop, drum or blade comes out of CAD as a triangle mesh. This notebook
loads a tool from an STL file, puts it in a settled bed of the paper's soil (Table 5's
parameters at the tiny scale: 5 mm spheres, for a notebook, not for physics), turns it about a
pivot at a constant rate, and plots the torque it feels beside the paper's analytic shovel dug
through the same bed.

The "CAD file" here is the paper's scoop itself, written by the project as an STL **in
millimetres**: so you can see the units step (`scale=1e-3`) and check the mesh tool against the
analytic one. Replace `TOOL_FILE` with your own file (STL, OBJ, PLY) and its pose and motion with
yours. What the engine does with a mesh (closest points, contact slots, edges and vertices) is in
docs/mesh-tools.md.

Set `JAXREGOLITH_QUICK=1` for a short run (the tests do): fewer degrees of rotation, and the
mesh tool digs the shipped bed as poured, without the relaxation."""),
    ("code", """import math, os, shutil, tempfile
from pathlib import Path
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from jaxregolith._data import data_dir
from jaxregolith.dem.motion import RigidMotion
from jaxregolith.io.mesh import load_mesh, write_mesh
from jaxregolith.scenes import excavation as ex, shovel as sh
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.dig import run_sweep
from jaxregolith.scenes.shovel_mesh import shovel_triangles
from jaxregolith.scenes.tool_dig import dig_with_mesh

QUICK = os.environ.get("JAXREGOLITH_QUICK") == "1"
work = Path(tempfile.mkdtemp(prefix="own_tool_"))
# the tiny bed is shipped (data/beds, poured by prepare_bed below with seed 0); a bed of another
# scene is poured here, about a minute on a laptop
shutil.copytree(data_dir() / "beds", work / "beds", dirs_exist_ok=True)
print("quick mode" if QUICK else "full run", "; work folder", work)"""),
    ("markdown", """## The bed and the tool's file

The bed: the tiny scale's settled bed at 1524 kg/m³ (Table 6's medium DEM bed), sized for an
entry angle of 10°. The tool: written in millimetres at the pose it starts from, rotated back
10° beyond the angle at which the paper's scoop enters the soil, so that it starts in the air."""),
    ("code", """scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
bed = prepare_bed(scene, cache_dir=work / "beds")
shovel = sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                         pivot_xy=(0.5 * bed.length, 0.5 * bed.width),
                         angular_speed=scene.angular_speed, push_height=scene.push_height)
start = -scene.entry_angle - math.radians(10.0)  # the file's pose [rad]
v_m, faces = shovel_triangles(shovel, theta=start)
TOOL_FILE = work / "my_scoop_mm.stl"
write_mesh(TOOL_FILE, 1e3 * v_m, faces)          # as a CAD program would: millimetres

vertices, faces = load_mesh(TOOL_FILE, scale=1e-3)   # metres per file unit
print(f"{bed.n} spheres, bed {1e3 * bed.length:.0f} x {1e3 * bed.width:.0f} mm, surface at "
      f"{1e3 * bed.surface_z:.1f} mm; tool: {len(faces)} triangles, "
      f"{1e3 * np.ptp(vertices, axis=0).max():.0f} mm across")"""),
    ("markdown", """## The motion and the dig

A rotation about the pivot (axis −y: the scoop's tip moves in +x, down into the soil and up
again) at the tiny scale's 60°/s, from the file's pose through 30° after the bed has relaxed for the scene's relaxation time (the paper's scoop enters at
−10° and leaves at +10°). `dig_with_mesh` simulates every sphere (no culling: it does not know
your tool's shape beyond its triangles) and averages the tool's force and torque over each
interval."""),
    ("code", """omega = scene.angular_speed                       # rad/s
sweep_deg = 2.0 if QUICK else 30.0
axis = (0.0, -1.0, 0.0)
# the tool waits while the bed relaxes under the scene's gravity and density (as the analytic
# dig's scene does before the scoop moves), then turns
relax = 0.0 if QUICK else scene.relax_time  # quick mode: the shipped bed as poured
motion = RigidMotion.make(pivot=shovel.pivot, axis=axis, angular_speed=omega, t_start=relax)
params = ex.scene_params(scene, bed.particle_density)
mesh_run = dig_with_mesh(bed, params, vertices, faces, motion,
                         duration_s=math.radians(sweep_deg) / omega, samples=int(sweep_deg), settle_s=relax,
                         image_center=np.asarray(shovel.pivot), progress=False)
mesh_angle = mesh_run.angle_deg + math.degrees(start)
mesh_torque = mesh_run.drive_torque_Nm(axis)
print(f"mesh tool: {mesh_run.steps} steps in {mesh_run.wall_s:.0f} s, peak torque "
      f"{mesh_torque.max():.3f} N m")"""),
    ("markdown", """## The paper's analytic shovel in the same bed

The excavation scene's own dig (exact plates, its culling and parking): the reference the mesh
tool should follow within the flow's chaos (two digs of one bed differ by 5-13 % in peak torque)."""),
    ("code", """analytic = run_sweep(scene, bed, stop_after_samples=1 if QUICK else None)
print(f"analytic shovel: {analytic.steps} steps, peak torque {analytic.torque_Nm.max():.3f} N m")"""),
    ("code", """fig, ax = plt.subplots(figsize=(6.5, 4))
ax.plot(mesh_angle, mesh_torque, "o-", label=f"your tool: {TOOL_FILE.name} ({len(faces)} triangles)")
ax.plot(analytic.rotation_deg, analytic.torque_Nm, "s-", label="the paper's analytic shovel")
ax.set_xlabel("rotation [deg]")
ax.set_ylabel("drive torque about the pivot [N m]")
ax.set_title("tiny bed, 1524 kg/m$^3$, Earth, 60 deg/s")
ax.legend()
fig.tight_layout()
fig.savefig(work / "own_tool_torque.png", dpi=110)
print("torque at the analytic shovel's angles:")
for a, t in zip(analytic.rotation_deg, analytic.torque_Nm):
    k = int(np.argmin(np.abs(mesh_angle - a)))
    print(f"  {a:6.1f} deg: analytic {t:.3f} N m, mesh {mesh_torque[k]:.3f} N m (at {mesh_angle[k]:.1f} deg)")"""),
    ("markdown", """## With your own tool

* **Units**: CAD files carry none; `load_mesh(path, scale=...)` says metres per file unit, and a
  mesh larger than 10 m is refused as a likely millimetre file read as metres.
* **Pose and motion**: place the tool above the surface (a tool that starts deeper than 5 % of a
  radius is refused) and give `RigidMotion.make` its pivot, axis, rate, a translation velocity,
  a wait (`t_start`) and a `duration`.
* **Size and cost**: every sphere is simulated, so keep the bed small; the periodic bed's images
  are taken about `image_center`, so the part of the tool in the soil must stay within half a
  period of it.
* **A second opinion**: `jaxregolith dem export-liggghts SCENE.toml DIR` writes the paper's dig as
  a LIGGGHTS deck with the scoop as an STL, the bed as a data file."""),
]


def main() -> None:
    write_notebook(CELLS, "05_own_tool.ipynb")


if __name__ == "__main__":
    main()
