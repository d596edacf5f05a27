"""The angle of repose by the lifting cylinder, as EDEM's calibration kit measures it.

A tube of ``cylinder_d`` largest diameters standing on the floor is filled by pouring a loose
lattice inside it and letting it settle; the tube is then lifted at ``lift_speed`` until its
bottom clears the pile, the material runs out into a heap, and the heap settles (99 % of the
particles slower than 5 mm/s). The angle of repose is the slope of the heap's flank: the top of
the heap in rings around the tube's axis (the highest sphere top in each ring, rings half a
largest diameter wide), fitted by a straight line between 20 % and 80 % of the heap's height,
``angle = atan(-dh/dr)``. A cohesive material may not run out at all and stand as a column
where the tube was: its angle is then reported as 90 deg (``stood``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith import dem
from jaxregolith._validate import check_range
from jaxregolith.dem.revolved import cylinder
from jaxregolith.io.materials import Materials
from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes.scales import get_scale, scale_materials

__all__ = ["ReposeSpec", "ReposeResult", "run_repose", "heap_angle"]


@dataclass(frozen=True)
class ReposeSpec:
    """One lifting-cylinder test (SI units).

    Attributes:
      scale: particle scale (:mod:`jaxregolith.scenes.scales`).
      cylinder_d: tube diameter in largest particle diameters.
      fill_ratio: fill height over the tube diameter.
      lift_speed: the tube's speed upwards [m/s] (EDEM's kit lifts slowly, 10 mm/s here).
      materials: default Table 5 at the scale. rolling, cohesion: contact laws.
      seed: the fill's random seed. gravity [m/s^2].
    """

    scale: str = "cpu"
    cylinder_d: float = 12.0
    fill_ratio: float = 1.5
    lift_speed: float = 0.01
    materials: Materials | None = None
    rolling: str = "epsd"
    cohesion: str = "jkr"
    seed: int = 0
    gravity: float = 9.8

    def validate(self) -> "ReposeSpec":
        get_scale(self.scale)
        check_range("cylinder_d", self.cylinder_d, 6.0, 100.0,
                    hint="the tube's diameter in largest particle diameters")
        check_range("fill_ratio", self.fill_ratio, 0.5, 4.0)
        check_range("lift_speed", self.lift_speed, 0.0, 1.0, unit="m/s", lo_open=True)
        check_range("gravity", self.gravity, 0.0, 100.0, unit="m/s^2", lo_open=True)
        return self

    @property
    def mats(self) -> Materials:
        return self.materials or scale_materials(self.scale)


@dataclass
class ReposeResult:
    """The heap: angle [deg], its height and radius [m], the ring profile (``ring_r_m``,
    ``ring_top_m``), the particles' final positions and the run's cost."""

    angle_of_repose_deg: float
    heap_height_m: float
    heap_radius_m: float
    ring_r_m: np.ndarray
    ring_top_m: np.ndarray
    fit_r_m: tuple
    pos: np.ndarray
    radius: np.ndarray
    particles: int
    steps: int
    wall_s: float
    settled: bool
    stood: bool


def heap_angle(pos, radius, axis_xy, ring: float, tube_radius: float = 0.0):
    """(angle [deg], heap height [m], heap radius [m], ring radii, ring tops, fit range, stood)
    of a heap on the floor z = 0 around ``axis_xy``: the top in rings of width ``ring`` [m], a
    line fitted to the flank between 20 % and 80 % of the peak height. A material that did not
    run out beyond ``tube_radius`` + one ring (a cohesive column standing where the tube was)
    has no flank: its angle is reported as 90 deg and ``stood`` is True."""
    rr = np.hypot(pos[:, 0] - axis_xy[0], pos[:, 1] - axis_xy[1])
    top = pos[:, 2] + radius
    k = np.floor(rr / ring).astype(int)
    n = k.max() + 1
    tops = np.full(n, 0.0)
    np.maximum.at(tops, k, top)
    r_c = (np.arange(n) + 0.5) * ring
    h = float(tops.max())
    occupied = tops > 0.5 * float(np.min(radius))
    radius_heap = float(r_c[occupied].max() + 0.5 * ring) if occupied.any() else 0.0
    if radius_heap <= tube_radius + ring:
        return 90.0, h, radius_heap, r_c, tops, (float("nan"), float("nan")), True
    flank = (tops >= 0.2 * h) & (tops <= 0.8 * h) & (r_c >= r_c[np.argmax(tops)])
    if flank.sum() < 3:
        return float("nan"), h, radius_heap, r_c, tops, (float("nan"), float("nan")), False
    slope, _ = np.polyfit(r_c[flank], tops[flank], 1)
    return (math.degrees(math.atan(max(-slope, 0.0))), h, radius_heap, r_c, tops,
            (float(r_c[flank].min()), float(r_c[flank].max())), False)


def run_repose(spec: ReposeSpec, progress: bool = False, dtype=None) -> ReposeResult:
    spec.validate()
    t_wall = time.perf_counter()
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    s = get_scale(spec.scale)
    bspec0 = _bed.BedSpec(length=1.0, width=1.0, height=1.0, radius_mean=s.radius_mean)
    d_max = 2 * bspec0.radius_max
    diam = spec.cylinder_d * d_max
    fill = spec.fill_ratio * diam
    half = 0.5 * diam
    # a square lattice clipped to the tube, layer by layer up to the fill height
    spacing = 1.05 * d_max
    per_side = int(diam // spacing)
    g = (np.arange(per_side) + 0.5) * spacing - 0.5 * per_side * spacing
    gx, gy = np.meshgrid(g, g, indexing="ij")
    inside = np.hypot(gx, gy) <= half - 0.55 * d_max
    layer = np.stack([gx[inside], gy[inside]], axis=1)
    n_layers = max(int(fill // spacing), 1)
    n = n_layers * layer.shape[0]
    xy = np.tile(layer, (n_layers, 1))
    z = 0.5 * d_max + spacing * np.repeat(np.arange(n_layers), layer.shape[0])
    pos = jnp.asarray(np.column_stack([xy, z]), dtype)
    bspec = _bed.BedSpec(length=diam, width=diam, height=fill, radius_mean=s.radius_mean,
                         seed=spec.seed).validate()
    key_r = jax.random.PRNGKey(spec.seed)
    r = _bed.sample_radii(key_r, n, bspec, dtype)
    params = spec.mats.to_params(gravity=(0.0, 0.0, -spec.gravity), dtype=dtype)
    dt = dem.suggest_timestep(params, r, s.dt_fraction)
    top = float(z.max()) + d_max
    box_half = 4.0 * diam
    box = dem.Box((-box_half, -box_half, 0.0), (box_half, box_half, top + 2 * d_max),
                  (False, False, False))
    skin = None if s.skin_r is None else s.skin_r * float(jnp.max(r))
    cfg = dem.make_config(dt, box, r, params, rolling=spec.rolling, cohesion=spec.mats.cohesion_law(spec.cohesion),
                          skin=skin)
    floor = dem.floor(0.0, dtype=dtype)
    tube_height = top + d_max
    tube = cylinder(diam, 0.0, tube_height, material="floor", dtype=dtype)
    walls = (floor, tube)
    state = dem.init_state(dem.make_particles(pos, r), params, cfg, walls)
    seg = max(int(round(0.02 / dt)), 1)
    bar = tqdm(desc="repose", unit="step") if progress else None
    try:
        state, steps, _ = _bed._settle(state, params, cfg, walls, 0, seg, 5e-3, 1.5, bar)
        fill_top = float(jnp.max(state.particles.pos[:, 2] + state.particles.radius))
        # lift the tube until its bottom clears the pile, then let the heap settle
        t0 = steps * dt
        lift = cylinder(diam, -spec.lift_speed * t0, tube_height - spec.lift_speed * t0,
                        velocity=(0.0, 0.0, spec.lift_speed), material="floor", dtype=dtype)
        walls = (floor, lift)
        n_lift = int(math.ceil((fill_top + d_max) / spec.lift_speed / dt))
        state = dem.simulate(state, params, cfg, walls, n_steps=n_lift, chunk=seg).state
        steps += n_lift
        if bar is not None:
            bar.update(n_lift)
        state, steps, vmax = _bed._settle(state, params, cfg, walls, steps, seg, 5e-3,
                                          steps * dt + 3.0, bar)
    finally:
        if bar is not None:
            bar.close()
    p = np.asarray(state.particles.pos)
    rad = np.asarray(state.particles.radius)
    angle, h, rh, r_c, tops, fit, stood = heap_angle(p, rad, (0.0, 0.0), 0.5 * d_max, half)
    return ReposeResult(angle, h, rh, r_c, tops, fit, p, rad, int(p.shape[0]), steps,
                        time.perf_counter() - t_wall, bool(vmax < 5e-3), stood)
