"""One sweep of the shovel through a settled bed: set-up, the loop over sample intervals with
its checkpoints, and the measurements.

:func:`run_sweep` is the entry point. It is cut into

* :func:`setup_rig` -- engine parameters, the shovel, the box, the configuration, the culled and
  kept particles, the parking angle and the step counts (a :class:`Rig`);
* :class:`SweepCheckpoint` -- the state and everything measured so far in one file, replaced
  atomically, so that a run stopped at any moment resumes from the last completed interval;
* :func:`_loop` -- the sample intervals, each a stretch of the engine's ``simulate`` with the
  tool's candidate lists (:class:`~.culling.WallLists`);
* :func:`_measure` -- the torque curve, work, sampled mass and trench profile
  (a :class:`SweepResult`).

Checkpoints are written every ``checkpoint_every_samples`` intervals and every
``checkpoint_every_s`` wall-clock seconds, whichever comes first, at the end, and when the loop
is left by an exception -- ``KeyboardInterrupt`` (SIGINT), or the exception a process turns
SIGTERM into (the command line does). A SIGKILL loses at most the intervals since the last
checkpoint. A resumed run gives the same rows as an uninterrupted one (on one device: the
state is saved exactly and the same compiled code continues it).
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith.dem.boundaries import Box, floor, minimum_image
from jaxregolith.dem.config import make_config, suggest_timestep
from jaxregolith.dem.driver import state_from_arrays, state_to_arrays
from jaxregolith.dem.integrate import init_state
from jaxregolith.dem.state import make_particles
from jaxregolith.errors import InputError
from jaxregolith.excavation import kinematics
from jaxregolith.scenes import measure as _measure
from jaxregolith.scenes import shovel as _sh
from jaxregolith.scenes.bed import Bed
from jaxregolith.scenes.culling import WallLists, parking_angle, select_particles
from jaxregolith.scenes.excavation import ExcavationScene, scene_params
from jaxregolith.scenes.shovel_body import ShovelBody
from jaxregolith.scenes.shovel_mesh import mesh_reach, shovel_mesh_wall

__all__ = ["SweepResult", "SweepCheckpoint", "run_sweep", "Rig", "setup_rig"]


@dataclass
class SweepResult:
    """Everything a sweep measured (NumPy arrays, SI units; angles in degrees where named so).

    Attributes:
      rotation_deg: [K] rotation angle at the middle of each sample interval.
      depth_m: [K] tip depth d(theta) (clipped at 0).
      torque_Nm: [K] torque of the soil on the shovel about the pivot axis, positive against
        the rotation (the drive torque the motor must supply, quasi-statically).
      force_N: [K, 3] force of the soil on the shovel (x: digging direction, z: up).
      work_J: work against the soil over the sweep, integral of torque d theta.
      sampled_mass_kg: mass of the particles inside the scoop at exit.
      profile: trench profiles (``y``, ``across_before``, ``across_after``, ``x``,
        ``along_before``, ``along_after``) [m].
      particles, mobile, kept: bed particles, how many were mobile and simulated.
      steps: time steps of the run. wall_s: wall-clock seconds of the stepping (every session
        of a resumed run).
      final_pos: [N, 3] final positions of the whole bed. radius: [N].
      info: scene, bed and run metadata (JSON-able), with ``total_wall_s`` (every session's
        wall time from its start, see :func:`run_sweep`), ``sessions`` and ``snapshots``.
    """

    rotation_deg: np.ndarray
    depth_m: np.ndarray
    torque_Nm: np.ndarray
    force_N: np.ndarray
    work_J: float
    sampled_mass_kg: float
    profile: dict
    particles: int
    mobile: int
    kept: int
    steps: int
    wall_s: float
    final_pos: np.ndarray
    radius: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def peak_torque_Nm(self) -> float:
        return float(np.max(self.torque_Nm)) if self.torque_Nm.size else 0.0

    @property
    def resistance_N(self) -> np.ndarray:
        return np.linalg.norm(self.force_N, axis=1)

    def summary(self) -> dict:
        return {"peak_torque_Nm": self.peak_torque_Nm, "sampled_mass_kg": self.sampled_mass_kg,
                "work_J": self.work_J, "peak_resistance_N": float(np.max(self.resistance_N))
                if self.force_N.size else 0.0,
                "particles": self.particles, "mobile_particles": self.mobile,
                "simulated_particles": self.kept, "steps": self.steps, "wall_s": self.wall_s,
                **self.info}


# ---------------------------------------------------------------------------------------------
# Set-up
# ---------------------------------------------------------------------------------------------


@dataclass
class Rig:
    """What the loop and the measurements need, built once by :func:`setup_rig`."""

    scene: ExcavationScene
    bed: Bed
    dtype: object
    params: object
    shovel: _sh.Shovel
    cfg: object
    walls: tuple
    lists: WallLists
    idx: np.ndarray          # indices of the simulated (kept) particles in the bed
    mobile: np.ndarray       # [N] bool over the bed
    kept: np.ndarray         # [N] bool over the bed
    theta_park: float
    n_relax: int
    n_approach: int
    seg: int                 # steps per sample interval
    n_samples: int

    @property
    def dt(self) -> float:
        return self.cfg.dt

    def theta(self, samples: int) -> float:
        """Rotation [rad] after ``samples`` whole intervals from entry."""
        return -self.scene.entry_angle + self.scene.angular_speed * samples * self.seg * self.dt

    def theta_mid(self, samples: int) -> np.ndarray:
        """Rotation [rad] at the middle of each of the first ``samples`` intervals (where the
        sweep reports its interval means)."""
        t_mid = (np.arange(samples) + 0.5) * self.seg * self.dt
        return -self.scene.entry_angle + self.scene.angular_speed * t_mid

    def whole(self, state) -> np.ndarray:
        """[N, 3] positions of the whole bed: the simulated particles' from ``state``."""
        out = np.array(self.bed.pos)
        out[self.idx] = np.asarray(state.particles.pos)
        return out

    def initial_state(self):
        parts = make_particles(jnp.asarray(self.bed.pos[self.idx], self.dtype),
                               jnp.asarray(self.bed.radius[self.idx], self.dtype),
                               mobile=jnp.asarray(self.mobile[self.idx]))
        return init_state(parts, self.params, self.cfg,
                          self.lists.walls(self.walls, parts.pos, self.theta_park,
                                           -self.scene.entry_angle))

    def entered(self, params=None):
        """The state at entry (theta = -alpha): the bed relaxed with the scoop parked, then the
        scoop turned to the entry angle; at ``params`` (default the rig's)."""
        state = self.initial_state()
        if self.n_relax + self.n_approach:
            state = self.lists.simulate(state, self.params if params is None else params,
                                        self.cfg, self.walls, self.n_relax + self.n_approach,
                                        self.theta_park, -self.scene.entry_angle).state
        return state

    def interval(self, state, k: int, params=None):
        """The engine's result (``simulate``) over sample interval ``k`` from ``state``, with
        the scoop's and the floor's lists of that stretch; at ``params`` (default the rig's)."""
        th0 = self.theta(k)
        return self.lists.simulate(state, self.params if params is None else params, self.cfg,
                                   self.walls, self.seg, th0,
                                   th0 + self.scene.angular_speed * self.seg * self.dt)


