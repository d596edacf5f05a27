"""Figures of a calibration: data with the fit, residuals, a prediction band, profile likelihoods.

matplotlib only (Agg backend when writing files); the engines never import this module.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["fit_figure", "profile_figure", "save_fit_figure"]


def fit_figure(result, prediction=None, profiles: Sequence | None = None):
    """Figure: (top) measured curves and the fitted model, (middle) residuals, (bottom, with
    ``prediction``) the predicted curve with its confidence band. Returns the Figure."""
    import matplotlib.pyplot as plt

    from jaxregolith.calibrate.problem import model_torque

    rows = 2 + (prediction is not None)
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 3.0 * rows + 0.5), sharex=False)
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
        ax_fit.plot(theta[i, m], data[i, m], ".", ms=3, color=col, alpha=0.6, label=label)
        ax_fit.plot(theta[i, m], model[i, m], "-", lw=1.5, color=col)
        ax_res.plot(theta[i, m], data[i, m] - model[i, m], ".", ms=3, color=col)
    est = ", ".join(
        f"{n} = {result.estimates[n]:.4g} ± {result.std_errors[n]:.2g}"
        for n in result.names
    )
    ax_fit.set_title(f"fit ({result.spec.config.model} model): {est}", fontsize=9)
    ax_fit.set_ylabel("torque [N m]")
    ax_fit.legend(fontsize=7, loc="upper left")
    ax_res.axhline(0.0, color="k", lw=0.8)
    ax_res.set_ylabel("data − fit [N m]")
    ax_res.set_title(f"residuals (RMS {result.rms_Nm:.3g} N m)", fontsize=9)
    for ax in (ax_fit, ax_res):
        ax.set_xlabel("rotation angle θ [deg]")
        ax.grid(alpha=0.3)
    if prediction is not None:
        ax = axes[2]
        th = np.degrees(prediction.theta)
        ax.fill_between(th, prediction.lower, prediction.upper, alpha=0.3, label="95% band (delta method)")
        ax.plot(th, prediction.torque, "-", lw=1.5, label="prediction")
        ax.set_title(
            f"predicted: entry angle {math.degrees(prediction.entry_angle):g} deg, "
            f"g = {prediction.gravity:g} m/s^2",
            fontsize=9,
        )
        ax.set_xlabel("rotation angle θ [deg]")
        ax.set_ylabel("torque [N m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def profile_figure(profiles: Sequence):
    """One panel per :class:`~jaxregolith.calibrate.fitting.Profile`: Δχ² against the value, with the
    95% threshold 3.84."""
    import matplotlib.pyplot as plt

    from jaxregolith.calibrate.problem import UNITS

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
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = fit_figure(result, prediction)
    fig.savefig(path, dpi=120)
    plt.close(fig)
