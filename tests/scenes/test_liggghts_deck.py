"""The LIGGGHTS export (issue 16, item 4): the deck, bed and mesh say what our run does."""

import json
import math
import re
import shutil
import subprocess
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.io.mesh import load_mesh
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.dig import setup_rig
from jaxregolith.scenes.liggghts_deck import (DECK, TORQUE, deck_text, export_excavation,
                                              read_liggghts_torque)
from jaxregolith.scenes.scene_run import ExcavationCase
from jaxregolith.scenes.shovel_mesh import shovel_triangles

CASE = ExcavationCase(10.0, 1524.0, scale="tiny")  # the tests' tiny bed (conftest)


@pytest.fixture(scope="module")
def exported(tiny_bed_cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("liggghts")
    info = export_excavation(CASE, out, bed_cache=tiny_bed_cache)
    scene = CASE.scene()
    rig = setup_rig(scene, prepare_bed(scene, cache_dir=tiny_bed_cache), jnp.float64)
    return out, info, rig


def _data(out):
    text = (out / "bed.data").read_text().splitlines()
    n = int(text[2].split()[0])
    box = np.array([[float(v) for v in ln.split()[:2]] for ln in text[5:8]])
    start = text.index("Atoms") + 2
    rows = np.loadtxt(text[start:start + n])
    return n, box, rows


def test_the_bed_is_the_runs_bed_tiled_by_whole_periods(exported):
    out, info, rig = exported
    bed = rig.bed
    n, box, rows = _data(out)
    tx, ty = info["tiles_xy"]
    assert n == tx * ty * bed.n == rows.shape[0]
    np.testing.assert_allclose(box[0, 1] - box[0, 0], tx * bed.length, rtol=1e-12)
    np.testing.assert_allclose(box[1, 1] - box[1, 0], ty * bed.width, rtol=1e-12)
    pos = rows[:, 4:7]
    assert np.all((pos[:, :2] >= box[:2, 0]) & (pos[:, :2] < box[:2, 1]))
    # every sphere of the bed appears once per tile, at its own position modulo the period
    wrapped = np.column_stack([np.mod(pos[:, 0], bed.length), np.mod(pos[:, 1], bed.width),
                               pos[:, 2]])
    key = lambda p: np.round(p / 1e-9).astype(np.int64)  # noqa: E731
    ours = {tuple(k) for k in key(np.column_stack([np.mod(bed.pos[:, 0], bed.length),
                                                   np.mod(bed.pos[:, 1], bed.width),
                                                   bed.pos[:, 2]]))}
    got, counts = np.unique(key(wrapped), axis=0, return_counts=True)
    assert {tuple(k) for k in got} == ours and np.all(counts == tx * ty)
    np.testing.assert_allclose(np.sort(rows[:, 2])[::tx * ty], np.sort(2 * bed.radius), rtol=1e-15)
    np.testing.assert_allclose(rows[:, 3], bed.particle_density, rtol=1e-15)


def test_the_box_holds_the_scoop_at_every_angle_of_its_schedule(exported):
    out, info, rig = exported
    lo, hi = np.array(info["box_lo_m"]), np.array(info["box_hi_m"])
    for th in np.linspace(rig.theta_park, float(rig.scene.entry_angle), 37):
        v, _ = shovel_triangles(rig.shovel, theta=float(th))
        assert np.all(v >= lo) and np.all(v <= hi)
    # the STL is the scoop at its parking angle, in metres
    v, f = load_mesh(out / "tool.stl")
    v0, f0 = shovel_triangles(rig.shovel, theta=rig.theta_park)
    np.testing.assert_allclose(np.sort(v[f].reshape(-1, 9), axis=0),
                               np.sort(v0[f0].reshape(-1, 9), axis=0), atol=1e-6)


def test_the_deck_carries_the_materials_step_and_schedule(exported):
    out, info, rig = exported
    deck = (out / DECK).read_text()
    p = rig.params

    def values(name):
        m = re.search(rf"property/global {name} \S+ (?:3 )?([^\n]+)", deck)
        return [float(x) for x in m.group(1).split()]

    tool, flo = p.walls["tool"], p.walls["floor"]
    np.testing.assert_allclose(values("youngsModulus"),
                               [2 * float(e.shear_modulus) * (1 + float(e.poisson_ratio))
                                for e in (p.particle, tool.elastic, flo.elastic)], rtol=1e-15)
    fr = np.array(values("coefficientFriction")).reshape(3, 3)
    assert fr[0, 0] == float(p.pp.static_friction)
    assert fr[0, 1] == fr[1, 0] == float(tool.interaction.static_friction)
    assert fr[0, 2] == fr[2, 0] == float(flo.interaction.static_friction)
    assert "rolling_friction epsd" in deck and "coefficientRollingViscousDamping" in deck
    assert float(re.search(r"timestep (\S+)", deck).group(1)) == rig.dt
    runs = [int(x) for x in re.findall(r"^run (\d+)", deck, re.M)]
    assert runs == [rig.n_relax, rig.n_approach, rig.seg * rig.n_samples]
    periods = [float(x) for x in re.findall(r"period (\S+)", deck)]
    omega = float(rig.shovel.angular_speed)
    fast = rig.scene.approach_speedup * omega  # the scene's approach, then the sweep
    np.testing.assert_allclose(periods, [2 * math.pi / fast, 2 * math.pi / omega])
    quick = replace(rig, scene=replace(rig.scene, approach_speedup=3.0))  # a faster approach
    periods = [float(x) for x in re.findall(r"period (\S+)", deck_text(quick))]
    np.testing.assert_allclose(periods, [2 * math.pi / (3 * omega), 2 * math.pi / omega])
    # the tiny scene has JKR cohesion, which LIGGGHTS 3.8 cannot run: said, not hidden
    assert "cohesion" not in deck and any("JKR" in w for w in info["warnings"])
    assert json.loads((out / "export.json").read_text())["samples"] == rig.n_samples


def test_the_torque_file_reads_back_as_our_curve(tmp_path):
    info = {"steps_per_sample": 10, "dt_s": 1e-3, "entry_angle_deg": 10.0,
            "angular_speed_deg_s": 100.0}
    (tmp_path / "export.json").write_text(json.dumps(info))
    rows = "\n".join(f"{10 * k} 1 2 3 4 {0.1 * k} 6" for k in range(4))
    (tmp_path / TORQUE).write_text("# Time-averaged data\n# TimeStep f_tool[1] ...\n" + rows)
    c = read_liggghts_torque(tmp_path)
    np.testing.assert_allclose(c["rotation_deg"], [-9.5, -8.5, -7.5])  # middles of 1-deg samples
    np.testing.assert_allclose(c["torque_Nm"], [0.1, 0.2, 0.3])


@pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")
def test_liggghts_runs_the_deck(exported, tmp_path):
    out, info, rig = exported
    run = tmp_path / "run"
    shutil.copytree(out, run, ignore=shutil.ignore_patterns("bed-cache"))
    proc = subprocess.run(["liggghts", "-in", DECK, "-log", "log.txt"], cwd=run,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:]
    c = read_liggghts_torque(run)
    assert c["torque_Nm"].shape == (rig.n_samples,) and np.all(np.isfinite(c["torque_Nm"]))
    assert c["torque_Nm"].max() > 0.0  # the scoop met the soil, resisting its rotation
