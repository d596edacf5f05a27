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

import ast
import math
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith import dem
from jaxregolith.errors import InputError
from jaxregolith.scenes.measure import solid_fraction, surface_height_grid

__all__ = [
    "BedSpec",
    "truncated_normal_moments",
    "sample_radii",
    "particle_count",
    "lattice_positions",
    "BED_METHODS",
]

BED_METHODS = ("paper", "compaction")
#: Pair-list slots per particle a settled bed needs (about 4.2 measured with a skin of half the
#: largest radius, and a margin): :func:`pour`'s ``presize`` allocates this many up front, so
#: that the list is not grown (and the step recompiled) six times as the lattice collapses.
SETTLED_PAIRS_PER_PARTICLE = 4.5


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
                raise InputError(f"{name} = {v!r} m must be a positive number")
        if not 0.0 <= self.radius_std_rel < 0.5:
            raise InputError(f"radius_std_rel = {self.radius_std_rel} is outside [0, 0.5)")
        if not 0.0 < self.truncation <= 5.0:
            raise InputError(f"truncation = {self.truncation} is outside (0, 5] standard deviations")
        if not 100.0 <= self.bulk_density <= 5000.0:
            raise InputError(f"bulk_density = {self.bulk_density} kg/m^3 is outside [100, 5000]")
        if self.method not in BED_METHODS:
            raise InputError(f"method = {self.method!r}; choose one of {', '.join(BED_METHODS)}")
        if self.method == "compaction":
            if self.particle_density is None:
                raise InputError("method='compaction' needs particle_density (kg/m^3)")
            phi = self.bulk_density / self.particle_density
            if not 0.3 <= phi <= 0.74:
                raise InputError(
                    f"bulk_density / particle_density = {phi:.4f} is not a sphere packing; the "
                    "target solid fraction must lie in [0.30, 0.74]")
        if not 0.3 <= self.solid_fraction_guess <= 0.74:
            raise InputError(f"solid_fraction_guess = {self.solid_fraction_guess} outside [0.3, 0.74]")
        rmax = self.radius_mean * (1 + self.truncation * self.radius_std_rel)
        for name, k in (("length", 4), ("width", 4), ("height", 3)):
            if getattr(self, name) < 2 * k * rmax:
                raise InputError(f"{name} = {getattr(self, name)} m is less than {k} largest "
                                 f"diameters ({2 * k * rmax:.4g} m)")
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


# ---------------------------------------------------------------------------------------------
# Pouring, settling, compaction (uses the DEM engine)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Bed:
    """A settled bed (NumPy arrays, SI units).

    Attributes:
      pos: [N, 3] centres [m] (wrapped into the periodic box). radius: [N] [m].
      particle_density: particle (solid) density the bed is used with [kg/m^3].
      solid_fraction: solid volume / (box area x mean surface height) [-].
      solid_fraction_core: solid fraction of the slab from 3 largest radii above the floor to
        3 largest radii below the mean surface [-] (no floor or surface-layer effect).
      bulk_density: particle_density x solid_fraction [kg/m^3].
      surface_z: mean surface height [m]. length, width: box sides [m].
      settle_time: simulated time of the pour [s]. steps: steps of the pour.
      method: how the bulk density was reached. gravity: gravity it was settled under [m/s^2].
    """

    pos: np.ndarray
    radius: np.ndarray
    particle_density: float
    solid_fraction: float
    solid_fraction_core: float
    bulk_density: float
    surface_z: float
    length: float
    width: float
    settle_time: float
    steps: int
    method: str
    gravity: float

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    def at_bulk_density(self, bulk_density: float) -> "Bed":
        """The paper's method: the same spheres in the same places, the particle density set to
        ``bulk_density`` / the solid fraction [kg/m^3]."""
        return replace(self, particle_density=bulk_density / self.solid_fraction,
                       bulk_density=float(bulk_density))

    def summary(self) -> dict:
        return {"particles": self.n, "particle_density_kg_m3": self.particle_density,
                "solid_fraction": self.solid_fraction,
                "solid_fraction_core": self.solid_fraction_core,
                "bulk_density_kg_m3": self.bulk_density, "surface_z_m": self.surface_z,
                "bed_length_m": self.length, "bed_width_m": self.width,
                "settle_time_s": self.settle_time, "settle_steps": self.steps,
                "method": self.method, "settle_gravity_m_s2": self.gravity}

    def save(self, path) -> None:
        np.savez(path, pos=self.pos, radius=self.radius,
                 meta=np.array(repr(sorted({k: v for k, v in self.__dict__.items()
                                            if k not in ("pos", "radius")}.items()))))

    @staticmethod
    def load(path) -> "Bed":
        with np.load(path) as z:
            meta = dict(ast.literal_eval(str(z["meta"])))
            return Bed(pos=z["pos"], radius=z["radius"], **meta)


