"""A user's tool from a mesh file, as a scene file (kind = "tool"): read, written, run."""

import csv
import json

import numpy as np
import pytest

from jaxregolith.errors import InputError
from jaxregolith.io.mesh import write_mesh
from jaxregolith.scenes.scene_file import read_scene, scene_to_dict, write_scene
from jaxregolith.scenes.tool_scene import run_tool_scene

# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = pytest.mark.engine_opt_level(3)

SCENE = """kind = "tool"
scale = "tiny"
gravity = "earth"
[bed]
bulk_density_kg_m3 = 1524
[tool]
file = "plate_mm.stl"
scale = 0.001
offset_m = [0.045, 0.03, 0.016]
[motion]
velocity_m_s = [0.0, 0.0, -0.25]
duration_s = 0.08
[output]
samples = 3
"""


def _plate(folder):
    """A 30 mm square plate in millimetres, centred on the file's origin."""
    v = np.array([[-15, -15, 0], [15, -15, 0], [15, 15, 0], [-15, 15, 0]], float)
    write_mesh(folder / "plate_mm.stl", v, np.array([[0, 1, 2], [0, 2, 3]]))


def test_a_tool_scene_reads_its_mesh_beside_it_and_writes_back_the_same(tmp_path):
    _plate(tmp_path)
    (tmp_path / "s.toml").write_text(SCENE)
    spec = read_scene(tmp_path / "s.toml")
    assert spec.kind == "tool" and spec.case.mesh_file == str(tmp_path / "plate_mm.stl")
    assert spec.case.velocity_m_s == (0.0, 0.0, -0.25) and spec.case.samples == 3
    write_scene(tmp_path / "back.toml", spec)
    assert read_scene(tmp_path / "back.toml") == spec
    assert scene_to_dict(spec)["tool"]["scale"] == 0.001


@pytest.mark.parametrize("edit, needle", [
    (("plate_mm.stl", "none.stl"), "none.stl' does not exist"),
    (("scale = 0.001", "scale = -1.0"), "tool.scale = -1 is outside the valid range"),
    (("duration_s = 0.08", "wait_s = 0.1"), "missing key motion.duration_s"),
    (("samples = 3", "samples = 0"), "output.samples = 0 is not allowed"),
    (("velocity_m_s = [0.0, 0.0, -0.25]", "velocity_m_s = [0.0, -0.25]"), "velocity_m_s"),
])
def test_bad_tool_scenes_name_the_key(edit, needle, tmp_path):
    _plate(tmp_path)
    (tmp_path / "s.toml").write_text(SCENE.replace(*edit))
    with pytest.raises(InputError, match=needle.replace("[", r"\[")):
        read_scene(tmp_path / "s.toml")


def test_a_plate_pushed_into_the_bed_is_pushed_back(tmp_path, tiny_bed_cache):
    """The plate starts 16 mm above the mean surface (the bed's highest sphere near it tops it
    by 13 mm) and moves down 20 mm: the soil pushes
    it up, harder as it goes deeper; the files a user reads are there."""
    _plate(tmp_path)
    (tmp_path / "s.toml").write_text(SCENE)
    spec = read_scene(tmp_path / "s.toml").case
    s = run_tool_scene(spec, tmp_path / "out", progress=False, bed_cache=tiny_bed_cache)
    with open(tmp_path / "out" / "tool.csv") as fh:
        rows = list(csv.DictReader(r for r in fh if not r.startswith("#")))
    assert len(rows) == 3
    fz = [float(r["force_z_N"]) for r in rows]
    # the force on the tool: the soil pushes it up, harder the deeper it goes
    assert 0.0 <= fz[0] < fz[1] < fz[2] and s["peak_force_N"] >= fz[-1]
    for name in ("tool.png", "summary.json", "snapshots/end.vtu"):
        assert (tmp_path / "out" / name).is_file()
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["triangles"] == 2
