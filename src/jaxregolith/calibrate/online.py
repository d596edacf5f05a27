"""On-orbit mode: recursive estimation of the soil parameters as torque samples arrive.

Two estimators:

* :func:`recursive_update` (default for the paper model with the entry rake law): exact recursive
  Gauss-Newton. The paper's torque along a sweep is T1 d^2 + T2 d, so the least-squares cost of
  all samples so far is a function of a few per-sweep sums (sum d^2, d^3, d^4, d^2 T, d T, T^2).
  Each sample updates those sums in O(1) and a couple of warm-started Levenberg-Marquardt steps on
  the full accumulated problem follow, in O(m k^2) whatever the number of samples. After a sweep
  the estimate equals the batch fit's (up to the steps not yet taken); no linearisation history is
  carried, so an early wrong linearisation cannot bias it.
* :func:`online_update`, for any model: an iterated extended Kalman filter, described next. It
  carries its linearisation history, so it is path-dependent: through the three Earth sweeps
  (25/30/35 deg, in that order) it ended within 0.2 SE of the batch fit for one noise seed and
  9 SE away for another, and ~1% off on clean data (see tests/calibrate/test_online.py).

An iterated extended Kalman filter (IEKF) on the free parameters' unconstrained coordinates ``u``
(see :mod:`.problem`): the parameters are static, so the state model is ``u_k = u_{k-1}`` (plus an
optional random walk ``process_std`` to keep adapting), and each sample y = T(theta; p(u)) + e,
e ~ N(0, noise_std^2), updates the Gaussian belief N(m, P) by a few Gauss-Newton steps on

    (u - m)^T P^{-1} (u - m) + (y - T(theta; u))^2 / noise_std^2,

warm-started at the current mean (``n_iter = 1`` is the plain EKF). This is recursive Gauss-Newton:
after a whole data set its mean approximates the batch least-squares fit regularised by the prior,
and ``P`` its Gauss-Newton covariance. One update costs one forward-mode model evaluation per
iteration on a single sample and a k x k rank-one update: microseconds (see
``benchmarks/calibration.py``).

Functions: :func:`online_init`, :func:`online_update` (one sample, jit-compiled),
:func:`online_run` (a stream of samples through ``lax.scan``), :func:`online_estimates`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp

from jaxregolith import params
from jaxregolith.calibrate.curves import CurveSet
from jaxregolith.calibrate.normal import (
    dp_du,
    separable_normal,
    separable_residual_sums,
    to_physical,
    to_u,
    to_unconstrained,
)
from jaxregolith.calibrate.problem import FitSpec, Problem, curve_coefficients, soil_of
from jaxregolith.calibrate.solvers import small_solve
from jaxregolith.calibrate.uncertainty import gauss_newton
from jaxregolith.errors import InputError
from jaxregolith.excavation import is_separable, kinematics, response

__all__ = [
    "OnlineState",
    "Sample",
    "online_init",
    "online_update",
    "online_run",
    "online_estimates",
    "RecursiveState",
    "recursive_init",
    "recursive_update",
    "recursive_run",
    "recursive_estimates",
    "recursive_updater",
]

U_CLIP = 12.0  # |u| cap: sigmoid(12) = 1 - 6e-6 of the way to a bound


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class OnlineState:
    """Belief about the free parameters: mean ``u`` ``(k,)`` and covariance ``cov`` ``(k, k)`` in
    unconstrained coordinates, the number of samples ``n`` and the running sum of squared
    normalised innovations ``nis`` (about n for a consistent filter)."""

    u: jax.Array
    cov: jax.Array
    n: jax.Array
    nis: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Sample:
    """One torque sample: rotation angle [rad], torque [N m], and the sweep's operation/tool."""

    theta: jax.Array
    torque: jax.Array
    entry_angle: jax.Array
    gravity: jax.Array
    angular_speed: jax.Array
    tool: params.Tool


