"""The cone penetration test of Table 4, built on :mod:`jaxregolith.dem`.

The paper gives penetration resistance in kPa at depths 0--12.5 cm for the three JLU-6 states
but not the penetrometer. We use the standard cone of ASABE S313.3 (soil cone penetrometer):
a 30 deg (included angle) cone, base diameter 20.27 mm (base area 323 mm^2, the standard's
small cone for soft soils), a 15.88 mm shaft, pushed at the standard's 30 mm/s. The
resistance is ASABE's *cone index*: the vertical force on the cone (its tip and the ring
between cone base and shaft; the shaft's own friction is measured apart and left out) over
the base area. Depth is the depth of the cone's base below the bed's mean initial surface
(the standard's convention); the cone starts with its tip half a largest diameter
above the highest sphere, so the first records are zero.

**The bed** is the excavation's kind of bed: a box periodic along x and y, poured from a loose
lattice under Earth's gravity and settled (:func:`jaxregolith.scenes.bed.pour`), brought to the
state's bulk density the paper's way (the packing the pour gives kept, the particle density set
to bulk density / solid fraction). It is ``width_cones`` base diameters wide (default 6: the
cell is 122 mm at the cone's size) and deep enough that the tip stops ``floor_clearance_d``
largest diameters above the floor at the deepest point.

**Wall and floor effect.** A periodic cell has no side walls, but the penetrometer's images are
one cell width apart; a floor stops the flow below. Both are reported as measured: the 95th
percentile displacement, in mean diameters, over the push, of the particles within one largest
diameter of the floor (``floor_displacement_d``) and of those farthest from the axis (beyond
half a cell width along x or y, ``edge_displacement_d``), and the share of the cone's load the
floor takes (``floor_load_share``: the floor's force increase over the cone's and shaft's
vertical force, 1 in a quasi-static balance).

Each replicate is saved when it is done, and a running one every ``checkpoint_mm`` of travel:
a test run again goes on from there.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith import dem
from jaxregolith._validate import check_range
from jaxregolith.dem.driver import state_from_arrays, state_to_arrays
from jaxregolith.dem.revolved import cone_tip, cylinder
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials
from jaxregolith.params import gravity_preset
from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes.run_files import load_run, save_run
from jaxregolith.scenes.scales import get_scale, scale_materials
from jaxregolith.scenes.tasks import run_or_raise, runs_here

__all__ = ["PenetrationSpec", "PenetrationRun", "run_penetration", "penetrate_once",
           "prepare_bed", "TABLE4_DEPTHS_M", "ASABE_CONE"]

#: Table 4's depths [m].
TABLE4_DEPTHS_M = (0.0, 0.025, 0.05, 0.075, 0.1, 0.125)
#: ASABE S313.3's small cone: base diameter [m], included angle [deg], shaft diameter [m],
#: push speed [m/s].
ASABE_CONE = {"base_diameter": 20.27e-3, "cone_angle_deg": 30.0, "shaft_diameter": 15.88e-3,
              "speed": 0.03}
#: The pour's time limit [s]: a 20 cm bed falls from a lattice twice as high and settles
#: slower than the excavation's (a 4-cone cell measured still 5.6 cm/s at 1.5 s).
POUR_MAX_TIME = 4.0
#: Gravity of the pour and the test [m/s^2] (Table 4 is a ground test: Table 1's Earth).
EARTH = gravity_preset("earth")


@dataclass(frozen=True)
class PenetrationSpec:
    """One cone penetration test (hashable; SI units).

    Attributes:
      scale: ``"cpu"``, ``"paper"`` or ``"tiny"`` (:mod:`jaxregolith.scenes.scales`).
      bulk_density: the state's bulk density [kg/m^3] (Table 2: 1290 / 1350 / 1430).
      base_diameter, cone_angle_deg, shaft_diameter, speed: the penetrometer (ASABE S313.3).
      max_depth: the deepest cone-base depth [m] (Table 4: 0.125).
      width_cones: the periodic cell's width in cone base diameters.
      floor_clearance_d: the tip's height above the floor at ``max_depth``, in largest
        particle diameters.
      record_depth: travel per record [m] (each record is the mean force over it).
      materials: default Table 5 at the scale. rolling, cohesion: contact laws.
      seed: the pour's random seed (replicates add their index). gravity [m/s^2].
    """

    scale: str = "cpu"
    bulk_density: float = 1350.0
    base_diameter: float = ASABE_CONE["base_diameter"]
    cone_angle_deg: float = ASABE_CONE["cone_angle_deg"]
    shaft_diameter: float = ASABE_CONE["shaft_diameter"]
    speed: float = ASABE_CONE["speed"]
    max_depth: float = 0.125
    width_cones: float = 6.0
    floor_clearance_d: float = 5.0
    record_depth: float = 1e-3
    materials: Materials | None = None
    rolling: str = "epsd"
    cohesion: str = "jkr"
    seed: int = 0
    gravity: float = EARTH

    def validate(self) -> "PenetrationSpec":
        get_scale(self.scale)
        check_range("bulk_density", self.bulk_density, 500.0, 3000.0, unit="kg/m^3")
        check_range("base_diameter", self.base_diameter, 1e-3, 0.2, unit="m")
        check_range("cone_angle_deg", self.cone_angle_deg, 10.0, 120.0, unit="deg")
        check_range("shaft_diameter", self.shaft_diameter, 0.1 * self.base_diameter,
                    self.base_diameter, unit="m", hint="at most the cone's base diameter")
        check_range("speed", self.speed, 0.0, 1.0, unit="m/s", lo_open=True,
                    hint="ASABE S313.3 pushes at 0.03 m/s")
        check_range("max_depth", self.max_depth, 0.0, 1.0, unit="m", lo_open=True)
        check_range("width_cones", self.width_cones, 3.0, 50.0,
                    hint="the periodic cell's width in cone base diameters")
        check_range("floor_clearance_d", self.floor_clearance_d, 1.0, 100.0,
                    hint="largest particle diameters between the tip and the floor")
        check_range("record_depth", self.record_depth, 1e-5, 0.1 * self.max_depth, unit="m")
        check_range("gravity", self.gravity, 0.0, 100.0, unit="m/s^2", lo_open=True)
        d_max = self.d_max
        if self.width_cones * self.base_diameter < 6 * d_max:
            raise InputError(
                f"width_cones = {self.width_cones:g}: the cell ({self.width:.4g} m) is "
                f"narrower than 6 largest particle diameters ({6 * d_max:.4g} m); give a "
                "larger width_cones or a finer scale")
        return self

    @property
    def mats(self) -> Materials:
        return self.materials or scale_materials(self.scale)

    @property
    def d_max(self) -> float:
        s = get_scale(self.scale)
        return 2.0 * _bed.BedSpec(1.0, 1.0, 1.0, radius_mean=s.radius_mean).radius_max

    @property
    def cone_height(self) -> float:
        return 0.5 * self.base_diameter / math.tan(math.radians(0.5 * self.cone_angle_deg))

    @property
    def width(self) -> float:
        return self.width_cones * self.base_diameter

    @property
    def bed_height(self) -> float:
        return self.max_depth + self.cone_height + self.floor_clearance_d * self.d_max

    def pour_key(self, replicate: int) -> str:
        """What a replicate's pour depends on (names its cache file)."""
        txt = repr((self.scale, self.width, self.bed_height, self.mats, self.rolling,
                    self.cohesion, self.gravity, self.seed + replicate))
        return hashlib.sha1(txt.encode()).hexdigest()[:12]


