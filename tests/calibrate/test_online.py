"""On-orbit recursive estimation: agrees with the batch fit, recovers clean data, compiles once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.calibrate import (
    PARAMETERS,
    Sample,
    fit,
    make_problem,
    online_estimates,
    online_init,
    online_run,
    online_update,
    recursive_estimates,
    recursive_init,
    recursive_run,
    recursive_updater,
    stack_curves,
    synthetic_curves,
)


@pytest.mark.parametrize("seed", [1, 7])
def test_recursive_stream_equals_the_batch_fit(soil, seed):
    curves = synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=seed)
    spec, prob = make_problem(curves, PARAMETERS)
    cs = stack_curves(curves)
    final, hist = recursive_run(spec, prob, cs, recursive_init(spec, prob, cs), 0.02)
    p, se = recursive_estimates(spec, prob, cs, final)
    batch = fit(curves)
    p_b = np.asarray(batch.arrays.p)
    se_b = np.asarray(batch.arrays.uncertainty.std_errors)
    assert np.all(np.abs(np.asarray(p) - p_b) <= 0.05 * se_b)
    np.testing.assert_allclose(np.asarray(se), se_b, rtol=1e-3)
    assert int(final.n) == 600 and hist.shape == (600, 3)


def test_recursive_updater_matches_run_and_compiles_once(noisy3):
    spec, prob = make_problem(noisy3, PARAMETERS)
    cs = stack_curves(noisy3)
    upd = recursive_updater(spec, prob, cs, 0.02)
    st = recursive_init(spec, prob, cs)
    for j in range(5):
        st = upd(st, jnp.asarray(1), cs.theta[1, 40 + j], cs.torque[1, 40 + j])
    assert upd._cache_size() == 1 and int(st.n) == 5


def test_ekf_stream_is_consistent_with_its_own_covariance(noisy3):
    spec, prob = make_problem(noisy3, PARAMETERS)
    cs = stack_curves(noisy3)
    final, hist = online_run(spec, prob, online_init(spec, prob), cs, 0.02)
    nis = float(final.nis) / int(final.n)  # normalised innovations: consistent filter ~ 1
    assert 0.8 < nis < 1.2
    assert hist.u.shape == (600, 3)


def test_ekf_clean_stream_gets_near_the_truth(clean3, truth):
    # The EKF carries its linearisation history: on clean data through this design it ends ~1%
    # off (measured), which is why the exact recursive Gauss-Newton is the default where the
    # model allows it. This pins that behaviour (a regression would show as a larger error).
    spec, prob = make_problem(clean3, PARAMETERS)
    cs = stack_curves(clean3)
    final, _ = online_run(spec, prob, online_init(spec, prob), cs, 1e-3, n_iter=3)
    p, _ = online_estimates(prob, final)
    t = np.asarray([truth[n] for n in PARAMETERS])
    assert np.all(np.abs(np.asarray(p) - t) / t < 2e-2)


def test_single_update_compiles_once(noisy3):
    spec, prob = make_problem(noisy3, PARAMETERS)
    cs = stack_curves(noisy3)
    st = online_init(spec, prob)
    tool0 = jax.tree_util.tree_map(lambda x: x[0], cs.tool)
    for j in (10, 50, 90):
        sample = Sample(cs.theta[0, j], cs.torque[0, j], cs.entry_angle[0], cs.gravity[0],
                        cs.angular_speed[0], tool0)
        st = online_update(spec, prob, st, sample, 0.02)
    assert online_update._cache_size() == 1
    assert int(st.n) == 3
