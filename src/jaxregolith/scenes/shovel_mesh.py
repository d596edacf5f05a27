"""The paper's shovel as a triangle mesh: the analytic scoop written as CAD would give it.

This is how a mesh tool is checked against the analytic one (issue 16): the same scoop, the same
motion, two contact routines. :func:`shovel_triangles` writes the scoop of
:mod:`jaxregolith.scenes.shovel` as a mesh with shared vertices (the cutting plate's cylinder as
``n_arc`` flat facets whose vertices lie on it, the pushing plate, the two side sectors), in
the scoop's pose at ``theta = 0``; :class:`ShovelMotion` turns it as
:class:`~jaxregolith.scenes.shovel_body.ShovelBody` turns the analytic scoop (parked, the fast
approach, then ``omega``); :func:`shovel_mesh_wall` puts the two together as an engine
:class:`~jaxregolith.dem.mesh_wall.MeshWall`, and :func:`write_shovel_mesh` writes the file
(STL for LIGGGHTS' ``fix mesh/surface``, OBJ, ...).

A facet is a chord of the cylinder: it lies inside the analytic plate by at most the sagitta
``L (1 - cos(Phi / (2 n_arc)))`` (5.5 um for the default :data:`N_ARC` = 48), which bounds the geometric
difference of the two tools.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.mesh_wall import MeshWall, mesh_wall
from jaxregolith.scenes import shovel as _sh
from jaxregolith.scenes.shovel_body import ShovelBody

__all__ = ["shovel_triangles", "ShovelMotion", "shovel_mesh_wall", "write_shovel_mesh",
           "sagitta", "N_ARC", "mesh_reach"]

#: Facets along the cutting plate's arc. Their sagitta (5.5 um at 48 for the paper's L = 0.205 m)
#: must stay well below the contacts' overlaps (a few um with Table 5's soft spheres): on one
#: tiny bed, the torque of the first 50 steps after entry was 2.8 % below the analytic scoop's
#: with 24 facets (22 um sagitta) and 0.13 % below with 48 (0.02 % with 96).
N_ARC = 48


def mesh_reach(radius_max: float, wall_range: float = 0.0) -> float:
    """The slots' reach [m] for the excavation's mesh scoop: the JKR range ``wall_range`` plus
    5 % of the largest radius (the slots are assigned every step, so the reach need only cover
    a step's motion, micrometres; a smaller reach holds fewer triangles per particle)."""
    return float(wall_range) + 0.05 * float(radius_max)


def sagitta(shovel: _sh.Shovel, n_arc: int) -> float:
    """Largest gap [m] between a cutting-plate facet and the cylinder it approximates."""
    return float(shovel.radius) * (1.0 - math.cos(float(shovel.arc_angle) / (2 * n_arc)))


def shovel_triangles(shovel: _sh.Shovel, n_arc: int = N_ARC, n_radial: int = 2,
                     theta: float = 0.0):
    """(vertices [V, 3], faces [F, 3]) of the scoop at rotation ``theta`` [rad] (default 0) in
    world coordinates [m],
    vertices shared between the plates (a grid in (phi, y) on the cutting plate, (phi, r) on
    the side plates, (r, y) on the pushing plate, meeting on common edges)."""
    L, h = float(shovel.radius), float(shovel.push_height)
    hw, phi_max = 0.5 * float(shovel.width), float(shovel.arc_angle)
    phis = np.linspace(-phi_max, 0.0, n_arc + 1)
    rads = np.linspace(L - h, L, n_radial + 1)
    ys = np.array([-hw, hw])
    index, verts, faces = {}, [], []

    def vid(r_i, p_i, y_i):
        key = (r_i, p_i, y_i)
        if key not in index:
            r, p, y = rads[r_i], phis[p_i], ys[y_i]
            index[key] = len(verts)
            verts.append((r * math.sin(p), y, -r * math.cos(p)))
        return index[key]

    def quad(a, b, c, d):
        faces.extend([(a, b, c), (a, c, d)])

    top = n_radial
    for p in range(n_arc):  # cutting plate at r = L, across y
        quad(vid(top, p, 0), vid(top, p + 1, 0), vid(top, p + 1, 1), vid(top, p, 1))
    for y in (0, 1):  # side plates: (phi, r) grid at y = -+ w/2
        for p in range(n_arc):
            for r in range(n_radial):
                quad(vid(r, p, y), vid(r + 1, p, y), vid(r + 1, p + 1, y), vid(r, p + 1, y))
    for r in range(n_radial):  # pushing plate at phi = -Phi, across y
        quad(vid(r, 0, 0), vid(r + 1, 0, 0), vid(r + 1, 0, 1), vid(r, 0, 1))
    q = jnp.asarray(np.array(verts), jnp.asarray(shovel.radius).dtype)
    world = np.asarray(_sh.from_local(shovel, jnp.asarray(theta, q.dtype), q))
    return world, np.asarray(faces, np.int64)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ShovelMotion:
    """The analytic scoop's schedule (:class:`ShovelBody`: park, approach, turn) as a rigid
    motion of the mesh (the :mod:`jaxregolith.dem.motion` protocol)."""

    body: ShovelBody

    def pose(self, t):
        theta = self.body.theta(t)
        c, s = jnp.cos(theta), jnp.sin(theta)
        one, zero = jnp.ones_like(c), jnp.zeros_like(c)
        rot = jnp.stack([jnp.stack([c, zero, -s]), jnp.stack([zero, one, zero]),
                         jnp.stack([s, zero, c])])  # from_local's rotation
        pivot = self.body.shovel.pivot
        return rot, pivot - rot @ pivot

    def _rate(self, t):
        on = self.body.turning(t)
        return jnp.where(on, self.body._rate(t), 0.0)

    def angular_velocity(self, t):
        rate = self._rate(t)
        zero = jnp.zeros_like(rate)
        return jnp.stack([zero, -rate, zero])

    def point_velocity(self, y, t):
        rate = self._rate(t)
        d = y - self.body.shovel.pivot
        return jnp.stack([-rate * d[..., 2], jnp.zeros_like(d[..., 1]), rate * d[..., 0]], -1)


def shovel_mesh_wall(body: ShovelBody, radius_max: float, *, n_arc: int = N_ARC,
                     n_slots: int = 12, n_active: int = 4, reach: float | None = None,
                     cell: float | None = None, dtype=None) -> MeshWall:
    """The scoop of ``body`` as a :class:`MeshWall` moving as ``body`` does (torque about the
    pivot, periodic images about the pivot as the analytic scoop's: the scoop is longer than a
    small bed's period, its reach in the soil is not). ``reach``, ``cell``: the wall's
    (:func:`~jaxregolith.dem.mesh_wall.mesh_wall`; the excavation passes :func:`mesh_reach`
    and half the grid's padding, which list fewer triangles per cell)."""
    v, f = shovel_triangles(body.shovel, n_arc)
    dt = dtype or jnp.asarray(body.shovel.radius).dtype
    return mesh_wall(v, f, motion=ShovelMotion(body), radius_max=radius_max, n_slots=n_slots,
                     n_active=n_active, reach=reach, cell=cell,
                     material=body.material, torque_center=body.shovel.pivot,
                     period=body.period, image_center=body.shovel.pivot, dtype=dt,
                     name="the paper's shovel as a mesh")


def write_shovel_mesh(path, shovel: _sh.Shovel, n_arc: int = N_ARC, theta: float = 0.0) -> None:
    """Write the scoop at rotation ``theta`` [rad] to ``path`` (format by suffix, metres)."""
    from jaxregolith.io.mesh import write_mesh

    write_mesh(path, *shovel_triangles(shovel, n_arc, theta=theta))
