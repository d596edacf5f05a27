"""The study's bookkeeping (case loop, resume by summary, results table, Figure 7 plot, worker
processes), through the scenes API's ``runner`` argument: a stand-in that writes what
:func:`jaxregolith.scenes.workflow.run_one` writes (the real sweep is tested in
test_excavation_tiny.py)."""

import csv
import json
import math

import numpy as np
import pytest

from jaxregolith.io.torque_csv import write_torque_csv
from jaxregolith.scenes import study


CALLS = []


def recording_stand_in(entry, rho, g, scale, case, **kw):
    """A module-level stand-in for run_one that records its calls (serial runs only)."""
    CALLS.append((entry, rho, g, kw["bed_entry_angle_deg"]))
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


def test_study_writes_table_and_plot(tmp_path):
    CALLS.clear()
    rows = study.run_study(tmp_path, (30.0, 50.0), (1314.0, 1787.0), ("earth", "moon"),
                           scale="tiny", progress=False, runner=recording_stand_in)
    assert len(rows) == 8 and len(CALLS) == 8
    assert {c[3] for c in CALLS} == {25.0}  # one bed, sized for the largest angle
    assert {c[0] for c in CALLS} == {15.0, 25.0}  # digging angle read as the total sweep
    # every row is its case's summary and curve, in the table's order
    assert [(r["gravity"], r["digging_angle_deg"], r["bulk_density_kg_m3"]) for r in rows] == [
        (g, a, rho) for g in ("earth", "moon") for a in (30.0, 50.0) for rho in (1314.0, 1787.0)]
    for r in rows:
        e = r["entry_angle_deg"]
        th = np.linspace(-e + 0.5, e - 0.5, 10)
        assert r["peak_torque_Nm"] == max(r["torque_Nm"])
        np.testing.assert_allclose(r["torque_Nm"], r["bulk_density_kg_m3"] * 1e-4
                                   * np.cos(np.radians(th)), rtol=1e-12)
        np.testing.assert_allclose(r["rotation_deg"], th, rtol=1e-12)
    with open(tmp_path / "results.csv") as fh:
        table = list(csv.DictReader(l for l in fh if not l.startswith("#")))
    assert len(table) == 8
    assert [float(r["peak_torque_Nm"]) for r in table] == [r["peak_torque_Nm"] for r in rows]
    assert (tmp_path / "study.png").stat().st_size > 1000
    # a second run reuses the finished cases
    rows2 = study.run_study(tmp_path, (30.0, 50.0), (1314.0, 1787.0), ("earth", "moon"),
                            scale="tiny", progress=False, runner=recording_stand_in)
    assert len(CALLS) == 8 and len(rows2) == 8
    assert math.isclose(rows2[-1]["sampled_mass_kg"], 0.025)


def test_cpu_sets_are_disjoint_and_cover_the_cpus():
    import os

    cpus = set(os.sched_getaffinity(0))
    for jobs in (1, 2, 64):
        sets = study.cpu_sets(jobs)
        assert len(sets) == min(jobs, len(cpus)) and all(sets)
        assert set().union(*sets) == cpus and sum(len(s) for s in sets) == len(cpus)


def test_study_rejects_a_bad_job_count(tmp_path):
    with pytest.raises(ValueError, match="jobs"):
        study.run_study(tmp_path, (30.0,), (1524.0,), ("earth",), scale="tiny", jobs=0)


def pinned_stand_in(entry, rho, g, scale, case, **kw):
    """A module-level stand-in for run_one (worker processes import it); records its CPUs."""
    import os

    case.mkdir(parents=True, exist_ok=True)
    th = np.linspace(-entry + 0.5, entry - 0.5, 10)
    tq = rho * 1e-4 * np.cos(np.radians(th)) * (1.0 if g == "earth" else 0.2)
    write_torque_csv(case / "torque.csv", {"rotation_deg": th, "torque_Nm": tq,
                                           "resistance_N": 5 * tq},
                     {"entry_angle_deg": entry, "gravity_m_s2": 9.8})
    s = {"peak_torque_Nm": float(tq.max()), "peak_resistance_N": float(5 * tq.max()),
         "work_J": 0.1, "sampled_mass_kg": 1e-3 * entry, "particles": 10,
         "simulated_particles": 8, "steps": 100, "wall_s": 1.0, "complete": True,
         "cpus": sorted(os.sched_getaffinity(0)), "pid": os.getpid(), "progress": kw["progress"]}
    (case / "summary.json").write_text(json.dumps(s))
    return s


def test_study_workers_are_pinned_and_rows_keep_their_order(tmp_path):
    import os

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one CPU: the study runs its cases in this process, no workers to test")
    rows = study.run_study(tmp_path, (30.0, 50.0), (1524.0,), ("earth", "moon"), scale="tiny",
                           progress=False, jobs=2, runner=pinned_stand_in)
    assert [(r["gravity"], r["digging_angle_deg"]) for r in rows] == [
        ("earth", 30.0), ("earth", 50.0), ("moon", 30.0), ("moon", 50.0)]
    assert [r["peak_torque_Nm"] > 0.1 for r in rows] == [True, True, False, False]
    sets = [sorted(c) for c in study.cpu_sets(2)]
    for r in ("earth_30deg_1524", "earth_50deg_1524", "moon_30deg_1524", "moon_50deg_1524"):
        s = json.loads((tmp_path / r / "summary.json").read_text())
        assert s["cpus"] in sets and s["progress"] is False
        assert s["pid"] != os.getpid()
    assert (tmp_path / "results.csv").is_file() and (tmp_path / "study.png").is_file()
