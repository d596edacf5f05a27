"""Least-squares solvers on the unconstrained coordinates ``u`` (see :mod:`.problem`).

All solvers minimise ``0.5 ||r(u, data)||^2`` and share one signature,
``solve(res_fn, u0, data, options) -> (u, iterations, converged)``; the fit runs them from a small
multi-start design (vmapped) and keeps the best. Choices (the ``solver`` argument):

* ``"lm"`` (default) -- a Levenberg-Marquardt written here in pure JAX (``lax.while_loop``, one
  forward-mode Jacobian per iteration, a k x k solve with k <= 3 free parameters). It is the
  fastest path, in particular for batched (vmapped) fits; differentiable with respect to the data
  by the implicit function theorem (``lax.custom_root`` on the gradient of the loss), not by
  unrolling iterations.
* ``"jaxopt-lm"`` -- jaxopt.LevenbergMarquardt (implicit differentiation by jaxopt).
* ``"optax-lbfgs"`` -- optax.lbfgs with its zoom line search (implicit differentiation as for
  ``"lm"``).
* ``"optax-adam"`` -- optax.adam, a fixed number of steps; a first-order baseline, much slower
  to reach the precision of the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax

SOLVERS = ("lm", "jaxopt-lm", "optax-lbfgs", "optax-adam")

__all__ = ["SOLVERS", "SolverOptions", "solve", "lm_solve", "start_design"]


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
            raise ValueError(f"max_iter = {self.max_iter} is outside the valid range [1, inf)")
        if not self.tol > 0:
            raise ValueError(f"tol = {self.tol} is outside the valid range (0, inf)")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate = {self.learning_rate} is outside (0, inf)")


def _cost(r):
    return 0.5 * jnp.sum(r * r)


def lm_solve(res_fn, u0, data, options: SolverOptions):
    """Levenberg-Marquardt with Marquardt's diagonal scaling; ``(u, iterations, converged)``.

    Each iteration evaluates the residual and its forward-mode Jacobian at a trial point
    ``u + s`` with ``(J^T J + lam diag(J^T J)) s = -J^T r``; a step that lowers the cost is taken and
    ``lam`` shrinks (x 1/3), otherwise ``lam`` grows (x 4). Stops when a taken step is below
    ``tol (|u| + tol)``, the cost falls by less than ``tol^2`` relative (a floor for flat valleys),
    the gradient is below ``tol``, or ``max_iter`` is reached.
    """
    tol = options.tol

    def rj(u):
        def f(v):
            r = res_fn(v, data)
            return r, r

        jac, r = jax.jacfwd(f, has_aux=True)(u)
        return r, jac

    r0, j0 = rj(u0)
    dt = u0.dtype
    k = u0.shape[0]
    eye = jnp.eye(k, dtype=dt)

    def cond(state):
        it, _, _, _, _, _, done = state
        return (it < options.max_iter) & ~done

    def body(state):
        it, u, r, jac, cost, lam, _ = state
        a = jac.T @ jac
        g = jac.T @ r
        diag = jnp.diag(a)
        diag = jnp.maximum(diag, 1e-12 * jnp.max(diag) + jnp.finfo(dt).tiny)
        step = jnp.linalg.solve(a + lam * diag * eye, -g)
        u_t = u + step
        r_t, jac_t = rj(u_t)
        cost_t = _cost(r_t)
        ok = jnp.isfinite(cost_t) & (cost_t < cost)
        small_step = jnp.sqrt(jnp.sum(step * step)) <= tol * (jnp.sqrt(jnp.sum(u * u)) + tol)
        flat = (cost - cost_t) <= (tol * tol) * cost
        tiny_grad = jnp.max(jnp.abs(g)) <= tol * tol
        done = (ok & (small_step | flat)) | tiny_grad | (cost <= jnp.finfo(dt).tiny)
        u = jnp.where(ok, u_t, u)
        r = jnp.where(ok, r_t, r)
        jac = jnp.where(ok, jac_t, jac)
        cost = jnp.where(ok, cost_t, cost)
        lam = jnp.where(ok, jnp.maximum(lam / 3.0, 1e-12), jnp.minimum(lam * 4.0, 1e12))
        return it + 1, u, r, jac, cost, lam, done

    state0 = (
        jnp.asarray(0),
        u0,
        r0,
        j0,
        _cost(r0),
        jnp.asarray(1e-3, dt),
        jnp.asarray(False),
    )
    it, u, _, _, _, _, done = jax.lax.while_loop(cond, body, state0)
    return u, it, done


def _lbfgs_solve(res_fn, u0, data, options: SolverOptions):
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


def _adam_solve(res_fn, u0, data, options: SolverOptions):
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


def _implicit(raw_solve):
    """Wrap a solver so that derivatives with respect to ``data`` follow the implicit function
    theorem at the optimum (grad_u L(u*, data) = 0), via ``lax.custom_root``; the iterations are
    not differentiated."""

    def wrapped(res_fn, u0, data, options):
        def grad_loss(u):
            return jax.grad(lambda v: _cost(res_fn(v, data)))(u)

        def inner(_f, x0):
            u, it, ok = raw_solve(res_fn, x0, data, options)
            return u, (it, ok)

        def tangent_solve(g, y):
            h = jax.jacobian(g)(y)  # the k x k Hessian of the loss (g is linear)
            return jnp.linalg.solve(h, y)

        u, (it, ok) = jax.lax.custom_root(grad_loss, u0, inner, tangent_solve, has_aux=True)
        return u, it, ok

    return wrapped


def _jaxopt_lm(res_fn, u0, data, options):
    from jaxregolith.calibrate import _jaxopt_backend

    return _jaxopt_backend.levenberg_marquardt(
        res_fn, u0, data, max_iter=options.max_iter, tol=options.tol
    )


_IMPL = {
    "lm": _implicit(lm_solve),
    "jaxopt-lm": _jaxopt_lm,
    "optax-lbfgs": _implicit(_lbfgs_solve),
    "optax-adam": _implicit(_adam_solve),
}


def solve(solver: str, res_fn, u0, data, options: SolverOptions = SolverOptions()):
    """Run the named solver (see the module docstring); ``(u, iterations, converged)``."""
    if solver not in _IMPL:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return _IMPL[solver](res_fn, u0, data, options)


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
        raise ValueError(f"n_starts = {n_starts} is outside the valid range [1, inf)")
    bases = (2, 3, 5)[:k]
    pts = [[0.5] * k]
    for i in range(1, n_starts):
        pts.append([0.15 + 0.7 * _halton(i, b) for b in bases])
    return pts
