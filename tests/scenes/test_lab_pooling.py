"""A shear test continued with more pours in folders of its own (``X_s1``, ``X_s2``) is one
test: the folders are grouped, and the pooled envelope is the least-squares line through every
pour's points (checked against numpy's polyfit), its spread that of the pours' own lines."""

import json
import math

import numpy as np
import pytest

from jaxregolith.errors import InputError
from jaxregolith.scenes.shear_files import group_continuations, pooled_summary

SIGMA = np.array([100.0, 300.0, 700.0, 1500.0])


def _folder(path, seeds, lines):
    """A test folder as dem shear writes it: envelope.csv (one row per run) and summary.json."""
    path.mkdir()
    rows = ["# one row per run",
            "replicate,normal_stress_Pa,peak_shear_stress_Pa,residual_shear_stress_Pa"]
    for k, (c, phi) in enumerate(lines):
        for s in SIGMA:
            tau = c + s * math.tan(math.radians(phi)) + 7.0 * math.sin(s + k)  # some scatter
            rows.append(f"{k},{s},{tau},{0.8 * tau}")
    (path / "envelope.csv").write_text("\n".join(rows) + "\n")
    (path / "summary.json").write_text(json.dumps({
        "seeds": seeds, "replicates": len(seeds), "bond_numbers": [0.4, 0.1, 0.06, 0.03],
        "inertial_number_max": 1e-3, "particles": 1017, "wall_s": 60.0 * len(seeds),
        "steps": 1000 * len(seeds)}))
    return path


def test_continuations_are_one_test_fitted_through_every_pour(tmp_path):
    a = _folder(tmp_path / "shear_t6_1314", [0], [(500.0, 40.0)])
    b = _folder(tmp_path / "shear_t6_1314_s1", [1], [(650.0, 35.0)])
    c = _folder(tmp_path / "shear_t6_1314_s2", [2], [(420.0, 44.0)])
    other = _folder(tmp_path / "shear_medium", [0, 1], [(500.0, 40.0), (550.0, 38.0)])
    groups = group_continuations([a, b, c, other])
    assert groups == {"shear_t6_1314": [a, b, c], "shear_medium": [other]}

    pooled = pooled_summary(groups["shear_t6_1314"])
    points = np.loadtxt([ln for f in (a, b, c) for ln in
                         (f / "envelope.csv").read_text().splitlines()[2:]], delimiter=",")
    slope, icpt = np.polyfit(points[:, 1], points[:, 2], 1)
    assert pooled["cohesion_Pa"] == pytest.approx(icpt, rel=1e-10)
    assert pooled["friction_angle_deg"] == pytest.approx(math.degrees(math.atan(slope)), rel=1e-10)
    own = [np.polyfit(points[k * 4:(k + 1) * 4, 1], points[k * 4:(k + 1) * 4, 2], 1)
           for k in range(3)]
    assert pooled["cohesion_Pa_std"] == pytest.approx(np.std([o[1] for o in own], ddof=1),
                                                      rel=1e-9)
    assert pooled["friction_angle_deg_std"] == pytest.approx(
        np.std([math.degrees(math.atan(o[0])) for o in own], ddof=1), rel=1e-9)
    assert pooled["replicates"] == 3 and pooled["seeds"] == [0, 1, 2]
    assert pooled["wall_s"] == 180.0 and pooled["steps"] == 3000
    # one folder is its own summary
    assert pooled_summary([other]) == json.loads((other / "summary.json").read_text())


def test_the_same_seed_twice_is_refused(tmp_path):
    a = _folder(tmp_path / "shear_x", [0], [(500.0, 40.0)])
    b = _folder(tmp_path / "shear_x_s1", [0], [(650.0, 35.0)])
    with pytest.raises(InputError, match="the same seed twice"):
        pooled_summary([a, b])
