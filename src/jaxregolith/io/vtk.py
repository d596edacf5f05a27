"""VTK snapshots that ParaView opens, written with meshio (``.vtu``, XML unstructured grid).

* :func:`write_particles` -- spheres as vertex cells with ``radius`` and any per-particle fields
  (use ParaView's "Point Gaussian" representation or a Glyph filter scaled by ``radius``).
* :func:`write_mesh` -- a triangle mesh (e.g. the shovel at one instant).
* :func:`write_series` -- a ParaView ``.pvd`` collection listing snapshots with their times.

Files are written in float64 as given; nothing is cast silently.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np
from jaxregolith.errors import InputError

__all__ = ["write_particles", "write_mesh", "write_series"]


def write_particles(path, positions, radius, **point_data) -> Path:
    """Write particles to ``path`` (``.vtu``). ``positions`` [N, 3], ``radius`` [N], fields [N] or [N, 3]."""
    x = np.asarray(positions)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"positions must have shape (N, 3), got {x.shape}")
    n = x.shape[0]
    data = {"radius": np.asarray(radius)}
    for key, val in point_data.items():
        arr = np.asarray(val)
        if arr.dtype == bool:
            arr = arr.astype(np.int8)
        data[key] = arr
    for key, arr in data.items():
        if arr.shape[0] != n:
            raise InputError(f"point field {key!r} has {arr.shape[0]} rows for {n} particles")
    cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
    path = Path(path)
    meshio.write(path, meshio.Mesh(x, cells, point_data=data), file_format="vtu")
    return path


def write_mesh(path, vertices, triangles, **cell_data) -> Path:
    """Write a triangle mesh to ``path`` (``.vtu``)."""
    v = np.asarray(vertices)
    t = np.asarray(triangles, dtype=np.int64)
    cd = {k: [np.asarray(a)] for k, a in cell_data.items()}
    path = Path(path)
    meshio.write(path, meshio.Mesh(v, [("triangle", t)], cell_data=cd), file_format="vtu")
    return path


def write_series(path, entries) -> Path:
    """Write a ParaView collection ``path`` (``.pvd``) from ``(time_s, file, part)`` entries."""
    path = Path(path)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f, part in entries:
        rel = Path(f).name if Path(f).parent == path.parent else str(f)
        lines.append(f'    <DataSet timestep="{float(t):.9g}" part="{int(part)}" file={quoteattr(rel)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines))
    return path
