"""On-orbit mode: recursive estimation of the soil parameters as torque samples arrive.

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
from jaxregolith.calibrate.problem import FitSpec, Problem, soil_of, to_physical, to_unconstrained
from jaxregolith.excavation import response

__all__ = ["OnlineState", "Sample", "online_init", "online_update", "online_run", "online_estimates"]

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
        raise ValueError(f"prior_std_u = {prior_std_u} is outside the valid range (0, inf)")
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
        raise ValueError(f"n_iter = {n_iter} is outside the valid range [1, inf)")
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
    s = jax.nn.sigmoid(state.u)
    dpdu = (problem.hi - problem.lo) * s * (1.0 - s)
    var_u = jnp.diagonal(state.cov, axis1=-2, axis2=-1)
    return p, dpdu * jnp.sqrt(var_u)
