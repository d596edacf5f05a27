"""The DEM shear-envelope calibrator (calibrate/dem_shear.py): the targets (Table 3 at Table 2's
densities, a user's table, their checks); the fit's wiring on a known smooth soil -- a
Mohr--Coulomb material whose c grows with the surface energy and whose tan(phi) with the
static friction, its derivatives handed over as the DEM's estimator hands them (too short,
and at fixed platen: with a normal-stress part the constant-stress correction must take
out) -- recovers the hidden parameters; three parameters from two numbers are reported as
not separable; the command line refuses bad input and writes nothing. The DEM's own part
(the shear's forward-mode derivative) is tested in tests/scenes/test_shear.py; a real
calibration on the tiny box costs minutes: docs/dem-shear-calibration.md."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from jaxregolith.calibrate import dem_shear as ds
from jaxregolith.cli import main
from jaxregolith.errors import InputError
from jaxregolith.scenes.shear import ShearSpec

SIG = (100.0, 300.0, 700.0, 1500.0)
SPEC = ShearSpec(scale="tiny", bulk_density=1350.0, normal_stresses=SIG)
#: the soil: c = K_C * Gamma, tan(phi) = K_T * mu_s, each pour's peaks off by its own noise
K_C, K_T, BIAS, SIGMA_PART = 3000.0, 0.7, 0.4, 0.3


@dataclass
class _Run:
    peak_Pa: float
    steps: int = 10


class _Sens:
    def __init__(self, peak, d_tau, d_sigma):
        self.run, self._d_tau, self._d_sigma = _Run(peak), d_tau, d_sigma
        self.d_tau = np.stack([d_tau, d_tau * np.nan])  # one record computed, one not

    def peak(self, slope=None):
        g = self._d_tau if slope is None else self._d_tau - slope * self._d_sigma
        return self.run.peak_Pa, g


class _Specimen:
    def __init__(self, noise):
        self.noise, self.pos = noise, np.zeros((5, 3))


def _soil(monkeypatch, calls):
    """shear_sensitivity of the known soil: the peak at x, its derivative BIAS x too short
    plus a part through the normal stress (the platen held) that the correction removes."""

    def sens(spec, sp, sigma, names, horizon):
        x = {n: spec.mats.particle_contact(n) for n in names}
        g, mu = x.get("surface_energy", 0.2), x.get("static_friction", 0.75)
        calls.append(dict(x))
        tan = K_T * mu
        peak = (K_C * g + sigma * tan) * (1.0 + sp.noise)
        exact = {"surface_energy": K_C * (1 + sp.noise),
                 "static_friction": sigma * K_T * (1 + sp.noise),
                 "rolling_friction": 0.5 * sigma * K_T * (1 + sp.noise)}
        d_sig = np.array([SIGMA_PART * sigma for _ in names])
        d_tau = BIAS * np.array([exact[n] for n in names]) + tan * d_sig
        return _Sens(peak, d_tau, d_sig)

    monkeypatch.setattr(ds, "shear_sensitivity", sens)


def test_targets_are_table3_at_table2s_density_and_checked(tmp_path):
    t = ds.table3_target("medium", 1350.0)
    assert (t.cohesion_Pa, t.friction_angle_deg) == (500.0, 27.4)
    np.testing.assert_allclose(t.at([0.0, 1000.0]), [500.0, 500.0 + 1000.0 * math.tan(math.radians(27.4))])
    f = tmp_path / "mine.csv"
    f.write_text("# my simulant\nstate,cohesion_kPa,internal_friction_angle_deg\nmine,0.8,31\n")
    mine = ds.read_targets(f, "mine", 1400.0)
    assert (mine.cohesion_Pa, mine.friction_angle_deg, mine.bulk_density_kg_m3) == (800.0, 31.0, 1400.0)
    with pytest.raises(InputError, match="no row for state 'dense'"):
        ds.read_targets(f, "dense", 1400.0)
    with pytest.raises(InputError, match="friction_angle_deg = 95"):
        ds.ShearTarget(500.0, 95.0, 1350.0)
    with pytest.raises(InputError, match="bulk density 1350 kg/m\\^3 is not the target's 1290"):
        ds.fit_shear(SPEC, [], ds.table3_target("loose", 1290.0))


def test_the_fit_recovers_a_known_soil_within_its_standard_errors(monkeypatch, tmp_path):
    calls = []
    _soil(monkeypatch, calls)
    specimens = [_Specimen(e) for e in (0.03, -0.02, 0.01)]
    target = ds.ShearTarget(1.6 * K_C * 0.2 / 1.0, math.degrees(math.atan(K_T * 0.6)), 1350.0)
    fit = ds.fit_shear(SPEC, specimens, target, max_iterations=12, work=tmp_path,
                       constant_stress=True)
    hidden = {"surface_energy": target.cohesion_Pa / K_C / (1 + np.mean([0.03, -0.02, 0.01])),
              "static_friction": math.tan(math.radians(target.friction_angle_deg)) / K_T
              / (1 + np.mean([0.03, -0.02, 0.01]))}
    assert fit.identifiable and fit.std_errors is not None
    for n, v in hidden.items():
        assert abs(fit.x[n] - v) <= max(2 * fit.std_errors[n], 0.01 * v), (n, fit.x, hidden)
    assert fit.iterations <= 10 and fit.converged, fit.stop_reason
    assert (tmp_path / "history.csv").read_text().splitlines()[0].count("rms_Pa") == 1


def test_three_parameters_from_c_and_phi_are_not_separable(monkeypatch):
    calls = []
    _soil(monkeypatch, calls)
    specimens = [_Specimen(e) for e in (0.03, -0.02)]
    fit = ds.fit_shear(SPEC, specimens, ds.table3_target("medium", 1350.0),
                       names=ds.FIT_NAMES, max_iterations=2)
    assert not fit.identifiable


@pytest.mark.parametrize("extra, message", [
    ([], "--target shear needs --state"),
    (["--state", "medium", "--fit", "cohesion"], "--fit cohesion"),
    (["--state", "medium", "--replicates", "1"], "--replicates 1: must be >= 2"),
    (["--state", "medium", "--curve", "x.csv"], "--curve is for --target torque"),
    (["--state", "medium", "--normal-stress", "100"], "at least two different normal stresses"),
    (["--state", "medium", "--box-width", "5"], "--box-width 5 is outside"),
    (["--state", "medium", "--surface-energy", "nan"], "--surface-energy nan"),
    (["--state", "medium", "--targets", "/nonexistent.csv"], "cannot read it"),
])
def test_the_command_line_refuses_bad_input_and_writes_nothing(tmp_path, capsys, extra,
                                                                message):
    out = tmp_path / "out"
    rc = main(["dem", "calibrate", "--target", "shear", "--scale", "tiny", "--out", str(out),
               *extra])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_the_jacobian_is_taken_at_constant_normal_stress(monkeypatch):
    """On noise-free pours the envelope's slope is the soil's tan(phi): the platen's part of
    the derivative is removed exactly, leaving the (short) derivative of the soil's line."""
    calls = []
    _soil(monkeypatch, calls)
    names, x = ("surface_energy", "static_friction"), np.array([0.2, 0.6])
    ev = ds.evaluate_shear(SPEC, [_Specimen(0.0), _Specimen(0.0)], names, x,
                           constant_stress=True)
    sig = np.asarray(SIG)
    exact = np.stack([np.full(sig.size, K_C), sig * K_T], axis=1) * x  # d peak / d log x
    np.testing.assert_allclose(ev.jac, np.stack([BIAS * exact] * 2), rtol=1e-9)
    np.testing.assert_allclose(ev.torque[0], K_C * 0.2 + sig * K_T * 0.6, rtol=1e-12)
    # the default: the platen held, the estimator's derivative as it is
    held = ds.evaluate_shear(SPEC, [_Specimen(0.0), _Specimen(0.0)], names, x)
    d_sig = SIGMA_PART * sig[:, None] * np.ones(2)
    np.testing.assert_allclose(held.jac[0], BIAS * exact + K_T * 0.6 * d_sig * x, rtol=1e-9)


