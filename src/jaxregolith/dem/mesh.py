"""Triangle meshes for the engine: closest points, topology and the search grid.

A tool brought from CAD is a triangle soup; this module makes it something the engine can test
spheres against, cheaply and without NaN:

* :func:`closest_point` -- the closest point of a triangle to a point, with the region it lies
  in (the face, one of the three edges, one of the three vertices), Ericson's Voronoi-region
  method (Real-Time Collision Detection, 2005, section 5.1.5), vectorised over any batch shape.
  Every division is guarded by a double ``where``, so value and gradient are finite at the
  region boundaries (where the closest point is continuous and piecewise smooth).
* :func:`check_mesh` and :class:`MeshTopology` -- what a mesh must be (no degenerate triangle,
  no edge shared by more than two triangles, no repeated triangle; the error names the
  triangles), and each triangle's edges and the vertices of every feature, which the wall
  needs to count a contact once where triangles meet (:mod:`.mesh_wall`).
* :class:`MeshGrid` -- a uniform grid over the mesh, in the mesh's own frame, each cell listing
  the triangles whose bounding box, padded by the largest reach of a sphere, overlaps it: a
  sphere's candidate triangles are its cell's list, so a step costs contacts, not
  particles x triangles.

Regions (``region`` codes): 0 face; 1, 2, 3 the edges v0-v1, v1-v2, v2-v0; 4, 5, 6 the vertices
v0, v1, v2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxregolith.errors import InputError

__all__ = ["closest_point", "check_mesh", "MeshTopology", "MeshGrid", "build_grid",
           "FACE", "feature_vertices"]

FACE = 0
#: the vertex slots (0, 1, 2 of a triangle, -1 none) of each region's feature
_REGION_VERTS = np.array([[0, 1, 2], [0, 1, -1], [1, 2, -1], [2, 0, -1],
                          [0, -1, -1], [1, -1, -1], [2, -1, -1]], np.int32)


def _dot(u, v):
    return jnp.sum(u * v, axis=-1)


def _ratio(num, den, where):
    """num / den where ``where`` (den != 0 there), else 0; finite gradient everywhere."""
    ok = where & (den != 0)
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def closest_point(p, a, b, c):
    """Closest point of triangle ``(a, b, c)`` to ``p`` and its region.

    Args: ``p``, ``a``, ``b``, ``c``: [..., 3] (broadcast together).
    Returns: (point [..., 3], region [...] int32, see the module docstring).
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    in_a = (d1 <= 0) & (d2 <= 0)
    in_b = (d3 >= 0) & (d4 <= d3)
    in_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    in_c = (d6 >= 0) & (d5 <= d6)
    in_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    in_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    t_ab = _ratio(d1, d1 - d3, in_ab)
    t_ac = _ratio(d2, d2 - d6, in_ac)
    t_bc = _ratio(d4 - d3, (d4 - d3) + (d5 - d6), in_bc)
    den = va + vb + vc
    face = ~(in_a | in_b | in_ab | in_c | in_ac | in_bc)
    v = _ratio(vb, den, face)
    w = _ratio(vc, den, face)
    # precedence as Ericson's early returns: a, b, ab, c, ac, bc, face
    x = a + ab * v[..., None] + ac * w[..., None]
    region = jnp.zeros(v.shape, jnp.int32)
    for mask, point, code in ((in_bc, b + (c - b) * t_bc[..., None], 2),
                              (in_ac, a + ac * t_ac[..., None], 3),
                              (in_c, jnp.broadcast_to(c, x.shape), 6),
                              (in_ab, a + ab * t_ab[..., None], 1),
                              (in_b, jnp.broadcast_to(b, x.shape), 5),
                              (in_a, jnp.broadcast_to(a, x.shape), 4)):
        x = jnp.where(mask[..., None], point, x)
        region = jnp.where(mask, code, region)
    return x, region


