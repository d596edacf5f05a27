"""The paper's swing-arm sampling shovel as a rigid body with prescribed rotation.

Geometry (Jin et al., Aerospace 2025, Section 2.1, Table 1; the parts the paper names, the shape
they do not give is stated here as this project's reading):

* The shovel turns about a fixed pivot axis parallel to ``y`` (across the bed). ``x`` is the
  digging direction, ``z`` points up. The rotation angle ``theta`` is measured from the downward
  vertical, positive in the digging direction, so the tip is at
  ``pivot + L (sin theta, 0, -cos theta)`` and the shovel's angular velocity vector is
  ``(0, -omega, 0)``.
* The pivot stands ``L cos(alpha)`` above the bed surface: the tip enters at ``theta = -alpha``,
  reaches the depth ``d(theta) = L (cos theta - cos alpha)`` and leaves at ``theta = +alpha``
  (total sweep ``2 alpha``; the kinematics are :mod:`jaxregolith.excavation.kinematics`, which
  this module uses rather than restates).
* **Cutting plate**: the scoop's bottom, a cylindrical plate of radius ``L`` (the tip's circle)
  that trails the tip by the arc length ``l`` (Table 1's tool length, 0.145 m, i.e. the angle
  ``Phi = l / L`` = 40.5 deg), width ``w`` = 0.04 m. Its leading edge is the tip. Because it lies
  on the tip's own circle it slices the soil and slides in its own cut (the paper: "the cutting
  plate is used to slice through the lunar soil to facilitate smooth insertion").
* **Pushing plate**: the scoop's back wall, a flat radial plate at the trailing end of the cutting
  plate, from radius ``L - h`` to ``L`` (``h`` = ``push_height``, not given in the paper; default
  0.05 m, Table 1's largest tool depth, so that it is taller than every cut of the study).
* **Side plates**: two flat annular sectors at ``y = +-w/2`` closing the scoop between radius
  ``L - h`` and ``L`` over the cutting plate's arc.
  The scoop is open at the front (the face at the tip, facing the digging direction) and towards
  the pivot (``r < L - h``), like one half of a clamshell: the paper's shovel closes against an
  upper cover to form the sealed sample container.

All plates have zero thickness; a sphere touches a plate from either side. Contact geometry is
analytic (closest point on a cylinder patch, a rectangle and two annular sectors), exact for every
sphere within a quarter turn of the scoop, vectorized over particles and gradient-safe (no NaN in
values or gradients when a sphere centre lies on a plate or on the axis).

**How a scene reads the paper's "digging angle".** Table 5/6's digging angles 30, 50 and 70 deg are
read as the total sweep ``2 alpha`` (entry angles 15, 25, 35 deg): a 70 deg entry angle would dig
``L (1 - cos 70deg)`` = 135 mm into the 75 mm bed, while a 70 deg sweep digs 37 mm (see
``data/README.md``, item 7). :func:`entry_angle_from_digging_angle` is that conversion; scenes and
the CLI take the entry angle ``alpha`` itself.

Units SI, angles in radians.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith._validate import check_range, check_range_deg
from jaxregolith.excavation import kinematics
from jaxregolith.params import shovel_preset
from jaxregolith.errors import InputError

__all__ = [
    "Shovel",
    "ToolDimensions",
    "paper_dimensions",
    "paper_shovel",
    "entry_angle_from_digging_angle",
    "tip_position",
    "to_local",
    "from_local",
    "closest_points",
    "plate_normals_local",
    "swept_distance",
    "inside_scoop",
    "point_velocity",
    "N_PLATES",
    "PLATE_NAMES",
]

#: Plates in the order :func:`closest_points` returns them.
PLATE_NAMES = ("cutting", "pushing", "side_minus", "side_plus")
N_PLATES = len(PLATE_NAMES)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Shovel:
    """Swing-arm shovel: geometry, pivot and prescribed rotation.

    Attributes:
      width: tool width w [m] (Table 1: 0.04).
      length: cutting-plate arc length l [m] (Table 1: 0.145).
      radius: digging radius L, pivot axis to tip [m] (Table 1: 0.205).
      push_height: radial height h of the pushing and side plates [m] (not in the paper; 0.05).
      pivot: pivot position [m], shape (3,); the axis is parallel to y through this point.
      entry_angle: entry angle alpha [rad]; the sweep is theta in [-alpha, alpha].
      angular_speed: omega [rad/s] (the paper: 10 deg/s).
    """

    width: jax.Array
    length: jax.Array
    radius: jax.Array
    push_height: jax.Array
    pivot: jax.Array
    entry_angle: jax.Array
    angular_speed: jax.Array

    @property
    def arc_angle(self):
        """Angle Phi = l / L [rad] that the cutting plate spans behind the tip."""
        return self.length / self.radius

    def validate(self) -> "Shovel":
        """Raise ``ValueError`` naming the parameter when a concrete value is out of range."""
        check_range("width", self.width, 0.0, 10.0, unit="m", lo_open=True)
        check_range("length", self.length, 0.0, 10.0, unit="m", lo_open=True)
        check_range("radius", self.radius, 0.0, 10.0, unit="m", lo_open=True)
        check_range("push_height", self.push_height, 0.0, float(np.asarray(self.radius)),
                    unit="m", lo_open=True)
        check_range_deg("entry_angle", self.entry_angle, 0.0, 80.0, lo_open=True)
        check_range("angular_speed", self.angular_speed, 0.0, 100.0, unit="rad/s", lo_open=True)
        if float(np.asarray(self.length)) / float(np.asarray(self.radius)) >= math.pi / 2:
            raise InputError(
                f"length/radius = {float(np.asarray(self.length / self.radius)):g} rad: the "
                "cutting plate must span less than a quarter turn (length < pi/2 * radius)"
            )
        if np.shape(self.pivot) != (3,):
            raise InputError(f"pivot must have shape (3,), got {np.shape(self.pivot)}")
        return self


class ToolDimensions(NamedTuple):
    """The paper's shovel in floats [m]: width w, cutting-plate length l, digging radius L."""

    width: float
    length: float
    radius: float