def measure_packing(pos, radius, length, width, cell):
    """(solid fraction, core solid fraction, mean surface height) of a bed on a floor at z = 0."""
    pos = jnp.asarray(pos)
    radius = jnp.asarray(radius)
    h, _, _ = surface_height_grid(pos, radius, (0.0, 0.0), (length, width), cell, 0.0)
    surface = float(jnp.mean(h))
    vol = float(jnp.sum(4.0 / 3.0 * jnp.pi * radius**3))
    phi = vol / (length * width * surface)
    rmax = float(jnp.max(radius))
    lo, hi = 3 * rmax, surface - 3 * rmax
    core = float(solid_fraction(pos, radius, (0.0, 0.0), (length, width), lo, hi)) if hi > lo else phi
    return phi, core, surface


def pour(spec: BedSpec, params, *, rolling: str = "epsd", cohesion: str = "jkr",
         dt_fraction: float = 0.2, max_time: float = 1.5, settle_speed: float = 5e-3,
         segment_time: float = 0.02, dtype=None, progress: bool = False,
         presize: bool = False) -> Bed:
    """Pour the spec's particles from a loose lattice onto a floor at z = 0 and let them settle.

    ``params``: :class:`jaxregolith.dem.DEMParams` (its density is the pour's particle density;
    with ``method="paper"`` the returned bed's ``particle_density`` is then set to
    ``bulk_density / solid_fraction``, the bed's geometry unchanged). Settled: 99 % of the
    particles move slower than ``settle_speed`` [m/s] (checked every ``segment_time`` s of
    simulated time); if ``max_time`` is reached first a ``RuntimeError`` says how fast they
    still move.

    With ``method="compaction"`` the settled bed is pressed by a lid moving down at 0.05 m/s
    until its mean height gives the target solid fraction, the lid is lifted away and the bed
    relaxes (``InputError`` if the pour is already denser than the target).

    ``presize``: allocate the pair list for the settled bed from the start
    (:data:`SETTLED_PAIRS_PER_PARTICLE`) instead of growing it as the lattice falls: the same
    physics with fewer compiles, but the list's size changes XLA's summation order, so a
    presized pour is not the same pour bit for bit (the excavation's bed keeps the grown list,
    so that its cached and documented beds stay reproducible).
    """
    spec.validate()
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    key_r, key_x = jax.random.split(jax.random.PRNGKey(spec.seed))
    if spec.method == "compaction":
        # pour enough for the target packing at the target height
        n = particle_count(spec, spec.target_solid_fraction)
    else:
        n = particle_count(spec)
    r = sample_radii(key_r, n, spec, dtype)
    x, top = lattice_positions(key_x, n, spec, dtype=dtype)
    box = dem.Box((0.0, 0.0, 0.0), (spec.length, spec.width, top + 4 * spec.radius_max),
                  (True, True, False))
    dt = dem.suggest_timestep(params, r, dt_fraction)
    cfg = dem.make_config(dt, box, r, params, rolling=rolling, cohesion=cohesion)
    walls = (dem.floor(0.0, dtype=dtype),)
    cap = int(math.ceil(SETTLED_PAIRS_PER_PARTICLE * n)) if presize else None
    state = dem.init_state(dem.make_particles(x, r), params, cfg, walls, pair_capacity=cap)
    seg = max(int(round(segment_time / dt)), 1)
    bar = tqdm(total=int(max_time / dt), unit="step", desc="pour") if progress else None
    try:
        state, steps, vmax = _settle(state, params, cfg, walls, 0, seg, settle_speed, max_time,
                                     bar)
        if vmax >= settle_speed:
            raise RuntimeError(
                f"the bed did not settle within max_time = {max_time:g} s: 1 % of the "
                f"particles still move faster than {vmax:.3g} m/s (settle_speed = "
                f"{settle_speed:g} m/s)")
        if spec.method == "compaction":
            state, steps = _compact(spec, state, params, cfg, walls, steps, seg, settle_speed,
                                    max_time)
    finally:
        if bar is not None:
            bar.close()
    pos = np.asarray(state.particles.pos)
    rad = np.asarray(state.particles.radius)
    phi, core, surface = measure_packing(pos, rad, spec.length, spec.width, 2 * spec.radius_max)
    if spec.method == "paper":
        rho_p = spec.bulk_density / phi
    else:
        rho_p = float(spec.particle_density)
    g = float(-np.asarray(params.gravity)[2])
    return Bed(pos, rad, rho_p, phi, core, rho_p * phi, surface, spec.length, spec.width,
               steps * dt, steps, spec.method, g)


