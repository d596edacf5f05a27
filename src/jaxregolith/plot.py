"""Matplotlib figures (Agg backend: files only, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_torque_curve"]


def plot_torque_curve(
    path: str | Path,
    rotation_deg,
    torque_Nm,
    *,
    t1_Nm=None,
    t2_Nm=None,
    depth_m=None,
    title: str = "",
) -> Path:
    """Save a PNG of a torque curve T(theta) [N m] against the rotation angle theta [deg].

    Args:
      path: output file (PNG; the suffix picks the format).
      rotation_deg, torque_Nm: the curve, shape ``(n,)``.
      t1_Nm, t2_Nm: optional split of the torque (the paper's T1, gravity/density part, and T2,
        cohesion part), drawn as stacked areas under the total.
      depth_m: optional tool depth d(theta) [m], drawn in millimetres on a second axis.
      title: figure title.

    Returns the path written.
    """
    # Deferred: matplotlib is heavy and only this function needs it (the CLI imports this module
    # for --plot alone).
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(rotation_deg, dtype=np.float64)
    total = np.asarray(torque_Nm, dtype=np.float64)
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    if t1_Nm is not None and t2_Nm is not None:
        t1 = np.asarray(t1_Nm, dtype=np.float64)
        t2 = np.asarray(t2_Nm, dtype=np.float64)
        ax.fill_between(x, 0.0, t1, color="tab:orange", alpha=0.45, label="T1 (depth, density, g)")
        ax.fill_between(x, t1, t1 + t2, color="tab:green", alpha=0.45, label="T2 (cohesion)")
    ax.plot(x, total, color="black", lw=1.8, label="T total")
    ax.set_xlabel("rotation angle theta [deg]")
    ax.set_ylabel("torque [N m]")
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if depth_m is not None:
        ax2 = ax.twinx()
        (line,) = ax2.plot(
            x, 1e3 * np.asarray(depth_m, dtype=np.float64), color="tab:blue", ls="--", lw=1.2
        )
        ax2.set_ylabel("depth [mm]", color="tab:blue")
        ax2.tick_params(axis="y", colors="tab:blue")
        ax2.set_ylim(bottom=0.0)
        handles.append(line)
        labels.append("depth d")
    lowest = float(np.nanmin(total)) if np.any(np.isfinite(total)) else 0.0
    ax.set_ylim(bottom=min(0.0, lowest))
    ax.legend(handles, labels, loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
