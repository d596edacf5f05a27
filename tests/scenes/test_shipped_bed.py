"""The settled bed data/beds ships is the tiny scene's pour under today's code: its name is the
scene's ``bed_key()`` (a stale file would never be read: ``prepare_bed`` would pour again, and the
notebook and the tests that start from it would silently pay a pour), and it is a settled bed of
the tiny scale. Re-pour it with ``python scripts/make_shipped_bed.py``."""

import os
import subprocess
import sys

import numpy as np

from jaxregolith._data import data_dir
from jaxregolith.scenes import bed as bed_mod
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import bed_path, prepare_bed

BEDS = data_dir() / "beds"


def test_the_shipped_bed_has_the_tiny_scene_s_current_name():
    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    shipped = sorted(p.name for p in BEDS.glob("bed-*.npz"))
    assert shipped == [bed_path(scene, BEDS).name], (
        f"data/beds holds {shipped}, the tiny scene's bed is {bed_path(scene, BEDS).name}: "
        "something the pour depends on changed; run python scripts/make_shipped_bed.py")


def test_the_shipped_bed_is_a_settled_bed_of_the_tiny_scale(tmp_path):
    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    src = bed_path(scene, BEDS)
    (tmp_path / src.name).write_bytes(src.read_bytes())
    bed = prepare_bed(scene, cache_dir=tmp_path)  # read back, not poured: the file is there
    assert sorted(p.name for p in tmp_path.iterdir()) == [src.name]
    spec = scene.bed
    assert bed.n == bed_mod.particle_count(spec)
    assert bed.length == spec.length and bed.width == spec.width
    r, pos = np.asarray(bed.radius), np.asarray(bed.pos)
    assert np.all(np.abs(r / spec.radius_mean - 1.0) <= spec.truncation * spec.radius_std_rel + 1e-12)
    assert np.all(pos[:, 2] - r > -1e-4)  # on the floor, not through it
    assert np.all((pos[:, 0] >= 0) & (pos[:, 0] < spec.length))  # inside the periodic box
    assert np.all((pos[:, 1] >= 0) & (pos[:, 1] < spec.width))
    # below random close packing (0.64); the tiny scale's cohesion (surface energy x its coarse
    # graining) holds it looser than a cohesionless pour's 0.55-0.6
    assert 0.3 < bed.solid_fraction < 0.64
    # the surface lies above half the grains and below the top one (a cohesive bed's surface
    # is rough: its highest grain stands 2.7 diameters above the mean surface)
    assert np.median(pos[:, 2]) < bed.surface_z < np.max(pos[:, 2] + r)


def test_scene_keys_do_not_depend_on_jax_s_default_float():
    """The bed's size and key are built from the presets' exact values: a script that never
    enables x64 finds the bed the command line and the notebook pour (a float32 round trip of
    the shovel's 0.04 m width or Table 5's Poisson ratio gave it another name, and a pour)."""
    code = ("from jaxregolith.scenes import excavation as ex; import jax.numpy as jnp; "
            "assert jnp.asarray(1.0).dtype == jnp.float32; "
            "print([ex.make_scene(a, 1524.0, 'earth', s).bed_key() "
            "for a, s in ((10.0, 'tiny'), (25.0, 'cpu'), (25.0, 'fine'))])")
    env = dict(os.environ, JAX_ENABLE_X64="0", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    here = [ex.make_scene(a, 1524.0, "earth", s).bed_key()
            for a, s in ((10.0, "tiny"), (25.0, "cpu"), (25.0, "fine"))]
    assert out.stdout.strip() == repr(here)