def check_mesh(vertices, faces, *, name: str = "mesh", area_tol: float = 1e-12):
    """Raise :class:`InputError` naming the triangles if the mesh cannot be a wall.

    Checks: finite coordinates; vertex indices in range; no degenerate triangle (area below
    ``area_tol`` times the squared bounding-box diagonal, or a repeated vertex); no triangle
    given twice; no edge shared by more than two triangles (non-manifold). Open edges (one
    triangle) are allowed: a plate or a scoop is an open surface.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InputError(f"{name}: needs vertices [V, 3] and triangles [F, 3] (F >= 1), got "
                         f"{v.shape} and {f.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name}: vertex {int(np.argwhere(~np.isfinite(v))[0, 0])} has a "
                         "non-finite coordinate")
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(f"{name}: triangle vertex indices must be in [0, {len(v) - 1}], got "
                         f"[{f.min()}, {f.max()}]")
    diag2 = float(np.sum((v.max(0) - v.min(0)) ** 2)) or 1.0
    area2 = np.sum(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) ** 2, axis=1)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    bad = np.flatnonzero(repeated | (np.sqrt(area2) < 2 * area_tol * diag2))
    if len(bad):
        raise InputError(f"{name}: {len(bad)} degenerate triangle(s) (zero area), e.g. "
                         f"{_listed(bad)}; remove them (e.g. trimesh's "
                         "update_faces(mesh.nondegenerate_faces()))")
    key = np.sort(f, axis=1)
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = np.flatnonzero(~np.isin(np.arange(len(f)), first))
        raise InputError(f"{name}: {len(dup)} triangle(s) repeat an earlier one, e.g. "
                         f"{_listed(dup)}")
    topo = MeshTopology.of(f)
    over = np.flatnonzero(topo.edge_count > 2)
    if len(over):
        tris = np.flatnonzero(np.isin(topo.tri_edges, over).any(axis=1))
        raise InputError(f"{name}: {len(over)} non-manifold edge(s) shared by more than two "
                         f"triangles, in triangles {_listed(tris)}; split the mesh into "
                         "separate walls or repair it")
    return topo


def _listed(idx, k: int = 5) -> str:
    txt = ", ".join(str(int(i)) for i in idx[:k])
    return txt + (", ..." if len(idx) > k else "")


@dataclass(frozen=True)
class MeshTopology:
    """Edges of a triangle mesh (numpy, built once).

    Attributes: ``tri_edges`` [F, 3] the global index of each triangle's edges (v0-v1, v1-v2,
    v2-v0); ``edge_count`` [E] how many triangles share each edge.
    """

    tri_edges: np.ndarray
    edge_count: np.ndarray

    @classmethod
    def of(cls, faces) -> "MeshTopology":
        f = np.asarray(faces, np.int64)
        pairs = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)  # [F, 3, 2]
        key = np.sort(pairs.reshape(-1, 2), axis=1)
        _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        return cls(inverse.reshape(-1, 3).astype(np.int32), counts.astype(np.int32))


def feature_vertices(faces, tri, region):
    """[..., 3] the global vertex ids of the feature (face, edge or vertex) a contact is on, -1
    padded. ``faces`` [F, 3] int (jnp), ``tri`` [...] (valid ids), ``region`` [...]."""
    local = jnp.asarray(_REGION_VERTS)[region]                          # [..., 3]
    ids = jnp.take_along_axis(faces[tri], jnp.maximum(local, 0), axis=-1)
    return jnp.where(local >= 0, ids, -1)


@dataclass(frozen=True)
class MeshGrid:
    """Uniform grid over a mesh in its own frame (numpy, built once).

    Attributes: ``origin`` [3] lower corner [m]; ``cell`` edge length [m]; ``dims`` (3 ints);
    ``cells`` [prod(dims), C] the triangles of each cell (padding: F); ``pad`` [m] the reach
    the triangles' boxes were padded by (a sphere centre farther than ``pad`` from a triangle
    cannot touch it).
    """

    origin: np.ndarray
    cell: float
    dims: tuple
    cells: np.ndarray
    pad: float


def _distance_np(p, t):
    """Distance [M] from points ``p`` [M, 3] to triangles ``t`` [M, 3, 3], in float64 numpy
    (Ericson's regions, as :func:`closest_point`; used only when the grid is built)."""
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4, d5, d6 = dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v_ = np.where(den != 0, vb / den, 0.0)
        w_ = np.where(den != 0, vc / den, 0.0)
        q = a + ab * v_[:, None] + ac * w_[:, None]                      # face
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        t_bc = np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0)
    q = np.where((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), (b + (c - b) * t_bc[:, None]).T, q.T).T
    q = np.where((vb <= 0) & (d2 >= 0) & (d6 <= 0), (a + ac * t_ac[:, None]).T, q.T).T
    q = np.where((vc <= 0) & (d1 >= 0) & (d3 <= 0), (a + ab * t_ab[:, None]).T, q.T).T
    q = np.where((d6 >= 0) & (d5 <= d6), c.T, q.T).T
    q = np.where((d3 >= 0) & (d4 <= d3), b.T, q.T).T
    q = np.where((d1 <= 0) & (d2 <= 0), a.T, q.T).T
    return np.linalg.norm(p - q, axis=1)


