"""The study's bookkeeping (case loop, resume by summary, results table, Figure 7 plot, Dask
worker processes, failures and retries, replicates), through the scenes API's ``runner``
argument: stand-ins that write what :func:`jaxregolith.scenes.workflow.run_one` writes (the
real sweep on Dask workers is tested in test_excavation_tiny.py)."""

import csv
import json
import math
import sys

import cloudpickle
import numpy as np
import pytest

from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import read_torque_csv, write_torque_csv
from jaxregolith.scenes import study, tasks

# the stand-ins below run in Dask's worker processes, which cannot import a test module
cloudpickle.register_pickle_by_value(sys.modules[__name__])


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
                           scale="tiny", progress=False, runner=recording_stand_in, workers=1)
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
                            scale="tiny", progress=False, runner=recording_stand_in, workers=1)
    assert len(CALLS) == 8 and len(rows2) == 8
    assert math.isclose(rows2[-1]["sampled_mass_kg"], 0.025)


def test_cpu_sets_are_disjoint_and_cover_the_cpus():
    import os

    cpus = set(os.sched_getaffinity(0))
    for jobs in (1, 2, 64):
        sets = tasks.cpu_sets(jobs)
        assert len(sets) == min(jobs, len(cpus)) and all(sets)
        assert set().union(*sets) == cpus and sum(len(s) for s in sets) == len(cpus)


def test_study_rejects_a_bad_worker_or_replicate_count(tmp_path):
    with pytest.raises(InputError, match="workers = 0"):
        study.run_study(tmp_path, (30.0,), (1524.0,), ("earth",), scale="tiny", workers=0,
                        runner=recording_stand_in)
    with pytest.raises(InputError, match="replicates = 0"):
        study.run_study(tmp_path, (30.0,), (1524.0,), ("earth",), scale="tiny", replicates=0)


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
         "cpus": sorted(os.sched_getaffinity(0)), "pid": os.getpid(), "progress": kw["progress"],
         "devices": len(__import__("jax").devices())}
    (case / "summary.json").write_text(json.dumps(s))
    return s


def flaky_stand_in(entry, rho, g, scale, case, **kw):
    """Fails at 1787 kg/m^3 always, and at 30 deg on its first try only (a file in the case's
    folder counts the tries)."""
    case.mkdir(parents=True, exist_ok=True)
    tries = case / "tries"
    n = int(tries.read_text()) + 1 if tries.is_file() else 1
    tries.write_text(str(n))
    if rho == 1787.0:
        raise FloatingPointError(f"diverged at {rho:g}")
    if entry == 15.0 and n == 1:
        raise OSError("a worker's disk hiccup")
    return pinned_stand_in(entry, rho, g, scale, case, **kw)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failed_case_is_retried_once_then_reported_and_the_others_kept(tmp_path, workers):
    """In this process (1) and on two Dask workers, each pinned to its own CPU with one XLA
    device (2): the failed cases are named, the others written in the table's order."""
    import os

    if workers > 1 and len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one CPU: the study runs its cases in this process, no workers to test")
    with pytest.raises(tasks.TasksFailed) as err:
        study.run_study(tmp_path, (30.0, 50.0), (1524.0, 1787.0), ("earth",), scale="tiny",
                        progress=False, workers=workers, runner=flaky_stand_in)
    failed = err.value.failures
    assert sorted(failed) == ["case 30 deg, 1787 kg/m3, earth", "case 50 deg, 1787 kg/m3, earth"]
    assert all(v == "FloatingPointError: diverged at 1787" for v in failed.values())
    assert "run the same command again" in str(err.value)
    for a in (30, 50):  # each failing case tried twice, the flaky one passed on its retry
        assert (tmp_path / f"earth_{a}deg_1787" / "tries").read_text() == "2"
    assert (tmp_path / "earth_30deg_1524" / "tries").read_text() == "2"
    assert (tmp_path / "earth_50deg_1524" / "tries").read_text() == "1"
    with open(tmp_path / "results.csv") as fh:  # the finished cases are written
        table = list(csv.DictReader(l for l in fh if not l.startswith("#")))
    assert [(r["digging_angle_deg"], r["bulk_density_kg_m3"]) for r in table] == [
        ("30.0", "1524.0"), ("50.0", "1524.0")]
    sets = [sorted(c) for c in tasks.cpu_sets(workers)]
    for case in ("earth_30deg_1524", "earth_50deg_1524"):
        s = json.loads((tmp_path / case / "summary.json").read_text())
        assert s["devices"] == 1  # one XLA device per CPU (the session has one, too)
        if workers > 1:
            assert s["cpus"] in sets and s["pid"] != os.getpid() and s["progress"] is False


