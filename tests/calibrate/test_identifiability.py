"""What one Earth ground test can determine, and what other entry angles or gravities add;
profile likelihoods and predictions with bands."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.calibrate import PARAMETERS, fit, predict, profile, synthetic_curves
from jaxregolith.calibrate.prediction import predict_arrays as _predict_arrays

from jaxregolith import params


def test_one_curve_cannot_separate_three_parameters(soil):
    r = fit(synthetic_curves(soil, [30.0], noise_Nm=0.02, seed=3))
    assert not r.identifiable
    assert any(w.startswith("NOT IDENTIFIABLE") and "one entry angle" in w for w in r.warnings)
    # the undetermined combination involves friction with cohesion/density
    wd = r.weakest_direction()
    assert abs(wd["friction_angle"]) > 0.5


def test_earth_and_moon_at_one_angle_still_cannot_fix_friction(soil):
    # g multiplies only the density term, whose phi-dependence is the same at both gravities.
    r = fit(synthetic_curves(soil, [30.0, 30.0], ["earth", "moon"], noise_Nm=0.02, seed=3))
    assert not r.identifiable


def test_three_entry_angles_separate_them(soil):
    r = fit(synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=3))
    assert r.identifiable
    assert not any(w.startswith("NOT IDENTIFIABLE") for w in r.warnings)
    assert r.condition_number < 1e4


def test_moon_curves_sharpen_cohesion(soil):
    # with friction known, one Earth curve fits c and gamma; adding the same sweep on the Moon,
    # where the cohesion share of the torque is several times larger, shrinks SE(c).
    fx = {"friction_angle": 27.4}
    earth = fit(synthetic_curves(soil, [30.0], noise_Nm=0.02, seed=4), "cohesion,density", fixed=fx)
    both = fit(synthetic_curves(soil, [30.0, 30.0], ["earth", "moon"], noise_Nm=0.02, seed=4),
               "cohesion,density", fixed=fx)
    assert earth.identifiable and both.identifiable
    assert both.std_errors["cohesion"] < 0.75 * earth.std_errors["cohesion"]
    assert abs(both.correlation["cohesion"]["density"]) < abs(earth.correlation["cohesion"]["density"])


def test_profile_intervals(soil):
    r = fit(synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=5))
    for n in PARAMETERS:
        pr = profile(r, n, n_grid=15)
        lo, hi = pr.interval
        assert lo is not None and hi is not None and lo < pr.estimate < hi
        w_prof, w_gn = hi - lo, 2 * 1.96 * r.std_errors[n]
        assert abs(w_prof / w_gn - 1) < 0.1  # nearly linear problem: profile ~ Wald interval
        assert np.min(pr.delta_chi2) > -1e-6
    one = fit(synthetic_curves(soil, [30.0], noise_Nm=0.02, seed=5))
    pr = profile(one, "friction_angle", n_grid=9)
    assert None in pr.interval  # flat profile: runs into a bound


def test_prediction_band_is_the_delta_method(soil):
    r = fit(synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=6))
    pr = predict(r, gravity="moon", entry_angle_deg=30.0, n_points=41)
    assert pr.gravity == pytest.approx(1.633)
    # finite-difference propagation of the covariance gives the same variance
    tool = params.shovel_preset(None)
    op = params.Operation(np.radians(30.0), np.radians(10.0), 1.633).astype(None)
    theta = jnp.asarray(pr.theta)
    p = r.arrays.p
    cov = np.asarray(r.arrays.uncertainty.covariance)
    h = 1e-6 * np.maximum(np.abs(np.asarray(p)), 1.0)
    cols = []
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = h[i]
        tp, _ = _predict_arrays(r.spec, r.problem, p + dp, cov, op, tool, theta)
        tm, _ = _predict_arrays(r.spec, r.problem, p - dp, cov, op, tool, theta)
        cols.append((np.asarray(tp) - np.asarray(tm)) / (2 * h[i]))
    g = np.stack(cols, axis=1)
    se_fd = np.sqrt(np.einsum("ni,ij,nj->n", g, cov, g))
    np.testing.assert_allclose(pr.se, se_fd, rtol=1e-5, atol=1e-12)
    assert np.all(pr.upper >= pr.torque) and np.all(pr.lower <= pr.torque)
    # and the predicted curve at the true parameters lies inside the band for this seed
    # (a 95% band; the check uses the band's peak region only, where the band is widest)
    true_t, _ = _predict_arrays(r.spec, r.problem, jnp.asarray([500.0, np.radians(27.4), 1350.0]),
                                cov, op, tool, theta)
    i = int(np.argmax(pr.torque))
    assert pr.lower[i] <= float(true_t[i]) <= pr.upper[i]


def test_profile_of_a_one_parameter_fit(soil):
    r = fit(synthetic_curves(soil, [30.0], noise_Nm=0.02, seed=8), "friction_angle",
            fixed={"cohesion": 500.0, "density": 1350.0})
    pr = profile(r, "friction_angle", n_grid=9)
    lo, hi = r.ci95["friction_angle"]
    assert abs(pr.interval[0] - lo) < 0.05 * (hi - lo) and abs(pr.interval[1] - hi) < 0.05 * (hi - lo)
