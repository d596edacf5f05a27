"""Pour the tiny scale's settled bed that data/beds ships (synthetic: the DEM's own pour).

    python scripts/make_shipped_bed.py

The bed is the one ``prepare_bed(make_scene(10, 1524, "earth", "tiny"), cache_dir=...)``
pours (Table 5's parameters at the tiny scale, seed 0), named by the scene's ``bed_key()``.
Run this after a change to anything the pour depends on: the stale file is removed, and
tests/scenes/test_shipped_bed.py fails until the shipped bed has the scene's current name (a
stale bed is never read: ``prepare_bed`` would pour again, and the notebook and the tests that
start from the shipped bed would silently pay for it).
"""

from __future__ import annotations

import jax

from jaxregolith._data import data_dir
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import bed_path, prepare_bed


def main() -> None:
    jax.config.update("jax_enable_x64", True)  # poured in float64, as `jaxregolith dem` pours
    beds = data_dir() / "beds"
    scene = ex.make_scene(10.0, 1524.0, "earth", "tiny")
    target = bed_path(scene, beds)
    for stale in beds.glob("bed-*.npz"):
        if stale != target:
            stale.unlink()
            print(f"removed stale {stale.name}")
    bed = prepare_bed(scene, cache_dir=beds, progress=True)
    print(f"{target.name}: {bed.n} spheres, {1e3 * bed.length:.0f} x {1e3 * bed.width:.0f} mm, "
          f"surface at {1e3 * bed.surface_z:.1f} mm")


if __name__ == "__main__":
    main()
