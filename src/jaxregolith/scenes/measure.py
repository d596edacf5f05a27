"""Measurements of the excavation scene: surface and trench profiles, sampled mass, work.

Pure functions of particle arrays; no Python loops over particles. Lengths in m, masses in kg.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.scenes import shovel as _shovel

__all__ = ["surface_height_grid", "trench_profile", "sampled_mass", "work_from_torque",
           "solid_fraction"]


def surface_height_grid(x, radius, box_lo, box_hi, cell: float, floor_z):
    """Height of the bed's top surface on an (x, y) grid of ``cell``-sized columns.

    Height of a column = the highest ``z + r`` of the particles whose centres lie in it, or
    ``floor_z`` where a column holds none. Positions are wrapped into the periodic box first.
    Returns ``(heights [nx, ny], x_centres [nx], y_centres [ny])``.
    """
    lo = jnp.asarray(box_lo)
    hi = jnp.asarray(box_hi)
    size = hi - lo
    nx = max(int(np.floor(float(size[0]) / cell)), 1)
    ny = max(int(np.floor(float(size[1]) / cell)), 1)
    rel = jnp.mod(x[:, :2] - lo[:2], size[:2])
    ix = jnp.clip((rel[:, 0] / size[0] * nx).astype(jnp.int32), 0, nx - 1)
    iy = jnp.clip((rel[:, 1] / size[1] * ny).astype(jnp.int32), 0, ny - 1)
    top = x[:, 2] + radius
    h = jax.ops.segment_max(top, ix * ny + iy, num_segments=nx * ny)
    h = jnp.maximum(h, floor_z)  # empty columns give -inf from segment_max
    xc = lo[0] + (jnp.arange(nx, dtype=x.dtype) + 0.5) * size[0] / nx
    yc = lo[1] + (jnp.arange(ny, dtype=x.dtype) + 0.5) * size[1] / ny
    return h.reshape(nx, ny), xc, yc


def trench_profile(x, radius, box_lo, box_hi, cell, floor_z, x_centre, x_halfwidth, y_centre,
                   y_halfwidth):
    """Cross-section (across y, the paper's Figure 5c-e) and long section (along x) of the surface.

    ``across``: surface height per y column, averaged over the columns with
    ``|x - x_centre| <= x_halfwidth`` (minimum image). ``along``: per x column, averaged over
    ``|y - y_centre| <= y_halfwidth``. Subtract the same profile of the undisturbed bed to get
    the trench depth. Returns a dict of NumPy arrays ``y, across, x, along`` [m].
    """
    h, xc, yc = surface_height_grid(x, radius, box_lo, box_hi, cell, floor_z)
    size = jnp.asarray(box_hi) - jnp.asarray(box_lo)
    dx = xc - x_centre
    dx = dx - size[0] * jnp.round(dx / size[0])
    dy = yc - y_centre
    dy = dy - size[1] * jnp.round(dy / size[1])
    wx = (jnp.abs(dx) <= x_halfwidth).astype(h.dtype)
    wy = (jnp.abs(dy) <= y_halfwidth).astype(h.dtype)
    across = (wx @ h) / jnp.maximum(jnp.sum(wx), 1.0)
    along = (h @ wy) / jnp.maximum(jnp.sum(wy), 1.0)
    return {"y": np.asarray(yc), "across": np.asarray(across), "x": np.asarray(xc),
            "along": np.asarray(along)}


def sampled_mass(shovel, theta, x, mass):
    """Mass [kg] of the particles whose centres are inside the scoop at rotation ``theta``."""
    inside = _shovel.inside_scoop(shovel, theta, x)
    return jnp.sum(jnp.where(inside, mass, 0.0)), inside


def work_from_torque(theta, torque):
    """Work [J] done against the soil, W = integral of T d(theta) (trapezoidal)."""
    theta = jnp.asarray(theta)
    torque = jnp.asarray(torque)
    return jnp.sum(0.5 * (torque[1:] + torque[:-1]) * jnp.diff(theta))


def solid_fraction(x, radius, box_lo, box_hi, z_lo, z_hi):
    """Solid fraction of the horizontal slab z in [z_lo, z_hi] of a periodic box.

    Each sphere's volume is cut exactly by the slab planes (spherical caps), so spheres that
    straddle a plane count with the part inside.
    """
    lo = jnp.asarray(box_lo)
    hi = jnp.asarray(box_hi)
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])

    def below(zp):  # volume of each sphere below the plane z = zp
        hcap = jnp.clip(zp - (x[:, 2] - radius), 0.0, 2.0 * radius)
        return jnp.pi * hcap * hcap * (3.0 * radius - hcap) / 3.0

    vol = jnp.sum(below(z_hi) - below(z_lo))
    return vol / (area * (z_hi - z_lo))