def setup_rig(scene: ExcavationScene, bed: Bed, dtype) -> Rig:
    params = scene_params(scene, bed.particle_density, dtype=dtype)
    shovel = _sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                              pivot_xy=(0.5 * bed.length, 0.5 * bed.width),
                              angular_speed=scene.angular_speed, push_height=scene.push_height,
                              dtype=dtype)
    radius = jnp.asarray(bed.radius, dtype)
    dt = suggest_timestep(params, radius, scene.dt_fraction)
    top = float(np.max(bed.pos[:, 2] + bed.radius))
    box = Box((0.0, 0.0, 0.0), (bed.length, bed.width, max(top, float(shovel.pivot[2])) + 0.01),
              (True, True, False))
    skin = None if scene.skin_r is None else scene.skin_r * float(np.max(bed.radius))
    cfg = make_config(dt, box, radius, params, rolling=scene.rolling, cohesion=scene.materials.cohesion_law(scene.cohesion),
                      skin=skin, pair_blocks=scene.pair_blocks)
    mobile, kept = select_particles(scene, bed, shovel, cfg.skin)
    idx = np.nonzero(kept)[0]
    theta_park = parking_angle(shovel, bed, radius, mobile, dtype)
    n_relax = int(math.ceil(scene.relax_time / dt))
    # the scoop waits at theta_park during the relaxation, then turns; theta = -alpha (entry,
    # the first sample's start) after n_relax + n_approach steps
    n_approach = int(math.ceil((-scene.entry_angle - theta_park)
                               / (scene.approach_speedup * scene.angular_speed) / dt))
    t_start = (n_relax + n_approach) * dt
    body = ShovelBody(shovel, jnp.asarray(t_start, dtype),
                      jnp.asarray([bed.length, bed.width, 0.0], dtype),
                      theta_park=jnp.asarray(theta_park, dtype),
                      approach_speedup=jnp.asarray(scene.approach_speedup, dtype))
    if scene.tool == "mesh":  # the same scoop and schedule, as the engine's mesh wall
        r_max = float(np.max(bed.radius))
        reach = mesh_reach(r_max, cfg.wall_range)
        body = shovel_mesh_wall(body, r_max, reach=reach, cell=0.5 * (r_max + reach),
                                dtype=dtype)
    walls = (floor(0.0, dtype=dtype), body)
    lists = WallLists(scene, bed, shovel, radius[idx], mobile[idx], dtype)
    sweep_t = 2.0 * scene.entry_angle / scene.angular_speed
    # whole sample intervals that end at (or within one step before) theta = +alpha
    n_samples = max(int(round(math.degrees(2.0 * scene.entry_angle) / scene.sample_deg)), 1)
    seg = max(int(math.floor(sweep_t / n_samples / dt)), 1)
    return Rig(scene, bed, dtype, params, shovel, cfg, walls, lists, idx, mobile, kept,
                theta_park, n_relax, n_approach, seg, n_samples)


