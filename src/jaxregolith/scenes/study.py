"""The paper's DEM full-factorial study (Table 6) on the virtual test bed.

Digging angles 30/50/70 deg (read as the total sweep 2 alpha: entry angles 15/25/35 deg) x bulk
densities 1314/1524/1787 kg/m^3, for each gravity asked for (Earth, Moon). Every case uses one
bed, sized for the largest angle and poured once (the paper's way: the bulk density is set by the
particle density at constant packing), so cases differ only in what the factors change.

Cases run one after another. They are not vmapped: each step's neighbour-list rebuild is a
data-dependent ``lax.cond``, which ``vmap`` turns into a rebuild on every step, several times
slower than running the cases in turn; and the mobile set differs with the angle.
Finished cases are skipped when the study is run again (their ``summary.json`` is read back) and
an interrupted case resumes from its checkpoint.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

__all__ = ["run_study", "RESULT_COLUMNS"]

RESULT_COLUMNS = ("digging_angle_deg", "entry_angle_deg", "bulk_density_kg_m3", "gravity",
                  "gravity_m_s2", "peak_torque_Nm", "peak_resistance_N", "work_J",
                  "sampled_mass_kg", "particles", "simulated_particles", "steps", "wall_s")


def _gname(g) -> str:
    return str(g).strip().lower()


def run_study(out, digging_angles_deg=(30.0, 50.0, 70.0), bulk_densities=(1314.0, 1524.0, 1787.0),
              gravities=("earth", "moon"), *, scale="cpu", method="paper", cull_margin_d=None,
              seed=0, progress=True):
    """Run every case; write ``results.csv``, ``results.json`` and ``study.png`` in ``out``."""
    import numpy as np

    from jaxregolith.cli.dem_excavate import run_one
    from jaxregolith.io.torque_csv import read_torque_csv
    from jaxregolith.params import resolve_gravity
    from jaxregolith.scenes.excavation import DEFAULT_CULL_MARGIN_D
    from jaxregolith.scenes.plots import plot_study

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for a in digging_angles_deg:
        if not 2.0 <= a <= 90.0:
            raise ValueError(f"digging angle = {a} deg is outside [2, 90] deg (total sweep 2 alpha)")
    margin = DEFAULT_CULL_MARGIN_D if cull_margin_d is None else cull_margin_d
    bed_alpha = max(digging_angles_deg) / 2.0
    rows = []
    for g in gravities:
        for a in digging_angles_deg:
            for rho in bulk_densities:
                case = out / f"{_gname(g)}_{a:g}deg_{rho:g}"
                summ_path = case / "summary.json"
                summary = None
                if summ_path.is_file():
                    s = json.loads(summ_path.read_text())
                    if s.get("complete"):
                        summary = s
                if summary is None:
                    summary = run_one(a / 2.0, rho, g, scale, case, method=method,
                                      cull_margin_d=margin, seed=seed, progress=progress,
                                      bed_entry_angle_deg=bed_alpha, bed_cache=out / "beds",
                                      command=(f"jaxregolith dem study --scale {scale} --method "
                                               f"{method} (case {a:g} deg, {rho:g} kg/m3, {g})"),
                                      snapshots=False)
                curve = read_torque_csv(case / "torque.csv")
                rows.append({
                    "digging_angle_deg": a, "entry_angle_deg": a / 2.0,
                    "bulk_density_kg_m3": rho, "gravity": _gname(g),
                    "gravity_m_s2": resolve_gravity(g),
                    "peak_torque_Nm": summary["peak_torque_Nm"],
                    "peak_resistance_N": summary["peak_resistance_N"],
                    "work_J": summary["work_J"], "sampled_mass_kg": summary["sampled_mass_kg"],
                    "particles": summary["particles"],
                    "simulated_particles": summary["simulated_particles"],
                    "steps": summary["steps"], "wall_s": summary["wall_s"],
                    "rotation_deg": np.asarray(curve.rotation_deg).tolist(),
                    "torque_Nm": np.asarray(curve.torque_Nm).tolist(),
                    "resistance_N": np.asarray(curve.columns["resistance_N"]).tolist(),
                })
                _write(out, rows, scale, method)
    plot_study(out / "study.png", rows,
               title=f"DEM study (scale {scale}, method {method}): Table 6 factors")
    return rows


def _write(out, rows, scale, method):
    with open(out / "results.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith dem study, scale = {scale}, method = {method}; synthetic DEM data\n")
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for r in rows:
            w.writerow([r[c] for c in RESULT_COLUMNS])
    (out / "results.json").write_text(json.dumps(rows, indent=1))
