"""DEM materials as data: the file format, the scale presets, the overrides, the errors."""

import json

import numpy as np
import pytest

from jaxregolith.cli import main
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials, read_materials, write_materials
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.scales import SCALES, scale_materials


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_round_trip(tmp_path, suffix):
    m = scale_materials("cpu")
    path = write_materials(tmp_path / f"m{suffix}", m)
    assert read_materials(path) == m
    if suffix == ".json":
        d = json.loads(path.read_text())
        assert d["particle"]["shear_modulus_Pa"] == 1.35e7 / 4.0  # units in the key names


@pytest.mark.parametrize("scale", list(SCALES))
def test_scale_presets_are_table5_with_the_scale_changes(scale):
    """The presets write out the coarse-graining rules: shear modulus divided, surface energy
    multiplied by the radius factor (Gamma / R kept), Table 5's friction and restitution, the
    scoop's values for the floor; and the scene's engine parameters are these."""
    s = SCALES[scale]
    m = scale_materials(scale)
    assert m.particle.shear_modulus_Pa == pytest.approx(1.35e7 / s.shear_divisor, rel=1e-15)
    assert m.particle.poisson_ratio == 0.39
    assert m.particle_particle.surface_energy_J_m2 == pytest.approx(0.1 * s.coarse_graining,
                                                                     rel=1e-15)
    pp = m.particle_particle
    assert (pp.restitution, pp.static_friction, pp.rolling_friction) == (0.84, 0.75, 0.6)
    tool = m.wall("tool")
    assert m.wall("floor") == tool
    assert (tool.solid.shear_modulus_Pa, tool.solid.poisson_ratio) == (1e8, 0.5)
    assert (tool.contact.restitution, tool.contact.static_friction) == (0.5, 0.5)
    assert tool.contact.surface_energy_J_m2 == pp.surface_energy_J_m2
    scene = ex.make_scene(10.0, 1524.0, "moon", scale)
    p = ex.scene_params(scene, 3000.0)
    assert float(p.particle.shear_modulus) == m.particle.shear_modulus_Pa
    assert float(p.pp.surface_energy) == pp.surface_energy_J_m2
    assert float(p.density) == 3000.0 and float(p.gravity[2]) == -1.633
    assert Materials.from_params(p).particle_particle == pp


def test_a_scene_runs_with_the_materials_it_is_given(tmp_path):
    m = scale_materials("tiny").with_contact(surface_energy_J_m2=0.05, static_friction=0.3)
    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny", materials=m)
    p = ex.scene_params(scene, 2800.0)
    assert float(p.pp.surface_energy) == 0.05 and float(p.walls["tool"].interaction.surface_energy) == 0.05
    assert float(p.pp.static_friction) == 0.3
    assert float(p.walls["tool"].interaction.static_friction) == 0.5  # the tool keeps its own
    # the materials are part of what the bed and the checkpoints are keyed by
    base = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    assert scene.bed_key() != base.bed_key() and scene.key() != base.key()
    assert scene.to_dict()["materials"] == m.to_dict()


def test_dem_materials_writes_a_file_every_dem_command_reads(tmp_path, capsys):
    f = tmp_path / "cpu.toml"
    assert main(["dem", "materials", "--scale", "cpu", "--out", str(f)]) == 0
    text = f.read_text()
    assert "shear_modulus_Pa = 3375000.0" in text and "[walls.tool]" in text
    assert read_materials(f) == scale_materials("cpu")


def _file(tmp_path, edit):
    d = scale_materials("tiny").to_dict()
    edit(d)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["particle"].update(youngs_modulus_Pa=1e7), ["unknown key particle.youngs_modulus_Pa"]),
    (lambda d: d["particle_particle"].pop("restitution"), ["missing key particle_particle.restitution"]),
    (lambda d: d["particle_particle"].update(static_friction="high"), ["particle_particle.static_friction", "'high'", "a number"]),
    (lambda d: d["particle_particle"].update(static_friction=True), ["particle_particle.static_friction", "a number"]),
    (lambda d: d["particle_particle"].update(restitution=1.5), ["particle_particle.restitution = 1.5", "(0, 1]"]),
    (lambda d: d["walls"]["tool"].update(poisson_ratio=0.7), ["walls.tool.poisson_ratio = 0.7", "[0, 0.5]"]),
    (lambda d: d["particle"].update(density_kg_m3=-5), ["particle.density_kg_m3 = -5"]),
    (lambda d: d.update(schema=2), ["schema = 2", "1"]),
    (lambda d: d.update(walls={}), ["walls", "at least one wall"]),
    (lambda d: d.update(colour="grey"), ["unknown key colour"]),
])
def test_bad_files_name_the_file_the_key_and_the_range(tmp_path, edit, words):
    path = _file(tmp_path, edit)
    with pytest.raises(InputError) as exc:
        read_materials(path)
    msg = str(exc.value)
    assert msg.startswith(str(path))
    for w in words:
        assert w in msg, msg


def test_non_finite_toml_value(tmp_path):
    path = tmp_path / "m.toml"
    write_materials(path, scale_materials("tiny"))
    path.write_text(path.read_text().replace("static_friction = 0.75", "static_friction = nan"))
    with pytest.raises(InputError, match=r"particle_particle.static_friction = nan .* a finite number"):
        read_materials(path)


def test_overrides_out_of_range_name_the_option():
    from argparse import Namespace

    from jaxregolith.cli.dem_materials import materials_from_args

    args = Namespace(materials=None, surface_energy=None, static_friction=-0.5, rolling_friction=None)
    with pytest.raises(InputError, match=r"--static-friction -0.5 is outside the valid range \[0, 10\]"):
        materials_from_args(args, "tiny")
    args = Namespace(materials=None, surface_energy=float("inf"), static_friction=None,
                     rolling_friction=None)
    with pytest.raises(InputError, match="--surface-energy inf: must be a finite number"):
        materials_from_args(args, "tiny")
    ok = materials_from_args(Namespace(materials=None, surface_energy=0.0, static_friction=0.2,
                                       rolling_friction=0.1), "cpu")
    assert ok.particle_particle.surface_energy_J_m2 == 0.0 and ok.wall("floor").contact.surface_energy_J_m2 == 0.0
    assert (ok.particle_particle.static_friction, ok.particle_particle.rolling_friction) == (0.2, 0.1)
    np.testing.assert_equal(ok.particle.shear_modulus_Pa, scale_materials("cpu").particle.shear_modulus_Pa)
