"""A user's mesh tool in a bed (scenes/tool_dig.py): inputs checked before any step."""

import math

import numpy as np
import pytest

from jaxregolith.dem.motion import RigidMotion
from jaxregolith.errors import InputError
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.tool_dig import dig_with_mesh

SCENE = ex.make_scene(10.0, 1524.0, "earth", "tiny")


def _plate(z, half=0.02, centre=(0.045, 0.03)):
    """A horizontal square plate at height z [m] (two triangles)."""
    cx, cy = centre
    v = np.array([[cx - half, cy - half, z], [cx + half, cy - half, z],
                  [cx + half, cy + half, z], [cx - half, cy + half, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_a_tool_that_starts_inside_the_bed_is_refused(tiny_bed_cache):
    bed = prepare_bed(SCENE, cache_dir=tiny_bed_cache)
    params = ex.scene_params(SCENE, bed.particle_density)
    v, f = _plate(0.5 * bed.surface_z)
    with pytest.raises(InputError, match="particle radii deep in the bed"):
        dig_with_mesh(bed, params, v, f, RigidMotion.make(), duration_s=0.01, samples=2)


@pytest.mark.parametrize("kw, needle", [
    (dict(samples=0), "samples = 0 must be an integer >= 1"),
    (dict(duration_s=-1.0), "duration_s = -1.0 must be a positive time"),
    (dict(settle_s=math.nan), "settle_s = nan must be a time >= 0"),
])
def test_bad_arguments_name_the_parameter(kw, needle, tiny_bed_cache):
    bed = prepare_bed(SCENE, cache_dir=tiny_bed_cache)
    params = ex.scene_params(SCENE, bed.particle_density)
    v, f = _plate(bed.surface_z + 0.02)
    args = dict(duration_s=0.01, samples=2) | kw
    with pytest.raises(InputError, match=needle.replace("(", r"\(")):
        dig_with_mesh(bed, params, v, f, RigidMotion.make(), **args)
