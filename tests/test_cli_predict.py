"""``jaxregolith predict`` and ``jaxregolith sweep``: outputs, overrides, and one-line errors."""

import csv
import json
import math

import numpy as np
import pytest

from jaxregolith import params
from jaxregolith.cli import main
from jaxregolith.excavation import ModelConfig, summarize, torque_curve
from jaxregolith.io.torque_csv import read_torque_csv


def run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors (invalid choice, missing value)
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def library_curve(soil_name="medium", alpha_deg=30.0, g=9.8, n=201, config=ModelConfig(), **over):
    from dataclasses import replace

    soil = replace(params.soil_preset(soil_name), **over)
    op = params.Operation(math.radians(alpha_deg), math.radians(10.0), g).astype(None)
    tool = params.shovel_preset()
    c = torque_curve(config, soil, tool, op, n)
    return c, summarize(c, soil, tool, op)


def test_predict_writes_csv_json_png(tmp_path, capsys):
    paths = {k: tmp_path / f"out.{k}" for k in ("csv", "json", "png")}
    rc, out, err = run(["predict", "--csv", str(paths["csv"]), "--json", str(paths["json"]),
                        "--plot", str(paths["png"])], capsys)
    assert rc == 0, err
    assert "peak torque" in out and "max depth" in out and "work" in out
    curve, summary = library_curve()
    f = read_torque_csv(paths["csv"])
    for col in ("rotation_deg", "depth_m", "torque_Nm", "torque_t1_Nm", "torque_t2_Nm"):
        assert col in f.columns
    np.testing.assert_allclose(f.rotation_deg, np.degrees(np.asarray(curve.theta)), atol=1e-11)
    np.testing.assert_allclose(f.torque_Nm, np.asarray(curve.torque), rtol=1e-13)
    np.testing.assert_allclose(f.columns["torque_t1_Nm"] + f.columns["torque_t2_Nm"], f.torque_Nm, rtol=1e-13)
    assert f.rotation_deg[0] == -30.0 and f.rotation_deg[-1] == 30.0
    m = f.metadata
    assert m["entry_angle_deg"] == 30.0 and m["gravity_m_s2"] == 9.8
    assert m["angular_speed_deg_s"] == 10.0
    assert (m["tool_width_m"], m["tool_length_m"], m["tool_radius_m"]) == (0.04, 0.145, 0.205)
    assert (m["cohesion_Pa"], m["friction_angle_deg"], m["density_kg_m3"]) == (500.0, 27.4, 1350.0)
    assert m["external_friction_angle_deg"] == 32.0
    assert f.text["source"] == "model:paper"
    report = json.loads(paths["json"].read_text())
    assert report["peak_torque_Nm"] == pytest.approx(float(summary.peak_torque), rel=1e-13)
    assert report["max_depth_m"] == pytest.approx(float(summary.max_depth), rel=1e-13)
    assert report["work_J"] == pytest.approx(float(summary.work), rel=1e-13)
    assert report["swept_volume_m3"] == pytest.approx(float(summary.swept_volume), rel=1e-13)
    assert report["swept_mass_kg"] == pytest.approx(float(summary.swept_mass), rel=1e-13)
    assert report["inputs"]["entry_angle_deg"] == 30.0 and report["inputs"]["model"] == "paper"
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_explicit_values_override_the_preset(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run(["predict", "--soil", "dense", "--csv", str(a)], capsys)[0] == 0
    rc, _, err = run(["predict", "--soil", "dense", "--cohesion", "2300", "--gravity", "moon",
                      "--entry-angle", "35", "--csv", str(b)], capsys)
    assert rc == 0, err
    fa, fb = read_torque_csv(a), read_torque_csv(b)
    assert fb.metadata["cohesion_Pa"] == 2300.0 and fb.metadata["density_kg_m3"] == 1430.0
    assert fb.metadata["gravity_m_s2"] == 1.633 and fb.metadata["entry_angle_deg"] == 35.0
    curve, _ = library_curve("dense", 35.0, 1.633, cohesion=2300.0)
    np.testing.assert_allclose(fb.torque_Nm, np.asarray(curve.torque), rtol=1e-13)
    # at the same rotation angle the depth is larger for 35 deg; T2 ~ c d
    assert fa.metadata["cohesion_Pa"] == 1150.0


@pytest.mark.parametrize("model", ["swick-perumpral", "mckyes", "reece"])
def test_predict_other_models(tmp_path, capsys, model):
    path = tmp_path / "c.csv"
    rc, _, err = run(["predict", "--model", model, "--failure-angle", "critical", "--rake-law",
                      "geometric", "--points", "31", "--csv", str(path)], capsys)
    assert rc == 0, err
    f = read_torque_csv(path)
    assert f.torque_Nm.size == 31 and f.text["model"] == model
    curve, _ = library_curve(n=31, config=ModelConfig(model, "critical", "geometric"))
    np.testing.assert_allclose(f.torque_Nm, np.asarray(curve.torque), rtol=1e-13)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--soil", "wet"], "unknown soil preset 'wet'; choose one of loose, medium, dense"),
        (["--entry-angle", "95"], "--entry-angle 95 is outside the valid range (0, 90) deg"),
        (["--entry-angle", "0"], "--entry-angle 0 is outside the valid range"),
        (["--density", "-1300"], "--density -1300 is outside the valid range (0, 20000] kg/m^3"),
        (["--friction-angle", "75"], "--friction-angle 75 is outside the valid range [0, 60] deg"),
        (["--cohesion", "-1"], "--cohesion -1 is outside the valid range"),
        (["--gravity", "mars"], "gravity 'mars' is neither a preset (earth, moon) nor a number"),
        (["--gravity", "-3"], "--gravity -3 is outside the valid range [0, 100] m/s^2"),
        (["--points", "1"], "--points 1 is outside the valid range [2, 1000000]"),
        (["--friction-angle", "55", "--external-friction-angle", "55"], "wedge angle eta"),
        (["--model", "coulomb"], "invalid choice: 'coulomb'"),
        (["--entry-angle", "thirty"], "invalid float value: 'thirty'"),
        (["--csv", "/nonexistent-dir/x.csv"], "--csv /nonexistent-dir/x.csv: the folder /nonexistent-dir does not exist"),
    ],
)
def test_predict_bad_input_is_one_line(argv, needle, capsys):
    rc, out, err = run(["predict", *argv], capsys)
    assert rc == 2
    assert needle in err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("jaxregolith predict: error:")


