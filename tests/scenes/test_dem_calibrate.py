"""The DEM torque-curve calibrator (calibrate/dem_torque.py). The fit's loop on a known smooth
curve handed a Jacobian 0.3x too short (as the DEM's estimator is): it recovers the parameter
within its standard error in a few trials, stops early with a wide error where noise beats the
signal, reports two parameters the curve cannot separate, resumes an interrupted fit to the
same rows; the files. The DEM's part on the tiny dig: its curve is the sweep's, its Jacobian
finite and positive where the scoop is loaded. Bad inputs named; the command line's (exit 2,
nothing written). The recovery of a hidden surface energy from another pour's DEM curve costs
minutes: benchmarks/dem_torque_calibration.py."""

import json

import numpy as np
import pytest

from jaxregolith.calibrate import dem_torque as dt
from jaxregolith.calibrate.dem_torque_files import write_calibration_outputs
from jaxregolith._data import data_dir
from jaxregolith.cli import main
from jaxregolith.errors import InputError
from jaxregolith.io.materials import read_materials

# the tiny dig's group (tests/scenes/test_excavation_tiny.py): this module's dig test reads the
# same shared sweep, which a worker of its own would wait for while the other computes it
# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = [pytest.mark.xdist_group("tiny-dig"), pytest.mark.engine_opt_level(3)]

NAMES = ("surface_energy",)
#: The fit loop's test problem: a curve of M angles from R pours, T_rj = A_j x^B (1 + E_rj),
#: whose Jacobian is handed to the fit BIAS x too short (as the DEM's restarted estimator is,
#: docs/dem-gradients.md): a known smooth function, so that the loop's answer is known.
M, R, B, BIAS = 12, 3, 0.6, 0.3
A = np.linspace(0.1, 0.3, M)


def _model(noise, bias=BIAS, exponents=(B,)):
    e = noise * np.random.default_rng(4).standard_normal((R, M))
    calls = []

    def at(x):
        x = np.asarray(x, np.float64)
        calls.append(x.copy())
        t = A * np.prod(x ** np.asarray(exponents)) * (1.0 + e)
        jac = bias * t[..., None] * np.asarray(exponents)
        return dt.Evaluation(x, np.arange(M, dtype=np.float64), t, jac, 10 * R, 0.0)

    return at, calls


class _Stop(Exception):
    pass


def test_the_loop_recovers_a_known_parameter_through_a_too_short_jacobian():
    at, calls = _model(0.01)
    truth = 0.42
    y = at([truth]).mean
    fit = dt.fit_curve(at, y, [0.1], NAMES, replicates=R, max_iterations=10)
    x, se = fit.x["surface_energy"], fit.std_errors["surface_energy"]
    assert fit.converged and fit.iterations <= 7, fit.log.rows
    assert abs(x - truth) <= 2.0 * se and abs(x / truth - 1.0) < 0.01, (x, se)
    # the secant put the Jacobian's length right: the model's own is 1 / BIAS longer
    assert fit.jacobian_scale == pytest.approx(1.0 / BIAS, rel=0.2)
    accepted = [r["objective"] for r in fit.log.rows if r["accepted"]]
    assert accepted == sorted(accepted, reverse=True) and accepted[-1] < 1e-2 * accepted[0]
    # the covariance is the sandwich of the pours' noise (module docstring): 1 % noise on
    # a curve of 12 points -> log x known to a few 1e-3
    assert 1e-4 < se / x < 0.05
    assert fit.dem_runs == R * len(fit.log.rows) == R * (len(calls) - 1)
    assert not any(np.any(c <= 0) for c in calls)  # positive: the steps are in log x


def test_noise_larger_than_the_signal_stops_early_with_a_wide_error():
    at, _ = _model(0.8)
    fit = dt.fit_curve(at, at([0.42]).mean * 1.0, [0.3], NAMES, replicates=R,
                       max_iterations=10)
    se = fit.std_errors["surface_energy"]
    assert abs(fit.x["surface_energy"] - 0.42) <= 2.0 * se
    assert se / fit.x["surface_energy"] > 0.2


def test_two_parameters_the_curve_cannot_separate_are_reported():
    at, _ = _model(0.01, exponents=(B, B))  # only the product x1 x2 moves the curve
    fit = dt.fit_curve(at, at([0.42, 0.5]).mean, [0.3, 0.3], ("surface_energy",
                       "static_friction"), replicates=R, max_iterations=3)
    assert not fit.identifiable
    assert fit.correlation is None or abs(fit.correlation[0][1]) > 0.95


def test_an_interrupted_fit_resumes_to_the_uninterrupted_rows(tmp_path):
    at, _ = _model(0.01)
    y = at([0.42]).mean
    whole = dt.fit_curve(at, y, [0.1], NAMES, replicates=R, max_iterations=10,
                         work=tmp_path / "whole")
    at2, calls = _model(0.01)

    def stop(k, row):
        if k == 3:
            raise _Stop

    with pytest.raises(_Stop):
        dt.fit_curve(at2, y, [0.1], NAMES, replicates=R, max_iterations=10,
                     work=tmp_path / "cut", progress=stop)
    n_before = len(calls)
    again = dt.fit_curve(at2, y, [0.1], NAMES, replicates=R, max_iterations=10,
                         work=tmp_path / "cut")
    assert len(calls) - n_before == len(whole.log.rows) - 3  # the done trials are not redone
    assert again.log.rows == whole.log.rows and again.x == whole.x
    lines = (tmp_path / "cut" / "history.csv").read_text().splitlines()
    assert lines[0].startswith("trial,iteration,accepted,objective,rms_Nm,surface_energy")
    assert lines[1:] == (tmp_path / "whole" / "history.csv").read_text().splitlines()[1:]
    with pytest.raises(InputError, match="holds another fit"):
        dt.fit_curve(at2, 2.0 * y, [0.1], NAMES, replicates=R, work=tmp_path / "cut")


