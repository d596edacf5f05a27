"""Fitting soil parameters to torque curves: the jit-compiled core, its batched form, the result
with uncertainty and identifiability warnings, profile likelihoods and predictions.

Entry points:

* :func:`fit` -- fit any subset of (cohesion, friction_angle, density) to a list of
  :class:`~jaxregolith.calibrate.curves.TorqueCurve`; returns a :class:`FitResult`.
* :func:`fit_batch` -- many independent data sets on one design (same angles, operations), one
  vmapped, jit-compiled call; returns :class:`FitArrays` with a leading batch axis.
* :func:`profile` -- profile likelihood of one fitted parameter (the others refitted, vmapped
  over the grid).
* :func:`predict` -- the fitted model's torque curve for another entry angle or gravity, with a
  delta-method confidence band from the covariance.

Compiled functions take the static :class:`~jaxregolith.calibrate.problem.FitSpec`, solver name
and options as static arguments and everything else as arrays, so a new data set of the same
shapes never recompiles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import params
from jaxregolith.calibrate import solvers
from jaxregolith.calibrate.curves import CurveSet, TorqueCurve, curve_labels, stack_curves
from jaxregolith.calibrate.problem import (
    PARAMETERS,
    UNITS,
    FitSpec,
    Problem,
    make_problem,
    residuals,
    residuals_and_normal,
    soil_of,
    to_display,
    to_physical,
    torque_scale,
)
from jaxregolith.calibrate.uncertainty import (
    HIGH_CORRELATION,
    POOR_COND,
    SINGULAR_RCOND,
    Uncertainty,
    gauss_newton,
)
from jaxregolith.excavation import ModelConfig, response
from jaxregolith.errors import InputError

__all__ = [
    "FitArrays",
    "FitResult",
    "Profile",
    "Prediction",
    "fit",
    "fit_arrays",
    "fit_batch",
    "loss",
    "profile",
    "predict",
    "Z95",
]

Z95 = 1.959963984540054  # two-sided 95% normal quantile (n - k is in the hundreds here)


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
    """(cost, A_u, g_u) on the scaled residuals in u, by the chain rule dp/du = (hi - lo) s (1 - s):
    A_u = D A_p D / scale^2, g_u = D g_p / scale^2 with D = diag(dp/du)."""

    def normal_fn(u, data):
        problem, curves = data
        p = to_physical(u, problem.lo, problem.hi)
        r, a, g = residuals_and_normal(spec, problem, curves, p)
        s = jax.nn.sigmoid(u)
        scale = torque_scale(curves)
        dd = (problem.hi - problem.lo) * s * (1.0 - s) / scale
        return 0.5 * jnp.sum(r * r) / (scale * scale), a * jnp.outer(dd, dd), g * dd / scale

    return normal_fn


def loss(spec: FitSpec, problem: Problem, curves: CurveSet, u):
    """The fit's objective 0.5 ||r(u)||^2 on the scaled residuals (differentiable in u and data)."""
    r = _scaled_residual_fn(spec)(u, (problem, curves))
    return 0.5 * jnp.sum(r * r)


def _design_u(k: int, n_starts: int, dtype):
    z = jnp.asarray(solvers.start_design(k, n_starts), dtype)
    return jnp.log(z) - jnp.log1p(-z)


def _core(spec, solver, options, problem, curves, u_starts):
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
    """The compiled fit on arrays (see :func:`fit` for the checked, user-facing version).

    Differentiable with respect to ``curves.torque`` (and any other array input) through the
    solver's implicit differentiation.
    """
    return _core(spec, solver, options, problem, curves, _design_u(spec.k, n_starts, problem.lo.dtype))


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
    u_starts = _design_u(spec.k, n_starts, problem.lo.dtype)
    one = lambda t: _core(spec, solver, options, problem, curves.with_torque(t), u_starts)  # noqa: E731
    return jax.vmap(one)(torques)


# ------------------------------------------------------------------------------------------------
# Results
# ------------------------------------------------------------------------------------------------


