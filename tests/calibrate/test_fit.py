"""Fitting: noise-free recovery for every solver, subsets, the fast path against the engine,
gradients (loss and implicit derivatives with respect to the data), compile counts, bad input."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxregolith.calibrate import (
    PARAMETERS,
    SolverOptions,
    fit,
    fit_arrays,
    loss,
    make_problem,
    model_torque,
    stack_curves,
    synthetic_curves,
)
from jaxregolith.calibrate.problem import to_physical, to_unconstrained
from jaxregolith.excavation import ModelConfig, response


def _rel_err(result, truth):
    p = np.asarray(result.arrays.p)
    return max(abs(p[i] - truth[n]) / abs(truth[n]) for i, n in enumerate(result.names))


@pytest.mark.parametrize("solver", ["lm", "jaxopt-lm", "optax-lbfgs"])
def test_noise_free_recovery_to_1e6(clean3, truth, solver):
    r = fit(clean3, PARAMETERS, solver=solver)
    assert r.success
    assert _rel_err(r, truth) <= 1e-6, r.report()
    assert r.identifiable


def test_adam_gets_close_but_is_a_first_order_baseline(clean3, truth):
    # Adam on order-one coordinates: 3000 steps reach ~1e-3, not the 1e-6 of the others.
    r = fit(clean3, PARAMETERS, solver="optax-adam", options=SolverOptions(max_iter=3000), n_starts=1)
    assert _rel_err(r, truth) <= 1e-2


def test_subset_fits_recover_and_use_fixed_values(soil, truth):
    one = synthetic_curves(soil, [30.0], noise_Nm=0.0)
    r = fit(one, "density,cohesion")  # friction_angle fixed at JLU-6 medium's 27.4 deg
    assert r.names == ("cohesion", "density")
    assert r.fixed["friction_angle"] == pytest.approx(27.4)
    assert _rel_err(r, truth) <= 1e-6 and r.identifiable
    r2 = fit(one, ["friction_angle"], fixed={"cohesion": 500.0, "density": 1350.0})
    assert abs(r2.estimates["friction_angle"] - 27.4) <= 27.4e-6


def test_separable_fast_path_equals_engine(noisy3, soil):
    cs = stack_curves(noisy3)
    t_fast = model_torque(ModelConfig(), soil.astype(None), cs)
    for i, c in enumerate(noisy3):
        t_ref = response(ModelConfig(), soil.astype(None), c.tool.astype(None), c.operation.astype(None),
                         jnp.asarray(c.theta)).torque
        np.testing.assert_allclose(np.asarray(t_fast[i]), np.asarray(t_ref), rtol=1e-12, atol=1e-15)


def test_generic_path_swick_perumpral_recovers(soil, truth):
    cfg = ModelConfig(model="swick-perumpral")
    curves = synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.0, n_points=60, config=cfg)
    r = fit(curves, PARAMETERS, config=cfg)
    assert _rel_err(r, truth) <= 1e-6


def test_loss_gradient_matches_finite_differences(noisy3):
    spec, prob = make_problem(noisy3, PARAMETERS)
    cs = stack_curves(noisy3)
    u = jnp.asarray([0.1, -0.3, 0.2])
    check_grads(lambda u: loss(spec, prob, cs, u), (u,), order=1, modes=["fwd", "rev"])
    check_grads(lambda t: loss(spec, prob, cs.with_torque(t), u), (cs.torque,), order=1,
                modes=["fwd", "rev"])


def test_implicit_derivative_of_the_estimate_with_respect_to_the_data(noisy3):
    spec, prob = make_problem(noisy3, PARAMETERS)
    cs = stack_curves(noisy3)
    opts = SolverOptions(tol=1e-13)
    direction = jnp.asarray(np.random.default_rng(0).standard_normal(cs.torque.shape)) * cs.mask
    w = jnp.asarray([1e-2, 1e2, 1e-2])  # order-one weights on (Pa, rad, kg/m^3)

    def f(eps):
        out = fit_arrays(spec, prob, cs.with_torque(cs.torque + eps * direction), options=opts, n_starts=1)
        return out.p @ w

    # reverse mode exercises the implicit JVP rule and its transpose (a separate forward-mode
    # check would cost one more compile of the whole fit for the same rule)
    g_rev = jax.grad(f)(0.0)
    h = 1e-4
    g_fd = (f(h) - f(-h)) / (2 * h)
    assert abs(g_rev - g_fd) <= 1e-5 * abs(g_fd)


def test_one_compile_per_shape(soil):
    a = synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=1)
    b = synthetic_curves(soil, [26.0, 31.0, 33.0], noise_Nm=0.05, seed=2)
    fit(a)
    n0 = fit_arrays._cache_size()
    fit(b)  # other data, other angles, same shapes: no new compile
    assert fit_arrays._cache_size() == n0
    # A shape no other test uses (the cache is shared by the whole session): one more compile.
    fit(synthetic_curves(soil, [25.0, 30.0], noise_Nm=0.02, seed=1, n_points=173))
    assert fit_arrays._cache_size() == n0 + 1


def test_reparametrisation_round_trip_and_bounds():
    lo, hi = jnp.asarray([0.0, 0.1]), jnp.asarray([10.0, 0.7])
    p = jnp.asarray([3.0, 0.5])
    np.testing.assert_allclose(to_physical(to_unconstrained(p, lo, hi), lo, hi), p, rtol=1e-14)
    big = to_physical(jnp.asarray([40.0, -40.0]), lo, hi)
    assert float(big[0]) <= 10.0 and float(big[1]) >= 0.1


def test_fit_is_float64_and_finite(noisy3):
    r = fit(noisy3)
    assert r.arrays.p.dtype == jnp.float64
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(r.arrays))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"free": "cohesion,porosity"}, r"unknown parameter 'porosity'; choose a subset of cohesion, friction_angle, density"),
        ({"free": ""}, "no parameter to fit"),
        ({"free": "cohesion,cohesion"}, "listed twice"),
        ({"bounds": {"friction_angle": (10.0, 60.0)}}, r"upper bound of friction_angle = 60 deg is outside the valid range \(0, 4\d\.\d\d\] deg"),
        ({"bounds": {"cohesion": (-5.0, 100.0)}}, r"lower bound of cohesion = -5 Pa is outside the valid range \[0, inf\) Pa"),
        ({"bounds": {"density": (2000.0, 1000.0)}}, "need lo < hi"),
        ({"free": "cohesion", "bounds": {"density": (1.0, 2.0)}}, "not fitted"),
        ({"free": "cohesion", "fixed": {"density": -3.0}}, r"density = -3 kg/m\^3 is outside the valid range"),
        ({"fixed": {"colour": 1.0}}, "unknown fixed parameter 'colour'"),
        ({"solver": "newton"}, "unknown solver 'newton'"),
    ],
)
def test_bad_configuration_errors(noisy3, kwargs, match):
    kw = dict(kwargs)
    free = kw.pop("free", PARAMETERS)
    with pytest.raises(ValueError, match=match):
        fit(noisy3, free, **kw)


def test_nan_in_data_is_rejected(soil):
    (c,) = synthetic_curves(soil, [30.0])
    t = c.torque.copy()
    t[17] = np.nan
    from jaxregolith.calibrate import TorqueCurve

    with pytest.raises(ValueError, match=r"torque\[17\] = nan is not finite"):
        TorqueCurve(c.theta, t, c.entry_angle, c.gravity, c.angular_speed, c.tool,
                    c.external_friction_angle, {}, label="x")


def test_too_few_samples(soil):
    (c,) = synthetic_curves(soil, [30.0], n_points=3)
    with pytest.raises(ValueError, match="3 samples cannot determine 3 parameters"):
        fit([c])
