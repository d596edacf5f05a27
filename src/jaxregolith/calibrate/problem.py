"""The least-squares problem: which soil parameters are free, their bounds, and the residuals.

Free parameters are any subset of :data:`PARAMETERS` = (cohesion [Pa], friction_angle [rad inside,
deg at the edges], density [kg/m^3]); the others are held at given values. Each free parameter
``p`` in its physical bounds ``[lo, hi]`` is mapped to an unconstrained, order-one coordinate

    z = (p - lo) / (hi - lo) in (0, 1),     u = logit(z),     p = lo + (hi - lo) sigmoid(u)

so every solver works on ``u`` without constraints and never leaves the bounds (the bounds
themselves are never reached, which is what keeps the wedge formulas defined; the maps and their
chain factor live in :mod:`.normal`, shared with the on-orbit estimators). The residual is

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
from jaxregolith.calibrate.curves import CurveSet, TorqueCurve
from jaxregolith.calibrate.fixed import LIBRARY_NAMES, resolve_fixed
from jaxregolith.calibrate.normal import (
    depth_moments,
    separable_normal,
    to_physical,
    to_unconstrained,
)
from jaxregolith.errors import InputError
from jaxregolith.excavation import (
    ModelConfig,
    depth_coefficients,
    is_separable,
    max_friction_angle,
    response,
)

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
    "curve_coefficients",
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
    every curve (:func:`jaxregolith.excavation.max_friction_angle` with 1 deg of clearance)."""
    beta = max(c.entry_angle for c in curves)
    return float(max_friction_angle(config, beta, delta, clearance=math.radians(1.0)))


def make_problem(
    curves: Sequence[TorqueCurve],
    free: str | Sequence[str],
    config: ModelConfig = ModelConfig(),
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    dtype=None,
    soil: str | None = None,
    names: Mapping[str, str] = LIBRARY_NAMES,
) -> tuple[FitSpec, Problem]:
    """Check a fit's configuration and build its static :class:`FitSpec` and traced :class:`Problem`.

    Args:
      curves: the data (their soil-tool friction angles must agree: it is one soil).
      free: names of the fitted parameters (see :func:`parse_free`).
      config: the excavation model.
      fixed: values of the parameters that are not fitted, in display units (Pa, deg, kg/m^3);
        also ``adhesion`` [Pa], ``surcharge`` [kg/m^2]. What it does not give comes from the
        curves' metadata, then the preset ``soil`` (:func:`~jaxregolith.calibrate.fixed.resolve_fixed`);
        a parameter nothing gives a value is an error.
      bounds: ``name -> (lo, hi)`` in display units for free parameters; default
        :data:`DEFAULT_BOUNDS` (the friction bound tightened to keep the wedge defined).
      soil: a JLU-6 preset (``loose``, ``medium``, ``dense``) for the non-fitted values that
        neither ``fixed`` nor the files give.
      names: how error messages call ``fixed``, ``soil`` and ``free`` (the CLI's options).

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

    values = {
        name: (math.radians(fv.value) if name == "friction_angle" else fv.value)
        for name, fv in resolve_fixed(curves, free_t, fixed, soil, names=names).items()
    }
    # The fitted fields of base_soil are placeholders, overwritten by the fitted values
    # (soil_of); any in-range value does.
    placeholder = params.soil_preset("medium")
    values.update({n: float(getattr(placeholder, n)) for n in PARAMETERS if n in free_t})
    base = params.Soil(
        cohesion=values["cohesion"],
        friction_angle=values["friction_angle"],
        density=values["density"],
        external_friction_angle=delta,
        adhesion=values["adhesion"],
        surcharge=values["surcharge"],
    )
    base.validate()
    if "friction_angle" not in free_t and values["friction_angle"] > phi_max:
        err = InputError(
            f"friction_angle = {math.degrees(values['friction_angle']):g} deg is outside the valid "
            f"range [0, {math.degrees(phi_max):.2f}] deg for these curves (the wedge angle would "
            "reach 180 deg)",
            parameter="friction_angle", value=math.degrees(values["friction_angle"]),
            valid_range=f"[0, {math.degrees(phi_max):.2f}] deg for these curves",
        )
        raise err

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
        base_soil=base.astype(dtype),
        lo=jnp.asarray(lo, dtype),
        hi=jnp.asarray(hi, dtype),
    )
    return spec, problem


def soil_of(spec: FitSpec, problem: Problem, p) -> params.Soil:
    """The soil with the free parameters set to ``p`` (``(k,)``, library units)."""
    return replace(problem.base_soil, **{name: p[i] for i, name in enumerate(spec.free)})


def curve_coefficients(config: ModelConfig, soil: params.Soil, curves: CurveSet):
    """The depth coefficients (T1, T2 at unit depth) of every curve, each ``(m,)``
    [N m / m^2, N m / m]: :func:`jaxregolith.excavation.depth_coefficients` with the curves'
    entry angles, gravities and tools (separable configurations only)."""
    op = params.Operation(curves.entry_angle, curves.angular_speed, curves.gravity)
    c = depth_coefficients(config, soil, curves.tool, op)
    return c.k2, c.k1


# The configurations whose torque is T1(d=1) d^2 + T2(d=1) d along a sweep (the fast path).
separable_depth_law = is_separable


def model_torque(config: ModelConfig, soil: params.Soil, curves: CurveSet):
    """Model torque [N m] at every sample of every curve, shape ``(m, n_max)`` (padding included).

    For the separable configurations (:func:`jaxregolith.excavation.is_separable`) the library's
    :func:`jaxregolith.excavation.depth_coefficients` (Eqs 4-6 at unit depth) is evaluated once per curve and
    scaled by d^2 (T1) and d (T2) per sample -- the same values as
    :func:`jaxregolith.excavation.response` (tested to 1e-12), two orders of magnitude fewer
    transcendental functions. Other configurations call ``response`` per sample.
    """
    if is_separable(config):
        t1, t2 = curve_coefficients(config, soil, curves)
        d = curves.depth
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

    For separable configurations r_ij = T1_i d_ij^2 + T2_i d_ij - T_ij, so with
    the per-curve depth moments S_q = sum_j d_ij^q and the coefficients' k-column Jacobians
    a_i = dT1_i/dp, b_i = dT2_i/dp (forward mode on m scalars):

        A = sum_i S4 a a^T + S3 (a b^T + b a^T) + S2 b b^T,
        g = sum_i a (sum_j d^2 r) + b (sum_j d r),

    exact, without forming the ``(N, k)`` Jacobian (which is what makes batched fits fast;
    the algebra is :func:`jaxregolith.calibrate.normal.separable_normal`, shared with the
    on-orbit estimator). Otherwise J is ``jax.jacfwd`` of :func:`residuals`.
    """
    if is_separable(spec.config):

        def coef(q):
            t = curve_coefficients(spec.config, soil_of(spec, problem, q), curves)
            return t, t

        (a, b), (t1, t2) = jax.jacfwd(coef, has_aux=True)(p)  # (m, k) and (m,)
        d = curves.depth
        d2 = d * d
        r = jnp.where(curves.mask > 0, t1[:, None] * d2 + t2[:, None] * d - curves.torque, 0.0)
        s2, s3, s4 = depth_moments(d)
        amat, g = separable_normal(
            a, b, s2, s3, s4, jnp.sum(d2 * r, axis=-1), jnp.sum(d * r, axis=-1)
        )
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
