"""``jaxregolith calibrate``: the default run on the shipped data, JSON/PNG output, one-line errors."""

import json

import pytest

from jaxregolith.cli import main


def test_default_run_on_shipped_data(tmp_path, capsys):
    js, png = tmp_path / "r.json", tmp_path / "r.png"
    rc = main(["calibrate", "--json", str(js), "--plot", str(png), "--predict-gravity", "moon"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "cohesion" in out and "fit RMS" in out and "SYNTHETIC" in out
    d = json.loads(js.read_text())
    for key in ("estimates", "std_errors", "correlation", "rms_Nm", "success", "condition_number"):
        assert key in d
    assert set(d["estimates"]) == {"cohesion", "friction_angle", "density"}
    assert 20 < d["estimates"]["friction_angle"] < 35  # degrees, not radians
    assert d["success"] is True
    assert d["prediction"]["gravity_m_s2"] == pytest.approx(1.633)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_curve_prints_the_identifiability_warning(capsys):
    from jaxregolith._data import data_dir

    f = data_dir() / "ground_tests" / "jlu6_medium_alpha30_earth.csv"
    assert main(["calibrate", str(f)]) == 0
    assert "NOT IDENTIFIABLE" in capsys.readouterr().out
    assert main(["calibrate", str(f), "--fit", "cohesion,density"]) == 0
    assert "NOT IDENTIFIABLE" not in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--fit", "cohesion,colour"], "unknown parameter 'colour'"),
        (["--solver", "magic"], "unknown solver 'magic'"),
        (["--model", "nope"], "unknown model 'nope'"),
        (["--fixed", "density"], "is not NAME=VALUE"),
        (["/nonexistent/x.csv"], "does not exist"),
    ],
)
def test_bad_input_is_one_line(argv, needle, capsys):
    assert main(["calibrate", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and err.startswith("jaxregolith calibrate: error:")


def test_malformed_file_is_one_line(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("# entry_angle_deg = 30\n# gravity_m_s2 = 9.8\nrotation_deg,torque_Nm\n0,1\n1,x\n")
    assert main(["calibrate", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{p}:5: column 'torque_Nm': 'x' is not a number" in err and "\n" not in err


def test_predict_csv_files_are_valid_calibration_input(tmp_path, capsys):
    # The files `jaxregolith predict --csv` writes (extra columns, text metadata) fit back to the
    # parameters they were made with.
    paths = []
    for a in ("25", "35"):
        p = tmp_path / f"dense{a}.csv"
        assert main(["predict", "--soil", "dense", "--entry-angle", a, "--points", "101", "--csv", str(p)]) == 0
        paths.append(str(p))
    capsys.readouterr()
    js = tmp_path / "fit.json"
    assert main(["calibrate", *paths, "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["estimates"]["cohesion"] == pytest.approx(1150.0, rel=1e-6)
    assert d["estimates"]["friction_angle"] == pytest.approx(25.9, rel=1e-6)
    assert d["estimates"]["density"] == pytest.approx(1430.0, rel=1e-6)
