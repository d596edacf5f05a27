"""The study's bookkeeping (case loop, resume by summary, results table, Figure 7 plot), with the
DEM sweep replaced by a stub that writes what ``run_one`` writes."""

import csv
import json
import math

import numpy as np

from jaxregolith.io.torque_csv import write_torque_csv
from jaxregolith.scenes import study


def test_study_writes_table_and_plot(tmp_path, monkeypatch):
    calls = []

    def fake_run_one(entry, rho, g, scale, case, **kw):
        calls.append((entry, rho, g, kw["bed_entry_angle_deg"]))
        case.mkdir(parents=True, exist_ok=True)
        th = np.linspace(-entry + 0.5, entry - 0.5, 10)
        tq = rho * 1e-4 * np.cos(np.radians(th))
        write_torque_csv(case / "torque.csv", {"rotation_deg": th, "torque_Nm": tq,
                                               "resistance_N": 5 * tq},
                         {"entry_angle_deg": entry, "gravity_m_s2": 9.8})
        s = {"peak_torque_Nm": float(tq.max()), "peak_resistance_N": float(5 * tq.max()),
             "work_J": 0.1, "sampled_mass_kg": 1e-3 * entry, "particles": 10,
             "simulated_particles": 8, "steps": 100, "wall_s": 1.0, "complete": True}
        (case / "summary.json").write_text(json.dumps(s))
        return s

    import jaxregolith.cli.dem_excavate as dx

    monkeypatch.setattr(dx, "run_one", fake_run_one)
    rows = study.run_study(tmp_path, (30.0, 50.0), (1314.0, 1787.0), ("earth", "moon"),
                           scale="tiny", progress=False)
    assert len(rows) == 8 and len(calls) == 8
    assert {c[3] for c in calls} == {25.0}  # one bed, sized for the largest angle
    assert {c[0] for c in calls} == {15.0, 25.0}  # digging angle read as the total sweep
    with open(tmp_path / "results.csv") as fh:
        table = list(csv.DictReader(l for l in fh if not l.startswith("#")))
    assert len(table) == 8 and float(table[0]["peak_torque_Nm"]) == rows[0]["peak_torque_Nm"]
    assert (tmp_path / "study.png").stat().st_size > 1000
    # a second run reuses the finished cases
    rows2 = study.run_study(tmp_path, (30.0, 50.0), (1314.0, 1787.0), ("earth", "moon"),
                            scale="tiny", progress=False)
    assert len(calls) == 8 and len(rows2) == 8
    assert math.isclose(rows2[-1]["sampled_mass_kg"], 0.025)