def _compact(spec, state, params, cfg, walls, steps, seg, settle_speed, max_time):
    """Press a lid down until the target solid fraction, then remove it and relax."""
    dt = cfg.dt
    pos = np.asarray(state.particles.pos)
    rad = np.asarray(state.particles.radius)
    phi, _, surface = measure_packing(pos, rad, spec.length, spec.width, 2 * spec.radius_max)
    target = spec.target_solid_fraction
    if phi > target:
        raise InputError(
            f"the poured bed's solid fraction {phi:.4f} already exceeds the target "
            f"bulk_density / particle_density = {target:.4f}: compaction cannot loosen a bed; "
            "use method='paper' or a smaller particle_density")
    vol = float(np.sum(4.0 / 3.0 * np.pi * rad**3))
    h_target = vol / (spec.length * spec.width * target)
    top = float(np.max(pos[:, 2] + rad))
    speed = 0.05
    dtype = state.particles.pos.dtype
    lid0 = top + 0.5 * spec.radius_max
    # lid position z(t) = lid0 - speed t: travel down to about the target mean height
    travel = max(lid0 - h_target, 0.0)
    lid = dem.Plane(point=jnp.asarray([0.0, 0.0, lid0], dtype),
                    normal=jnp.asarray([0.0, 0.0, -1.0], dtype),
                    velocity=jnp.asarray([0.0, 0.0, -speed], dtype),
                    torque_center=jnp.zeros(3, dtype), material="floor")
    t0 = float(state.step) * dt
    lid = dem.Plane(point=lid.point - lid.velocity * t0, normal=lid.normal, velocity=lid.velocity,
                    torque_center=lid.torque_center, material="floor")
    walls2 = tuple(walls) + (lid,)
    state2 = dem.init_state(state.particles, params, cfg, walls2)
    n_press = int(np.ceil(travel / speed / dt))
    state2 = dem.simulate(state2, params, cfg, walls2, n_steps=n_press, chunk=seg).state
    steps += n_press
    # hold the lid still while the bed relaxes under it
    held = dem.Plane(point=jnp.asarray([0.0, 0.0, lid0 - speed * n_press * dt], dtype),
                     normal=lid.normal, velocity=jnp.zeros(3, dtype),
                     torque_center=lid.torque_center, material="floor")
    walls3 = tuple(walls) + (held,)
    st = dem.init_state(state2.particles, params, cfg, walls3)
    st = dem.simulate(st, params, cfg, walls3, n_steps=seg * 5, chunk=seg).state
    steps += 5 * seg
    # lift the lid away and relax (until settled, or until max_time of the whole pour)
    st = dem.init_state(st.particles, params, cfg, walls)
    st, steps, _ = _settle(st, params, cfg, walls, steps, seg, settle_speed, max_time)
    return st, steps


def _settle(state, params, cfg, walls, steps, seg, settle_speed, max_time, bar=None):
    """Run ``seg``-step stretches until 99 % of the particles move slower than ``settle_speed``
    [m/s], or until the run (``steps`` so far) reaches ``max_time`` [s]. Returns (state,
    steps, the 99th-percentile speed of the last stretch [m/s])."""
    while True:
        state = dem.simulate(state, params, cfg, walls, n_steps=seg, chunk=seg).state
        steps += seg
        if bar is not None:
            bar.update(seg)
        vmax = float(jnp.percentile(jnp.linalg.norm(state.particles.vel, axis=1), 99.0))
        if vmax < settle_speed or steps * cfg.dt >= max_time:
            return state, steps, vmax
