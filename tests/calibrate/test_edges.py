"""The calibration edges of issue 17: where fixed values come from (item 1), fitted-and-fixed and
duplicate files (2), curves outside their geometry and lack of fit (3), the lunar prediction's two
bands (4), and what triggered the identifiability warning (12)."""

import json
import math

import numpy as np
import pytest

from jaxregolith import params
from jaxregolith.calibrate import fit, load_curves, predict, synthetic_curve, synthetic_curves
from jaxregolith.calibrate.report import LACK_OF_FIT_RATIO, lack_of_fit
from jaxregolith.cli import main
from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import write_torque_csv

Z95 = 1.959963984540054


def write_curve(path, curve, meta=None, source="synthetic"):
    """A schema-1 file of a TorqueCurve with the given numeric metadata (degrees, SI)."""
    md = {"entry_angle_deg": round(math.degrees(curve.entry_angle), 12), "gravity_m_s2": curve.gravity}
    md.update(meta or {})
    cols = {"rotation_deg": np.round(np.degrees(curve.theta), 12), "torque_Nm": curve.torque}
    write_torque_csv(path, cols, md, {"source": source})
    return str(path)


@pytest.fixture(scope="module")
def dem_like(tmp_path_factory):
    """Two 'DEM' curves of a soil of density 1524 whose files state the density only."""
    d = tmp_path_factory.mktemp("dem")
    soil = params.Soil(cohesion=700.0, friction_angle=math.radians(30.0), density=1524.0,
                       external_friction_angle=math.radians(32.0))
    curves = synthetic_curves(soil, [25.0, 35.0], noise_Nm=0.01, seed=2)
    return [write_curve(d / f"dem{i}.csv", c, {"density_kg_m3": 1524.0}, "dem")
            for i, c in enumerate(curves)]


# -- item 1 -------------------------------------------------------------------------------------