def test_help_mentions_units(capsys):
    rc, out, _ = run(["predict", "--help"], capsys)
    assert rc == 0
    for unit in ("Pa", "kg/m^3", "degrees", "m/s^2", "N m"):
        assert unit in out
    rc, out, _ = run(["sweep", "--help"], capsys)
    assert rc == 0 and "start:stop:step" in out


def read_sweep(path):
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def test_sweep_one_row_per_set(tmp_path, capsys):
    path = tmp_path / "s.csv"
    rc, out, err = run(["sweep", "--soil", "loose,dense", "--entry-angle", "20:30:5",
                        "--gravity", "earth,moon", "--csv", str(path)], capsys)
    assert rc == 0, err
    rows = read_sweep(path)
    assert len(rows) == 2 * 3 * 2
    assert [r["soil"] for r in rows] == ["loose"] * 6 + ["dense"] * 6
    assert [float(r["entry_angle_deg"]) for r in rows[:6]] == [20, 20, 25, 25, 30, 30]
    assert [float(r["gravity_m_s2"]) for r in rows[:2]] == [9.8, 1.633]
    for r in (rows[0], rows[9]):
        curve, s = library_curve(r["soil"], float(r["entry_angle_deg"]), float(r["gravity_m_s2"]))
        assert float(r["peak_torque_Nm"]) == pytest.approx(float(s.peak_torque), rel=1e-13)
        assert float(r["work_J"]) == pytest.approx(float(s.work), rel=1e-13)
        assert float(r["max_depth_m"]) == pytest.approx(float(s.max_depth), rel=1e-13)
        assert float(r["swept_mass_kg"]) == pytest.approx(float(s.swept_mass), rel=1e-13)


def test_sweep_per_point(tmp_path, capsys):
    path = tmp_path / "p.csv"
    rc, _, err = run(["sweep", "--cohesion", "0,400", "--points", "7", "--per-point",
                      "--csv", str(path)], capsys)
    assert rc == 0, err
    rows = read_sweep(path)
    assert len(rows) == 2 * 7
    assert {r["case"] for r in rows} == {"0", "1"}
    curve, _ = library_curve(n=7, cohesion=400.0)
    np.testing.assert_allclose([float(r["torque_Nm"]) for r in rows[7:]], np.asarray(curve.torque),
                               rtol=1e-13)
    zero = [float(r["torque_t2_Nm"]) for r in rows[:7]]
    assert zero == [0.0] * 7  # no cohesion: no T2


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--entry-angle", "20:40"], "range '20:40' must be start:stop:step"),
        (["--entry-angle", "40:20:5"], "needs stop >= start"),
        (["--entry-angle", "20:40:0"], "needs a step > 0"),
        (["--cohesion", "1,,2"], "empty value"),
        (["--density", "heavy"], "'heavy' is not a number"),
        (["--soil", "loose,wet"], "unknown soil preset 'wet'"),
        (["--gravity", "earth,mars"], "'mars' is neither a preset"),
        (["--friction-angle", "10:70:10"], "--friction-angle 70 is outside the valid range [0, 60] deg"),
        (["--density=-5,1000"], "--density -5 is outside the valid range"),
        (["--entry-angle", "0:90:1e-6"], "at most"),
    ],
)
def test_sweep_bad_input_is_one_line(tmp_path, argv, needle, capsys):
    rc, _, err = run(["sweep", "--csv", str(tmp_path / "x.csv"), *argv], capsys)
    assert rc == 2
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_predict_outside_the_tested_range_warns_but_runs(tmp_path, capsys):
    """Issue 17 item 5: 60 deg is inside the shovel's geometry (<= 72.98 deg) but outside the
    paper's tests (20-40 deg, depth <= 50 mm): predicted, with a warning (89 deg is refused:
    tests/test_bad_inputs.py)."""
    js = tmp_path / "s.json"
    rc, out, err = run(["predict", "--entry-angle", "60", "--friction-angle", "20",
                        "--json", str(js)], capsys)
    assert rc == 0, err
    assert ("WARNING: entry angle 60 deg is outside the paper's tested entry angles 20-40 deg; "
            "its deepest cut 102 mm is beyond the tested depths (0-50 mm)") in out
    assert json.loads(js.read_text())["warnings"] == [out.split("WARNING: ")[1].splitlines()[0]]
    rc, out, _ = run(["predict", "--entry-angle", "30"], capsys)
    assert rc == 0 and "WARNING" not in out