# ---------------------------------------------------------------------------------------------
# Checkpoints
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Progress:
    """What a sweep has done so far (immutable: the loop swaps one for the next in a single
    assignment, so an interruption never sees half an update)."""

    state: object
    torque: tuple = ()
    force: tuple = ()
    wall_s: float = 0.0            # stepping, every session
    prior_total_s: float = 0.0     # total wall time of the sessions before this one
    sessions: int = 1
    snapshots: tuple = ()          # ({"tag", "theta_rad"}, ...) taken so far
    list_capacity: tuple = (None, None)

    @property
    def done(self) -> int:
        return len(self.torque)


class SweepCheckpoint:
    """The sweep's checkpoint: one file ``sweep-<scene key>-<bed hash>.ckpt`` in ``directory``
    holding the engine state and the progress, written to a temporary name and renamed."""

    def __init__(self, directory, scene: ExcavationScene, bed: Bed):
        d = Path(directory)
        tag = f"sweep-{scene.key()}-{hashlib.sha1(bed.pos.tobytes()).hexdigest()[:8]}"
        self.path = d / f"{tag}.ckpt"

    def load(self) -> _Progress | None:
        if not self.path.is_file():
            return None
        with open(self.path, "rb") as fh:
            blob = pickle.load(fh)
        return _Progress(state=state_from_arrays(blob["state"]), torque=tuple(blob["torque"]),
                         force=tuple(np.asarray(f) for f in blob["force"]),
                         wall_s=blob["wall_s"], prior_total_s=blob["total_s"],
                         sessions=blob["sessions"] + 1, snapshots=tuple(blob["snapshots"]),
                         list_capacity=tuple(blob["list_capacity"]))

    def save(self, prog: _Progress, total_s: float) -> None:
        """Write ``prog`` atomically; ``total_s``: the wall time of every session so far."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        blob = {"state": state_to_arrays(prog.state), "torque": list(prog.torque),
                "force": [np.asarray(f) for f in prog.force], "wall_s": prog.wall_s,
                "total_s": total_s, "sessions": prog.sessions,
                "snapshots": list(prog.snapshots), "list_capacity": list(prog.list_capacity)}
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(blob, fh)
        os.replace(tmp, self.path)


# ---------------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------------


def _loop(rig: Rig, prog: _Progress, save, *, progress, on_sample, snapshot,
          stop_after_samples, every_samples, every_s) -> _Progress:
    """Run the sample intervals from ``prog.done``; ``save(prog)`` checkpoints. Returns the
    progress at the end (all intervals, or ``stop_after_samples``)."""
    scene, n = rig.scene, rig.n_samples
    bar = (tqdm(total=n, initial=prog.done, unit="deg" if scene.sample_deg == 1 else "sample",
                desc=f"dig {math.degrees(scene.entry_angle):.0f} deg") if progress else None)
    last_save_t, last_save_k = time.perf_counter(), prog.done
    try:
        while prog.done < n:
            t0 = time.perf_counter()
            res = rig.interval(prog.state, prog.done)
            wt = res.outputs.wall_torque[:, 1, :]
            wf = res.outputs.wall_force[:, 1, :]
            prog = replace(prog, state=res.state, torque=prog.torque + (float(np.mean(wt[:, 1])),),
                           force=prog.force + (np.mean(wf, axis=0),),
                           wall_s=prog.wall_s + time.perf_counter() - t0,
                           list_capacity=tuple(rig.lists.capacity))
            if bar is not None:
                bar.update(1)
            theta = rig.theta(prog.done)
            if on_sample is not None:
                on_sample(prog.done, n, prog.state, theta)
            if prog.done == n // 2:
                prog = snapshot(prog, "middle", theta)
            stop = stop_after_samples is not None and prog.done >= stop_after_samples
            if (prog.done - last_save_k >= every_samples or stop or prog.done == n
                    or time.perf_counter() - last_save_t > every_s):
                save(prog)
                last_save_t, last_save_k = time.perf_counter(), prog.done
            if stop:
                break
    except BaseException:
        # interrupted (SIGINT, SIGTERM turned into an exception) or failed: keep what is done
        if prog.done > last_save_k:
            save(prog)
        raise
    finally:
        if bar is not None:
            bar.close()
    return prog


# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------


def _measure_sweep(rig: Rig, prog: _Progress, total_s: float) -> SweepResult:
    scene, bed, shovel, dtype = rig.scene, rig.bed, rig.shovel, rig.dtype
    tool = _sh.paper_dimensions()
    theta_mid = rig.theta_mid(prog.done)
    final = rig.whole(prog.state)
    theta_end = rig.theta(prog.done)
    rho_p = bed.particle_density
    mass = rho_p * 4.0 / 3.0 * np.pi * bed.radius**3
    pivot = np.asarray(shovel.pivot)
    rel = minimum_image(final - pivot, np.array([bed.length, bed.width, 0.0]))
    m_in, _ = _measure.sampled_mass(shovel, jnp.asarray(theta_end, dtype),
                                    jnp.asarray(rel) + shovel.pivot, jnp.asarray(mass))
    cell = 2.0 * float(np.max(bed.radius))
    prof_kw = dict(box_lo=(0.0, 0.0), box_hi=(bed.length, bed.width), cell=cell, floor_z=0.0,
                   x_centre=0.5 * bed.length, x_halfwidth=cell, y_centre=0.5 * bed.width,
                   y_halfwidth=0.5 * tool.width)
    before = _measure.trench_profile(jnp.asarray(bed.pos), jnp.asarray(bed.radius), **prof_kw)
    after = _measure.trench_profile(jnp.asarray(final), jnp.asarray(bed.radius), **prof_kw)
    profile = {"y": before["y"], "across_before": before["across"],
               "across_after": after["across"], "x": before["x"],
               "along_before": before["along"], "along_after": after["along"]}
    tq = np.asarray(prog.torque, np.float64)
    work = (float(_measure.work_from_torque(jnp.asarray(theta_mid), jnp.asarray(tq)))
            if tq.size > 1 else 0.0)
    depth = np.asarray(kinematics.depth(theta_mid, scene.entry_angle, tool.radius))
    escaped = int(np.sum(final[rig.idx][:, 2] < -1e-3))
    state = prog.state
    info = {"dt_s": rig.dt, "samples": prog.done, "samples_planned": rig.n_samples,
            "steps_per_sample": rig.seg, "relax_steps": rig.n_relax,
            "approach_steps": rig.n_approach, "theta_park_deg": math.degrees(rig.theta_park),
            "complete": prog.done == rig.n_samples,
            "particle_density_kg_m3": rho_p, "solid_fraction": bed.solid_fraction,
            "bulk_density_kg_m3": bed.bulk_density, "surface_z_m": bed.surface_z,
            "pivot_m": [float(v) for v in pivot],
            "below_floor": escaped, "pair_capacity": int(state.pairs.capacity),
            "neighbour_builds": int(state.pairs.n_builds), **rig.lists.info(),
            "total_wall_s": total_s, "sessions": prog.sessions,
            "snapshots": [dict(s) for s in prog.snapshots]}
    return SweepResult(
        rotation_deg=np.degrees(theta_mid), depth_m=depth, torque_Nm=tq,
        force_N=np.asarray(prog.force, np.float64).reshape(-1, 3), work_J=work,
        sampled_mass_kg=float(m_in), profile=profile, particles=bed.n,
        mobile=int(rig.mobile.sum()), kept=int(rig.kept.sum()),
        steps=rig.n_relax + rig.n_approach + prog.done * rig.seg, wall_s=prog.wall_s,
        final_pos=final, radius=np.asarray(bed.radius), info=info)


# ---------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------


def run_sweep(scene: ExcavationScene, bed: Bed, *, checkpoint_dir=None,
              checkpoint_every_s: float = 30.0, checkpoint_every_samples: int = 5,
              progress: bool = False, on_sample=None, snapshot_fn=None,
              stop_after_samples: int | None = None, dtype=None,
              session_start: float | None = None) -> SweepResult:
    """Run the sweep on a settled bed and measure it.

    Args:
      scene, bed: from :func:`~.excavation.make_scene` and :func:`~.bed_cache.prepare_bed`.
      checkpoint_dir: if given, the run's state and everything measured so far are written
        there (:class:`SweepCheckpoint`) every ``checkpoint_every_samples`` intervals and every
        ``checkpoint_every_s`` wall-clock seconds, at the end and on an interruption; a run
        started again with the same scene and bed resumes from the checkpoint and gives the
        same result as an uninterrupted run.
      progress: tqdm bar over the sample intervals.
      on_sample: ``f(k, n_samples, state, theta)`` called after each sample interval.
      snapshot_fn: ``f(tag, positions [N,3], theta)`` called at entry, mid-sweep and exit with
        the whole bed's positions (e.g. to write VTK); the result's ``info["snapshots"]``
        lists every snapshot taken, before an interruption too.
      stop_after_samples: stop (after checkpointing) once this many intervals are done: for
        testing resume; the result then holds the partial curve.
      dtype: the engine's float type (default: float64 where JAX has it enabled, else its
        default float).
      session_start: ``time.perf_counter()`` at which this session's work began (the caller's
        set-up counts; default: now); ``info["total_wall_s"]`` adds every earlier session's.
    """
    session_start = time.perf_counter() if session_start is None else session_start
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    if not (isinstance(checkpoint_every_samples, int) and checkpoint_every_samples >= 1):
        raise InputError(f"checkpoint_every_samples = {checkpoint_every_samples!r} must be an "
                         "integer >= 1")
    rig = setup_rig(scene, bed, dtype)
    ckpt = None if checkpoint_dir is None else SweepCheckpoint(checkpoint_dir, scene, bed)
    prog = None if ckpt is None else ckpt.load()

    def total(p: _Progress) -> float:
        return p.prior_total_s + time.perf_counter() - session_start

    def save(p: _Progress) -> None:
        if ckpt is not None:
            ckpt.save(p, total(p))

    def snapshot(p: _Progress, tag: str, theta: float) -> _Progress:
        if snapshot_fn is None:
            return p
        snapshot_fn(tag, rig.whole(p.state), theta)
        return replace(p, snapshots=p.snapshots + ({"tag": tag, "theta_rad": float(theta)},))

    if prog is None:
        t0 = time.perf_counter()
        state = rig.entered()
        prog = _Progress(state=state, wall_s=time.perf_counter() - t0,
                         list_capacity=tuple(rig.lists.capacity))
        prog = snapshot(prog, "entry", -scene.entry_angle)
        save(prog)
    else:
        rig.lists.capacity = list(prog.list_capacity)
    prog = _loop(rig, prog, save, progress=progress, on_sample=on_sample, snapshot=snapshot,
                 stop_after_samples=stop_after_samples, every_samples=checkpoint_every_samples,
                 every_s=checkpoint_every_s)
    if prog.done == rig.n_samples and not any(s["tag"] == "exit" for s in prog.snapshots):
        prog = snapshot(prog, "exit", rig.theta(prog.done))
        save(prog)
    return _measure_sweep(rig, prog, total(prog))
