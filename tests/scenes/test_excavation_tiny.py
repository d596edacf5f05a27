"""The excavation scene end to end on a tiny bed (about 800 spheres of 5 mm, 60 deg/s).

One bed is poured per session (module fixture) and reused; the sweeps are short (0.4 s).
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.excavation import kinematics
from jaxregolith.scenes import excavation as ex

ENTRY = 10.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.fixture(scope="module")
def scene():
    # a 4-diameter culling margin (the default, 5 d, leaves every particle of this small bed
    # mobile, and the culled run would not differ from the full one)
    return ex.make_scene(ENTRY, 1524.0, "earth", "tiny", cull_margin_d=4.0)


@pytest.fixture(scope="module")
def bed(scene, cache):
    return ex.prepare_bed(scene, cache_dir=cache)


@pytest.fixture(scope="module")
def culled(scene, bed):
    return ex.run_sweep(scene, bed)


@pytest.fixture(scope="module")
def full(scene, bed):
    from dataclasses import replace

    return ex.run_sweep(replace(scene, cull_margin=None), bed)


def test_bed_reaches_the_bulk_density_the_paper_way(scene, bed):
    assert bed.n == ex._bed.particle_count(scene.bed)
    assert 0.3 < bed.solid_fraction < 0.7
    assert bed.bulk_density == pytest.approx(1524.0, rel=1e-12)
    assert bed.particle_density * bed.solid_fraction == pytest.approx(1524.0, rel=1e-12)
    assert np.all(bed.pos[:, 2] - bed.radius > -1e-4)  # on the floor, not through it


def test_particle_count_and_mass_conserved(culled, full, bed):
    for res in (culled, full):
        assert res.final_pos.shape == bed.pos.shape
        assert np.all(np.isfinite(res.final_pos))
        np.testing.assert_array_equal(res.radius, bed.radius)  # same particles, same masses
        assert res.info["below_floor"] == 0


def test_torque_sign_and_magnitude(culled, full, scene, bed):
    """The soil resists the rotation, and the peak torque is within two decades of the paper's
    model for a medium JLU-6 soil at the same entry angle (the tiny bed is 1-2 particles deep
    and the shovel runs at 60 deg/s, so only the order of magnitude can be asked for)."""
    import jax.numpy as jnp

    from jaxregolith import params
    from jaxregolith.excavation import ModelConfig, torque_curve

    for res in (culled, full):
        tq = res.torque_Nm
        assert np.all(np.isfinite(tq))
        assert np.mean(tq) > 0 and tq.max() > 0
    op = params.Operation(entry_angle=jnp.asarray(scene.entry_angle),
                          angular_speed=jnp.asarray(scene.angular_speed), gravity=jnp.asarray(9.8))
    curve = torque_curve(ModelConfig(), params.soil_preset("medium"), params.shovel_preset(), op, 51)
    t_model = float(np.max(np.asarray(curve.torque)))
    assert 0.01 * t_model < full.peak_torque_Nm < 100 * t_model, (full.peak_torque_Nm, t_model)
    # the samples tile the sweep [-alpha, alpha]; depth follows the shared kinematics exactly
    assert culled.rotation_deg[0] == pytest.approx(-ENTRY + 0.5, abs=0.05)
    assert culled.rotation_deg[-1] < ENTRY
    np.testing.assert_allclose(culled.depth_m, kinematics.depth(
        np.radians(culled.rotation_deg), scene.entry_angle, 0.205), atol=1e-15)


def test_culled_matches_full_within_stated_error(culled, full):
    """Culling at a 4-diameter margin keeps the peak torque and the work over the
    sweep within a factor of two of the full simulation's on this tiny bed, and integrates
    fewer particles.

    The bound is the tiny bed's own noise, not the culling error: the bed is 1-2 particles
    deep, the scoop turns at 60 deg/s, and the torque is a handful of contacts. Only 54 of its
    778 particles are frozen at 4 d, yet the differences were 30.5 % (peak) and 21.5 % (work) in
    benchmarks/results/excavation_culling_tiny_m45.txt and 46 % (work) after a change of float
    summation order alone (the pair list's blocks); two full runs that differed only in the
    scoop's approach speed differed by 50 % in peak torque. What the bound catches is the
    failure of a too-small margin, frozen soil jamming the scoop: +336 % (2 d) and +2185 % (1 d)
    in peak torque in excavation_culling_tiny_m123.txt. The culling error at the CPU scale is
    measured by benchmarks/excavation_culling.py --scale cpu (README)."""
    assert culled.mobile < full.mobile and culled.kept <= full.kept
    assert abs(culled.work_J - full.work_J) / full.work_J < 1.0
    assert abs(culled.peak_torque_Nm - full.peak_torque_Nm) / full.peak_torque_Nm < 1.0


def test_resume_gives_the_same_result(scene, bed, culled, tmp_path):
    part = ex.run_sweep(scene, bed, checkpoint_dir=tmp_path, stop_after_samples=7,
                        checkpoint_every_s=1e9)
    assert part.info["samples"] == 7 and not part.info["complete"]
    resumed = ex.run_sweep(scene, bed, checkpoint_dir=tmp_path)
    assert resumed.info["complete"]
    np.testing.assert_array_equal(resumed.torque_Nm, culled.torque_Nm)
    np.testing.assert_array_equal(resumed.final_pos, culled.final_pos)
    assert resumed.steps == culled.steps


def test_wall_lists_reproduce_the_full_wall_tests(scene, bed, tmp_path):
    """The scoop and floor tested only against listed particles (the cpu and paper scales'
    default) give the same torque as testing every particle, up to round-off that the bed's
    chaos amplifies (1e-13 in the first sample, 1e-7 by the fourth, measured); a particle
    missed by a list would change a sample at order one."""
    from dataclasses import replace

    n = 4
    lists = ex.run_sweep(replace(scene, wall_list_margin_d=2.0), bed, stop_after_samples=n,
                         checkpoint_dir=tmp_path / "lists", checkpoint_every_s=1e9)
    every = ex.run_sweep(scene, bed, stop_after_samples=n, checkpoint_dir=tmp_path / "every",
                         checkpoint_every_s=1e9)
    assert lists.info["wall_list_capacity"] > 0 and "wall_list_capacity" not in every.info
    assert lists.info["wall_list_mean"] < lists.mobile
    np.testing.assert_allclose(lists.torque_Nm, every.torque_Nm, rtol=1e-4,
                               atol=1e-4 * np.max(np.abs(every.torque_Nm)))
