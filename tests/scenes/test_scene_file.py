"""Scene files (issue 16, part 1): a command's options and the scene file it writes run the same
thing through the same runner; the shipped scenes are the commands their headers name.

Nothing here simulates: the runners are replaced by recorders, so these tests are parsing and
object comparisons (the runners themselves are tested by the dig and lab tests). The bad
files are rows of tests/test_bad_inputs.py.
"""

import math
import shlex
from pathlib import Path

import pytest
import tomli_w

from jaxregolith.cli import dem_run, main
from jaxregolith.errors import InputError
from jaxregolith.io.materials import write_materials
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes import scene_file, scene_run
from jaxregolith.scenes.penetration import PenetrationSpec
from jaxregolith.scenes.repose import ReposeSpec
from jaxregolith.scenes.scales import scale_materials
from jaxregolith.scenes.scene_file import KEYS, read_scene, scene_to_dict, write_scene
from jaxregolith.scenes.scene_run import ExcavationCase, SceneSpec, run_scene
from jaxregolith.scenes.shear import ShearSpec

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "scenes").glob("*.toml"))
#: The shipped scenes a command writes (a tool scene has no command: it is a file only).
COMMANDS = [p for p in SHIPPED if not p.name.startswith("tool_")]

#: Every summary key the four console lines read (a recorder's stand-in summary).
SUMMARY = {"peak_torque_Nm": 1.0, "sampled_mass_kg": 0.05, "particles": 1,
           "simulated_particles": 1, "steps": 1, "wall_s": 0.0, "cohesion_Pa": 0.0,
           "cohesion_se_Pa": 0.0, "friction_angle_deg": 0.0, "friction_angle_se_deg": 0.0,
           "r2": 1.0, "residual_cohesion_Pa": 0.0, "residual_friction_angle_deg": 0.0,
           "depths_m": [0.0], "resistance_kPa": [0.0], "angle_of_repose_deg": 0.0,
           "stood": False, "heap_height_m": 0.0, "heap_radius_m": 0.0}

#: One command per kind, with options away from their defaults (so that a key lost on the
#: way would show).
OPTIONS = {
    "excavation": ["dem", "excavate", "--entry-angle", "20", "--bulk-density", "1314",
                   "--scale", "tiny", "--gravity", "moon", "--no-cull", "--seed", "3",
                   "--checkpoint-every", "2", "--surface-energy", "0.3", "--method", "compaction",
                   "--tool", "mesh", "--replicates", "3"],
    "shear": ["dem", "shear", "--bulk-density", "1400", "--normal-stress", "200,400,800",
              "--replicates", "2", "--box-width", "12", "--inertial-number", "5e-4",
              "--travel", "0.1", "--static-friction", "0.5", "--scale", "tiny", "--seed", "7"],
    "penetration": ["dem", "penetrate", "--state", "dense", "--cone-angle", "60", "--gravity",
                    "3.71", "--replicates", "2", "--max-depth", "0.05", "--cell-width", "8",
                    "--speed", "0.02", "--scale", "tiny"],
    "repose": ["dem", "repose", "--fill", "1", "--lift-speed", "0.05", "--cylinder-diameter",
               "10", "--rolling-friction", "0.3", "--seed", "4", "--scale", "tiny"],
}


@pytest.fixture
def runs(monkeypatch):
    """The calls of the one runner the CLI uses (``run_scene``), which runs nothing."""
    calls = []

    def runner(scene, out, progress=True, command=None, workers=None, scheduler=None):
        calls.append((scene, str(out), progress, command, workers, scheduler))
        return SUMMARY

    monkeypatch.setattr(dem_run, "run_scene", runner)
    return calls


@pytest.mark.parametrize("kind", list(OPTIONS))
def test_options_and_the_scene_they_write_run_the_same(kind, runs, tmp_path, capsys):
    out, scene = str(tmp_path / "out"), tmp_path / "scene.toml"
    argv = OPTIONS[kind]
    assert main([*argv, "--no-progress", "--out", out]) == 0
    assert main([*argv, "--write-scene", str(scene)]) == 0
    assert len(runs) == 1  # writing the scene ran nothing
    assert f"wrote {scene}" in capsys.readouterr().out
    assert read_scene(scene) == runs[0][0]  # write, read back: the same spec
    assert main(["dem", "run", str(scene), "--out", out, "--no-progress"]) == 0
    assert runs[1] == runs[0]  # the same runner, the same arguments
    assert runs[0][0].kind == kind and not Path(out).exists()