def online_init(spec: FitSpec, problem: Problem, prior_mean=None, prior_std_u: float = 1.5):
    """Initial belief: mean at ``prior_mean`` (``(k,)`` library units; default the centre of the
    bounds) and an isotropic ``prior_std_u`` in u (1.5 spans most of the bounds)."""
    dt = problem.lo.dtype
    if prior_mean is None:
        u0 = jnp.zeros(spec.k, dt)
    else:
        u0 = to_unconstrained(jnp.asarray(prior_mean, dt), problem.lo, problem.hi)
    if not prior_std_u > 0:
        raise InputError(f"prior_std_u = {prior_std_u} is outside the valid range (0, inf)")
    return OnlineState(
        u=u0,
        cov=jnp.eye(spec.k, dtype=dt) * prior_std_u**2,
        n=jnp.asarray(0, jnp.int32),
        nis=jnp.asarray(0.0, dt),
    )


def _predict(spec, problem, sample, u):
    p = to_physical(u, problem.lo, problem.hi)
    op = params.Operation(sample.entry_angle, sample.angular_speed, sample.gravity)
    return response(spec.config, soil_of(spec, problem, p), sample.tool, op, sample.theta).torque


def _update(spec, n_iter, problem, state, sample, noise_std, process_std):
    k = spec.k
    eye = jnp.eye(k, dtype=state.u.dtype)
    m = state.u
    cov = state.cov + (process_std**2) * eye
    r = noise_std**2

    def h(u):
        return _predict(spec, problem, sample, u)

    def gn_step(_, u):
        y_hat, hrow = h(u), jax.grad(h)(u)
        s = hrow @ cov @ hrow + r
        gain = cov @ hrow / s
        return m + gain * (sample.torque - y_hat - hrow @ (m - u))

    u = jax.lax.fori_loop(0, n_iter - 1, gn_step, m) if n_iter > 1 else m
    y_hat = h(u)
    hrow = jax.grad(h)(u)
    s = hrow @ cov @ hrow + r
    gain = cov @ hrow / s
    innov = sample.torque - y_hat - hrow @ (m - u)
    u_new = jnp.clip(m + gain * innov, -U_CLIP, U_CLIP)
    ikh = eye - jnp.outer(gain, hrow)
    cov_new = ikh @ cov @ ikh.T + r * jnp.outer(gain, gain)  # Joseph form: stays symmetric PSD
    cov_new = 0.5 * (cov_new + cov_new.T)
    return OnlineState(u=u_new, cov=cov_new, n=state.n + 1, nis=state.nis + innov * innov / s)


@partial(jax.jit, static_argnames=("spec", "n_iter"))
def online_update(
    spec: FitSpec,
    problem: Problem,
    state: OnlineState,
    sample: Sample,
    noise_std,
    process_std=0.0,
    n_iter: int = 2,
) -> OnlineState:
    """Fold one torque sample into the belief (iterated EKF, ``n_iter`` Gauss-Newton steps)."""
    if n_iter < 1:
        raise InputError(f"n_iter = {n_iter} is outside the valid range [1, inf)")
    return _update(spec, n_iter, problem, state, sample, noise_std, process_std)


@partial(jax.jit, static_argnames=("spec", "n_iter"))
def online_run(
    spec: FitSpec,
    problem: Problem,
    state: OnlineState,
    curves: CurveSet,
    noise_std,
    process_std=0.0,
    n_iter: int = 2,
):
    """Stream every real sample of ``curves`` (curve by curve, in sample order) through
    :func:`online_update` with ``lax.scan``. Returns ``(final_state, history)`` where
    ``history`` is the state after every sample (padding samples leave the state unchanged)."""
    m, n = curves.theta.shape
    rep = lambda x: jnp.repeat(x, n)  # noqa: E731
    samples = Sample(
        theta=curves.theta.reshape(-1),
        torque=curves.torque.reshape(-1),
        entry_angle=rep(curves.entry_angle),
        gravity=rep(curves.gravity),
        angular_speed=rep(curves.angular_speed),
        tool=jax.tree_util.tree_map(rep, curves.tool),
    )
    mask = curves.mask.reshape(-1) > 0

    def step(st, xs):
        sample, keep = xs
        new = _update(spec, n_iter, problem, st, sample, noise_std, process_std)
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), new, st)
        return st, st

    return jax.lax.scan(step, state, (samples, mask))


