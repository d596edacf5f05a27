"""Bed preparation pieces that need no dynamics: size distribution, counts, initial lattice."""

import math

import jax
import numpy as np
import pytest

from jaxregolith.scenes import bed


def test_radii_truncated_normal():
    spec = bed.BedSpec(0.05, 0.05, 0.03, radius_mean=1.5e-3, radius_std_rel=0.1, truncation=2.0)
    r = np.asarray(bed.sample_radii(jax.random.PRNGKey(0), 20000, spec))
    assert r.dtype == np.float64
    assert r.min() >= 1.5e-3 * 0.8 and r.max() <= 1.5e-3 * 1.2
    assert r.mean() == pytest.approx(1.5e-3, rel=2e-3)
    # std of a normal cut at 2 sigma is 0.8796 sigma
    assert r.std() == pytest.approx(0.1 * 1.5e-3 * 0.8796, rel=0.03)
    m3 = bed.truncated_normal_moments(1.5e-3, 1.5e-4, 2.0, 3)
    assert np.mean(r**3) == pytest.approx(m3, rel=5e-3)


def test_particle_count_matches_solid_fraction():
    spec = bed.BedSpec(0.1, 0.3, 0.075, radius_mean=1.5e-3, radius_std_rel=0.0)
    n = bed.particle_count(spec, 0.5256)
    assert n == round(0.5256 * 0.1 * 0.3 * 0.075 / (4 / 3 * math.pi * 1.5e-3**3))


def test_lattice_has_no_overlaps_and_fits_the_box():
    spec = bed.BedSpec(0.03, 0.02, 0.02, radius_mean=1.5e-3)
    n = 300
    r = bed.sample_radii(jax.random.PRNGKey(1), n, spec)
    x, top = bed.lattice_positions(jax.random.PRNGKey(2), n, spec)
    x = np.asarray(x)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(n)
    rr = np.asarray(r)
    assert np.all(d >= rr[:, None] + rr[None] - 1e-15)
    assert np.all(x[:, 0] > 0) and np.all(x[:, 0] < 0.03) and np.all(x[:, 1] < 0.02)
    assert np.all(x[:, 2] - rr >= 0) and np.all(x[:, 2] + rr <= top)


def test_spec_errors_name_the_parameter():
    with pytest.raises(ValueError, match="method"):
        bed.BedSpec(0.1, 0.1, 0.05, method="vibrate").validate()
    with pytest.raises(ValueError, match="particle_density"):
        bed.BedSpec(0.1, 0.1, 0.05, method="compaction").validate()
    with pytest.raises(ValueError, match="solid fraction"):
        bed.BedSpec(0.1, 0.1, 0.05, method="compaction", particle_density=1600.0).validate()
