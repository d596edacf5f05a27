"""What a fit tells its user: the plain-text report, and the warnings about what the data cannot
determine, about a model that does not fit them, and about curves outside the tested range.

Warnings (:func:`fit_warnings`, stored in ``FitResult.warnings``):

* **not identifiable** -- the column-scaled normal matrix is numerically singular (condition number
  at its cap 1/SINGULAR_RCOND): some combination of the parameters leaves the fit unchanged.
* **poorly identified** -- a pair of estimates correlated beyond +-HIGH_CORRELATION (0.95), or a
  condition number above POOR_COND (1e4); the warning says which of the two triggered it.
* **not determined** -- a standard error above half the estimate; **at a bound** -- an estimate
  within 0.1 % of the bounds' width of a bound.
* **lack of fit** -- every fitted parameter at a bound, or the residuals far larger than the noise
  they themselves imply (:func:`lack_of_fit`: the ratio of the residual variance to the
  successive-difference noise variance above LACK_OF_FIT_RATIO).
* **extrapolated** -- a curve whose entry angle or depth is outside the paper's tests (Table 1).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np

from jaxregolith.calibrate.fixed import FIXABLE
from jaxregolith.calibrate.problem import UNITS, residuals, to_display
from jaxregolith.calibrate.uncertainty import HIGH_CORRELATION, POOR_COND
from jaxregolith.excavation import extrapolation_notes

if TYPE_CHECKING:  # type hints only: result.py imports this module
    from jaxregolith.calibrate.curves import TorqueCurve
    from jaxregolith.calibrate.result import FitResult

__all__ = [
    "LACK_OF_FIT_RATIO",
    "format_report",
    "fit_warnings",
    "identifiability_warnings",
    "lack_of_fit",
    "lack_of_fit_warnings",
    "design_note",
]

# Residual variance over the successive-difference noise variance above which the fit is said not
# to follow the data: an RMS twice the noise the residuals imply. Under the model with independent
# noise the ratio is 1 with a standard deviation of about 1/sqrt(n) (von Neumann), so 4 is many
# standard deviations away for the 20 or more differences the test requires.
LACK_OF_FIT_RATIO = 4.0
MIN_DIFFERENCES = 20


def design_note(curves: Sequence[TorqueCurve], spec) -> str:
    """Why this design (entry angles, gravities) cannot determine more, in plain words."""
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
        note = design_note(curves, result.spec)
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
            why = []
            if high:
                why.append(
                    f"strongly correlated estimates {', '.join(high)}, beyond the threshold "
                    f"|r| > {HIGH_CORRELATION:g}"
                )
            if cond > POOR_COND:
                why.append(f"condition number {cond:.3g}, above the threshold {POOR_COND:.0e}")
            else:
                why.append(f"the condition number {cond:.3g} is below its threshold {POOR_COND:.0e}")
            msg = "poorly identified: " + "; ".join(why)
            note = design_note(curves, result.spec)
            out.append(msg + (f". {note}" if note else ""))
    for n in names:
        if result.identifiable and abs(se[n]) > 0.5 * max(abs(est[n]), 1e-12):
            out.append(
                f"{n} is not determined by these data: standard error {se[n]:.3g} {UNITS[n]} is "
                f"more than half of the estimate {est[n]:.4g} {UNITS[n]}"
            )
    for n, b in _at_bounds(result).items():
        out.append(f"{n} ended at its bound {float(to_display(n, b)):g} {UNITS[n]}")
    return out


def _at_bounds(result: FitResult) -> dict[str, float]:
    """Fitted parameters within 0.1 % of the bounds' width of a bound -> that bound (library)."""
    p = np.asarray(result.arrays.p)
    lo, hi = np.asarray(result.problem.lo), np.asarray(result.problem.hi)
    frac = (p - lo) / (hi - lo)
    return {
        n: float(lo[i] if frac[i] < 0.5 else hi[i])
        for i, n in enumerate(result.names)
        if frac[i] < 1e-3 or frac[i] > 1 - 1e-3
    }


def lack_of_fit(result: FitResult) -> dict[str, float]:
    """The residuals' size against the noise they imply, a model-free noise estimate.

    With r_ij the residuals of curve i in order of rotation angle, the successive-difference
    (von Neumann) noise variance

        sigma_d^2 = sum_i sum_j (r_i,j+1 - r_i,j)^2 / (2 sum_i (n_i - 1))

    estimates the measurement noise whatever smooth misfit the model leaves (a smooth misfit
    barely changes from one sample to the next), while s^2 = RSS / (n - k) contains both. With a
    model that fits and independent noise, ``ratio`` = s^2 / sigma_d^2 is 1 to within about
    1/sqrt(n); a systematic misfit makes it large. So does noise correlated from sample to sample
    (filtered, averaged or oversampled signals), which the warning mentions.

    Returns ``{"sigma_Nm": s, "noise_from_differences_Nm": sigma_d, "ratio": s^2/sigma_d^2,
    "differences": count}`` (``ratio`` is NaN with fewer than two samples per curve).
    """
    cs = result.curves
    theta, mask = np.asarray(cs.theta), np.asarray(cs.mask) > 0
    model_minus_data = np.asarray(_residual_matrix(result))
    ssd, count = 0.0, 0
    for i in range(theta.shape[0]):
        m = mask[i]
        order = np.argsort(theta[i, m], kind="stable")
        r = model_minus_data[i, m][order]
        ssd += float(np.sum(np.diff(r) ** 2))
        count += max(int(m.sum()) - 1, 0)
    s2 = float(result.arrays.uncertainty.sigma2)
    sd2 = ssd / (2 * count) if count else math.nan
    ratio = s2 / sd2 if count and sd2 > 0 else (math.inf if count and s2 > 0 else math.nan)
    return {
        "sigma_Nm": math.sqrt(s2),
        "noise_from_differences_Nm": math.sqrt(sd2) if count else math.nan,
        "ratio": ratio,
        "differences": count,
    }


