"""Triangle meshes from and to CAD files (STL, OBJ, PLY, ...), through trimesh.

A tool designed in CAD reaches the engine's :class:`~jaxregolith.dem.mesh_wall.MeshWall` as
arrays: :func:`load_mesh` reads any format trimesh reads (STL and OBJ at least), merges the
repeated corners of an STL into shared vertices (the wall needs the mesh's edges), scales it to
metres and checks it (:func:`jaxregolith.dem.mesh.check_mesh`: degenerate, repeated and
non-manifold triangles are named). :func:`write_mesh` writes one (the paper's shovel for
LIGGGHTS, a user's edited tool).

Units: CAD files carry no unit the formats agree on. ``scale`` says what one file unit is in
metres (``1e-3`` for a file in millimetres); the default is 1 (the file is in metres), and a
mesh whose extent exceeds :data:`IMPLAUSIBLE_EXTENT_M` is refused with a hint, since that is a
millimetre file read as metres far more often than a 10 m tool.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxregolith.dem.mesh import check_mesh
from jaxregolith.errors import InputError

__all__ = ["load_mesh", "write_mesh", "IMPLAUSIBLE_EXTENT_M"]

#: Largest tool extent [m] accepted without ``scale`` being given explicitly.
IMPLAUSIBLE_EXTENT_M = 10.0


def load_mesh(path, *, scale: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(vertices [V, 3] in metres, faces [F, 3] int) of the mesh file ``path``.

    ``scale``: metres per file unit (default 1, with the extent check of the module docstring).
    Raises :class:`InputError` (naming the file) for a missing or unreadable file, a file with
    no triangles, or a mesh :func:`check_mesh` rejects.
    """
    import trimesh  # imported here: only mesh tools need it

    p = Path(path)
    if not p.is_file():
        raise InputError(f"mesh file {str(p)!r} does not exist")
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise InputError(f"mesh file {p}: scale = {scale!r} must be a positive number of "
                         "metres per file unit (1e-3 for millimetres)")
    try:
        mesh = trimesh.load(p, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for a bad file
        raise InputError(f"mesh file {p}: trimesh cannot read it ({exc})") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64)
    if faces.ndim != 2 or len(faces) == 0:
        raise InputError(f"mesh file {p}: no triangles in it")
    vertices = np.asarray(mesh.vertices, np.float64) * (1.0 if scale is None else float(scale))
    extent = float(np.ptp(vertices, axis=0).max())
    if scale is None and extent > IMPLAUSIBLE_EXTENT_M:
        raise InputError(f"mesh file {p}: the tool is {extent:g} m across, read as metres; give "
                         "its unit (scale = 1e-3 for a file in millimetres)")
    check_mesh(vertices, faces, name=f"mesh file {p}")
    return vertices, faces


def write_mesh(path, vertices, faces) -> None:
    """Write a mesh (metres) to ``path``; the format follows the suffix (.stl, .obj, ...)."""
    import trimesh

    trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64),
                    process=False).export(Path(path))