def online_estimates(problem: Problem, state: OnlineState):
    """Current estimates ``p`` ``(..., k)`` (library units) and standard errors (delta method
    through dp/du); works on a single state or a history from :func:`online_run`."""
    p = to_physical(state.u, problem.lo, problem.hi)
    var_u = jnp.diagonal(state.cov, axis1=-2, axis2=-1)
    return p, dp_du(state.u, problem.lo, problem.hi) * jnp.sqrt(var_u)


# ------------------------------------------------------------------------------------------------
# Exact recursive Gauss-Newton on accumulated sufficient statistics (separable models)
# ------------------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RecursiveState:
    """State of :func:`recursive_update`: current estimate ``u`` ``(k,)``, LM damping ``lam``, and
    per-curve sums over the samples so far: ``moments`` ``(m, 3)`` = (sum d^2, sum d^3, sum d^4),
    ``cross`` ``(m, 2)`` = (sum d^2 T, sum d T), ``tt`` ``(m,)`` = sum T^2, and the count ``n``."""

    u: jax.Array
    lam: jax.Array
    moments: jax.Array
    cross: jax.Array
    tt: jax.Array
    n: jax.Array
    u_prior: jax.Array


def _require_separable(spec):
    if not is_separable(spec.config):
        raise InputError(
            "recursive (sufficient-statistics) estimation needs a model whose torque is "
            "T1 d^2 + T2 d along the sweep: model 'paper' with rake_law 'entry' and failure_angle "
            f"'paper' or 'passive' (got {spec.config}); use online_update (EKF) instead"
        )


def recursive_init(spec: FitSpec, problem: Problem, design: CurveSet, prior_mean=None):
    """Empty sums for the ``m`` sweeps of ``design`` (its angles, gravities and tools; its torque
    values are not used) and the start ``u`` (default: centre of the bounds)."""
    _require_separable(spec)
    dt = problem.lo.dtype
    m = design.theta.shape[0]
    u0 = (
        jnp.zeros(spec.k, dt)
        if prior_mean is None
        else to_unconstrained(jnp.asarray(prior_mean, dt), problem.lo, problem.hi)
    )
    return RecursiveState(
        u=u0,
        lam=jnp.asarray(1e-2, dt),
        moments=jnp.zeros((m, 3), dt),
        cross=jnp.zeros((m, 2), dt),
        tt=jnp.zeros((m,), dt),
        n=jnp.asarray(0, jnp.int32),
        u_prior=u0,
    )


def _sums_normal(spec, problem, design, state, p):
    """(rss, A_p, g_p) of all samples so far, from the sums: the batch fit's separable normal
    equations (:func:`jaxregolith.calibrate.normal.separable_normal`) on accumulated sums."""

    def coef(q):
        t = curve_coefficients(spec.config, soil_of(spec, problem, q), design)
        return t, t

    (a, b), (t1, t2) = jax.jacfwd(coef, has_aux=True)(p)
    s2, s3, s4 = state.moments[:, 0], state.moments[:, 1], state.moments[:, 2]
    rss, r2, r1 = separable_residual_sums(
        t1, t2, s2, s3, s4, state.cross[:, 0], state.cross[:, 1], state.tt
    )
    amat, g = separable_normal(a, b, s2, s3, s4, r2, r1)
    return rss, amat, g


def _rgn_terms(spec, problem, design, state, u, noise_std, prior_std_u):
    """Cost 0.5 rss/sigma^2 + 0.5 |u - u_prior|^2/prior^2 from the sums, and its GN matrix and
    gradient in u."""
    rss, amat, g = _sums_normal(spec, problem, design, state, to_physical(u, problem.lo, problem.hi))
    w = 1.0 / noise_std**2
    wp = 1.0 / prior_std_u**2
    du = u - state.u_prior
    a_u, g_u = to_u(amat, g, dp_du(u, problem.lo, problem.hi))
    cost = 0.5 * w * jnp.maximum(rss, 0.0) + 0.5 * wp * jnp.sum(du * du)
    return cost, w * a_u + wp * jnp.eye(spec.k, dtype=u.dtype), w * g_u + wp * du, rss