def test_the_files_give_the_fit_and_materials_a_dem_command_reads(tiny_scene, tmp_path):
    at, _ = _model(0.01)
    fit = dt.fit_curve(at, at([0.42]).mean, [0.1], NAMES, replicates=R, max_iterations=10)
    s = write_calibration_outputs(tmp_path, fit, fit.final, scene=tiny_scene,
                                  curve_path="x.csv", seeds=[0, 1, 2], validation_seeds=[7],
                                  command="test", wall_s=1.0)
    for key in ("fitted", "std_errors", "correlation", "target", "achieved",
                "validation_seeds", "iterations", "dem_runs", "dem_particle_steps", "wall_s",
                "converged", "estimator"):
        assert key in s, key
    m = read_materials(tmp_path / "calibrated_materials.json")
    assert m.particle_particle.surface_energy_J_m2 == pytest.approx(fit.x["surface_energy"])
    assert m.walls == tiny_scene.materials.walls  # only the fitted particle-particle value
    assert json.loads((tmp_path / "summary.json").read_text())["fitted"] == fit.x
    rows = (tmp_path / "curves.csv").read_text().splitlines()
    assert rows[0].startswith("rotation_deg,target_Nm") and len(rows) == 1 + M
    assert (tmp_path / "calibration.png").stat().st_size > 1000


def test_the_dig_gives_the_sweeps_curve_and_its_derivative(tiny_scene, tiny_bed_cache,
                                                          tiny_culled):
    """The calibrator's dig is the sweep's: its torque at the sample angles is the sweep's
    torque curve; its Jacobian is finite, and positive where the scoop carries soil."""
    rig = dt.pour_rigs(tiny_scene, [0], tiny_bed_cache)[0]
    rot = dt.dig_rotation_deg(rig)
    np.testing.assert_allclose(rot, tiny_culled.rotation_deg, rtol=1e-12)
    angles = rot[0:2]  # soil is on the scoop from entry
    ev = dt.evaluate([rig], NAMES, [tiny_scene.surface_energy], angles)
    assert ev.torque.shape == (1, 2) and ev.jac.shape == (1, 2, 1)
    # the same steps and laws; the two runs grow their pair lists at different steps
    # (stretches of 100 steps here, of one sample there), so the order of the force sums and
    # their last bits differ from then on, and the dig's chaos (an e-fold per ~70 steps,
    # docs/dem-gradients.md) lifts that to 3e-5 relative by the fifth sample (measured): equal
    # to the sweep before that growth
    np.testing.assert_allclose(ev.torque[0], tiny_culled.torque_Nm[0:2], rtol=1e-5)
    assert np.all(np.isfinite(ev.jac))
    loaded = ev.torque[0] > 0.01  # the scoop carries soil (a light touch may go either way)
    assert loaded.any() and np.all(ev.jac[0, loaded, 0] > 0)
    # dug to the first sample at or past the last angle, not further
    assert ev.particle_steps == rig.idx.size * (rig.n_relax + rig.n_approach + 2 * rig.seg) * 2


def test_bad_inputs_are_named(tiny_scene, tiny_bed_cache):
    at, _ = _model(0.01)
    with pytest.raises(InputError, match="one positive start value"):
        dt.fit_curve(at, np.ones(M), [-1.0], NAMES, replicates=R)
    with pytest.raises(InputError, match="replicates = 1"):
        dt.fit_curve(at, np.ones(M), [1.0], NAMES, replicates=1)
    with pytest.raises(InputError, match="max_iterations = 0"):
        dt.fit_curve(at, np.ones(M), [1.0], NAMES, replicates=R, max_iterations=0)
    with pytest.raises(InputError, match="must increase"):
        dt.Curve([0.0, -1.0], [0.1, 0.1])
    rigs = dt.pour_rigs(tiny_scene, [0, 0], tiny_bed_cache)
    with pytest.raises(InputError, match="fit = cohesion"):
        dt.fit_torque_curve(rigs, dt.Curve([-5.5, -4.5], [0.1, 0.1]), [1.0], ("cohesion",))
    with pytest.raises(InputError, match="fewer than two points inside the dig"):
        dt.fit_torque_curve(rigs, dt.Curve([20.0, 21.0], [0.1, 0.1]), [1.0], NAMES)


@pytest.mark.parametrize("extra, message", [
    (["--fit", "cohesion"], "--fit cohesion"),
    (["--replicates", "1"], "--replicates 1: must be >= 2"),
    (["--max-iterations", "0"], "--max-iterations 0"),
    (["--entry-angle", "80"], "--entry-angle 80 is outside"),
    (["--surface-energy", "nan"], "--surface-energy nan"),
])
def test_the_command_line_refuses_bad_input_and_writes_nothing(tmp_path, capsys, extra,
                                                                message):
    out = tmp_path / "out"
    curve = str(data_dir() / "ground_tests" / "jlu6_medium_alpha25_earth.csv")
    rc = main(["dem", "calibrate", "--target", "torque", "--curve", curve, "--scale", "tiny",
               "--out", str(out), *extra])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()
