"""Every use of jaxopt in jaxregolith lives here (jaxopt is unmaintained upstream; swap this file).

jaxopt's internals mix weakly and strongly typed floats in ways that JAX's *strict* dtype
promotion (which the test suite enables to catch hidden casts in our own code) rejects, so the
calls below run under ``jax.numpy_dtype_promotion('standard')``, locally and only here. All our
inputs are float64 (or all float32), so standard promotion changes no dtype in practice.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jaxopt

__all__ = ["levenberg_marquardt"]


def levenberg_marquardt(res_fn, u0, data, *, max_iter: int, tol: float):
    """Minimise 0.5 ||res_fn(u, data)||^2 with jaxopt.LevenbergMarquardt.

    Returns ``(u, iterations, converged)``. jaxopt's own implicit differentiation is off: the fit
    attaches one implicit-function step for every solver alike
    (:func:`jaxregolith.calibrate.solvers.implicit_solution`).
    """
    # jaxopt stops on the gradient norm; compiled, its rounding floor on our order-one scaled cost
    # is ~1e-10 (measured: with tol = 1e-10 it ran to max_iter at the optimum), so its tolerance is
    # floored at 1e-8 (parameter error ~1e-10 relative; the recovery test checks 1e-6).
    tol = max(tol, 1e-8)
    with jax.numpy_dtype_promotion("standard"):
        solver = jaxopt.LevenbergMarquardt(
            residual_fun=res_fn,
            maxiter=max_iter,
            tol=tol,
            xtol=tol,
            gtol=tol,
            implicit_diff=False,
            jit=True,
        )
        sol, state = solver.run(u0, data)
        iters = jnp.asarray(state.iter_num)
        converged = iters < max_iter
    return sol, iters, converged
