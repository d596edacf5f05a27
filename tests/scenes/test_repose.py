"""The lifting-cylinder angle of repose: the heap's slope measure, and the test end to end."""

import math

import numpy as np
import pytest

from jaxregolith.cli import main
from jaxregolith.scenes import repose

# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = pytest.mark.engine_opt_level(3)


def _cone_of_spheres(angle_deg, height=0.05, r=1e-3, seed=0):
    """Spheres resting on a cone h(rho) = height - rho tan(angle), filled below it."""
    rng = np.random.default_rng(seed)
    rho_max = height / math.tan(math.radians(angle_deg))
    rho = rho_max * np.sqrt(rng.random(20000))
    phi = 2 * math.pi * rng.random(20000)
    surf = height - rho * math.tan(math.radians(angle_deg))
    z = surf * rng.random(20000) ** 0.2 - r  # most of them near the surface, tops below it
    pos = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), np.maximum(z, r)])
    return pos, np.full(pos.shape[0], r)


@pytest.mark.parametrize("angle", [25.0, 35.0, 50.0])
def test_heap_angle_reads_a_cones_slope(angle):
    pos, rad = _cone_of_spheres(angle)
    got, h, radius, *_, stood = repose.heap_angle(pos, rad, (0.0, 0.0), 2e-3, tube_radius=5e-3)
    assert not stood
    assert got == pytest.approx(angle, abs=1.5)  # rings of 2 mm on a 50 mm heap
    # the apex ring's highest top is below the apex by at most its width's drop (and a radius)
    assert 0.05 - 2e-3 * math.tan(math.radians(angle)) - 1e-3 <= h <= 0.05


def test_a_standing_column_is_90_degrees():
    rng = np.random.default_rng(1)
    pos = np.column_stack([0.004 * (rng.random(200) - 0.5), 0.004 * (rng.random(200) - 0.5),
                           0.03 * rng.random(200) + 1e-3])
    got, *_, stood = repose.heap_angle(pos, np.full(200, 1e-3), (0.0, 0.0), 1e-3,
                                       tube_radius=3e-3)
    assert stood and got == 90.0


def test_the_test_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "r"
    rc = main(["dem", "repose", "--scale", "tiny", "--cylinder-diameter", "6", "--fill", "1",
               "--lift-speed", "0.02", "--no-progress", "--out", str(out)])
    assert rc == 0
    import json

    s = json.loads((out / "summary.json").read_text())
    assert s["settled"] and s["particles"] > 50
    assert 0.0 < s["angle_of_repose_deg"] <= 90.0
    assert s["heap_height_m"] <= 1.0 * 6 * 0.006 + 1e-9  # no higher than the fill
    assert (out / "repose.png").stat().st_size > 10_000
    import meshio

    assert meshio.read(out / "heap.vtu").points.shape == (s["particles"], 3)
    assert s["materials"]["particle"]["shear_modulus_Pa"] == pytest.approx(1.35e7 / 4)
