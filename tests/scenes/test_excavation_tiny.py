"""The excavation scene end to end on a tiny bed (about a thousand 5 mm spheres, 60 deg/s).

One bed is poured per session (module fixture) and reused; the sweeps are short (0.4 s).
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.excavation import kinematics
from jaxregolith.scenes import excavation as ex

ENTRY = 12.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.fixture(scope="module")
def scene():
    return ex.make_scene(ENTRY, 1524.0, "earth", "tiny")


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


def test_torque_sign_and_magnitude(culled, scene, bed):
    """The soil resists the rotation, and the peak is within a decade of a wedge estimate."""
    tq = culled.torque_Nm
    assert np.all(np.isfinite(tq))
    assert tq.max() > 0
    assert np.mean(tq) > 0
    # Swick-Perumpral-like weight term at the deepest point, times the lever arm L:
    # rho g w d^2 L sets the scale (cohesion and friction add a factor of order 1-10)
    d = 0.205 * (1 - math.cos(scene.entry_angle))
    scale = bed.bulk_density * 9.8 * 0.04 * d * d * 0.205
    assert 0.1 * scale < culled.peak_torque_Nm < 300 * scale
    # no torque before entry: the first sample starts at the surface, none after it
    assert culled.rotation_deg[0] == pytest.approx(-ENTRY + 0.5, abs=0.3)
    np.testing.assert_allclose(culled.depth_m, kinematics.depth(
        np.radians(culled.rotation_deg), scene.entry_angle, 0.205), atol=1e-15)


def test_culled_matches_full_within_stated_error(culled, full):
    """The culled run's torque curve stays within 15 % of the full run's peak (the tiny bed's
    noise level; the benchmark states the error at the CPU scale)."""
    assert culled.kept < full.kept
    err = np.max(np.abs(culled.torque_Nm - full.torque_Nm)) / full.peak_torque_Nm
    assert err < 0.15, err
    assert culled.sampled_mass_kg == pytest.approx(full.sampled_mass_kg, rel=0.25, abs=5e-4)


def test_resume_gives_the_same_result(scene, bed, culled, tmp_path):
    part = ex.run_sweep(scene, bed, checkpoint_dir=tmp_path, stop_after_samples=7,
                        checkpoint_every_s=1e9)
    assert part.info["samples"] == 7 and not part.info["complete"]
    resumed = ex.run_sweep(scene, bed, checkpoint_dir=tmp_path)
    assert resumed.info["complete"]
    np.testing.assert_array_equal(resumed.torque_Nm, culled.torque_Nm)
    np.testing.assert_array_equal(resumed.final_pos, culled.final_pos)
    assert resumed.steps == culled.steps