def build_grid(vertices, faces, pad: float, *, cell: float | None = None,
               max_entries: int = 4_000_000) -> MeshGrid:
    """The grid of :class:`MeshGrid` with cells of ``cell`` [m] (default: ``pad``, coarsened
    until cells x capacity fits ``max_entries``)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    lo_t = v[f].min(axis=1) - pad
    hi_t = v[f].max(axis=1) + pad
    origin = lo_t.min(axis=0)
    extent = hi_t.max(axis=0) - origin
    h = float(cell or pad)
    while True:
        dims = tuple(int(x) for x in np.maximum(np.ceil(extent / h), 1))
        i0 = np.clip(np.floor((lo_t - origin) / h).astype(np.int64), 0, np.array(dims) - 1)
        i1 = np.clip(np.floor((hi_t - origin) / h).astype(np.int64), 0, np.array(dims) - 1)
        span = i1 - i0 + 1
        per_tri = np.prod(span, axis=1)
        # every (triangle, cell) pair, vectorised: offsets within each triangle's cell box
        tri = np.repeat(np.arange(len(f)), per_tri)
        k = np.arange(per_tri.sum()) - np.repeat(np.cumsum(per_tri) - per_tri, per_tri)
        sy, sz = span[tri, 1], span[tri, 2]
        ix = i0[tri, 0] + k // (sy * sz)
        iy = i0[tri, 1] + (k // sz) % sy
        iz = i0[tri, 2] + k % sz
        # keep a pair only if the triangle can be within pad of some point of the cell: its
        # distance to the cell's centre at most pad + the half diagonal (the bounding boxes
        # alone list slanted triangles in many cells they cannot reach)
        centre = origin + (np.stack([ix, iy, iz], axis=1) + 0.5) * h
        near = _distance_np(centre, v[f[tri]]) <= pad + 0.5 * math.sqrt(3.0) * h * (1 + 1e-9)
        tri, ix, iy, iz = tri[near], ix[near], iy[near], iz[near]
        flat = (ix * dims[1] + iy) * dims[2] + iz
        n_cells = int(np.prod(dims))
        occ = np.bincount(flat, minlength=n_cells)
        cap = int(occ.max())
        if n_cells * cap <= max_entries or h > extent.max():
            break
        h *= 1.25
    order = np.argsort(flat, kind="stable")
    flat_s, tri_s = flat[order], tri[order]
    start = np.cumsum(occ) - occ
    slot = np.arange(len(flat_s)) - start[flat_s]
    cells = np.full((n_cells, cap), len(f), np.int32)
    cells[flat_s, slot] = tri_s
    return MeshGrid(origin=origin, cell=h, dims=dims, cells=cells, pad=float(pad))