@dataclass
class FitResult:
    """A fit with its uncertainty, in user-facing form.

    ``estimates``, ``std_errors``, ``ci95`` map parameter names to display units (cohesion Pa,
    friction_angle deg, density kg/m^3); ``arrays`` holds the raw :class:`FitArrays`.
    """

    spec: FitSpec
    problem: Problem
    curves: CurveSet
    labels: list[str]
    solver: str
    arrays: FitArrays
    fixed: dict[str, float]
    warnings: list[str] = field(default_factory=list)
    source_curves: list[TorqueCurve] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, ...]:
        return self.spec.free

    @property
    def estimates(self) -> dict[str, float]:
        p = np.asarray(self.arrays.p)
        return {n: float(to_display(n, p[i])) for i, n in enumerate(self.names)}

    @property
    def std_errors(self) -> dict[str, float]:
        se = np.asarray(self.arrays.uncertainty.std_errors)
        return {n: float(to_display(n, se[i])) for i, n in enumerate(self.names)}

    @property
    def ci95(self) -> dict[str, tuple[float, float]]:
        return {
            n: (self.estimates[n] - Z95 * self.std_errors[n], self.estimates[n] + Z95 * self.std_errors[n])
            for n in self.names
        }

    @property
    def correlation(self) -> dict[str, dict[str, float]]:
        c = np.asarray(self.arrays.uncertainty.correlation)
        return {a: {b: float(c[i, j]) for j, b in enumerate(self.names)} for i, a in enumerate(self.names)}

    @property
    def condition_number(self) -> float:
        return float(self.arrays.uncertainty.condition_number)

    @property
    def identifiable(self) -> bool:
        return self.condition_number < 0.99 / SINGULAR_RCOND

    @property
    def rms_Nm(self) -> float:
        return float(self.arrays.rms)

    @property
    def success(self) -> bool:
        return bool(self.arrays.converged) and math.isfinite(float(self.arrays.rss))

    @property
    def soil(self) -> params.Soil:
        return soil_of(self.spec, self.problem, self.arrays.p)

    def weakest_direction(self) -> dict[str, float]:
        """Unit combination (in column-scaled units) the data determine worst."""
        v = np.asarray(self.arrays.uncertainty.eigenvectors)[:, 0]
        v = v * np.sign(v[np.argmax(np.abs(v))])
        return {n: float(v[i]) for i, n in enumerate(self.names)}

    def to_dict(self) -> dict:
        unc = self.arrays.uncertainty
        return {
            "estimates": self.estimates,
            "std_errors": self.std_errors,
            "ci95": {n: list(v) for n, v in self.ci95.items()},
            "units": {n: UNITS[n] for n in self.names},
            "correlation": self.correlation,
            "condition_number": self.condition_number,
            "identifiable": self.identifiable,
            "weakest_direction": self.weakest_direction(),
            "rms_Nm": self.rms_Nm,
            "sigma_Nm": float(np.sqrt(unc.sigma2)),
            "n_samples": int(self.arrays.n),
            "iterations": int(self.arrays.iterations),
            "success": self.success,
            "solver": self.solver,
            "model": {
                "model": self.spec.config.model,
                "failure_angle": self.spec.config.failure_angle,
                "rake_law": self.spec.config.rake_law,
            },
            "fixed": self.fixed,
            "curves": self.labels,
            "warnings": self.warnings,
        }

    def report(self) -> str:
        """A plain-text report: estimates +- standard errors, 95% intervals, fit RMS, warnings."""
        cfg = self.spec.config
        lines = [
            f"calibration of {', '.join(self.names)} from {len(self.labels)} torque curve(s), "
            f"{int(self.arrays.n)} samples",
            f"  model {cfg.model} (failure angle {cfg.failure_angle}, rake law {cfg.rake_law}), "
            f"solver {self.solver}",
        ]
        for lab in self.labels:
            lines.append(f"  - {lab}")
        if self.fixed:
            fx = ", ".join(f"{n} = {v:g} {UNITS.get(n, '')}".rstrip() for n, v in self.fixed.items())
            lines.append(f"  fixed: {fx}")
        lines.append("")
        lines.append(f"  {'parameter':<16}{'estimate':>12}{'std error':>12}   95% interval")
        for n in self.names:
            e, s = self.estimates[n], self.std_errors[n]
            lo, hi = self.ci95[n]
            lines.append(
                f"  {n:<16}{e:>12.5g}{s:>12.3g}   [{lo:.5g}, {hi:.5g}] {UNITS[n]}"
            )
        lines.append("")
        lines.append(
            f"  fit RMS {self.rms_Nm:.4g} N m; condition number {self.condition_number:.3g}; "
            f"converged: {'yes' if self.success else 'NO'} ({int(self.arrays.iterations)} iterations)"
        )
        if len(self.names) > 1:
            pairs = [
                f"{a}/{b} {self.correlation[a][b]:+.3f}"
                for i, a in enumerate(self.names)
                for b in self.names[i + 1 :]
            ]
            lines.append("  correlations: " + ", ".join(pairs))
        for w in self.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)


