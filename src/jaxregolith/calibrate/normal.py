"""The bounded reparametrisation and the Gauss-Newton normal equations, in one place for the batch
fit (:mod:`.core`) and the on-orbit estimators (:mod:`.online`).

Reparametrisation: each free parameter ``p`` in its bounds ``[lo, hi]`` is written

    p = lo + (hi - lo) sigmoid(u),        u = logit((p - lo) / (hi - lo)),

so the solvers work on the unconstrained, order-one ``u``; the chain factor is
dp/du = (hi - lo) s (1 - s) with s = sigmoid(u) (:func:`dp_du`), and a normal matrix ``A_p`` and
gradient ``g_p`` in ``p`` become ``A_u = D A_p D``, ``g_u = D g_p`` with D = diag(dp/du)
(:func:`to_u`).

Separable normal equations: when the model torque along sweep ``i`` is T1_i d^2 + T2_i d
(:func:`jaxregolith.excavation.is_separable`), the residual r_ij = T1_i d_ij^2 + T2_i d_ij - T_ij
and, with a_i = dT1_i/dp and b_i = dT2_i/dp (k-vectors) and the depth moments
S_q,i = sum_j d_ij^q,

    A = sum_i S4 a a^T + S3 (a b^T + b a^T) + S2 b b^T,
    g = sum_i a (sum_j d^2 r) + b (sum_j d r)

(:func:`separable_normal`), exact, without forming the (N, k) Jacobian. The on-orbit estimator
keeps only running sums of the data, from which :func:`separable_residual_sums` rebuilds the
residual sums these formulas need.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "to_physical",
    "to_unconstrained",
    "dp_du",
    "to_u",
    "depth_moments",
    "separable_normal",
    "separable_residual_sums",
]


def to_physical(u, lo, hi):
    """Unconstrained ``u`` -> physical ``p = lo + (hi - lo) sigmoid(u)`` (library units)."""
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def to_unconstrained(p, lo, hi):
    """Physical ``p`` (strictly inside the bounds) -> ``u = logit((p - lo)/(hi - lo))``."""
    z = (p - lo) / (hi - lo)
    return jnp.log(z) - jnp.log1p(-z)


def dp_du(u, lo, hi):
    """The chain factor dp/du = (hi - lo) s (1 - s), s = sigmoid(u), elementwise."""
    s = jax.nn.sigmoid(u)
    return (hi - lo) * s * (1.0 - s)


def to_u(a_p, g_p, dpdu, scale=1.0):
    """Normal matrix and gradient in ``p`` -> in ``u``, for residuals divided by ``scale``:
    ``A_u = D A_p D / scale^2``, ``g_u = D g_p / scale^2`` with D = diag(dp/du)."""
    dd = dpdu / scale
    return a_p * jnp.outer(dd, dd), g_p * dd / scale


def depth_moments(depth):
    """Per-sweep depth moments ``(S2, S3, S4)`` = sums of d^2, d^3, d^4 over the last axis
    (padding has d = 0 and adds nothing)."""
    d2 = depth * depth
    return jnp.sum(d2, axis=-1), jnp.sum(d2 * depth, axis=-1), jnp.sum(d2 * d2, axis=-1)


def separable_normal(a, b, s2, s3, s4, r2, r1):
    """Gauss-Newton normal matrix ``A`` ``(k, k)`` and gradient ``g`` ``(k,)`` of the separable
    residuals (module docstring) from the coefficients' Jacobians ``a``, ``b`` ``(m, k)``, the
    depth moments ``s2, s3, s4`` ``(m,)`` and the residual sums ``r2 = sum_j d^2 r``,
    ``r1 = sum_j d r`` ``(m,)``."""
    ab = jnp.einsum("mi,mj,m->ij", a, b, s3)
    amat = jnp.einsum("mi,mj,m->ij", a, a, s4) + ab + ab.T + jnp.einsum("mi,mj,m->ij", b, b, s2)
    return amat, a.T @ r2 + b.T @ r1


def separable_residual_sums(t1, t2, s2, s3, s4, c2, c1, tt):
    """From running sums of the data -- depth moments ``s2, s3, s4``, ``c2 = sum d^2 T``,
    ``c1 = sum d T``, ``tt = sum T^2`` per sweep -- and the coefficients ``t1, t2`` (T1 and T2 at
    unit depth): the residual sum of squares (over all sweeps) and the per-sweep residual sums
    ``r2 = sum d^2 r``, ``r1 = sum d r`` that :func:`separable_normal` takes."""
    rss = jnp.sum(t1 * t1 * s4 + 2 * t1 * t2 * s3 + t2 * t2 * s2 - 2 * (t1 * c2 + t2 * c1) + tt)
    return rss, t1 * s4 + t2 * s3 - c2, t1 * s3 + t2 * s2 - c1