@functools.cache
def paper_dimensions() -> ToolDimensions:
    """Table 1's shovel (w = 0.04, l = 0.145, L = 0.205 m), read once from
    :func:`jaxregolith.params.shovel_preset`: the one source of the scenes' tool sizes."""
    tool = shovel_preset(float)  # exact, with or without x64 (the bed's size and key)
    return ToolDimensions(float(tool.width), float(tool.length), float(tool.radius))


def paper_shovel(entry_angle: float, *, surface_z: float = 0.0, pivot_xy=(0.0, 0.0),
                 angular_speed: float = math.radians(10.0), push_height: float = 0.05,
                 dtype=None) -> Shovel:
    """The paper's shovel (Table 1: w = 0.04, l = 0.145, L = 0.205 m) over a surface at ``surface_z``.

    The pivot is placed ``L cos(alpha)`` above the surface so the tip touches it at ``theta = -alpha``.
    """
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    tool = paper_dimensions()
    L = tool.radius
    check_range_deg("entry_angle", entry_angle, 0.0, 80.0, lo_open=True)
    pivot = np.array([pivot_xy[0], pivot_xy[1], surface_z + L * math.cos(entry_angle)])
    sh = Shovel(
        width=jnp.asarray(tool.width, dtype),
        length=jnp.asarray(tool.length, dtype),
        radius=jnp.asarray(L, dtype),
        push_height=jnp.asarray(push_height, dtype),
        pivot=jnp.asarray(pivot, dtype),
        entry_angle=jnp.asarray(entry_angle, dtype),
        angular_speed=jnp.asarray(angular_speed, dtype),
    )
    return sh.validate()


def entry_angle_from_digging_angle(digging_angle_rad):
    """The paper's DEM "digging angle" (Tables 5-6) read as the total sweep: alpha = angle / 2."""
    return 0.5 * digging_angle_rad


