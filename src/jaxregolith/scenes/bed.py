"""A regolith bed for the excavation scene: polydisperse spheres poured and settled.

The paper's bed (Section 3.2, Tables 5-6): spheres with normally distributed sizes, mean
diameter 3 mm (Table 5's 1.5 mm read as the radius), in a 100 x 300 x 75 mm box periodic in
length and width; bulk densities 1314 / 1524 / 1787 kg/m^3. Table 6's bulk densities divided by
Table 5's particle densities give one solid fraction, 0.5256 for all three: the paper changed the
particle density at constant packing although its text says "by changing the compaction"
(``data/README.md``, item 3). Both ways are offered:

* ``method="paper"`` -- pour once, measure the solid fraction ``phi`` the pour gives, and set the
  particle density to ``rho_bulk / phi`` (constant packing; the bulk density is met exactly, the
  particle density is whatever it must be). Reported: ``phi``, the particle density.
* ``method="compaction"`` -- keep the given particle density and compact the poured bed with a
  lid moving down until ``phi = rho_bulk / rho_particle`` is reached, then lift the lid and let
  the bed relax. A pour looser than the target can be compacted; one already denser cannot be
  loosened (a ``ValueError`` says so, with the fraction the pour gave).

Sizes: a truncated normal distribution of radii (mean ``radius_mean``, standard deviation
``radius_std_rel * radius_mean``, cut at ``+- truncation`` standard deviations); the spread is not
given in the paper (default 10 %, cut at 2 sigma).

The solid fraction and bulk density are measured on the settled bed as the solid volume over the
box area times the mean surface height (the top surface = mean over columns of the highest sphere
top, :func:`jaxregolith.scenes.measure.surface_height_grid`); the solid fraction of a slab that
avoids the floor and the rough surface layer is reported too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.stats import norm as _norm

__all__ = [
    "BedSpec",
    "truncated_normal_moments",
    "sample_radii",
    "particle_count",
    "lattice_positions",
    "BED_METHODS",
]

BED_METHODS = ("paper", "compaction")


@dataclass(frozen=True)
class BedSpec:
    """What bed to build (static configuration).

    Attributes:
      length: box length along x (digging direction, periodic) [m].
      width: box width along y (periodic) [m].
      height: target settled bed height [m].
      radius_mean: mean particle radius [m].
      radius_std_rel: standard deviation of the radius over its mean [-].
      truncation: the distribution is cut at +- this many standard deviations.
      bulk_density: target bulk density [kg/m^3].
      method: ``"paper"`` or ``"compaction"`` (module docstring).
      particle_density: particle density [kg/m^3] for ``"compaction"`` (``"paper"`` derives it).
      solid_fraction_guess: packing used to decide how many particles to pour [-].
      seed: random seed of sizes and initial positions.
    """

    length: float
    width: float
    height: float
    radius_mean: float = 1.5e-3
    radius_std_rel: float = 0.1
    truncation: float = 2.0
    bulk_density: float = 1524.0
    method: str = "paper"
    particle_density: float | None = None
    solid_fraction_guess: float = 0.5256
    seed: int = 0

    def validate(self) -> "BedSpec":
        for name in ("length", "width", "height", "radius_mean"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} m must be a positive number")
        if not 0.0 <= self.radius_std_rel < 0.5:
            raise ValueError(f"radius_std_rel = {self.radius_std_rel} is outside [0, 0.5)")
        if not 0.0 < self.truncation <= 5.0:
            raise ValueError(f"truncation = {self.truncation} is outside (0, 5] standard deviations")
        if not 100.0 <= self.bulk_density <= 5000.0:
            raise ValueError(f"bulk_density = {self.bulk_density} kg/m^3 is outside [100, 5000]")
        if self.method not in BED_METHODS:
            raise ValueError(f"method = {self.method!r}; choose one of {', '.join(BED_METHODS)}")
        if self.method == "compaction":
            if self.particle_density is None:
                raise ValueError("method='compaction' needs particle_density (kg/m^3)")
            phi = self.bulk_density / self.particle_density
            if not 0.3 <= phi <= 0.74:
                raise ValueError(
                    f"bulk_density / particle_density = {phi:.4f} is not a sphere packing; the "
                    "target solid fraction must lie in [0.30, 0.74]")
        if not 0.3 <= self.solid_fraction_guess <= 0.74:
            raise ValueError(f"solid_fraction_guess = {self.solid_fraction_guess} outside [0.3, 0.74]")
        rmax = self.radius_mean * (1 + self.truncation * self.radius_std_rel)
        for name in ("length", "width", "height"):
            if getattr(self, name) < 8 * rmax:
                raise ValueError(f"{name} = {getattr(self, name)} m is less than 4 largest diameters "
                                 f"({8 * rmax:.4g} m)")
        return self

    @property
    def radius_max(self) -> float:
        return self.radius_mean * (1.0 + self.truncation * self.radius_std_rel)

    @property
    def radius_min(self) -> float:
        return self.radius_mean * (1.0 - self.truncation * self.radius_std_rel)

    @property
    def target_solid_fraction(self) -> float | None:
        if self.method == "compaction":
            return self.bulk_density / self.particle_density
        return None


def truncated_normal_moments(mean, std, trunc, order: int) -> float:
    """E[r^order] of a normal(mean, std) cut at mean +- trunc*std (by quadrature; exact to 1e-12)."""
    if std == 0:
        return mean**order
    u = np.linspace(-trunc, trunc, 4001)
    w = np.exp(-0.5 * u * u)
    r = mean + std * u
    return float(np.trapezoid(w * r**order, u) / np.trapezoid(w, u))


def sample_radii(key, n: int, spec: BedSpec, dtype=None):
    """``n`` radii [m] from the spec's truncated normal distribution (float64 unless ``dtype``)."""
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    u = jax.random.truncated_normal(key, -spec.truncation, spec.truncation, (n,), dtype)
    return spec.radius_mean * (1.0 + spec.radius_std_rel * u)


