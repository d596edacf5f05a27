"""Least-squares solvers on the unconstrained coordinates ``u`` (see :mod:`.problem`).

All solvers minimise ``0.5 ||r(u, data)||^2`` and share one signature,
``solve(res_fn, u0, data, options) -> (u, iterations, converged)``; the fit runs them from a small
multi-start design (vmapped) and keeps the best. Choices (the ``solver`` argument):

* ``"lm"`` (default) -- a Levenberg-Marquardt written here in pure JAX (``lax.while_loop``, one
  forward-mode Jacobian per iteration, a k x k solve with k <= 3 free parameters). It is the
  fastest path, in particular for batched (vmapped) fits.
* ``"jaxopt-lm"`` -- jaxopt.LevenbergMarquardt.
* ``"optax-lbfgs"`` -- optax.lbfgs with its zoom line search.
* ``"optax-adam"`` -- optax.adam, a fixed number of steps; a first-order baseline, much slower
  to reach the precision of the others.

Whatever the solver, the fit is differentiable with respect to the data by the implicit function
theorem at the optimum (:func:`implicit_solution`, ``lax.custom_root`` on the gradient of the
loss), not by unrolling iterations: the solvers run on ``stop_gradient`` data and one implicit
step is attached to the chosen solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from jaxregolith.errors import InputError

SOLVERS = ("lm", "jaxopt-lm", "optax-lbfgs", "optax-adam")

__all__ = ["SOLVERS", "SolverOptions", "solve", "implicit_solution", "lm_solve", "small_solve", "start_design"]


@dataclass(frozen=True)
class SolverOptions:
    """Static solver settings.

    Attributes:
      max_iter: iteration cap (Adam: number of steps).
      tol: convergence tolerance (relative step in u, gradient norm, relative cost decrease).
      learning_rate: Adam's step size in u (order-one coordinates).
    """

    max_iter: int = 100
    tol: float = 1e-10
    learning_rate: float = 0.05

    def __post_init__(self):
        if self.max_iter < 1:
            raise InputError(f"max_iter = {self.max_iter} is outside the valid range [1, inf)")
        if not self.tol > 0:
            raise InputError(f"tol = {self.tol} is outside the valid range (0, inf)")
        if not self.learning_rate > 0:
            raise InputError(f"learning_rate = {self.learning_rate} is outside (0, inf)")


def _cost(r):
    return 0.5 * jnp.sum(r * r)


def lm_solve(res_fn, u0, data, options: SolverOptions, normal_fn=None):
    """Levenberg-Marquardt with Marquardt's diagonal scaling; ``(u, iterations, converged)``.

    ``normal_fn(u, data) -> (cost, J^T J, J^T r)``, if given, supplies the cost and the normal
    equations together
    (default: ``jax.jacfwd`` of ``res_fn``). Each iteration evaluates the residual and its forward-mode Jacobian at a trial point
    ``u + s`` with ``(J^T J + lam diag(J^T J)) s = -J^T r``; a step that lowers the cost is taken and
    ``lam`` shrinks (x 1/3), otherwise ``lam`` grows (x 4). Stops when a taken step is below
    ``tol (|u| + tol)``, both the predicted and the actual relative decrease of the cost are below ``tol``
    (MINPACK's ftol test, which also ends a walk along a flat valley), or ``max_iter`` is reached.
    """
    tol = options.tol

    def normal(u):
        if normal_fn is not None:
            return normal_fn(u, data)

        def f(v):
            r = res_fn(v, data)
            return r, r

        jac, r = jax.jacfwd(f, has_aux=True)(u)
        return _cost(r), jac.T @ jac, jac.T @ r

    c0, a0, g0 = normal(u0)
    dt = u0.dtype

    def cond(state):
        it, _, _, _, _, _, done = state
        return (it < options.max_iter) & ~done

    def body(state):
        it, u, a, g, cost, lam, _ = state
        diag = jnp.diag(a)
        diag = jnp.maximum(diag, 1e-12 * jnp.max(diag) + jnp.finfo(dt).tiny)
        step = small_solve(a + jnp.diag(lam * diag), -g)
        u_t = u + step
        cost_t, a_t, g_t = normal(u_t)
        ok = jnp.isfinite(cost_t) & (cost_t < cost)
        # MINPACK-style tests: relative step (xtol), actual and predicted relative reduction (ftol).
        small_step = jnp.sqrt(jnp.sum(step * step)) <= tol * (jnp.sqrt(jnp.sum(u * u)) + tol)
        predicted = -(g @ step + 0.5 * step @ (a @ step))
        actual = cost - jnp.where(jnp.isfinite(cost_t), cost_t, jnp.inf)
        flat = (predicted <= tol * cost) & (jnp.abs(actual) <= tol * cost) & (lam < 1.0)
        done = small_step | flat | (cost <= jnp.finfo(dt).tiny)
        u = jnp.where(ok, u_t, u)
        a = jnp.where(ok, a_t, a)
        g = jnp.where(ok, g_t, g)
        cost = jnp.where(ok, cost_t, cost)
        lam = jnp.where(ok, jnp.maximum(lam / 3.0, 1e-12), jnp.minimum(lam * 4.0, 1e12))
        return it + 1, u, a, g, cost, lam, done

    state0 = (
        jnp.asarray(0),
        u0,
        a0,
        g0,
        c0,
        jnp.asarray(1e-3, dt),
        jnp.asarray(False),
    )
    it, u, _, _, _, _, done = jax.lax.while_loop(cond, body, state0)
    return u, it, done


def small_solve(a, b):
    """Solve ``a x = b`` for a small symmetric positive-definite ``(k, k)`` matrix by an unrolled
    Cholesky factorisation written in jnp (no LAPACK call: it vectorises under vmap, where batched
    LAPACK on CPU loops over tiny matrices). ``k`` is static (1-3 here)."""
    k = a.shape[-1]
    ell = [[None] * k for _ in range(k)]
    for i in range(k):
        for j in range(i + 1):
            s = a[i, j] - sum((ell[i][m] * ell[j][m] for m in range(j)), start=jnp.zeros_like(a[i, j]))
            if i == j:
                ell[i][j] = jnp.sqrt(jnp.maximum(s, jnp.finfo(a.dtype).tiny))
            else:
                ell[i][j] = s / ell[j][j]
    y = [None] * k
    for i in range(k):
        y[i] = (b[i] - sum((ell[i][m] * y[m] for m in range(i)), start=jnp.zeros_like(b[i]))) / ell[i][i]
    x = [None] * k
    for i in reversed(range(k)):
        x[i] = (y[i] - sum((ell[m][i] * x[m] for m in range(i + 1, k)), start=jnp.zeros_like(b[i]))) / ell[i][i]
    return jnp.stack(x)


def _lbfgs_solve(res_fn, u0, data, options: SolverOptions, normal_fn=None):
    del normal_fn
    # optax's linesearch internals mix weak and strong float types; standard promotion, locally.
    with jax.numpy_dtype_promotion("standard"):
        fun = lambda u: _cost(res_fn(u, data))  # noqa: E731
        opt = optax.lbfgs()
        value_and_grad = optax.value_and_grad_from_state(fun)

        def step(carry):
            u, state = carry
            value, grad = value_and_grad(u, state=state)
            updates, state = opt.update(grad, state, u, value=value, grad=grad, value_fn=fun)
            return optax.apply_updates(u, updates), state

        def cond(carry):
            _, state = carry
            count = optax.tree_utils.tree_get(state, "count")
            grad = optax.tree_utils.tree_get(state, "grad")
            err = optax.tree_utils.tree_norm(grad)
            return (count == 0) | ((count < options.max_iter) & (err >= options.tol))

        u, state = jax.lax.while_loop(cond, step, (u0, opt.init(u0)))
        count = optax.tree_utils.tree_get(state, "count")
        return u, jnp.asarray(count), count < options.max_iter


def _adam_solve(res_fn, u0, data, options: SolverOptions, normal_fn=None):
    del normal_fn
    with jax.numpy_dtype_promotion("standard"):
        fun = lambda u: _cost(res_fn(u, data))  # noqa: E731
        opt = optax.adam(options.learning_rate)

        def step(_, carry):
            u, state = carry
            grad = jax.grad(fun)(u)
            updates, state = opt.update(grad, state, u)
            return optax.apply_updates(u, updates), state

        u, _ = jax.lax.fori_loop(0, options.max_iter, step, (u0, opt.init(u0)))
        grad = jax.grad(fun)(u)
        return u, jnp.asarray(options.max_iter), jnp.max(jnp.abs(grad)) < jnp.sqrt(options.tol)


def implicit_solution(res_fn, u_star, data):
    """Attach implicit derivatives to a solution: returns ``u_star`` (unchanged in value) whose
    derivatives with respect to ``data`` follow the implicit function theorem at the optimum,
    du*/d(data) = -H^{-1} d(grad_u L)/d(data) with H the k x k Hessian of the loss, via
    ``lax.custom_root`` (the solver's iterations are never differentiated; the solve should be run
    on ``lax.stop_gradient(data)``)."""

    def grad_loss(u):
        return jax.grad(lambda v: _cost(res_fn(v, data)))(u)

    def tangent_solve(g, y):
        h = jax.jacobian(g)(y)  # the k x k Hessian of the loss (g is linear)
        return jnp.linalg.solve(h, y)

    return jax.lax.custom_root(
        grad_loss, jax.lax.stop_gradient(u_star), lambda _f, x0: x0, tangent_solve
    )


def _jaxopt_lm(res_fn, u0, data, options, normal_fn=None):
    del normal_fn  # jaxopt computes its own Jacobian
    # Deferred on purpose: importing jaxopt costs ~0.5 s and prints a DeprecationWarning (it is
    # unmaintained), so only a fit that asks for this solver pays for it.
    from jaxregolith.calibrate import _jaxopt_backend

    return _jaxopt_backend.levenberg_marquardt(
        res_fn, u0, data, max_iter=options.max_iter, tol=options.tol
    )


_IMPL = {
    "lm": lm_solve,
    "jaxopt-lm": _jaxopt_lm,
    "optax-lbfgs": _lbfgs_solve,
    "optax-adam": _adam_solve,
}


def solve(solver: str, res_fn, u0, data, options: SolverOptions = SolverOptions(), normal_fn=None):
    """Run the named solver (see the module docstring); ``(u, iterations, converged)``.

    Not differentiable itself (loops): differentiate the fit through :func:`implicit_solution`."""
    if solver not in _IMPL:
        raise InputError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return _IMPL[solver](res_fn, u0, data, options, normal_fn)


def _halton(i: int, base: int) -> float:
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def start_design(k: int, n_starts: int):
    """A small space-filling design of ``n_starts`` points in the unit box ``(0, 1)^k``: the
    centre, then Halton points (bases 2, 3, 5) mapped into [0.15, 0.85]. Python floats, shape
    ``(n_starts, k)`` as nested lists (made once per compile)."""
    if n_starts < 1:
        raise InputError(f"n_starts = {n_starts} is outside the valid range [1, inf)")
    bases = (2, 3, 5)[:k]
    pts = [[0.5] * k]
    for i in range(1, n_starts):
        pts.append([0.15 + 0.7 * _halton(i, b) for b in bases])
    return pts