def test_the_options_arrive_in_the_spec(runs, tmp_path, capsys):
    """The non-default options of :data:`OPTIONS` are in the specs compared above."""
    for argv in OPTIONS.values():
        assert main([*argv, "--out", str(tmp_path / "o")]) == 0
    exc, shear, pen, rep = (s for s, *_ in runs)
    c = exc.case
    assert (c.entry_angle_deg, c.bulk_density_kg_m3, c.gravity_m_s2, c.cull_margin_d, c.seed,
            c.checkpoint_every_samples, c.method) == (20.0, 1314.0, 1.633, None, 3, 2, "compaction")
    assert c.materials.particle_particle.surface_energy_J_m2 == 0.3
    assert c.angular_speed_deg_s == 60.0 and c.dt_fraction == 0.25  # the tiny scale's
    assert c.tool == "mesh" and c.scene().tool == "mesh" and exc.replicates == 3
    assert shear.replicates == 2 and shear.case.normal_stresses == (200.0, 400.0, 800.0)
    assert shear.case.materials.particle_particle.static_friction == 0.5
    assert (pen.case.bulk_density, pen.case.gravity, pen.replicates) == (1430.0, 3.71, 2)
    assert (rep.case.fill_ratio, rep.case.seed) == (1.0, 4)


@pytest.mark.parametrize("scale, entry", [("tiny", 10.0), ("tiny", 25.0), ("cpu", 25.0),
                                          ("paper", 25.0)])
def test_run_scene_calls_run_one_as_dem_excavate_did(scale, entry, monkeypatch, tmp_path):
    """``dem excavate`` called ``run_one(entry, density, gravity, scale, out, ...)``; the scene's
    arguments build the same ExcavationScene, so old checkpoints and cached beds are found
    (the tiny 10-degree scene is the resume test's, test_excavation_tiny.py)."""
    got = {}
    monkeypatch.setattr(scene_run, "run_one", lambda **kw: got.update(kw) or SUMMARY)
    case = ExcavationCase(entry, 1524.0, 9.8, scale).resolved()
    assert run_scene(SceneSpec(case), tmp_path / "o", progress=False) is SUMMARY
    overrides = got.pop("scene_overrides")
    assert got == {"entry_angle_deg": entry, "bulk_density": 1524.0, "gravity": 9.8,
                   "scale": scale, "method": "paper", "cull_margin_d": ex.DEFAULT_CULL_MARGIN_D,
                   "seed": 0, "bed_entry_angle_deg": None, "snapshots": True,
                   "checkpoint_every_samples": 5, "materials": scale_materials(scale),
                   "out": tmp_path / "o", "progress": False, "command": None}
    before = ex.make_scene(entry, 1524, "earth", scale)
    now = ex.make_scene(entry, 1524.0, 9.8, scale, materials=got["materials"], **overrides)
    assert now == before and (now.key(), now.bed_key()) == (before.key(), before.bed_key())
    assert case.scene() == before


def test_run_scene_runs_the_lab_tests_as_their_commands_did(monkeypatch, tmp_path):
    calls = []

    def rec(name, ret):
        return lambda *a, **k: calls.append((name, a, k)) or ret

    for name in ("run_shear", "run_penetration", "run_repose", "write_shear_outputs",
                 "write_penetration_outputs", "write_repose_outputs"):
        monkeypatch.setattr(scene_run, name, rec(name, name + "-result"))
    shear, pen, rep = ShearSpec(scale="tiny"), PenetrationSpec(scale="tiny"), ReposeSpec(scale="tiny")
    run_scene(SceneSpec(shear, replicates=2), tmp_path, progress=False)
    run_scene(SceneSpec(pen, replicates=3), tmp_path, progress=False)
    run_scene(SceneSpec(rep), tmp_path, progress=True)
    assert [c[:2] for c in calls] == [
        ("run_shear", (shear, tmp_path)), ("write_shear_outputs", (tmp_path, "run_shear-result")),
        ("run_penetration", (pen, tmp_path)),
        ("write_penetration_outputs", (tmp_path, pen, "run_penetration-result")),
        ("run_repose", (rep,)), ("write_repose_outputs", (tmp_path, rep, "run_repose-result"))]
    tasks = {"workers": None, "scheduler": None}
    assert calls[0][2] == {"replicates": 2, "progress": False, **tasks}
    assert calls[2][2] == {"replicates": 3, "progress": False, **tasks}
    assert calls[4][2] == {"progress": True}
    assert calls[1][2]["wall_s"] >= 0 and calls[3][2]["wall_s"] >= 0


