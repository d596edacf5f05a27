"""The virtual cone penetration test on a tiny bed: zero force before contact, resistance rising
with depth, the floor carrying the cone's load (a quasi-static balance), resume bit for bit, the
files and the bad specs (the command line's bad inputs: tests/test_bad_inputs.py)."""

import json
import math

import numpy as np
import pytest

from jaxregolith.dem.revolved import cone_penetrometer, cone_tip
from jaxregolith.errors import InputError
from jaxregolith.scenes import penetration as pen
from jaxregolith.scenes.penetration_files import table4, write_penetration_outputs

# one xdist worker runs this module whole (--dist loadgroup): the bed is poured once
# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = [pytest.mark.xdist_group("tiny-penetration"), pytest.mark.engine_opt_level(3)]

#: A small cone in a tiny bed: 12 mm base, 60 deg, pushed 15 mm deep at 0.1 m/s.
SPEC = pen.PenetrationSpec(scale="tiny", bulk_density=1350.0, base_diameter=0.012,
                           cone_angle_deg=60.0, shaft_diameter=0.008, speed=0.1,
                           max_depth=0.015, width_cones=4.0, floor_clearance_d=2.0)


@pytest.fixture(scope="module")
def bed_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("pen-bed")


@pytest.fixture(scope="module")
def bed(bed_dir):
    return pen.prepare_bed(SPEC, cache_dir=bed_dir)


@pytest.fixture(scope="module")
def run(bed):
    return pen.penetrate_once(SPEC, bed)


def test_the_cone_tip_is_a_cone_and_a_ring():
    """The profile: a 60 deg cone of 12 mm base is 5.196 mm high, then the ring to the shaft."""
    tip = cone_tip(0.012, 60.0, 0.008)
    h = 0.006 / math.tan(math.radians(30.0))
    np.testing.assert_allclose(np.asarray([tip.r0, tip.z0, tip.r1, tip.z1]).T,
                               [[0, 0, 0.006, h], [0.006, h, 0.004, h]], atol=1e-15)
    full = cone_penetrometer(0.012, 60.0, 0.012, 0.05)   # no ring when the shaft is as wide
    assert full.n_slots == 2 and float(full.z1[1]) == pytest.approx(h + 0.05)


def test_no_force_before_contact_and_resistance_rising_with_depth(run, bed):
    tip = bed.surface_z - SPEC.cone_height - run.depth_m   # the tip's height at each record
    # records whose whole travel is clear of every sphere
    above = tip - 0.5 * SPEC.record_depth > float(np.max(bed.pos[:, 2] + bed.radius))
    assert above.sum() >= 2
    assert np.all(run.resistance_kPa[above] == 0.0)
    assert np.all(np.isfinite(run.resistance_kPa)) and run.steps > 0
    deep = run.depth_m > 0.5 * SPEC.max_depth
    shallow = (run.depth_m > -SPEC.cone_height) & (run.depth_m < 0.0)
    assert run.resistance_kPa[deep].mean() > 2 * run.resistance_kPa[shallow].mean() > 0
    assert run.depth_m[-1] == pytest.approx(SPEC.max_depth, abs=SPEC.record_depth)


def test_the_floor_carries_the_cones_load(run):
    """Without side walls (a periodic bed) the floor's force increase balances the cone's and
    the shaft's vertical force, up to the bed's momentum change: the push is slow against the
    bed's wave speed, so the share is one within 10 %."""
    assert run.floor_load_share == pytest.approx(1.0, abs=0.1)
    assert 0.0 <= run.floor_displacement_d < 1.0  # the floor region barely moves


def test_resume_after_an_interruption_is_bit_for_bit(run, bed, tmp_path):
    ck = tmp_path / "ck.pkl"
    assert pen.penetrate_once(SPEC, bed, checkpoint=ck, checkpoint_mm=5.0, stop_after_mm=5.0) is None
    assert ck.is_file()
    resumed = pen.penetrate_once(SPEC, bed, checkpoint=ck, checkpoint_mm=5.0)
    np.testing.assert_array_equal(resumed.resistance_kPa, run.resistance_kPa)
    np.testing.assert_array_equal(resumed.floor_force_N, run.floor_force_N)


