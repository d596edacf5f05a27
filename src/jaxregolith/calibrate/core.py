"""The compiled fit: multi-start least squares on the scaled residuals, on arrays only.

* :func:`fit_arrays` -- one data set, jit-compiled; differentiable with respect to the data
  through the solver's implicit differentiation.
* :func:`fit_batch` -- many independent data sets on one design (same angles, operations), one
  vmapped, jit-compiled call; outputs carry a leading batch axis.
* :func:`fit_core` -- the traceable body both compile (also used by the profile likelihood).

Compiled functions take the static :class:`~jaxregolith.calibrate.problem.FitSpec`, solver name
and options as static arguments and everything else as arrays, so a new data set of the same
shapes never recompiles. :func:`jaxregolith.calibrate.fit` is the checked, user-facing version.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp

from jaxregolith.calibrate import solvers
from jaxregolith.calibrate.curves import CurveSet
from jaxregolith.calibrate.normal import dp_du, to_physical, to_u
from jaxregolith.calibrate.problem import (
    FitSpec,
    Problem,
    residuals,
    residuals_and_normal,
    torque_scale,
)
from jaxregolith.calibrate.uncertainty import Uncertainty, gauss_newton

__all__ = ["FitArrays", "fit_arrays", "fit_batch", "fit_core", "loss", "start_points"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class FitArrays:
    """Array outputs of a fit (library units; leading batch axis for :func:`fit_batch`).

    Attributes:
      p: ``(k,)`` estimates; u: the unconstrained coordinates of ``p``.
      rss: residual sum of squares [N^2 m^2]; rms: sqrt(rss / n) [N m]; n: real samples.
      iterations, converged: of the best start; start_costs: ``(n_starts,)`` final scaled cost of
        every start (spread = several local minima or a flat valley).
      uncertainty: :class:`~jaxregolith.calibrate.uncertainty.Uncertainty` at ``p``.
    """

    p: jax.Array
    u: jax.Array
    rss: jax.Array
    rms: jax.Array
    n: jax.Array
    iterations: jax.Array
    converged: jax.Array
    start_costs: jax.Array
    uncertainty: Uncertainty


def _scaled_residual_fn(spec: FitSpec):
    def res_fn(u, data):
        problem, curves = data
        p = to_physical(u, problem.lo, problem.hi)
        return residuals(spec, problem, curves, p) / torque_scale(curves)

    return res_fn


def _scaled_normal_fn(spec: FitSpec):
    """(cost, A_u, g_u) on the scaled residuals in u (:func:`~jaxregolith.calibrate.normal.to_u`
    with the chain factor dp/du and the torque scale)."""

    def normal_fn(u, data):
        problem, curves = data
        p = to_physical(u, problem.lo, problem.hi)
        r, a, g = residuals_and_normal(spec, problem, curves, p)
        scale = torque_scale(curves)
        a_u, g_u = to_u(a, g, dp_du(u, problem.lo, problem.hi), scale)
        return 0.5 * jnp.sum(r * r) / (scale * scale), a_u, g_u

    return normal_fn


def loss(spec: FitSpec, problem: Problem, curves: CurveSet, u):
    """The fit's objective 0.5 ||r(u)||^2 on the scaled residuals (differentiable in u and data)."""
    r = _scaled_residual_fn(spec)(u, (problem, curves))
    return 0.5 * jnp.sum(r * r)


def start_points(k: int, n_starts: int, dtype):
    """The multi-start design (:func:`~jaxregolith.calibrate.solvers.start_design`) in u."""
    z = jnp.asarray(solvers.start_design(k, n_starts), dtype)
    return jnp.log(z) - jnp.log1p(-z)


def fit_core(spec, solver, options, problem, curves, u_starts) -> FitArrays:
    """Run ``solver`` from every start in ``u_starts`` ``(n_starts, k)`` (vmapped), keep the
    lowest cost, attach implicit derivatives and the Gauss-Newton uncertainty. Traceable."""
    res_fn = _scaled_residual_fn(spec)
    normal_fn = _scaled_normal_fn(spec)
    data = (problem, curves)
    data_ng = jax.lax.stop_gradient(data)
    us, its, oks = jax.vmap(
        lambda u0: solvers.solve(solver, res_fn, u0, data_ng, options, normal_fn=normal_fn)
    )(u_starts)
    costs = jax.vmap(lambda u: 0.5 * jnp.sum(res_fn(u, data_ng) ** 2))(us)
    costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
    best = jnp.argmin(costs)
    u = solvers.implicit_solution(res_fn, us[best], data)
    p = to_physical(u, problem.lo, problem.hi)
    r, a, _ = residuals_and_normal(spec, problem, curves, p)
    n = curves.n_samples
    rss = jnp.sum(r * r)
    return FitArrays(
        p=p,
        u=u,
        rss=rss,
        rms=jnp.sqrt(rss / n),
        n=n,
        iterations=its[best],
        converged=oks[best] & jnp.isfinite(costs[best]),
        start_costs=costs,
        uncertainty=gauss_newton(a, r, n),
    )


@partial(jax.jit, static_argnames=("spec", "solver", "options", "n_starts"))
def fit_arrays(
    spec: FitSpec,
    problem: Problem,
    curves: CurveSet,
    *,
    solver: str = "lm",
    options: solvers.SolverOptions = solvers.SolverOptions(),
    n_starts: int = 4,
) -> FitArrays:
    """The compiled fit on arrays (see :func:`jaxregolith.calibrate.fit` for the checked,
    user-facing version).

    Differentiable with respect to ``curves.torque`` (and any other array input) through the
    solver's implicit differentiation.
    """
    u_starts = start_points(spec.k, n_starts, problem.lo.dtype)
    return fit_core(spec, solver, options, problem, curves, u_starts)


@partial(jax.jit, static_argnames=("spec", "solver", "options", "n_starts"))
def fit_batch(
    spec: FitSpec,
    problem: Problem,
    curves: CurveSet,
    torques,
    *,
    solver: str = "lm",
    options: solvers.SolverOptions = solvers.SolverOptions(),
    n_starts: int = 1,
) -> FitArrays:
    """Fit ``B`` independent data sets that share ``curves``' design (angles, operations, mask):
    ``torques`` has shape ``(B, m, n_max)``. One vmapped, compiled call; outputs have a leading
    ``B`` axis. ``n_starts`` defaults to 1 (the centre of the bounds) for speed."""
    u_starts = start_points(spec.k, n_starts, problem.lo.dtype)
    one = lambda t: fit_core(spec, solver, options, problem, curves.with_torque(t), u_starts)  # noqa: E731
    return jax.vmap(one)(torques)