def prepare_bed(spec: PenetrationSpec, replicate: int = 0, cache_dir=None, progress=False,
                dtype=None) -> _bed.Bed:
    """The replicate's bed at the spec's bulk density (poured once, cached in ``cache_dir``)."""
    path = None if cache_dir is None else Path(cache_dir) / f"pour-{spec.pour_key(replicate)}.npz"
    if path is not None and path.is_file():
        b = _bed.Bed.load(path)
    else:
        s = get_scale(spec.scale)
        bspec = _bed.BedSpec(length=spec.width, width=spec.width, height=spec.bed_height,
                             radius_mean=s.radius_mean, bulk_density=spec.bulk_density,
                             seed=spec.seed + replicate)
        params = spec.mats.to_params(gravity=(0.0, 0.0, -spec.gravity), dtype=dtype)
        b = _bed.pour(bspec, params, rolling=spec.rolling,
                      cohesion=spec.mats.cohesion_law(spec.cohesion), dt_fraction=s.dt_fraction,
                      dtype=dtype, progress=progress, presize=True, max_time=POUR_MAX_TIME)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp.npz")
            b.save(tmp)
            os.replace(tmp, path)
    return b.at_bulk_density(spec.bulk_density)  # the paper's method


@dataclass
class PenetrationRun:
    """One replicate (NumPy arrays, SI units): ``depth_m`` [K] (cone base below the surface,
    negative above it), ``resistance_kPa`` [K] (cone index), ``shaft_force_N`` [K] (vertical),
    ``floor_force_N`` [K] (the floor's vertical force increase), the reported scalars, and
    the particles (``snapshot_pos`` [S, N, 3], ``radius`` [N]) at the start and after the
    cone's base passes each of Table 4's depths (``snapshot_depth_m`` [S], the depth each was
    taken at: the first checkpoint after the crossing)."""

    depth_m: np.ndarray
    resistance_kPa: np.ndarray
    shaft_force_N: np.ndarray
    floor_force_N: np.ndarray
    particles: int
    steps: int
    wall_s: float
    solid_fraction: float
    particle_density: float
    floor_displacement_d: float
    edge_displacement_d: float
    floor_load_share: float
    snapshot_depth_m: np.ndarray | None = None
    snapshot_pos: np.ndarray | None = None
    radius: np.ndarray | None = None

    def at_depths(self, depths=TABLE4_DEPTHS_M) -> list:
        """The resistance [kPa] at ``depths`` [m], interpolated between records (0 above the
        surface)."""
        return [float(v) for v in np.interp(depths, self.depth_m, self.resistance_kPa,
                                            left=0.0)]