def particle_count(spec: BedSpec, solid_fraction: float | None = None) -> int:
    """Particles that fill ``length x width x height`` at ``solid_fraction`` (default: the guess)."""
    phi = spec.solid_fraction_guess if solid_fraction is None else solid_fraction
    r3 = truncated_normal_moments(spec.radius_mean, spec.radius_std_rel * spec.radius_mean,
                                  spec.truncation, 3)
    v = 4.0 / 3.0 * math.pi * r3
    return int(round(phi * spec.length * spec.width * spec.height / v))


def lattice_positions(key, n: int, spec: BedSpec, z0: float = 0.0, gap: float = 1.05,
                      dtype=None):
    """Loose initial positions: a jittered cubic lattice of spacing ``gap * 2 r_max``, filled
    layer by layer upwards from ``z0 + r_max`` (no two spheres overlap). Returns [n, 3] and the
    top height of the column."""
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    s = gap * 2.0 * spec.radius_max
    nx = max(int(spec.length // s), 1)
    ny = max(int(spec.width // s), 1)
    sx, sy = spec.length / nx, spec.width / ny
    per_layer = nx * ny
    layers = -(-n // per_layer)
    k = jnp.arange(n)
    ix, iy, iz = ((k % nx).astype(dtype), ((k // nx) % ny).astype(dtype),
                  (k // per_layer).astype(dtype))
    jitter = (jax.random.uniform(key, (n, 3), dtype) - 0.5) * (min(sx, sy, s) - 2 * spec.radius_max)
    jitter = jitter.at[:, 2].set(0.0)
    pos = jnp.stack([(ix + 0.5) * sx, (iy + 0.5) * sy, z0 + spec.radius_max + iz * s], 1)
    return pos + jitter, z0 + layers * s