def _residual_matrix(result: FitResult):
    r = residuals(result.spec, result.problem, result.curves, result.arrays.p)
    return r.reshape(result.curves.torque.shape)


def lack_of_fit_warnings(result: FitResult) -> list[str]:
    """A lack-of-fit warning when every fitted parameter sits at a bound, or when the residual
    RMS is far above the noise the residuals imply (:func:`lack_of_fit`)."""
    out = []
    bounds = _at_bounds(result)
    if result.names and len(bounds) == len(result.names):
        out.append(
            "LACK OF FIT: every fitted parameter ended at a bound, so the model cannot follow "
            "these data within the bounds; check the files' entry angle, gravity, units and "
            "torque sign, or the choice of model"
        )
    lof = lack_of_fit(result)
    if lof["differences"] >= MIN_DIFFERENCES and lof["ratio"] > LACK_OF_FIT_RATIO:
        out.append(
            f"LACK OF FIT: the residual RMS {lof['sigma_Nm']:.3g} N m is "
            f"{math.sqrt(lof['ratio']):.3g} times the noise the residuals imply "
            f"({lof['noise_from_differences_Nm']:.3g} N m from successive differences; the "
            f"warning's threshold is {math.sqrt(LACK_OF_FIT_RATIO):g} times): the model leaves a "
            "systematic misfit (or the noise is correlated from sample to sample, e.g. filtered "
            "or averaged data), so the standard errors understate the uncertainty"
        )
    return out


def curve_notes(curves: Sequence[TorqueCurve]) -> list[str]:
    """Curves outside the paper's tested entry angles or depths (the model is extrapolated)."""
    out = []
    for c in curves:
        for note in extrapolation_notes(c.tool, c.entry_angle):
            out.append(f"{c.label or 'a curve'}: {note}")
    return out


def fit_warnings(result: FitResult, curves: Sequence[TorqueCurve]) -> list[str]:
    """Every warning of a fit, in the order the report prints them."""
    return (
        identifiability_warnings(result, curves) + lack_of_fit_warnings(result) + curve_notes(curves)
    )


def format_report(result: FitResult) -> str:
    """A plain-text report: estimates +- standard errors, 95% intervals, fit RMS, the fixed values
    and where each came from, correlations, warnings."""
    cfg = result.spec.config
    names = result.names
    lines = [
        f"calibration of {', '.join(names)} from {len(result.labels)} torque curve(s), "
        f"{int(result.arrays.n)} samples",
        f"  model {cfg.model} (failure angle {cfg.failure_angle}, rake law {cfg.rake_law}), "
        f"solver {result.solver}",
    ]
    for lab in result.labels:
        lines.append(f"  - {lab}")
    if result.fixed:
        parts = []
        for n, v in result.fixed.items():
            unit = FIXABLE[n][0] if n in FIXABLE else ""
            src = result.fixed_sources.get(n)
            where = f" ({src.describe(result.option_names)})" if src is not None else ""
            parts.append(f"{n} = {v:g} {unit}".rstrip() + where)
        lines.append("  fixed: " + "; ".join(parts))
    lines.append("")
    lines.append(f"  {'parameter':<16}{'estimate':>12}{'std error':>12}   95% interval")
    for n in names:
        e, s = result.estimates[n], result.std_errors[n]
        lo, hi = result.ci95[n]
        lines.append(f"  {n:<16}{e:>12.5g}{s:>12.3g}   [{lo:.5g}, {hi:.5g}] {UNITS[n]}")
    lines.append("")
    lines.append(
        f"  fit RMS {result.rms_Nm:.4g} N m; condition number {result.condition_number:.3g}; "
        f"converged: {'yes' if result.success else 'NO'} ({int(result.arrays.iterations)} iterations)"
    )
    if len(names) > 1:
        pairs = [
            f"{a}/{b} {result.correlation[a][b]:+.3f}"
            for i, a in enumerate(names)
            for b in names[i + 1 :]
        ]
        lines.append("  correlations: " + ", ".join(pairs))
    for w in result.warnings:
        lines.append(f"  WARNING: {w}")
    return "\n".join(lines)
