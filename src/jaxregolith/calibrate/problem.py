"""The least-squares problem: which soil parameters are free, their bounds, and the residuals.

Free parameters are any subset of :data:`PARAMETERS` = (cohesion [Pa], friction_angle [rad inside,
deg at the edges], density [kg/m^3]); the others are held at given values. Each free parameter
``p`` in its physical bounds ``[lo, hi]`` is mapped to an unconstrained, order-one coordinate

    z = (p - lo) / (hi - lo) in (0, 1),     u = logit(z),     p = lo + (hi - lo) sigmoid(u)

so every solver works on ``u`` without constraints and never leaves the bounds (the bounds
themselves are never reached, which is what keeps the wedge formulas defined). The residual is

    r_ij = mask_ij (T_model(theta_ij; p, curve i) - T_ij) / s,

with ``s`` the data's RMS torque (the minimiser does not depend on it), so the loss
0.5 sum r^2 is order one whatever the torque scale. Uncertainty is reported in physical units
from the unscaled residuals (see :mod:`jaxregolith.calibrate.uncertainty`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import params
from jaxregolith.excavation import ModelConfig, paper, response
from jaxregolith.excavation.failure_angle import rule_angle
from jaxregolith.excavation._safe import ANGLE_MARGIN
from jaxregolith.calibrate.curves import CurveSet, TorqueCurve
from jaxregolith.errors import InputError

__all__ = [
    "PARAMETERS",
    "UNITS",
    "DEFAULT_BOUNDS",
    "FitSpec",
    "Problem",
    "parse_free",
    "make_problem",
    "to_internal",
    "to_display",
    "to_physical",
    "to_unconstrained",
    "soil_of",
    "model_torque",
    "separable_depth_law",
    "residuals",
    "residuals_and_normal",
    "torque_scale",
]

PARAMETERS = ("cohesion", "friction_angle", "density")
# Units shown to users (CLI, JSON, plots); friction_angle is radians inside the library.
UNITS = {"cohesion": "Pa", "friction_angle": "deg", "density": "kg/m^3"}
# Physical bounds in display units: wider than Table 1's ranges (200-1350 Pa, 20-35 deg,
# 1000-1500 kg/m^3) so that a fit is not pinned by them; the friction bound is tightened further
# where the wedge formula would leave its domain (see make_problem).
DEFAULT_BOUNDS = {
    "cohesion": (0.0, 5000.0),
    "friction_angle": (5.0, 42.0),
    "density": (500.0, 2500.0),
}


def to_internal(name: str, value):
    """Display units (deg for friction_angle) -> library units (rad)."""
    return math.radians(value) if name == "friction_angle" else float(value)


def to_display(name: str, value):
    """Library units -> display units (works on floats and arrays)."""
    return np.degrees(value) if name == "friction_angle" else value


def parse_free(free: str | Sequence[str]) -> tuple[str, ...]:
    """``"cohesion,density"`` or a sequence of names -> canonical tuple in :data:`PARAMETERS` order.

    Raises ``ValueError`` for an unknown or repeated name, or an empty selection.
    """
    names = [s.strip() for s in free.split(",")] if isinstance(free, str) else list(free)
    names = [n for n in names if n]
    if not names:
        raise InputError(f"no parameter to fit; choose a subset of {', '.join(PARAMETERS)}")
    for n in names:
        if n not in PARAMETERS:
            raise InputError(f"unknown parameter {n!r}; choose a subset of {', '.join(PARAMETERS)}")
    if len(set(names)) != len(names):
        raise InputError(f"parameter listed twice in {', '.join(names)}")
    return tuple(n for n in PARAMETERS if n in names)


@dataclass(frozen=True)
class FitSpec:
    """Static (hashable) part of a fit: the model and which parameters are free."""

    free: tuple[str, ...]
    config: ModelConfig = ModelConfig()

    def __post_init__(self):
        # An empty selection is allowed here (a profile of a one-parameter fit evaluates the cost
        # with nothing free); user input goes through parse_free, which rejects it.
        if self.free and parse_free(self.free) != tuple(self.free):
            raise InputError(f"free parameters must be in the order {PARAMETERS}, got {self.free}")

    @property
    def k(self) -> int:
        return len(self.free)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Problem:
    """Traced part of a fit: the fixed soil values and the bounds of the free ones.

    Attributes:
      base_soil: :class:`~jaxregolith.params.Soil` holding the fixed values (its free fields are
        placeholders, overwritten by the fitted values).
      lo, hi: ``(k,)`` bounds of the free parameters in library units (rad for friction_angle).
    """

    base_soil: params.Soil
    lo: jax.Array
    hi: jax.Array


def _max_friction(curves: Sequence[TorqueCurve], config: ModelConfig, delta: float) -> float:
    """Largest friction angle [rad] for which the wedge angle eta stays 1 deg inside its domain on
    every curve (eta = beta + phi + rho(phi) + delta < 180 deg - margin)."""
    beta = max(c.entry_angle for c in curves)
    if config.rake_law == "geometric":
        beta = math.hypot(beta, math.radians(config.rake_floor_deg))
    room = math.pi - ANGLE_MARGIN - math.radians(1.0) - beta - delta
    if config.failure_angle == "paper":  # rho = 45 + phi/2
        return (room - math.pi / 4) / 1.5
    if config.failure_angle == "passive":  # rho = 45 - phi/2
        return (room - math.pi / 4) / 0.5
    return room - 4.0 * ANGLE_MARGIN


def make_problem(
    curves: Sequence[TorqueCurve],
    free: str | Sequence[str],
    config: ModelConfig = ModelConfig(),
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    dtype=None,
) -> tuple[FitSpec, Problem]:
    """Check a fit's configuration and build its static :class:`FitSpec` and traced :class:`Problem`.

    Args:
      curves: the data (their soil-tool friction angles must agree: it is one soil).
      free: names of the fitted parameters (see :func:`parse_free`).
      config: the excavation model.
      fixed: values of the parameters that are not fitted, in display units (Pa, deg, kg/m^3);
        default: JLU-6 ``medium`` (Tables 2-3). Also accepts ``adhesion`` [Pa], ``surcharge``
        [kg/m^2].
      bounds: ``name -> (lo, hi)`` in display units for free parameters; default
        :data:`DEFAULT_BOUNDS` (the friction bound tightened to keep the wedge defined).

    Raises ``ValueError`` naming the parameter, value and valid range for bad bounds or values.
    """
    free_t = parse_free(free)
    spec = FitSpec(free=free_t, config=config)
    dtype = dtype or jax.dtypes.canonicalize_dtype(jnp.float64)
    deltas = {round(c.external_friction_angle, 12) for c in curves}
    if len(deltas) != 1:
        raise InputError(
            "the curves state different soil-tool friction angles "
            f"({', '.join(f'{math.degrees(d):g}' for d in sorted(deltas))} deg); one fit is one soil"
        )
    delta = curves[0].external_friction_angle
    phi_max = _max_friction(curves, config, delta)

    base = params.soil_preset("medium")
    values = {
        "cohesion": float(base.cohesion),
        "friction_angle": float(base.friction_angle),
        "density": float(base.density),
        "adhesion": 0.0,
        "surcharge": 0.0,
    }
    allowed_fixed = set(PARAMETERS) | {"adhesion", "surcharge"}
    for name, value in (fixed or {}).items():
        if name not in allowed_fixed:
            raise InputError(
                f"unknown fixed parameter {name!r}; choose from {', '.join(sorted(allowed_fixed))}"
            )
        values[name] = to_internal(name, value)
    soil = params.Soil(
        cohesion=values["cohesion"],
        friction_angle=values["friction_angle"],
        density=values["density"],
        external_friction_angle=delta,
        adhesion=values["adhesion"],
        surcharge=values["surcharge"],
    )
    soil.validate()
    if "friction_angle" not in free_t and values["friction_angle"] > phi_max:
        raise InputError(
            f"friction_angle = {math.degrees(values['friction_angle']):g} deg is outside the valid "
            f"range [0, {math.degrees(phi_max):.2f}] deg for these curves (the wedge angle would "
            "reach 180 deg)"
        )

    bounds = dict(bounds or {})
    for name in bounds:
        if name not in PARAMETERS:
            raise InputError(f"unknown parameter {name!r} in bounds; choose from {PARAMETERS}")
        if name not in free_t:
            raise InputError(f"bounds given for {name!r}, which is not fitted (fitted: {free_t})")
    lo, hi = [], []
    for name in free_t:
        user = name in bounds
        b_lo, b_hi = (float(v) for v in bounds.get(name, DEFAULT_BOUNDS[name]))
        if not (math.isfinite(b_lo) and math.isfinite(b_hi) and b_lo < b_hi):
            raise InputError(f"bounds of {name} = ({b_lo:g}, {b_hi:g}) {UNITS[name]}: need lo < hi")
        d_lo, d_hi = DEFAULT_BOUNDS[name]
        phys_lo = {"cohesion": 0.0, "friction_angle": 0.0, "density": 0.0}[name]
        if b_lo < phys_lo:
            raise InputError(
                f"lower bound of {name} = {b_lo:g} {UNITS[name]} is outside the valid range "
                f"[{phys_lo:g}, inf) {UNITS[name]}"
            )
        if name == "density" and b_lo <= 0.0:
            raise InputError("lower bound of density = 0 kg/m^3 must be positive")
        if name == "friction_angle":
            lim = math.degrees(phi_max)
            if b_hi > lim:
                if user:
                    raise InputError(
                        f"upper bound of friction_angle = {b_hi:g} deg is outside the valid range "
                        f"(0, {lim:.2f}] deg for these curves (entry angle up to "
                        f"{max(math.degrees(c.entry_angle) for c in curves):g} deg, "
                        f"delta = {math.degrees(delta):g} deg: the wedge angle would reach 180 deg)"
                    )
                b_hi = lim
            if b_lo >= b_hi:
                raise InputError(f"bounds of friction_angle = ({b_lo:g}, {b_hi:g}) deg: need lo < hi")
        lo.append(to_internal(name, b_lo))
        hi.append(to_internal(name, b_hi))
    problem = Problem(
        base_soil=soil.astype(dtype),
        lo=jnp.asarray(lo, dtype),
        hi=jnp.asarray(hi, dtype),
    )
    return spec, problem


def to_physical(u, lo, hi):
    """Unconstrained ``u`` -> physical ``p = lo + (hi - lo) sigmoid(u)`` (library units)."""
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def to_unconstrained(p, lo, hi):
    """Physical ``p`` (strictly inside the bounds) -> ``u = logit((p - lo)/(hi - lo))``."""
    z = (p - lo) / (hi - lo)
    return jnp.log(z) - jnp.log1p(-z)


def soil_of(spec: FitSpec, problem: Problem, p) -> params.Soil:
    """The soil with the free parameters set to ``p`` (``(k,)``, library units)."""
    return replace(problem.base_soil, **{name: p[i] for i, name in enumerate(spec.free)})


def _unit_depth_coefficients(config, soil, curves):
    """Eqs 4-6 at unit depth per curve: (T1(d=1), T2(d=1)), each ``(m,)`` [N m / m^2, N m / m]."""

    def coeffs(alpha, g, tool):
        rho = rule_angle(config.failure_angle, soil.friction_angle)
        pt = paper.torque(soil, tool.width, tool.radius, jnp.ones_like(alpha), alpha, g, rho)
        return pt.t1, pt.t2

    return jax.vmap(coeffs)(curves.entry_angle, curves.gravity, curves.tool)


def _depth(curves):
    return curves.depth


def separable_depth_law(config: ModelConfig) -> bool:
    """True when the model's torque along a sweep is ``T(theta) = T1(d=1) d^2 + T2(d=1) d`` with
    d = d(theta) and per-curve coefficients: the paper's model (Eqs 4-6: T1 oc d^2, T2 oc d) with
    the entry rake law (beta = alpha) and a closed-form failure-angle rule (rho depends on phi
    only). :func:`model_torque` then evaluates Eqs 4-6 once per curve instead of once per sample."""
    return (
        config.model == "paper"
        and config.rake_law == "entry"
        and config.failure_angle in ("paper", "passive")
    )


def model_torque(config: ModelConfig, soil: params.Soil, curves: CurveSet):
    """Model torque [N m] at every sample of every curve, shape ``(m, n_max)`` (padding included).

    For the configurations of :func:`separable_depth_law` the library's own
    :func:`jaxregolith.excavation.paper.torque` is evaluated at unit depth once per curve and
    scaled by d^2 (T1) and d (T2) per sample -- the same values as
    :func:`jaxregolith.excavation.response` (tested to 1e-12), two orders of magnitude fewer
    transcendental functions. Other configurations call ``response`` per sample.
    """
    if separable_depth_law(config):
        t1, t2 = _unit_depth_coefficients(config, soil, curves)
        d = _depth(curves)
        return (t1[:, None] * d + t2[:, None]) * d

    def one(theta, alpha, omega, g, tool):
        op = params.Operation(entry_angle=alpha, angular_speed=omega, gravity=g)
        return response(config, soil, tool, op, theta).torque

    return jax.vmap(one)(
        curves.theta, curves.entry_angle, curves.angular_speed, curves.gravity, curves.tool
    )


def residuals(spec: FitSpec, problem: Problem, curves: CurveSet, p):
    """Unscaled residuals ``mask * (T_model - T_data)`` [N m], flattened to ``(m * n_max,)``."""
    t = model_torque(spec.config, soil_of(spec, problem, p), curves)
    r = jnp.where(curves.mask > 0, t - curves.torque, 0.0)
    return r.reshape(-1)


def residuals_and_normal(spec: FitSpec, problem: Problem, curves: CurveSet, p):
    """Residuals ``r`` ``(N,)`` [N m] (as :func:`residuals`) with the Gauss-Newton normal matrix
    ``A = J^T J`` ``(k, k)`` and gradient ``g = J^T r`` ``(k,)``, J = dr/dp.

    For :func:`separable_depth_law` configurations r_ij = T1_i d_ij^2 + T2_i d_ij - T_ij, so with
    the per-curve depth moments S_q = sum_j d_ij^q and the coefficients' k-column Jacobians
    a_i = dT1_i/dp, b_i = dT2_i/dp (forward mode on m scalars):

        A = sum_i S4 a a^T + S3 (a b^T + b a^T) + S2 b b^T,
        g = sum_i a (sum_j d^2 r) + b (sum_j d r),

    exact, without forming the ``(N, k)`` Jacobian (which is what makes batched fits fast).
    Otherwise J is ``jax.jacfwd`` of :func:`residuals`.
    """
    if separable_depth_law(spec.config):

        def coef(q):
            t = _unit_depth_coefficients(spec.config, soil_of(spec, problem, q), curves)
            return t, t

        (a, b), (t1, t2) = jax.jacfwd(coef, has_aux=True)(p)  # (m, k) and (m,)
        d = _depth(curves)
        d2 = d * d
        valid = curves.mask > 0
        r = jnp.where(valid, t1[:, None] * d2 + t2[:, None] * d - curves.torque, 0.0)
        s2 = jnp.sum(d2, axis=-1)
        s3 = jnp.sum(d2 * d, axis=-1)
        s4 = jnp.sum(d2 * d2, axis=-1)
        q2 = jnp.sum(d2 * r, axis=-1)
        q1 = jnp.sum(d * r, axis=-1)
        ab = jnp.einsum("mi,mj,m->ij", a, b, s3)
        amat = jnp.einsum("mi,mj,m->ij", a, a, s4) + ab + ab.T + jnp.einsum("mi,mj,m->ij", b, b, s2)
        g = a.T @ q2 + b.T @ q1
        return r.reshape(-1), amat, g

    def f(q):
        r = residuals(spec, problem, curves, q)
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(p)
    return r, jac.T @ jac, jac.T @ r


def torque_scale(curves: CurveSet):
    """RMS of the measured torque over real samples [N m], the scale of the residuals.

    It depends on the data and is differentiated like everything else (so ``loss`` has the true
    gradient with respect to the data); the minimiser does not depend on it."""
    n = jnp.maximum(curves.n_samples, 1.0)
    ms = jnp.sum(curves.mask * curves.torque**2) / n
    safe = jnp.where(ms > 0, ms, 1.0)
    return jnp.sqrt(safe)
