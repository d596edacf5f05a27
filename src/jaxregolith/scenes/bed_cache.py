"""The excavation scene's settled bed, poured once and cached on disk.

:func:`prepare_bed` pours and settles the bed of an :class:`~.excavation.ExcavationScene`
(:func:`jaxregolith.scenes.bed.pour`) and keeps it as ``bed-<key>.npz`` in a cache folder,
keyed by what the bed depends on (:meth:`~.excavation.ExcavationScene.bed_key`). With
``method="paper"`` the bed's geometry does not depend on the target bulk density (only the
particle density does, set after the pour), so one cached pour serves every bulk density of a
study.
"""

from __future__ import annotations

import os
from pathlib import Path

from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes.excavation import POUR_DT_FRACTION, ExcavationScene, scene_params

__all__ = ["prepare_bed", "bed_path"]

#: Particle density [kg/m^3] a ``method="paper"`` bed is poured at (Table 5's middle value);
#: its packing is kept and the particle density set afterwards.
PAPER_POUR_DENSITY = 2900.0


def bed_path(scene: ExcavationScene, cache_dir) -> Path:
    """Where the scene's bed is cached in ``cache_dir``."""
    return Path(cache_dir) / f"bed-{scene.bed_key()}.npz"


def prepare_bed(scene: ExcavationScene, cache_dir=None, progress: bool = False) -> _bed.Bed:
    """Pour and settle the scene's bed, or read it from ``cache_dir`` (written there, atomically,
    after a pour)."""
    path = None if cache_dir is None else bed_path(scene, cache_dir)
    if path is not None and path.is_file():
        return _with_bulk(scene, _bed.Bed.load(path))
    spec = scene.bed
    rho_pour = (spec.particle_density if spec.method == "compaction" else PAPER_POUR_DENSITY)
    params = scene_params(scene, rho_pour, gravity=scene.settle_gravity)
    b = _bed.pour(spec, params, rolling=scene.rolling, cohesion=scene.materials.cohesion_law(scene.cohesion),
                  dt_fraction=POUR_DT_FRACTION, progress=progress)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        b.save(tmp)
        os.replace(tmp, path)
    return _with_bulk(scene, b)


def _with_bulk(scene: ExcavationScene, b: _bed.Bed) -> _bed.Bed:
    """The bed at the scene's bulk density (``method="paper"``: the particle density set to
    bulk density / solid fraction, the geometry kept)."""
    return b.at_bulk_density(scene.bulk_density) if scene.bed.method == "paper" else b