def test_files(run, tmp_path):
    s = write_penetration_outputs(tmp_path, SPEC, [run, run], command="test")
    assert s["depths_m"] == [0.0]                         # Table 4's depths down to 15 mm
    assert s["resistance_kPa"] == run.at_depths([0.0])
    assert s["resistance_kPa_std"] == [0.0]
    assert s["runs_wall_s"] == pytest.approx(2 * run.wall_s, rel=1e-12)
    assert s["table4"] == table4() and s["penetrometer"]["standard"] == "custom"
    rows = (tmp_path / "penetration.csv").read_text().splitlines()
    assert rows[1] == "replicate,depth_m,resistance_kPa,shaft_force_N,floor_force_N"
    assert len(rows) == 2 + 2 * run.depth_m.size
    assert (tmp_path / "penetration.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "summary.json").read_text())["particles"] == run.particles
    # snapshots: the start and the end (no Table 4 depth below 0 within 15 mm but 0 itself)
    import meshio

    vtus = sorted((tmp_path / "snapshots").glob("rep0_*.vtu"))
    assert len(vtus) == run.snapshot_depth_m.size >= 2
    last = meshio.read(tmp_path / "snapshots" / f"rep0_{1e3 * run.snapshot_depth_m[-1]:+06.1f}mm.vtu")
    np.testing.assert_array_equal(last.points, run.snapshot_pos[-1])
    assert np.abs(last.point_data["displacement"]).max() < 0.5 * SPEC.width  # images taken back
    assert (tmp_path / "snapshots" / "series.pvd").read_text().count("<DataSet") == 2 * len(vtus)


def test_table4_is_read_as_transcribed():
    t = table4()
    assert t["depth_m"] == pytest.approx([0.0, 0.025, 0.05, 0.075, 0.1, 0.125])
    assert t["medium"][-1] == 1123.0 and t["dense"][2] == 175.0


@pytest.mark.parametrize("field,value,msg", [
    ("speed", -0.01, "speed"), ("base_diameter", float("nan"), "base_diameter"),
    ("shaft_diameter", 0.03, "shaft_diameter"), ("width_cones", 1.0, "width_cones"),
    ("bulk_density", 200.0, "bulk_density")])
def test_bad_specs_are_named(field, value, msg):
    from dataclasses import replace

    with pytest.raises(InputError, match=msg):
        replace(SPEC, **{field: value}).validate()


def test_a_bed_too_shallow_for_the_depth_is_refused(bed):
    from dataclasses import replace

    with pytest.raises(InputError, match="max_depth"):
        pen.penetrate_once(replace(SPEC, max_depth=0.03), bed)


def test_a_replicate_as_a_dask_task_equals_the_run_here(run, bed, bed_dir, tmp_path, monkeypatch):
    """A replicate not yet done runs as a task on a pinned single-device Dask worker (forced
    here for one replicate, which would otherwise run in this process): it is saved, equals
    the run here bit for bit, and a rerun reads it back."""
    import shutil

    shutil.copytree(bed_dir, tmp_path / "checkpoint")
    calls = []
    real = pen.run_or_raise
    monkeypatch.setattr(pen, "runs_here", lambda *a: False)
    monkeypatch.setattr(pen, "run_or_raise", lambda fn, tasks, **k: calls.append(
        (list(tasks), k["workers"])) or real(fn, tasks, **k))
    runs = pen.run_penetration(SPEC, tmp_path, workers=2)
    assert calls == [(["replicate 0"], 2)]
    np.testing.assert_array_equal(runs[0].resistance_kPa, run.resistance_kPa)
    np.testing.assert_array_equal(runs[0].floor_force_N, run.floor_force_N)
    monkeypatch.setattr(pen, "penetrate_once", lambda *a, **k: pytest.fail("recomputed"))
    again = pen.run_penetration(SPEC, tmp_path, workers=2)
    np.testing.assert_array_equal(again[0].resistance_kPa, run.resistance_kPa)
    assert len(calls) == 1