def _design_note(curves: Sequence[TorqueCurve], spec: FitSpec) -> str:
    alphas = sorted({round(math.degrees(c.entry_angle), 6) for c in curves})
    gs = sorted({round(c.gravity, 6) for c in curves})
    parts = []
    if len(alphas) == 1 and len(gs) == 1:
        parts.append(
            f"all curves share one entry angle ({alphas[0]:g} deg) and one gravity ({gs[0]:g} m/s^2): "
            "one depth range"
        )
    elif len(alphas) == 1:
        parts.append(f"all curves share one entry angle ({alphas[0]:g} deg)")
    if spec.config.model == "paper" and spec.config.rake_law == "entry" and len(alphas) == 1:
        parts.append(
            "in the paper's model such a curve depends on (c, phi, gamma) only through "
            "c cos(phi)/sin(rho)/sin(eta) and g gamma (cot beta + cot rho) sin(phi+rho)/sin(eta), "
            "two combinations, so at most two parameters can be fitted; other gravities do not "
            "help with phi (g only rescales the known factor of the gamma term); add curves at "
            "other entry angles or fix friction_angle (e.g. from a direct shear test)"
        )
    return "; ".join(parts)


def identifiability_warnings(result: FitResult, curves: Sequence[TorqueCurve]) -> list[str]:
    """Warnings about what the data cannot determine (see the module docstring)."""
    out = []
    names = result.names
    if not result.success:
        out.append(
            "the solver did not converge (increase max_iter, try another --solver); "
            "estimates and errors are not reliable"
        )
    cond = result.condition_number
    est, se = result.estimates, result.std_errors
    if not result.identifiable:
        wd = result.weakest_direction()
        combo = " ".join(f"{v:+.3f}*{n}" for n, v in wd.items() if abs(v) > 1e-3)
        msg = (
            f"NOT IDENTIFIABLE: these data cannot separate {', '.join(names)} (condition number "
            f"{cond:.2g}): the combination {combo} (in column-scaled units) leaves the fit "
            "unchanged; the standard errors of the parameters in it are meaningless"
        )
        note = _design_note(curves, result.spec)
        out.append(msg + (f". {note}" if note else ""))
    else:
        corr = result.correlation
        high = [
            f"{a}/{b} ({corr[a][b]:+.3f})"
            for i, a in enumerate(names)
            for b in names[i + 1 :]
            if abs(corr[a][b]) > HIGH_CORRELATION
        ]
        if cond > POOR_COND or high:
            msg = f"poorly identified: condition number {cond:.3g}"
            if high:
                msg += f"; strongly correlated estimates {', '.join(high)}"
            note = _design_note(curves, result.spec)
            out.append(msg + (f". {note}" if note else ""))
    for n in names:
        if result.identifiable and abs(se[n]) > 0.5 * max(abs(est[n]), 1e-12):
            out.append(
                f"{n} is not determined by these data: standard error {se[n]:.3g} {UNITS[n]} is "
                f"more than half of the estimate {est[n]:.4g} {UNITS[n]}"
            )
    p = np.asarray(result.arrays.p)
    lo, hi = np.asarray(result.problem.lo), np.asarray(result.problem.hi)
    frac = (p - lo) / (hi - lo)
    for i, n in enumerate(names):
        if frac[i] < 1e-3 or frac[i] > 1 - 1e-3:
            b = lo[i] if frac[i] < 0.5 else hi[i]
            out.append(f"{n} ended at its bound {float(to_display(n, b)):g} {UNITS[n]}")
    return out