def _tools(spec: PenetrationSpec, tip_z0: float, axis_xy, dtype):
    """The cone (its tip and ring: one wall) and the shaft (a second wall, measured apart),
    moving down at the spec's speed."""
    v = (0.0, 0.0, -spec.speed)
    cone = cone_tip(spec.base_diameter, spec.cone_angle_deg, spec.shaft_diameter,
                    tip=(axis_xy[0], axis_xy[1], tip_z0), velocity=v, dtype=dtype)
    z_base = tip_z0 + spec.cone_height
    shaft_len = spec.max_depth + spec.cone_height + 4 * spec.d_max
    shaft = cylinder(spec.shaft_diameter, z_base, z_base + shaft_len, centre_xy=axis_xy,
                     velocity=v, material="tool", dtype=dtype)
    return cone, shaft


def _checkpoint_path(out, spec, rep) -> Path | None:
    return None if out is None else Path(out) / "runs" / f"rep{rep}_{spec.pour_key(rep)}.pkl"


def penetrate_once(spec: PenetrationSpec, bed: _bed.Bed, *, checkpoint=None,
                   checkpoint_mm: float = 5.0, stop_after_mm: float | None = None,
                   progress=False, dtype=None) -> PenetrationRun | None:
    """Push the cone into ``bed`` from just above its highest sphere to ``max_depth``.

    ``checkpoint``: a file the running state is saved to every ``checkpoint_mm`` of travel (and
    resumed from); ``stop_after_mm``: stop after that much travel with the checkpoint saved and
    return None (a long run in parts)."""
    spec.validate()
    clearance = bed.surface_z - spec.max_depth - spec.cone_height
    if clearance < spec.d_max:
        raise InputError(
            f"max_depth = {spec.max_depth:g} m: the bed is {bed.surface_z:.4g} m deep, so the "
            f"tip would come within {clearance:.3g} m of the floor (at least one largest "
            f"diameter, {spec.d_max:.3g} m, is needed); give a smaller max_depth or a deeper bed")
    t_wall = time.perf_counter()
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    s = get_scale(spec.scale)
    d_max = spec.d_max
    r = jnp.asarray(bed.radius, dtype)
    params = spec.mats.to_params(gravity=(0.0, 0.0, -spec.gravity), dtype=dtype,
                                 density=bed.particle_density)
    dt = dem.suggest_timestep(params, r, s.dt_fraction)
    top = float(np.max(bed.pos[:, 2] + bed.radius)) + 10 * d_max
    box = dem.Box((0.0, 0.0, 0.0), (bed.length, bed.width, top), (True, True, False))
    skin = None if s.skin_r is None else s.skin_r * float(jnp.max(r))
    cfg = dem.make_config(dt, box, r, params, rolling=spec.rolling,
                          cohesion=spec.mats.cohesion_law(spec.cohesion), skin=skin)
    axis = (0.5 * bed.length, 0.5 * bed.width)
    surface = bed.surface_z
    tip_z0 = float(np.max(bed.pos[:, 2] + bed.radius)) + 0.5 * d_max   # clear of every sphere
    walls = (dem.floor(0.0, dtype=dtype),) + _tools(spec, tip_z0, axis, dtype)
    travel = tip_z0 - (surface - spec.max_depth - spec.cone_height)  # tip: start to deepest
    per_record = max(int(round(spec.record_depth / spec.speed / dt)), 1)
    n_records = int(math.ceil(travel / (per_record * dt * spec.speed)))
    per_ckpt = max(int(round(checkpoint_mm * 1e-3 / spec.record_depth)), 1)
    stop_at = n_records if stop_after_mm is None else min(
        n_records, max(int(round(stop_after_mm * 1e-3 / spec.record_depth)), 1))
    area = math.pi * (0.5 * spec.base_diameter) ** 2
    pos0 = np.asarray(bed.pos)
    w_bed = float(np.sum(params.density * 4.0 / 3.0 * np.pi * bed.radius**3)) * spec.gravity

    rec = {"fz": [], "shaft": [], "floor": [], "snap_depth": [surface - tip_z0 - spec.cone_height],
           "snap_pos": [pos0]}

    def depth_at(n_done):
        return surface - (tip_z0 - spec.speed * n_done * per_record * dt) - spec.cone_height

    state = None
    done = 0
    if checkpoint is not None and Path(checkpoint).is_file():
        with open(checkpoint, "rb") as fh:
            saved = pickle.load(fh)
        state, rec, done = state_from_arrays(saved["state"]), saved["rec"], saved["done"]
    if state is None:
        state = dem.init_state(dem.make_particles(jnp.asarray(bed.pos, dtype), r), params, cfg,
                               walls)
    bar = tqdm(total=n_records * per_record, initial=done * per_record, unit="step",
               desc="penetrate") if progress else None
    try:
        while done < stop_at:
            k = min(per_ckpt, n_records - done, stop_at - done)
            res = dem.simulate(state, params, cfg, walls, n_steps=k * per_record, chunk=per_record)
            state = res.state
            f = np.asarray(res.outputs.wall_force)[:, :, 2].reshape(k, per_record, -1).mean(axis=1)
            rec["floor"] += list(-f[:, 0] - w_bed)  # the floor is pushed down: -z
            rec["fz"] += list(f[:, 1])
            rec["shaft"] += list(f[:, 2])
            done += k
            passed = [d for d in TABLE4_DEPTHS_M if depth_at(done - k) < d <= depth_at(done)]
            if passed or done == n_records:
                rec["snap_depth"].append(depth_at(done))
                rec["snap_pos"].append(np.asarray(state.particles.pos))
            if bar is not None:
                bar.update(k * per_record)
            if checkpoint is not None and done < n_records:
                Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
                tmp = Path(checkpoint).with_suffix(".tmp")
                with open(tmp, "wb") as fh:
                    pickle.dump({"state": state_to_arrays(state), "rec": rec,
                                 "done": done}, fh)
                os.replace(tmp, checkpoint)
    finally:
        if bar is not None:
            bar.close()
    if done < n_records:
        return None
    # record i is the mean over its travel: its depth is the middle of that travel
    t_mid = (np.arange(n_records) + 0.5) * per_record * dt
    tip = tip_z0 - spec.speed * t_mid
    depth = surface - (tip + spec.cone_height)
    fz, shaft, floor = (np.asarray(rec[k]) for k in ("fz", "shaft", "floor"))
    pos = np.asarray(state.particles.pos)
    floor_disp, edge_disp = _boundary_displacements(pos0, pos, bed, axis, spec)
    deep = depth > 0.5 * spec.max_depth
    load = fz[deep] + shaft[deep]
    share = float(np.mean(floor[deep]) / np.mean(load)) if deep.any() and np.mean(load) > 0 \
        else float("nan")
    return PenetrationRun(
        depth_m=depth, resistance_kPa=1e-3 * fz / area, shaft_force_N=shaft, floor_force_N=floor,
        particles=int(pos.shape[0]), steps=n_records * per_record,
        wall_s=time.perf_counter() - t_wall, solid_fraction=bed.solid_fraction,
        particle_density=bed.particle_density,
        floor_displacement_d=floor_disp, edge_displacement_d=edge_disp,
        floor_load_share=share, snapshot_depth_m=np.asarray(rec["snap_depth"]),
        snapshot_pos=np.stack(rec["snap_pos"]), radius=np.asarray(bed.radius))