@pytest.mark.parametrize("path", COMMANDS, ids=lambda p: p.name)
def test_a_shipped_scene_is_the_command_its_header_names(path, tmp_path, capsys):
    text = path.read_text()
    assert "Jin et al., Aerospace 2025, 12(4), 315" in text and "Table" in text
    assert f"# Run: jaxregolith dem run scenes/{path.name} --out DIR" in text
    (line,) = [ln for ln in text.splitlines() if ln.startswith("# Same as: jaxregolith ")]
    argv = shlex.split(line.removeprefix("# Same as: jaxregolith "))
    assert argv[-2:] == ["--out", "DIR"]
    written = tmp_path / "w.toml"
    assert main([*argv[:-2], "--write-scene", str(written)]) == 0
    assert read_scene(path) == read_scene(written)


def test_the_shipped_tool_scene_reads_its_mesh():
    (path,) = [p for p in SHIPPED if p.name.startswith("tool_")]
    text = path.read_text()
    assert "Jin et al., Aerospace 2025, 12(4), 315" in text and "Table 1" in text
    assert f"# Run: jaxregolith dem run scenes/{path.name} --out DIR" in text
    spec = read_scene(path)  # validates: the mesh file loads, in millimetres
    assert spec.kind == "tool" and spec.case.mesh_scale == 0.001


def test_the_shipped_scenes_cover_table6_and_the_lab():
    names = {p.name for p in SHIPPED}
    assert {"excavation_paper_25deg_1524_earth.toml", "excavation_cpu_25deg_1524_earth.toml",
            "shear_medium_cpu.toml", "penetration_medium_cpu.toml", "repose_cpu.toml"} <= names
    assert {read_scene(p).kind for p in SHIPPED} == set(scene_run.KINDS)


def test_a_short_file_takes_the_defaults(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('kind = "excavation"\n[bed]\nbulk_density_kg_m3 = 1524\n[motion]\n'
                 "entry_angle_deg = 25\n")
    assert read_scene(f) == SceneSpec(ExcavationCase(25.0, 1524.0).resolved())
    f.write_text('kind = "shear"\nstate = "medium"\n')
    assert read_scene(f) == SceneSpec(ShearSpec(bulk_density=1350.0,
                                                materials=scale_materials("cpu")))


def test_speed_time_step_and_bed_angle_are_the_file_s(tmp_path):
    s = SceneSpec(ExcavationCase(20.0, 1524.0, scale="tiny", angular_speed_deg_s=30.0,
                                 dt_fraction=0.1, bed_entry_angle_deg=30.0, cull_margin_d=None))
    write_scene(tmp_path / "s.toml", s)
    back = read_scene(tmp_path / "s.toml")
    assert back == SceneSpec(s.case.resolved())
    sc = back.case.scene()
    assert (sc.angular_speed, sc.dt_fraction, sc.cull_margin) == (math.radians(30.0), 0.1, None)
    assert sc.bed == ex.make_scene(30.0, 1524.0, "earth", "tiny").bed  # sized for 30 deg


def test_materials_by_path_relative_to_the_scene_or_inline(tmp_path, monkeypatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    m = scale_materials("tiny").with_contact(surface_energy_J_m2=0.05)
    write_materials(sub / "m.toml", m)
    (sub / "a.toml").write_text('kind = "repose"\nscale = "tiny"\nmaterials = "m.toml"\n')
    (sub / "b.toml").write_text('kind = "repose"\nscale = "tiny"\n\n'
                                + tomli_w.dumps({"materials": m.to_dict()}))
    monkeypatch.chdir(tmp_path)  # the path is the scene file's, not the working folder's
    assert read_scene("sub/a.toml").case.materials == m
    assert read_scene("sub/b.toml") == read_scene("sub/a.toml")


def test_a_spec_the_file_cannot_say_is_not_written():
    with pytest.raises(InputError, match="ShearSpec.height_d = 8.0: a scene file has no key"):
        scene_to_dict(SceneSpec(ShearSpec(height_d=8.0)))


def test_every_key_is_documented():
    doc = (ROOT / "docs" / "scene-files.md").read_text()
    for keys in KEYS.values():
        for key in scene_file._dotted(keys):
            assert f"`{key}`" in doc, key
            assert key.rsplit(".", 1)[-1] in scene_file.__doc__, key