def fit(
    curves: Sequence[TorqueCurve],
    free: str | Sequence[str] = PARAMETERS,
    *,
    config: ModelConfig = ModelConfig(),
    solver: str = "lm",
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    n_starts: int = 4,
    options: solvers.SolverOptions = solvers.SolverOptions(),
    pad_to: int | None = None,
) -> FitResult:
    """Least-squares fit of soil parameters to torque curves.

    Args:
      curves: one or more :class:`~jaxregolith.calibrate.curves.TorqueCurve` (any mix of entry
        angles and gravities; one soil).
      free: the fitted parameters, a subset of ``cohesion``, ``friction_angle``, ``density``
        (a comma-separated string or a sequence).
      config: the excavation model (:class:`~jaxregolith.excavation.ModelConfig`).
      solver: one of :data:`~jaxregolith.calibrate.solvers.SOLVERS`.
      fixed: values of the non-fitted parameters in display units (default JLU-6 medium).
      bounds: physical bounds of fitted parameters in display units (default
        :data:`~jaxregolith.calibrate.problem.DEFAULT_BOUNDS`).
      n_starts: size of the multi-start design (centre + Halton points).
      pad_to: pad curves to this many samples (one compile for data of different lengths).

    Returns:
      :class:`FitResult` with estimates, standard errors, correlations, condition number and
      identifiability warnings.
    """
    if solver not in solvers.SOLVERS:
        raise InputError(f"unknown solver {solver!r}; choose one of {', '.join(solvers.SOLVERS)}")
    curves = list(curves)
    if not curves:
        raise InputError("no torque curves to fit")
    spec, problem = make_problem(curves, free, config, fixed, bounds)
    n_total = sum(c.n for c in curves)
    if n_total <= spec.k:
        raise InputError(
            f"{n_total} samples cannot determine {spec.k} parameters (need more than {spec.k})"
        )
    stacked = stack_curves(curves, pad_to=pad_to)
    arrays = fit_arrays(spec, problem, stacked, solver=solver, options=options, n_starts=n_starts)
    fixed_out = {
        n: float(to_display(n, getattr(problem.base_soil, n)))
        for n in PARAMETERS
        if n not in spec.free
    }
    result = FitResult(
        spec=spec,
        problem=problem,
        curves=stacked,
        labels=curve_labels(curves),
        solver=solver,
        arrays=arrays,
        fixed=fixed_out,
        source_curves=curves,
    )
    result.warnings = identifiability_warnings(result, curves)
    return result


# ------------------------------------------------------------------------------------------------
# Profile likelihood
# ------------------------------------------------------------------------------------------------


@dataclass
class Profile:
    """Profile likelihood of one parameter (display units).

    ``delta_chi2[i] = (RSS(values[i]) - RSS_min) / sigma^2`` with the other free parameters refitted;
    ``interval`` is where it stays below 3.84 (95%), with ``None`` for an end that runs into the
    grid's edge (at a physical bound: the data do not bound the parameter on that side).
    """

    name: str
    values: np.ndarray
    delta_chi2: np.ndarray
    interval: tuple[float | None, float | None]
    estimate: float


@partial(jax.jit, static_argnames=("spec", "sub", "j", "options"))
def _profile_arrays(spec, sub, j, options, problem, curves, grid, u_best):
    others = [i for i in range(spec.k) if i != j]
    name = spec.free[j]

    def one(v):
        base = replace(problem.base_soil, **{name: v})
        if sub.k == 0:
            r = residuals(sub, Problem(base, problem.lo[:0], problem.hi[:0]), curves, problem.lo[:0])
            return jnp.sum(r * r)
        subp = Problem(base, problem.lo[jnp.asarray(others)], problem.hi[jnp.asarray(others)])
        starts = jnp.stack([u_best[jnp.asarray(others)], jnp.zeros(sub.k, u_best.dtype)])
        return _core(sub, "lm", options, subp, curves, starts).rss

    return jax.vmap(one)(grid)