def _boundary_displacements(pos0, pos, bed: _bed.Bed, axis, spec: PenetrationSpec):
    """The 95th-percentile displacement [mean diameters] of the particles that started within
    one largest diameter of the floor, and of those at the cell's edge (within one largest
    diameter of half a cell from the axis along x or y): the floor and wall effect."""
    cell = np.array([bed.length, bed.width])
    disp = pos - pos0
    disp[:, :2] -= np.round(disp[:, :2] / cell) * cell          # periodic images taken back
    dn = np.linalg.norm(disp, axis=1) / (2 * get_scale(spec.scale).radius_mean)
    near_floor = pos0[:, 2] < spec.d_max
    at_edge = np.any(np.abs(pos0[:, :2] - np.array(axis)) > 0.5 * cell - spec.d_max, axis=1)
    return tuple(float(np.percentile(dn[m], 95)) if m.any() else float("nan")
                 for m in (near_floor, at_edge))


def _done_path(out, spec: PenetrationSpec, rep: int) -> Path:
    return Path(out) / "runs" / f"rep{rep}_{spec.pour_key(rep)}.npz"


def _replicate(spec: PenetrationSpec, rep: int, out, progress=False, bed=None):
    """One replicate: its pour (cached), the penetration (checkpointed), saved (a task)."""
    b = bed if bed is not None else prepare_bed(
        spec, rep, cache_dir=None if out is None else Path(out) / "checkpoint",
        progress=progress)
    ck = _checkpoint_path(out, spec, rep)
    run = penetrate_once(spec, b, checkpoint=ck, progress=progress)
    if out is not None:
        save_run(_done_path(out, spec, rep), run)
        if ck is not None and ck.is_file():
            ck.unlink()
    return run