def tip_position(shovel: Shovel, theta):
    """Tip position [m] in world coordinates, shape ``theta.shape + (3,)``:
    :func:`jaxregolith.excavation.kinematics.tip_position` (the surface frame below the pivot)
    placed at the pivot."""
    theta = jnp.asarray(theta)
    xz = kinematics.tip_position(theta, shovel.entry_angle, shovel.radius)
    surface_z = shovel.pivot[2] - shovel.radius * jnp.cos(shovel.entry_angle)
    return jnp.stack([shovel.pivot[0] + xz[..., 0], jnp.broadcast_to(shovel.pivot[1], theta.shape),
                      surface_z + xz[..., 1]], axis=-1)


def to_local(shovel: Shovel, theta, x):
    """Positions ``x`` [..., 3] relative to the pivot, turned back by ``theta``: the shovel frame.

    In the shovel frame the tip is at (0, 0, -L), the cutting plate spans the polar angle
    [-Phi, 0] (measured from -z towards +x) at radius L, and the pushing plate is at -Phi.
    """
    d = x - shovel.pivot
    c, s = jnp.cos(theta), jnp.sin(theta)
    qx = d[..., 0] * c + d[..., 2] * s
    qz = d[..., 2] * c - d[..., 0] * s
    return jnp.stack([qx, d[..., 1], qz], axis=-1)