def test_fixed_density_comes_from_the_files(dem_like, tmp_path, capsys):
    js = tmp_path / "r.json"
    assert main(["calibrate", *dem_like, "--fit", "cohesion,friction_angle", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "fixed: density = 1524 kg/m^3 (from the files' metadata: 2 of 2 files state density_kg_m3 = 1524)" in out
    d = json.loads(js.read_text())
    assert d["fixed"] == {"density": 1524.0}
    assert d["fixed_sources"]["density"]["source"] == "metadata"
    # and so the fitted parameters are those of the soil the curves were made with
    lo, hi = d["ci95"]["friction_angle"]
    assert lo < 30.0 < hi


def test_noise_free_dense_cohesion_density_interval_contains_the_truth(tmp_path, capsys):
    """Issue 17: density 1310.8 +- 2.47 (friction silently from 'medium'); now 25.9 deg from the
    files, and the estimate is the truth to round-off."""
    paths = []
    for a in ("25", "35"):
        p = tmp_path / f"dense{a}.csv"
        assert main(["predict", "--soil", "dense", "--entry-angle", a, "--points", "101", "--csv", str(p)]) == 0
        paths.append(str(p))
    js = tmp_path / "fit.json"
    assert main(["calibrate", *paths, "--fit", "cohesion,density", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "friction_angle = 25.9 deg (from the files' metadata" in out
    d = json.loads(js.read_text())
    assert d["estimates"]["density"] == pytest.approx(1430.0, rel=1e-9)
    lo, hi = d["ci95"]["density"]
    assert lo <= 1430.0 <= hi


def test_given_value_wins_then_metadata_then_preset(soil):
    curves = synthetic_curves(soil, [25.0, 35.0], noise_Nm=0.02, seed=4)  # state all three
    r = fit(curves, "cohesion,density", fixed={"friction_angle": 28.0}, soil="dense")
    assert r.fixed == {"friction_angle": 28.0} and r.fixed_sources["friction_angle"].source == "fixed"
    r = fit(curves, "cohesion,density", soil="dense")
    assert r.fixed["friction_angle"] == pytest.approx(27.4) and r.fixed_sources["friction_angle"].source == "metadata"
    bare = [c.__class__(**{**c.__dict__, "truth": {}}) for c in curves]
    r = fit(bare, "cohesion,density", soil="dense")
    assert r.fixed["friction_angle"] == pytest.approx(25.9) and r.fixed_sources["friction_angle"].source == "preset"
    assert "from the preset 'dense'" in r.report()
    with pytest.raises(InputError, match="friction_angle is not fitted and nothing gives its value"):
        fit(bare, "cohesion,density")


def test_files_that_disagree_stop_the_fit(soil):
    a, b = synthetic_curves(soil, [25.0, 35.0], noise_Nm=0.02, seed=4)
    b = b.__class__(**{**b.__dict__, "truth": {**b.truth, "density": 1430.0}, "label": "b.csv"})
    with pytest.raises(InputError, match="disagree on density .*1350 kg/m\\^3, b.csv 1430 kg/m\\^3"):
        fit([a, b], "cohesion,friction_angle")
    fit([a, b], "cohesion,friction_angle", fixed={"density": 1400.0})  # a given value settles it


# -- item 2 -------------------------------------------------------------------------------------


def test_fitted_and_fixed_is_an_error(noisy3):
    with pytest.raises(InputError, match="cohesion is both fitted .* and fixed .*not both"):
        fit(noisy3, "cohesion", fixed={"cohesion": 500.0})


def test_one_file_twice_is_refused(dem_like, tmp_path):
    with pytest.raises(InputError, match="is the same file as"):
        load_curves([dem_like[0], dem_like[0]])
    link = tmp_path / "link.csv"
    link.symlink_to(dem_like[0])
    with pytest.raises(InputError, match="is the same file as"):
        load_curves([dem_like[0], link])


# -- item 3 -------------------------------------------------------------------------------------


def test_rotation_outside_the_sweep_and_geometry_are_refused(soil, tmp_path):
    c = synthetic_curve(soil, 30.0, n_points=21)
    p = write_curve(tmp_path / "a.csv", c)
    text = open(p).read()
    (tmp_path / "rot.csv").write_text(text.replace("# entry_angle_deg = 30.0", "# entry_angle_deg = 20.0"))
    with pytest.raises(InputError, match=r"rot.csv:\d+: rotation_deg = -30 is outside the sweep \[-20, 20\]"):
        load_curves([tmp_path / "rot.csv"])
    # a rotation 1e-7 deg beyond alpha (round-off of a writer) is still on the sweep
    (tmp_path / "ok.csv").write_text(text.replace("\n30.0,", "\n30.0000001,"))
    load_curves([tmp_path / "ok.csv"])
    (tmp_path / "a80.csv").write_text(text.replace("# entry_angle_deg = 30.0", "# entry_angle_deg = 80.0"))
    with pytest.raises(InputError, match="a80.csv: entry_angle_deg = 80 deg cuts 169 mm deep"):
        load_curves([tmp_path / "a80.csv"])


def test_lack_of_fit_statistic_is_one_for_the_right_model(noisy3):
    """Right model, independent noise sigma = 0.02: the successive-difference noise estimate is
    sigma and the ratio is 1, to within a few 1/sqrt(600) = 0.04."""
    r = fit(noisy3)
    lof = lack_of_fit(r)
    assert lof["noise_from_differences_Nm"] == pytest.approx(0.02, rel=0.1)
    assert lof["ratio"] == pytest.approx(1.0, abs=0.2)
    assert not any(w.startswith("LACK OF FIT") for w in r.warnings)


def test_a_systematic_misfit_is_reported(soil):
    curves = synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=5)
    bumped = [c.__class__(**{**c.__dict__, "torque": c.torque + 0.15 * np.sin(3 * c.theta / c.entry_angle * np.pi)})
              for c in curves]
    r = fit(bumped)
    lof = lack_of_fit(r)
    assert lof["ratio"] > LACK_OF_FIT_RATIO
    assert lof["noise_from_differences_Nm"] == pytest.approx(0.02, rel=0.25)  # still the noise
    assert any(w.startswith("LACK OF FIT: the residual RMS") for w in r.warnings)


def test_every_parameter_at_a_bound_is_a_lack_of_fit(soil):
    flipped = [c.__class__(**{**c.__dict__, "torque": -c.torque})
               for c in synthetic_curves(soil, [25.0, 35.0], noise_Nm=0.02, seed=6)]
    r = fit(flipped)
    assert any(w.startswith("LACK OF FIT: every fitted parameter ended at a bound") for w in r.warnings)


# -- item 4 -------------------------------------------------------------------------------------


def test_prediction_interval_covers_new_measurements_and_the_band_does_not(soil):
    r = fit(synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.02, seed=9))
    pr = predict(r, gravity="moon", entry_angle_deg=30.0, n_points=400)
    np.testing.assert_allclose(pr.prediction_upper - pr.torque, Z95 * np.sqrt(pr.se**2 + pr.sigma**2), rtol=1e-12)
    np.testing.assert_allclose(pr.upper - pr.torque, Z95 * pr.se, rtol=1e-12)
    new = synthetic_curve(soil, 30.0, gravity="moon", n_points=400, noise_Nm=0.02, seed=123)
    in_pi = np.mean((new.torque >= pr.prediction_lower) & (new.torque <= pr.prediction_upper))
    in_cb = np.mean((new.torque >= pr.lower) & (new.torque <= pr.upper))
    assert in_pi > 0.9  # ~0.95 (400 samples: +- 0.01)
    assert in_cb < 0.5  # the band of the mean is much narrower than the noise
    assert pr.conditions == {"gravity": "given", "entry_angle": "given"}


def test_default_prediction_says_whose_entry_angle(capsys, tmp_path):
    assert main(["calibrate", "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "entry angle 25 deg, the first curve's (jlu6_medium_alpha25_earth.csv; the curves have entry angles 25, 30, 35 deg" in out
    assert "95% confidence band of the model curve" in out
    assert "95% prediction interval of a new measurement" in out
    assert "not included: the error of the model itself" in out
    p = json.loads((tmp_path / "r.json").read_text())["prediction"]
    lo, hi = p["peak_prediction_interval_Nm"]
    clo, chi = p["peak_confidence_band_Nm"]
    assert lo < clo < p["peak_torque_Nm"] < chi < hi


def test_curves_with_one_entry_angle_predict_at_it(soil):
    r = fit(synthetic_curves(soil, [30.0, 30.0], ["earth", "moon"], noise_Nm=0.02, seed=3),
            "cohesion,density")
    pr = predict(r, gravity="moon", n_points=11)
    assert pr.entry_angle == pytest.approx(math.radians(30.0))
    assert pr.conditions["entry_angle"] == "the calibration curves'"


# -- item 12 ------------------------------------------------------------------------------------


def test_poorly_identified_says_what_triggered_it(noisy3):
    r = fit(noisy3, "cohesion,density")
    (w,) = [w for w in r.warnings if w.startswith("poorly identified")]
    assert "strongly correlated estimates cohesion/density" in w
    assert "beyond the threshold |r| > 0.95" in w
    assert f"the condition number {r.condition_number:.3g} is below its threshold 1e+04" in w