def run_penetration(spec: PenetrationSpec, out=None, replicates: int = 1, progress=False,
                    bed=None, workers=1, scheduler=None) -> list:
    """Every replicate's :class:`PenetrationRun` (pours from seeds ``seed``, ``seed + 1``, ...;
    poured beds cached in ``out/checkpoint``, finished runs kept in ``out/runs``, so that a
    test run again skips what is done). With ``out``, the replicates not yet done are Dask
    tasks (:func:`~.tasks.run_tasks`: ``workers`` local processes, None: one per core, or the
    cluster at ``scheduler``); the default, ``workers=1``, runs them here one after another.
    ``bed``: a prepared bed for one replicate (tests; runs here)."""
    spec.validate()
    if out is not None and bed is None:
        pending = [rep for rep in range(replicates) if not _done_path(out, spec, rep).is_file()]
        if pending and not runs_here(workers, scheduler, len(pending)):
            run_or_raise(_replicate, {f"replicate {rep}": (spec, rep, out) for rep in pending},
                         workers=workers, scheduler=scheduler, progress=progress,
                         desc="penetrations")
    runs = []
    for rep in range(replicates):
        if out is not None and _done_path(out, spec, rep).is_file():
            runs.append(load_run(_done_path(out, spec, rep), PenetrationRun))
        else:
            runs.append(_replicate(spec, rep, out, progress, bed))
    return runs
