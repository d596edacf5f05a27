"""VTK snapshots read back with meshio; CLI errors name the parameter and the valid range."""

import meshio
import numpy as np
import pytest

from jaxregolith.cli import main
from jaxregolith.io import vtk
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes import shovel as sh
from jaxregolith.scenes.shovel_mesh import shovel_triangles


def test_vtk_particles_and_mesh_round_trip(tmp_path):
    x = np.random.default_rng(0).random((10, 3))
    r = np.linspace(1e-3, 2e-3, 10)
    f = vtk.write_particles(tmp_path / "p.vtu", x, r, velocity=x * 2, mobile=r > 1.5e-3)
    m = meshio.read(f)
    np.testing.assert_allclose(m.points, x)
    np.testing.assert_allclose(m.point_data["radius"], r)
    np.testing.assert_allclose(m.point_data["velocity"], 2 * x)
    tool = sh.paper_shovel(0.4)
    v, t = shovel_triangles(tool)
    m2 = meshio.read(vtk.write_mesh(tmp_path / "s.vtu", v, t))
    assert m2.cells_dict["triangle"].shape == t.shape
    pvd = vtk.write_series(tmp_path / "series.pvd", [(0.0, f, 0), (0.0, tmp_path / "s.vtu", 1)])
    assert 'file="p.vtu"' in pvd.read_text()


@pytest.mark.parametrize("argv, words", [
    (["--entry-angle", "70", "--bulk-density", "1524"], ["--entry-angle 70", "[1, 45]"]),
    (["--entry-angle", "25", "--bulk-density", "90"], ["--bulk-density 90", "[500, 3000]"]),
    (["--entry-angle", "25", "--bulk-density", "1524", "--gravity", "mars"], ["gravity", "mars"]),
])
def test_cli_errors(tmp_path, capsys, argv, words):
    rc = main(["dem", "excavate", *argv, "--out", str(tmp_path / "o"), "--scale", "tiny"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("jaxregolith dem excavate: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err
    assert not (tmp_path / "o").exists()  # rejected input leaves nothing behind


def test_scale_report_numbers():
    sc = ex.make_scene(25.0, 1524.0, "earth", "cpu")
    rep = ex.scene_report(sc)
    assert rep["tool_width_over_diameter"] == pytest.approx(0.04 / 0.006)
    assert rep["max_depth_m"] == pytest.approx(0.205 * (1 - np.cos(np.radians(25))))
    m = max(rep["max_depth_m"], 4 * 0.006)  # margin: one cut depth, at least 4 diameters
    assert sc.bed.length == pytest.approx(2 * 0.205 * np.sin(np.radians(25)) + 2 * m, rel=1e-12)
    assert sc.bed.width == pytest.approx(0.04 + 2 * m, rel=1e-12)
    assert sc.bed.height == pytest.approx(rep["max_depth_m"] + m, rel=1e-12)
    fine = ex.make_scene(25.0, 1524.0, "earth", "fine")  # the cpu bed with 4.5 mm spheres
    assert (fine.bed.length, fine.bed.width, fine.bed.height) == (
        sc.bed.length, sc.bed.width, sc.bed.height)
    assert fine.bed.radius_mean == pytest.approx(2.25e-3, rel=1e-15)
    assert fine.dt_fraction == sc.dt_fraction and fine.cull_margin == pytest.approx(
        0.75 * sc.cull_margin, rel=1e-12)  # the margin in diameters
    assert ex.scene_report(fine)["tool_width_over_diameter"] == pytest.approx(0.04 / 0.0045)
    paper = ex.make_scene(35.0, 1524.0, "moon", "paper")
    assert (paper.bed.length, paper.bed.width, paper.bed.height) == (0.3, 0.1, 0.075)
    assert paper.bed.radius_mean == 1.5e-3 and paper.gravity == 1.633
