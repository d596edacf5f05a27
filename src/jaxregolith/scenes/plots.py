"""Figures of the excavation scene (matplotlib, Agg backend; nothing is shown on screen)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_sweep", "plot_sweep_band", "plot_study"]


def _plt():
    # matplotlib is imported on first use (it is heavy, and most runs write one figure at the
    # end); the Agg backend draws to files without a display
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(path, rotation_deg, torque_Nm, resistance_N, title: str = "") -> Path:
    """Torque about the pivot and resistance force against the rotation angle (two panels)."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    a1.plot(rotation_deg, torque_Nm, lw=1.2)
    a1.set_xlabel("rotation angle theta [deg]")
    a1.set_ylabel("torque about the pivot [N m]")
    a1.axhline(0.0, color="0.6", lw=0.6)
    for key, val in resistance_N.items():
        a2.plot(rotation_deg, val, lw=1.0, label=key)
    a2.set_xlabel("rotation angle theta [deg]")
    a2.set_ylabel("force on the shovel [N]")
    a2.axhline(0.0, color="0.6", lw=0.6)
    a2.legend(fontsize=8)
    return _save(plt, fig, path, title)


def plot_sweep_band(path, rotation_deg, torques_Nm, mean_Nm, half_Nm, title: str = "") -> Path:
    """Replicates' torque curves ``[N, samples]`` faint, their mean ``mean_Nm`` and a band of
    half-width ``half_Nm`` (the 95 % interval of the mean) around it."""
    plt = _plt()
    tq = np.asarray(torques_Nm, dtype=np.float64)
    n = tq.shape[0]
    mean, half = np.asarray(mean_Nm), np.asarray(half_Nm)
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    for k in range(n):
        ax.plot(rotation_deg, tq[k], color="0.6", lw=0.6, alpha=0.6,
                label="replicates" if k == 0 else None)
    ax.fill_between(rotation_deg, mean - half, mean + half, color="C0", alpha=0.3,
                    label="95 % interval of the mean")
    ax.plot(rotation_deg, mean, color="C0", lw=1.6, label=f"mean of {n}")
    ax.set_xlabel("rotation angle theta [deg]")
    ax.set_ylabel("torque about the pivot [N m]")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.legend(fontsize=8)
    return _save(plt, fig, path, title)


def plot_study(path, rows, title: str = "") -> Path:
    """Figure 7-like panels: (a) resistance against rotation for each case, (b) sampled mass
    against digging angle, one line per bulk density and gravity.

    ``rows``: list of dicts with ``digging_angle_deg``, ``bulk_density_kg_m3``, ``gravity``,
    ``sampled_mass_kg``, and optionally ``rotation_deg`` / ``resistance_N`` arrays.
    """
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    groups = {}
    for r in rows:
        groups.setdefault((r["gravity"], r["bulk_density_kg_m3"]), []).append(r)
    for (g, rho), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["digging_angle_deg"])
        a2.plot([r["digging_angle_deg"] for r in rs], [1e3 * r["sampled_mass_kg"] for r in rs],
                "o-", label=f"{g}, {rho:g} kg/m3")
        for r in rs:
            if "rotation_deg" in r:
                a1.plot(np.asarray(r["rotation_deg"]) + r["digging_angle_deg"] / 2,
                        r["resistance_N"], lw=0.9,
                        label=f"{r['digging_angle_deg']:g} deg, {rho:g}, {g}")
    a1.set_xlabel("shovel angle from entry, theta + alpha [deg]")
    a1.set_ylabel("resistance |F| [N]")
    a1.legend(fontsize=6, ncol=2)
    a2.set_xlabel("digging angle (total sweep 2 alpha) [deg]")
    a2.set_ylabel("sampled mass [g]")
    a2.legend(fontsize=7)
    return _save(plt, fig, path, title)


def _save(plt, fig, path, title: str) -> Path:
    """Title (if any), write the PNG and close the figure."""
    if title:
        fig.suptitle(title, fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