def seeded_stand_in(entry, rho, g, scale, case, **kw):
    """A stand-in whose curve depends on the seed (a replicate's bed)."""
    case.mkdir(parents=True, exist_ok=True)
    th = np.linspace(-entry + 0.5, entry - 0.5, 10)
    tq = (1.0 + 0.1 * kw["seed"]) * np.cos(np.radians(th))
    write_torque_csv(case / "torque.csv", {"rotation_deg": th, "depth_m": 0 * th,
                                           "torque_Nm": tq, "resistance_N": 5 * tq},
                     {"entry_angle_deg": entry, "gravity_m_s2": 9.8})
    s = {"peak_torque_Nm": float(tq.max()), "peak_resistance_N": float(5 * tq.max()),
         "work_J": 0.1 * kw["seed"], "sampled_mass_kg": 1e-3, "particles": 10,
         "simulated_particles": 8, "steps": 100, "wall_s": 1.0, "complete": True,
         "seed": kw["seed"]}
    (case / "summary.json").write_text(json.dumps(s))
    return s


def test_replicates_are_seeds_and_the_row_is_their_mean_with_its_interval(tmp_path):
    from scipy import stats

    rows = study.run_study(tmp_path, (30.0,), (1524.0,), ("earth",), scale="tiny", seed=3,
                           replicates=3, progress=False, workers=1, runner=seeded_stand_in)
    (row,) = rows
    case = tmp_path / "earth_30deg_1524"
    seeds = [json.loads((case / f"replicate_{k}" / "summary.json").read_text())["seed"]
             for k in range(3)]
    assert seeds == [3, 4, 5]
    work = np.array([0.3, 0.4, 0.5])
    assert row["work_J_replicates"] == pytest.approx(work.tolist(), rel=1e-12)
    assert row["work_J"] == pytest.approx(0.4, rel=1e-12)
    assert row["work_J_std"] == pytest.approx(0.1, rel=1e-12)
    assert row["work_J_ci95"] == pytest.approx(stats.t.ppf(0.975, 2) * 0.1 / math.sqrt(3),
                                               rel=1e-12)
    summary = json.loads((case / "summary.json").read_text())
    assert summary["replicates"] == 3 and summary["seeds"] == [3, 4, 5]
    th = np.linspace(-14.5, 14.5, 10)
    assert summary["peak_torque_Nm_mean"] == pytest.approx(1.4 * np.cos(np.radians(th)).max(),
                                                           rel=1e-12)
    curve = read_torque_csv(case / "torque.csv")  # the calibration schema, the mean curve
    np.testing.assert_allclose(curve.torque_Nm, 1.4 * np.cos(np.radians(th)), rtol=1e-12)
    np.testing.assert_allclose(curve.columns["torque_replicate_2_Nm"],
                               1.5 * np.cos(np.radians(th)), rtol=1e-12)
    np.testing.assert_allclose(curve.columns["torque_std_Nm"], 0.1 * np.cos(np.radians(th)),
                               rtol=1e-9)
    first = th <= -15.0 + 5.0  # the first 5 degrees after entry
    assert summary["first_5deg_torque_Nm_mean"] == pytest.approx(
        1.4 * np.cos(np.radians(th[first])).mean(), rel=1e-12)
    assert (case / "torque.png").stat().st_size > 1000
    with open(tmp_path / "results.csv") as fh:
        table = list(csv.DictReader(l for l in fh if not l.startswith("#")))
    assert float(table[0]["work_J_std"]) == pytest.approx(0.1, rel=1e-12)
    assert table[0]["replicates"] == "3"
