"""Figures of a calibration: data with the fit, residuals, a prediction band, profile likelihoods.

matplotlib only; the engines and the rest of :mod:`jaxregolith.calibrate` never import this module
(the command line imports it only when asked for a figure), so matplotlib is imported here at
module level. Layout: matplotlib's constrained layout, with the legend outside the axes (below
the figure) so that it never covers data, and a title that wraps instead of being clipped.
"""

from __future__ import annotations

import math
import textwrap
from typing import Sequence

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from jaxregolith.calibrate.problem import UNITS, model_torque

__all__ = ["fit_figure", "profile_figure", "save_fit_figure", "fit_title"]

TITLE_WIDTH = 95  # characters per title line at the default figure width


def fit_title(result) -> str:
    """The figure's title: model, number of curves, estimates +- standard errors with units."""
    est = ", ".join(
        f"{n} = {result.estimates[n]:.4g} ± {result.std_errors[n]:.2g} {UNITS[n]}"
        for n in result.names
    )
    fixed = "; ".join(f"{n} = {v:g} {UNITS.get(n, '')}".rstrip() for n, v in result.fixed.items()
                      if n in UNITS)
    text = (f"fit of the {result.spec.config.model} model to {len(result.labels)} curve(s): {est}"
            + (f" (fixed: {fixed})" if fixed else ""))
    return "\n".join(textwrap.wrap(text, TITLE_WIDTH))


def _warning_text(result) -> str:
    """The first warning that says the data do not determine the parameters, shortened."""
    keys = ("NOT IDENTIFIABLE", "LACK OF FIT", "poorly identified")
    for key in keys:
        for w in result.warnings:
            if w.startswith(key):
                head = w.split(". ")[0].split(": the combination")[0]
                return "\n".join(textwrap.wrap(f"WARNING: {head} (see the report)", TITLE_WIDTH))
    return ""


def fit_figure(result, prediction=None, profiles: Sequence | None = None):
    """Figure: (top) measured curves and the fitted model, (middle) residuals, (bottom, with
    ``prediction``) the predicted curve with its confidence band and prediction interval.
    Returns the Figure; its axes are, in order, fit, residuals[, prediction]."""
    rows = 2 + (prediction is not None)
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.9 * rows + 1.6), layout="constrained")
    ax_fit, ax_res = axes[0], axes[1]
    cs = result.curves
    model = np.asarray(model_torque(result.spec.config, result.soil, cs))
    theta = np.degrees(np.asarray(cs.theta))
    data = np.asarray(cs.torque)
    mask = np.asarray(cs.mask) > 0
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, label in enumerate(result.labels):
        m = mask[i]
        col = colors[i % len(colors)]
        ax_fit.plot(theta[i, m], data[i, m], ".", ms=3, color=col, alpha=0.6, label=f"{label}: data")
        ax_fit.plot(theta[i, m], model[i, m], "-", lw=1.5, color=col, label="fit")
        ax_res.plot(theta[i, m], data[i, m] - model[i, m], ".", ms=3, color=col)
    fig.suptitle(fit_title(result), fontsize=9)
    warning = _warning_text(result)
    if warning:
        ax_fit.set_title(warning, fontsize=8, color="tab:red", loc="left")
    ax_fit.set_ylabel("torque [N m]")
    ax_res.axhline(0.0, color="k", lw=0.8)
    ax_res.set_ylabel("data − fit [N m]")
    ax_res.set_title(f"residuals (RMS {result.rms_Nm:.3g} N m)", fontsize=9)
    for ax in (ax_fit, ax_res):
        ax.set_xlabel("rotation angle θ [deg]")
        ax.grid(alpha=0.3)
    handles, labels = ax_fit.get_legend_handles_labels()
    # One entry per curve (data dots; the line of the same colour is its fit) plus one for the
    # fit, outside the axes so that it covers nothing.
    keep = [k for k, lab in enumerate(labels) if lab != "fit"] + [labels.index("fit")]
    fig.legend([handles[k] for k in keep], [labels[k] for k in keep], loc="outside lower center",
               fontsize=7, ncols=1 if len(keep) > 4 else 2, frameon=False)
    if prediction is not None:
        ax = axes[2]
        th = np.degrees(prediction.theta)
        pct = round(100 * prediction.level)
        if prediction.prediction_lower is not None:
            ax.fill_between(th, prediction.prediction_lower, prediction.prediction_upper,
                            color="tab:blue", alpha=0.12,
                            label=f"{pct}% prediction interval of a new measurement")
        ax.fill_between(th, prediction.lower, prediction.upper, color="tab:blue", alpha=0.35,
                        label=f"{pct}% confidence band of the model curve")
        ax.plot(th, prediction.torque, "-", color="tab:blue", lw=1.5, label="prediction")
        ax.set_title(
            f"predicted: entry angle {math.degrees(prediction.entry_angle):g} deg, "
            f"g = {prediction.gravity:g} m/s^2",
            fontsize=9,
        )
        ax.set_xlabel("rotation angle θ [deg]")
        ax.set_ylabel("torque [N m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower center", framealpha=0.8)
    return fig


def profile_figure(profiles: Sequence):
    """One panel per :class:`~jaxregolith.calibrate.profiles.Profile`: Δχ² against the value, with the
    95% threshold 3.84."""
    n = len(profiles)
    fig, axes = plt.subplots(1, n, figsize=(3.3 * n, 3.0), squeeze=False)
    for ax, pr in zip(axes[0], profiles):
        ax.plot(pr.values, pr.delta_chi2, "o-", ms=3)
        ax.axhline(3.841, color="r", lw=0.8, ls="--", label="95% (3.84)")
        ax.axvline(pr.estimate, color="k", lw=0.8)
        ax.set_xlabel(f"{pr.name} [{UNITS[pr.name]}]")
        ax.set_ylabel("Δχ² (profile)")
        top = max(10.0, min(float(np.nanmax(pr.delta_chi2)), 50.0))
        ax.set_ylim(-0.5, top)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def save_fit_figure(path, result, prediction=None) -> None:
    """Write :func:`fit_figure` to ``path`` (PNG, SVG, PDF by suffix) with the Agg backend."""
    matplotlib.use("Agg", force=False)
    fig = fit_figure(result, prediction)
    fig.savefig(path, dpi=120)
    plt.close(fig)