def from_local(shovel: Shovel, theta, q):
    """Inverse of :func:`to_local`: shovel-frame points back to world positions."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    dx = q[..., 0] * c - q[..., 2] * s
    dz = q[..., 2] * c + q[..., 0] * s
    return shovel.pivot + jnp.stack([dx, q[..., 1], dz], axis=-1)


def _polar(qx, qz):
    """Polar angle from -z towards +x and radius, gradient-safe at the axis."""
    r2 = qx * qx + qz * qz
    safe = r2 > 0
    r = jnp.sqrt(jnp.where(safe, r2, 1.0))
    r = jnp.where(safe, r, 0.0)
    phi = jnp.arctan2(jnp.where(safe, qx, 0.0), jnp.where(safe, -qz, 1.0))
    return phi, r


def _ray(phi):
    return jnp.sin(phi), -jnp.cos(phi)


def closest_points(shovel: Shovel, q):
    """Closest point on each plate to shovel-frame points ``q`` [..., 3] -> [..., N_PLATES, 3].

    Plates in :data:`PLATE_NAMES` order. Exact for points within a quarter turn of the scoop
    (every point a sphere could touch the scoop from).
    """
    L, h, hw, Phi = shovel.radius, shovel.push_height, 0.5 * shovel.width, shovel.arc_angle
    qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]
    phi, r = _polar(qx, qz)
    yc = jnp.clip(qy, -hw, hw)
    # cutting plate: cylinder r = L, phi in [-Phi, 0], |y| <= w/2
    pc = jnp.clip(phi, -Phi, 0.0)
    ex, ez = _ray(pc)
    cut = jnp.stack([L * ex, yc, L * ez], axis=-1)
    # pushing plate: radial rectangle at phi = -Phi, r in [L-h, L]
    px, pz = _ray(-Phi + jnp.zeros_like(phi))
    s = jnp.clip(qx * px + qz * pz, L - h, L)
    push = jnp.stack([s * px, yc, s * pz], axis=-1)
    # side plates: annular sector r in [L-h, L], phi in [-Phi, 0] in the planes y = -+w/2
    inside = (phi >= -Phi) & (phi <= 0.0)
    sx, sz = _ray(pc)
    s_edge = jnp.clip(qx * sx + qz * sz, L - h, L)
    s_in = jnp.clip(r, L - h, L)
    ss = jnp.where(inside, s_in, s_edge)
    side_m = jnp.stack([ss * sx, -hw + jnp.zeros_like(qy), ss * sz], axis=-1)
    side_p = jnp.stack([ss * sx, hw + jnp.zeros_like(qy), ss * sz], axis=-1)
    return jnp.stack([cut, push, side_m, side_p], axis=-2)


def plate_normals_local(shovel: Shovel, q):
    """Geometric normals of the plates at the points' side, shovel frame, [..., N_PLATES, 3].

    Used only where a sphere centre lies exactly on a plate (distance 0), where the direction to
    the closest point is undefined: the normal then points to the scoop's inside.
    """
    qx = q[..., 0]
    phi, r = _polar(qx, q[..., 2])
    pc = jnp.clip(phi, -shovel.arc_angle, 0.0)
    ex, ez = _ray(pc)
    z = jnp.zeros_like(qx)
    cut = jnp.stack([-ex, z, -ez], axis=-1)  # towards the pivot
    ang = shovel.arc_angle
    push = jnp.stack([jnp.cos(ang) + z, z, -jnp.sin(ang) + z], axis=-1)  # towards +phi
    side_m = jnp.stack([z, 1.0 + z, z], axis=-1)
    side_p = jnp.stack([z, -1.0 + z, z], axis=-1)
    return jnp.stack([cut, push, side_m, side_p], axis=-2)


def swept_distance(shovel: Shovel, x, theta_start, theta_end):
    """Distance [m] from world points ``x`` [..., 3] to the solid volume the scoop sweeps.

    The scoop's volume is ``r in [L-h, L], phi in [theta-Phi, theta], |y - y_pivot| <= w/2``;
    rotating theta from ``theta_start`` to ``theta_end`` sweeps ``phi in
    [theta_start-Phi, theta_end]``. Points inside have distance 0. Used to decide which particles
    the shovel can reach (culling).
    """
    L, h, hw = shovel.radius, shovel.push_height, 0.5 * shovel.width
    d = x - shovel.pivot
    phi, r = _polar(d[..., 0], d[..., 2])
    lo, hi = theta_start - shovel.arc_angle, theta_end
    inside = (phi >= lo) & (phi <= hi)
    pc = jnp.clip(phi, lo, hi)
    ex, ez = _ray(pc)
    s = jnp.where(inside, jnp.clip(r, L - h, L),
                  jnp.clip(d[..., 0] * ex + d[..., 2] * ez, L - h, L))
    closest = jnp.stack([s * ex, jnp.clip(d[..., 1], -hw, hw), s * ez], axis=-1)
    diff = d - closest
    dist2 = jnp.sum(diff * diff, axis=-1)
    safe = dist2 > 0
    return jnp.where(safe, jnp.sqrt(jnp.where(safe, dist2, 1.0)), 0.0)


def inside_scoop(shovel: Shovel, theta, x):
    """True where world points ``x`` [..., 3] lie inside the scoop at rotation ``theta``.

    Inside: between the side plates, inside the cutting plate's circle and outside radius
    ``L - h``, and between the pushing plate and the front face (phi in [-Phi, 0] in the
    shovel frame). Sampled mass = mass of the particles whose centres are inside.
    """
    q = to_local(shovel, theta, x)
    phi, r = _polar(q[..., 0], q[..., 2])
    return ((jnp.abs(q[..., 1]) <= 0.5 * shovel.width)
            & (r <= shovel.radius) & (r >= shovel.radius - shovel.push_height)
            & (phi >= -shovel.arc_angle) & (phi <= 0.0))


def point_velocity(shovel: Shovel, theta, x):
    """Rigid-body velocity [m/s] of the shovel at world points ``x``: Omega x (x - pivot).

    Omega = (0, -omega, 0) (see module docstring); ``theta`` is accepted for symmetry with
    other bodies but the prescribed rotation rate is constant.
    """
    del theta
    d = x - shovel.pivot
    w = shovel.angular_speed
    # (0, -w, 0) x (dx, dy, dz) = (-w dz, 0, w dx)
    return jnp.stack([-w * d[..., 2], jnp.zeros_like(d[..., 1]), w * d[..., 0]], axis=-1)
