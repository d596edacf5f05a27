"""Cross-check against a mature DEM code: LIGGGHTS 3.8.0, where it is installed (Debian's
``liggghts`` package). Skipped otherwise: the suite never depends on it.

The same head-on impact (R = 1.5 mm, G = 1.35e7 Pa, nu = 0.39, rho = 2900 kg/m^3, 0.5 m/s, same
time step) run in both codes must give the same returned restitution and contact duration; both
use Hertz with restitution-based damping (Tsuji/LIGGGHTS form), so they agree to round-off.
"""

import importlib.util
import shutil
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS not installed")


def _compare_module():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "liggghts_compare.py"
    spec = importlib.util.spec_from_file_location("liggghts_compare", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("e", [0.3, 0.84])
def test_impact_matches_liggghts(e):
    lc = _compare_module()
    from jaxregolith.dem import validate as dval

    e_jr, t_jr, info = dval._impact(e)
    e_lg, t_lg = lc.liggghts_impact(e, info["dt"], 2000)
    assert abs(e_jr - e_lg) <= 1e-6 * e_lg
    # Contact durations are counted in whole steps: equal to within one step.
    assert abs(t_jr - t_lg) <= 1.01 * info["dt"]
