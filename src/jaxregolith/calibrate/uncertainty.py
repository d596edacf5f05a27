"""Gauss-Newton uncertainty and identifiability of a least-squares fit.

At the estimate p^ with unscaled residuals r [N m] and Jacobian J = dr/dp (library units), n real
samples and k free parameters:

    sigma^2 = ||r||^2 / (n - k),     Cov = sigma^2 (J^T J)^{-1},     SE_i = sqrt(Cov_ii),
    Corr_ij = Cov_ij / (SE_i SE_j).

Identifiability is judged on the *column-scaled* normal matrix C = D^{-1/2} J^T J D^{-1/2}
(D = diag J^T J), which does not depend on units. Its condition number cond(C) = lam_max/lam_min
(= cond(J D^{-1/2})^2) is reported as ``condition_number``; its eigenvector of the smallest
eigenvalue is the parameter combination the data determine worst. A numerically singular C
(lam_min < 1e-13 lam_max in float64) means the data cannot separate the parameters at all: its
inverse is then taken with that eigenvalue floored, so the standard errors are finite but huge,
and ``identifiable`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

__all__ = ["Uncertainty", "gauss_newton", "SINGULAR_RCOND", "POOR_COND", "HIGH_CORRELATION"]

# Relative eigenvalue below which the scaled normal matrix counts as singular (float64).
SINGULAR_RCOND = 1e-13
# Thresholds of the "poorly identified" warning (see identifiability_warnings in .fit).
POOR_COND = 1e4
HIGH_CORRELATION = 0.95


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Uncertainty:
    """Gauss-Newton uncertainty at an estimate (library units: friction angle in rad).

    Attributes:
      sigma2: residual variance estimate [N^2 m^2].
      covariance: ``(k, k)``; std_errors: ``(k,)``; correlation: ``(k, k)``.
      condition_number: cond of the column-scaled J^T J (capped at 1/SINGULAR_RCOND).
      eigenvalues, eigenvectors: of the column-scaled J^T J (ascending; columns are vectors).
      jacobian_norms: sqrt(diag J^T J), the scale of each column [N m per unit].
    """

    sigma2: jax.Array
    covariance: jax.Array
    std_errors: jax.Array
    correlation: jax.Array
    condition_number: jax.Array
    eigenvalues: jax.Array
    eigenvectors: jax.Array
    jacobian_norms: jax.Array


def gauss_newton(a, r, n_samples, sigma2=None) -> Uncertainty:
    """Uncertainty from the normal matrix ``a = J^T J`` ``(k, k)`` and the ``(N,)`` residuals of a
    fit (padding entries are zero). ``sigma2`` overrides the residual-variance estimate (e.g. a
    known noise level)."""
    k = a.shape[-1]
    dnorm = jnp.sqrt(jnp.maximum(jnp.diag(a), jnp.finfo(a.dtype).tiny))
    c = a / jnp.outer(dnorm, dnorm)
    w, v = jnp.linalg.eigh(c)
    w_max = jnp.maximum(w[-1], jnp.finfo(a.dtype).tiny)
    w_floor = jnp.maximum(w, SINGULAR_RCOND * w_max)
    c_inv = (v / w_floor) @ v.T
    if sigma2 is None:
        dof = jnp.maximum(n_samples - k, 1.0)
        sigma2 = jnp.sum(r * r) / dof
    cov = sigma2 * c_inv / jnp.outer(dnorm, dnorm)
    se = jnp.sqrt(jnp.diag(cov))
    corr = cov / jnp.outer(se, se)
    return Uncertainty(
        sigma2=jnp.asarray(sigma2, a.dtype),
        covariance=cov,
        std_errors=se,
        correlation=corr,
        condition_number=w_max / w_floor[0],
        eigenvalues=w,
        eigenvectors=v,
        jacobian_norms=dnorm,
    )
