"""The torque-curve CSV schema: round trip, loading into curves, and errors naming file/line/column."""

import math

import numpy as np
import pytest

from jaxregolith.calibrate import load_curves
from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import TorqueCurveFormatError, read_torque_csv, write_torque_csv

GOOD = """# jaxregolith torque curve, schema 1
# source = model:paper
# entry_angle_deg = 30
# gravity_m_s2 = 9.8
rotation_deg,depth_m,torque_Nm
-30,0,0
0,0.0275,1.2
30,0,0
"""


def _write(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_round_trip_of_what_predict_writes(tmp_path):
    theta = np.linspace(-30, 30, 7)
    cols = {"rotation_deg": theta, "depth_m": np.zeros(7), "torque_Nm": np.sin(np.radians(theta)) ** 2,
            "torque_t1_Nm": np.ones(7)}
    p = tmp_path / "pred.csv"
    write_torque_csv(p, cols, {"entry_angle_deg": 30.0, "gravity_m_s2": 1.633}, {"source": "model:paper"})
    f = read_torque_csv(p)
    np.testing.assert_array_equal(f.torque_Nm, cols["torque_Nm"])
    np.testing.assert_array_equal(f.columns["torque_t1_Nm"], np.ones(7))
    assert f.metadata["gravity_m_s2"] == 1.633 and f.text["source"] == "model:paper"
    (c,) = load_curves([p])
    assert c.gravity == 1.633 and math.isclose(c.entry_angle, math.radians(30))
    np.testing.assert_allclose(c.theta, np.radians(theta), rtol=0, atol=1e-15)


def test_shipped_ground_tests_load_and_are_labelled_synthetic():
    from jaxregolith._data import data_dir

    paths = sorted((data_dir() / "ground_tests").glob("*.csv"))
    assert len(paths) == 3
    curves = load_curves(paths)
    assert [round(math.degrees(c.entry_angle)) for c in curves] == [25, 30, 35]
    assert all(c.source == "synthetic" and c.n == 200 for c in curves)
    assert all(c.truth["cohesion"] == 500.0 for c in curves)


@pytest.mark.parametrize(
    "text, needle",
    [
        (GOOD.replace("rotation_deg,depth_m,torque_Nm", "rotation_deg,depth_m,torque"), ":5: missing column 'torque_Nm'"),
        (GOOD.replace("0,0.0275,1.2", "0,0.0275,abc"), ":7: column 'torque_Nm': 'abc' is not a number"),
        (GOOD.replace("0,0.0275,1.2", "0,nan,1.2"), ":7: column 'depth_m': 'nan' is not a finite number"),
        (GOOD.replace("0,0.0275,1.2", "0,0.0275,"), ":7: column 'torque_Nm': '' is not a number"),
        (GOOD.replace("0,0.0275,1.2", "0,0.0275"), ":7: 2 values but the header has 3 columns"),
        (GOOD.replace("# gravity_m_s2 = 9.8\n", ""), "missing metadata line '# gravity_m_s2"),
        (GOOD.replace("# gravity_m_s2 = 9.8", "# gravity_m_s2 = nine"), ":4: metadata 'gravity_m_s2'"),
        (GOOD + "# gravity_m_s2 = 1.6\n", ":9: metadata line"),
        (GOOD.replace("# source = model:paper", "# gravity_m_s2 = 1.6"), ":4: metadata 'gravity_m_s2' given twice"),
        ("", "the file is empty"),
        ("# jaxregolith torque curve, schema 1\n# entry_angle_deg = 30\n", "the file is empty"),
        (GOOD.split("-30,0,0")[0], "no data rows after the header on line 5"),
    ],
)
def test_malformed_files_name_file_line_and_column(tmp_path, text, needle):
    p = _write(tmp_path, text)
    with pytest.raises(TorqueCurveFormatError) as e:
        read_torque_csv(p)
    assert str(p) in str(e.value) and needle in str(e.value)
    with pytest.raises(ValueError):  # the loader surfaces the same error
        load_curves([p])


def test_missing_file_and_no_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_curves([tmp_path / "nope.csv"])
    with pytest.raises(ValueError, match="no torque-curve files"):
        load_curves([])


def test_out_of_range_metadata_is_reported_with_the_file(tmp_path):
    p = _write(tmp_path, GOOD.replace("entry_angle_deg = 30", "entry_angle_deg = 95"))
    with pytest.raises(ValueError, match=r"c\.csv: entry_angle = 95 deg is outside the valid range"):
        load_curves([p])