def _rgn_update(spec, n_steps, problem, design, state, index, theta, torque, noise_std, prior_std_u):
    d = kinematics.depth(theta, design.entry_angle[index], design.tool.radius[index])
    d2 = d * d
    moments = state.moments.at[index].add(jnp.stack([d2, d2 * d, d2 * d2]))
    cross = state.cross.at[index].add(jnp.stack([d2 * torque, d * torque]))
    tt = state.tt.at[index].add(torque * torque)
    st = RecursiveState(state.u, state.lam, moments, cross, tt, state.n + 1, state.u_prior)

    def lm_step(_, carry):
        u, lam = carry
        cost, a, g, _ = _rgn_terms(spec, problem, design, st, u, noise_std, prior_std_u)
        step = small_solve(a + jnp.diag(lam * jnp.diag(a)), -g)
        u_t = jnp.clip(u + step, -U_CLIP, U_CLIP)
        cost_t = _rgn_terms(spec, problem, design, st, u_t, noise_std, prior_std_u)[0]
        ok = jnp.isfinite(cost_t) & (cost_t <= cost)
        return (
            jnp.where(ok, u_t, u),
            jnp.where(ok, jnp.maximum(lam / 3.0, 1e-9), jnp.minimum(lam * 4.0, 1e9)),
        )

    u, lam = jax.lax.fori_loop(0, n_steps, lm_step, (st.u, st.lam))
    return RecursiveState(u, lam, moments, cross, tt, st.n, st.u_prior)


@partial(jax.jit, static_argnames=("spec", "n_steps"))
def recursive_update(
    spec: FitSpec,
    problem: Problem,
    design: CurveSet,
    state: RecursiveState,
    index,
    theta,
    torque,
    noise_std,
    prior_std_u=3.0,
    n_steps: int = 2,
) -> RecursiveState:
    """Fold one sample (sweep ``index``, rotation ``theta`` [rad], ``torque`` [N m]) into the sums
    and take ``n_steps`` warm-started Levenberg-Marquardt steps on *all* samples so far (exact, in
    O(m k^2) per step whatever the number of samples), with a weak Gaussian prior on u
    (``prior_std_u``) that only matters while the data cannot yet determine the parameters."""
    return _rgn_update(spec, n_steps, problem, design, state, index, theta, torque, noise_std, prior_std_u)


@partial(jax.jit, static_argnames=("spec", "n_steps"))
def recursive_run(spec, problem, curves: CurveSet, state, noise_std, prior_std_u=3.0, n_steps: int = 2):
    """Stream every real sample of ``curves`` through :func:`recursive_update` (``lax.scan``);
    returns ``(final_state, history_of_u)``."""
    m, n = curves.theta.shape
    idx = jnp.repeat(jnp.arange(m), n)
    mask = curves.mask.reshape(-1) > 0

    def step(st, xs):
        i, th, t, keep = xs
        new = _rgn_update(spec, n_steps, problem, curves, st, i, th, t, noise_std, prior_std_u)
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), new, st)
        return st, st.u

    return jax.lax.scan(step, state, (idx, curves.theta.reshape(-1), curves.torque.reshape(-1), mask))


def recursive_estimates(spec: FitSpec, problem: Problem, design: CurveSet, state: RecursiveState):
    """Estimates ``p`` (library units) and Gauss-Newton standard errors sigma^2 (J^T J)^-1 with
    sigma^2 = rss/(n - k) from the sums (the batch fit's formula; the prior is left out)."""
    p = to_physical(state.u, problem.lo, problem.hi)
    rss, a_p, _ = _sums_normal(spec, problem, design, state, p)
    n = state.n.astype(p.dtype)
    sigma2 = jnp.maximum(rss, 0.0) / jnp.maximum(n - spec.k, 1.0)
    unc = gauss_newton(a_p, jnp.zeros(1, p.dtype), n, sigma2=sigma2)
    return p, unc.std_errors


def recursive_updater(
    spec: FitSpec,
    problem: Problem,
    design: CurveSet,
    noise_std: float,
    prior_std_u: float = 3.0,
    n_steps: int = 2,
):
    """A compiled ``update(state, index, theta, torque) -> state`` with the problem, the sweep
    design and the noise bound in (fewer arguments to pass per call: what a flight loop calls once
    per torque sample)."""
    _require_separable(spec)

    @jax.jit
    def update(state, index, theta, torque):
        return _rgn_update(
            spec, n_steps, problem, design, state, index, theta, torque, noise_std, prior_std_u
        )

    return update