def profile(
    result: FitResult,
    name: str,
    n_grid: int = 21,
    span: float = 4.0,
    options: solvers.SolverOptions = solvers.SolverOptions(),
) -> Profile:
    """Profile likelihood of the fitted parameter ``name`` on ``n_grid`` values.

    The grid spans the estimate +- ``span`` standard errors, clipped to the bounds; where the data
    do not identify the parameter (huge SE) it spans the whole bounds. The other free parameters
    are refitted at every grid value (vmapped LM, warm-started from the estimate).
    """
    if name not in result.names:
        raise InputError(f"{name!r} was not fitted (fitted: {', '.join(result.names)})")
    j = result.names.index(name)
    lo, hi = float(result.problem.lo[j]), float(result.problem.hi[j])
    width = hi - lo
    p_hat = float(result.arrays.p[j])
    se = float(result.arrays.uncertainty.std_errors[j])
    a = max(p_hat - span * se, lo + 1e-3 * width)
    b = min(p_hat + span * se, hi - 1e-3 * width)
    if not (np.isfinite(a) and np.isfinite(b)) or b <= a:
        a, b = lo + 1e-3 * width, hi - 1e-3 * width
    grid = np.linspace(a, b, n_grid)
    sub = FitSpec(free=tuple(n for n in result.names if n != name), config=result.spec.config)
    rss = np.asarray(
        _profile_arrays(
            result.spec,
            sub,
            j,
            options,
            result.problem,
            result.curves,
            jnp.asarray(grid, result.problem.lo.dtype),
            result.arrays.u,
        )
    )
    rss_min = min(float(result.arrays.rss), float(np.min(rss)))
    sigma2 = float(result.arrays.uncertainty.sigma2)
    d = (rss - rss_min) / sigma2
    thr = 3.841458820694124  # chi2_1 95% quantile
    below = d <= thr
    i_min = int(np.argmin(d))

    def crossing(step):
        i = i_min
        while 0 <= i + step < n_grid and below[i + step]:
            i += step
        if not (0 <= i + step < n_grid):
            return None
        x0, x1, y0, y1 = grid[i], grid[i + step], d[i], d[i + step]
        return float(x0 + (thr - y0) * (x1 - x0) / (y1 - y0))

    left, right = crossing(-1), crossing(+1)
    disp = lambda x: None if x is None else float(to_display(name, x))  # noqa: E731
    return Profile(
        name=name,
        values=np.asarray(to_display(name, grid)),
        delta_chi2=d,
        interval=(disp(left), disp(right)),
        estimate=float(to_display(name, p_hat)),
    )


# ------------------------------------------------------------------------------------------------
# Prediction
# ------------------------------------------------------------------------------------------------


@dataclass
class Prediction:
    """A predicted torque curve with a delta-method band (arrays in library units, theta rad).

    ``se`` is the standard error of the model curve from the parameter covariance
    (sqrt(g^T Cov g), g = dT/dp); ``lower``/``upper`` = torque -+ z se (a confidence band for the
    curve, not for a new noisy measurement; add ``sigma`` in quadrature for that).
    """

    theta: np.ndarray
    torque: np.ndarray
    se: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    entry_angle: float
    gravity: float
    sigma: float


@partial(jax.jit, static_argnames=("spec",))
def _predict_arrays(spec, problem, p, cov, op, tool, theta):
    def t_of(q):
        return response(spec.config, soil_of(spec, problem, q), tool, op, theta).torque

    t = t_of(p)
    g = jax.jacfwd(t_of)(p)  # (n, k)
    var = jnp.einsum("ni,ij,nj->n", g, cov, g)
    return t, jnp.sqrt(jnp.maximum(var, 0.0))


def predict(
    result: FitResult,
    *,
    gravity: float | str | None = None,
    entry_angle_deg: float | None = None,
    n_points: int = 201,
    level: float = 0.95,
) -> Prediction:
    """The fitted model's torque curve at another gravity (``'moon'``, ``'earth'`` or m/s^2)
    and/or entry angle [deg], with a ``level`` confidence band (delta method)."""
    if not 0.0 < level < 1.0:
        raise InputError(f"level = {level} is outside the valid range (0, 1)")
    ref = result.source_curves[0]
    g = ref.gravity if gravity is None else params.resolve_gravity(gravity)
    alpha = ref.entry_angle if entry_angle_deg is None else math.radians(entry_angle_deg)
    dt = result.problem.lo.dtype
    op = params.Operation(entry_angle=alpha, angular_speed=ref.angular_speed, gravity=g).astype(dt)
    op.validate()
    from jaxregolith.excavation import check_inputs

    check_inputs(result.spec.config, result.soil, ref.tool.astype(dt), op)
    theta = jnp.linspace(-alpha, alpha, n_points, dtype=dt)
    t, se = _predict_arrays(
        result.spec,
        result.problem,
        result.arrays.p,
        result.arrays.uncertainty.covariance,
        op,
        ref.tool.astype(dt),
        theta,
    )
    from statistics import NormalDist

    z = NormalDist().inv_cdf(0.5 + level / 2)
    t, se = np.asarray(t), np.asarray(se)
    return Prediction(
        theta=np.asarray(theta),
        torque=t,
        se=se,
        lower=t - z * se,
        upper=t + z * se,
        entry_angle=alpha,
        gravity=g,
        sigma=float(np.sqrt(result.arrays.uncertainty.sigma2)),
    )