def test_the_files_give_the_fit_and_materials_a_dem_command_reads(monkeypatch, tmp_path):
    import json

    from jaxregolith.calibrate.dem_shear_files import write_outputs
    from jaxregolith.io.materials import read_materials

    calls = []
    _soil(monkeypatch, calls)
    target = ds.table3_target("medium", 1350.0)
    fit = ds.fit_shear(SPEC, [_Specimen(0.02), _Specimen(-0.02)], target, max_iterations=3)
    peaks = [list(target.at(SIG) * 1.01), list(target.at(SIG) * 0.98)]
    achieved = {"cohesion_Pa": 480.0, "cohesion_se_Pa": 40.0, "friction_angle_deg": 28.0,
                "friction_angle_se_deg": 1.0, "cohesion_Pa_std": 30.0,
                "friction_angle_deg_std": 0.5, "bulk_density_kg_m3": 1350.0,
                "bulk_density_kg_m3_std": 0.0, "peak_shear_stresses_Pa": peaks,
                "particle_steps": 1000}
    s = write_outputs(tmp_path, fit, achieved, spec=SPEC, target=target,
                      validation_seeds=[1000, 1001], validation_wall_s=1.0, command="test",
                      wall_s=2.0)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    for key in ("fitted", "std_errors", "correlation", "target", "achieved", "validation_seeds",
                "iterations", "dem_runs", "dem_particle_steps", "wall_s", "converged",
                "estimator", "reproduce"):
        assert key in on_disk, key
    for key in ("cohesion_Pa", "friction_angle_deg", "bulk_density_kg_m3"):
        assert key in on_disk["achieved"] and key + "_std" in on_disk["achieved"]
    # 480 Pa is within 15 % of 500, 28.0 deg within 1.5 deg of 27.4
    assert s["achieved"]["cohesion_within"] and s["achieved"]["friction_angle_within"]
    assert s["target_reached"] and s["dem_runs"] == (fit.dem_runs + 2) * len(SIG)
    mats = read_materials(tmp_path / "calibrated_materials.json")
    for n, v in fit.x.items():
        assert mats.particle_contact(n) == pytest.approx(v, rel=1e-12)
    assert "--pour-surface-energy 0.166667" in s["reproduce"]
    assert (tmp_path / "calibration.png").stat().st_size > 0
    assert (tmp_path / "envelope.csv").read_text().count("\n") == 2 + len(SIG)
