"""``dem excavate --replicates N``: N pours as tasks, each in its own folder, and their mean with
its spread (scenes/replicates.py), through the command line with a stand-in for the dig (the
real dig on Dask workers is tested in test_excavation_tiny.py)."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from jaxregolith.cli import main
from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import read_torque_csv, write_torque_csv
from jaxregolith.scenes import replicates as reps

ARGS = ["dem", "excavate", "--scale", "tiny", "--entry-angle", "10", "--bulk-density", "1524",
        "--no-progress", "--jobs", "1"]


def _stand_in(calls, fail_seed=None):
    def run_one(out, progress, command, **kw):
        calls.append(kw["seed"])
        if kw["seed"] == fail_seed:
            raise FloatingPointError("the step diverged")
        out.mkdir(parents=True, exist_ok=True)
        th = np.arange(-9.5, 10.0, 1.0)
        tq = (1.0 + 0.25 * kw["seed"]) * (1.0 + 0.1 * th)
        write_torque_csv(out / "torque.csv", {"rotation_deg": th, "depth_m": 0 * th,
                                              "torque_Nm": tq, "resistance_N": 2 * tq},
                         {"entry_angle_deg": kw["entry_angle_deg"], "gravity_m_s2": 9.8})
        s = {"peak_torque_Nm": float(tq.max()), "peak_resistance_N": float(2 * tq.max()),
             "work_J": 0.5 + kw["seed"], "sampled_mass_kg": 1e-3, "particles": 7,
             "simulated_particles": 7, "steps": 10, "wall_s": 1.0, "complete": True,
             "command": command, "scene": {"seed": kw["seed"]}}
        (out / "summary.json").write_text(json.dumps(s))
        return s
    return run_one


def test_replicates_write_each_run_and_their_mean_with_its_interval(tmp_path, monkeypatch,
                                                                   capsys):
    calls = []
    monkeypatch.setattr(reps, "run_one", _stand_in(calls))
    out = tmp_path / "o"
    assert main([*ARGS, "--replicates", "3", "--seed", "2", "--out", str(out)]) == 0
    assert calls == [2, 3, 4]
    line = capsys.readouterr().out
    assert line.startswith("3 replicates: peak torque") and "95 % interval" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["replicates"] == 3 and s["seeds"] == [2, 3, 4] and s["complete"]
    work = [2.5, 3.5, 4.5]
    assert s["work_J_replicates"] == work and s["work_J_mean"] == pytest.approx(3.5, rel=1e-12)
    assert s["work_J_std"] == pytest.approx(1.0, rel=1e-12)
    assert s["work_J_ci95"] == pytest.approx(stats.t.ppf(0.975, 2) / math.sqrt(3), rel=1e-12)
    th = np.arange(-9.5, 10.0, 1.0)
    first = th <= -10.0 + 5.0
    assert s["first_5deg_torque_Nm_replicates"][0] == pytest.approx(
        1.5 * np.mean(1.0 + 0.1 * th[first]), rel=1e-12)
    assert s["mean_torque_Nm_mean"] == pytest.approx(1.75 * np.mean(1.0 + 0.1 * th), rel=1e-12)
    assert s["scene"] == {"seed": 2}  # the first replicate's description
    curve = read_torque_csv(out / "torque.csv")  # readable by `jaxregolith calibrate`
    np.testing.assert_allclose(curve.torque_Nm, 1.75 * (1.0 + 0.1 * th), rtol=1e-12)
    np.testing.assert_allclose(curve.columns["torque_std_Nm"], 0.25 * np.abs(1.0 + 0.1 * th),
                               rtol=1e-12)
    for k in range(3):
        np.testing.assert_allclose(curve.columns[f"torque_replicate_{k}_Nm"],
                                   (1.5 + 0.25 * k) * (1.0 + 0.1 * th), rtol=1e-12)
        assert (out / f"replicate_{k}" / "summary.json").is_file()
    assert curve.text["seeds"] == "2 3 4"
    assert (out / "torque.png").stat().st_size > 1000
    # run again: the finished replicates are read back, nothing is dug
    assert main([*ARGS, "--replicates", "3", "--seed", "2", "--out", str(out)]) == 0
    assert calls == [2, 3, 4]


def test_a_failed_replicate_is_retried_reported_and_the_others_kept(tmp_path, monkeypatch,
                                                                    capsys):
    calls = []
    monkeypatch.setattr(reps, "run_one", _stand_in(calls, fail_seed=1))
    out = tmp_path / "o"
    assert main([*ARGS, "--replicates", "3", "--out", str(out)]) == 4
    err = capsys.readouterr().err
    assert "replicate 1 (seed 1): FloatingPointError: the step diverged" in err
    assert "run the same command again" in err and "\n" not in err.strip()
    assert calls == [0, 1, 1, 2]  # tried twice
    assert (out / "replicate_0" / "summary.json").is_file()
    assert (out / "replicate_2" / "summary.json").is_file()
    assert not (out / "summary.json").exists()
    monkeypatch.setattr(reps, "run_one", _stand_in(calls))  # the cause is fixed: rerun
    assert main([*ARGS, "--replicates", "3", "--out", str(out)]) == 0
    assert calls == [0, 1, 1, 2, 1]


def test_replicates_must_share_their_rotation_samples(tmp_path):
    for k, th in enumerate((np.arange(-9.5, 10.0, 1.0), np.arange(-9.0, 10.0, 1.0))):
        d = reps.replicate_dir(tmp_path, k)
        d.mkdir()
        write_torque_csv(d / "torque.csv", {"rotation_deg": th, "depth_m": 0 * th,
                                            "torque_Nm": 1 + 0 * th, "resistance_N": 0 * th},
                         {"entry_angle_deg": 10.0, "gravity_m_s2": 9.8})
    with pytest.raises(InputError, match="replicate 1's torque curve is sampled at other"):
        reps.write_replicate_outputs(tmp_path, [{"complete": True}] * 2, [0, 1])


def test_replicates_whose_windows_are_a_fraction_of_a_step_apart_are_combined(tmp_path):
    """Each bed has its own time step (its smallest sphere) and parking angle, so the sample
    windows' mean angles drift apart (0.02 deg over 50 samples at the CPU scale): the same
    samples, whose combined curve is at the mean angle."""
    th0 = np.arange(-9.5, 10.0, 1.0)
    for k, off in enumerate((0.0, 0.03, -0.02)):
        d = reps.replicate_dir(tmp_path, k)
        d.mkdir()
        write_torque_csv(d / "torque.csv", {"rotation_deg": th0 + off, "depth_m": 0 * th0,
                                            "torque_Nm": 1.0 + k + 0 * th0,
                                            "resistance_N": 0 * th0},
                         {"entry_angle_deg": 10.0, "gravity_m_s2": 9.8})
    summaries = [{"complete": True, "peak_torque_Nm": 1.0 + k} for k in range(3)]
    reps.write_replicate_outputs(tmp_path, summaries, [0, 1, 2])
    c = read_torque_csv(tmp_path / "torque.csv")
    np.testing.assert_allclose(c.rotation_deg, th0 + 0.01 / 3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.torque_Nm, 2.0, rtol=1e-14)
    # a shift of a fifth of the spacing is another sampling
    d = reps.replicate_dir(tmp_path, 1)
    write_torque_csv(d / "torque.csv", {"rotation_deg": th0 + 0.2, "depth_m": 0 * th0,
                                        "torque_Nm": 1 + 0 * th0, "resistance_N": 0 * th0},
                     {"entry_angle_deg": 10.0, "gravity_m_s2": 9.8})
    with pytest.raises(InputError, match="replicate 1's torque curve is sampled at other"):
        reps.write_replicate_outputs(tmp_path, summaries, [0, 1, 2])
