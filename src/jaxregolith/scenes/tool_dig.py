"""A user's own tool, from a CAD mesh, dug through a settled bed: the torque and force it feels.

:func:`dig_with_mesh` puts a triangle mesh (metres, as :func:`jaxregolith.io.mesh.load_mesh`
gives it) into a settled bed (:func:`~.bed_cache.prepare_bed`) as the engine's mesh wall, moves
it as a :class:`~jaxregolith.dem.motion.RigidMotion` (a rotation about a pivot and axis at a
constant rate, a translation, a wait) and records, over equal sample intervals, the force on the
tool and its torque about a point: a drum, a blade or a scoop of the user's design, in the same
soil as the paper's shovel.

Unlike the paper's excavation (:mod:`.dig`), nothing here knows the tool's shape beyond its
triangles: every particle is simulated (no culling, no tool lists: the cost is the whole bed's,
so keep beds small, the tiny and cpu scales), and there is no parking search: a tool that starts
deeper in the bed than :data:`START_OVERLAP_R` radii is refused with what to do.

Periodic beds: particles are taken to the minimum image about ``image_center`` (default the
mesh's bounding-box centre), so the part of the tool in the soil must stay within half a period
of that point along x and y.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxregolith.dem import Box, floor, init_state, make_config, make_particles, simulate
from jaxregolith.dem import suggest_timestep
from jaxregolith.dem.mesh_wall import mesh_wall
from jaxregolith.dem.motion import RigidMotion
from jaxregolith.errors import InputError
from jaxregolith.scenes.bed import Bed
from jaxregolith.scenes.shovel_mesh import mesh_reach

__all__ = ["ToolDigResult", "dig_with_mesh", "START_OVERLAP_R"]

#: Largest overlap, in particle radii, the tool may start with (deeper, and the first step's
#: Hertz force would throw the particles out of the bed).
START_OVERLAP_R = 0.05


@dataclass(frozen=True)
class ToolDigResult:
    """What :func:`dig_with_mesh` measured, one row per sample interval.

    time_s: [K] interval middles. angle_deg: [K] the motion's rotation angle there.
    torque_Nm: [K, 3] mean torque on the tool about ``torque_center``. force_N: [K, 3] mean
    force on the tool. steps, particles, dt_s, wall_s (stepping), final_pos [N, 3].
    """

    time_s: np.ndarray
    angle_deg: np.ndarray
    torque_Nm: np.ndarray
    force_N: np.ndarray
    steps: int
    particles: int
    dt_s: float
    wall_s: float
    final_pos: np.ndarray

    def drive_torque_Nm(self, axis) -> np.ndarray:
        """[K] the torque that drives the tool about ``axis`` (its rotation's direction) against
        the soil: -(torque . axis), positive when the soil resists the rotation."""
        a = np.asarray(axis, float)
        return -(self.torque_Nm @ (a / np.linalg.norm(a)))

    def work_J(self, axis) -> float:
        """Work [J] done against the soil turning about ``axis``: the trapezoidal integral of
        :meth:`drive_torque_Nm` over the rotation angle."""
        tq = self.drive_torque_Nm(axis)
        th = np.radians(self.angle_deg)
        return float(np.sum(0.5 * (tq[1:] + tq[:-1]) * np.diff(th)))


def dig_with_mesh(bed: Bed, params, vertices, faces, motion: RigidMotion, *, duration_s: float,
                  samples: int, settle_s: float = 0.0, torque_center=None,
                  image_center=None, rolling: str = "epsd",
                  cohesion: str = "jkr", dt_fraction: float = 0.2, n_slots: int = 12,
                  progress: bool = False, dtype=None) -> ToolDigResult:
    """Move the mesh ``(vertices [V, 3] m, faces [F, 3])`` through ``bed`` as ``motion`` for
    ``duration_s`` seconds and measure the force and torque over ``samples`` equal intervals.

    ``settle_s``: time [s] simulated before the samples start (the bed relaxing under the
    scene's gravity and density; the motion's clock runs through it, so give the motion a
    ``t_start`` of at least this wait).
    ``params``: the engine's :class:`~jaxregolith.dem.DEMParams`, with a ``"tool"`` wall
    material (the excavation's :func:`~.excavation.scene_params` has it) and ``"floor"``.
    ``torque_center``: default the motion's pivot. ``rolling``, ``cohesion``, ``dt_fraction``:
    the engine's laws and time step (fraction of the Rayleigh time). ``n_slots``: contact slots
    per particle (a particle near more triangles at once stops the run with the count needed).
    Raises :class:`InputError` for out-of-range inputs and a tool that starts inside the bed.
    """
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    if not (isinstance(samples, int) and samples >= 1):
        raise InputError(f"samples = {samples!r} must be an integer >= 1", parameter="samples")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration_s = {duration_s!r} must be a positive time [s]",
                         parameter="duration_s")
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise InputError(f"settle_s = {settle_s!r} must be a time >= 0 [s]", parameter="settle_s")
    radius = jnp.asarray(bed.radius, dtype)
    r_max = float(np.max(bed.radius))
    dt = suggest_timestep(params, radius, dt_fraction)
    v = np.asarray(vertices, np.float64)
    top = max(float(np.max(bed.pos[:, 2] + bed.radius)), float(v[:, 2].max()))
    box = Box((0.0, 0.0, 0.0), (bed.length, bed.width, top + 0.01), (True, True, False))
    cfg = make_config(dt, box, radius, params, rolling=rolling, cohesion=cohesion)
    reach = mesh_reach(r_max, cfg.wall_range)
    tool = mesh_wall(v, faces, motion=motion, radius_max=r_max, reach=reach,
                     cell=0.5 * (r_max + reach), n_slots=n_slots, torque_center=torque_center,
                     period=(bed.length, bed.width, 0.0), image_center=image_center,
                     dtype=dtype, name="the tool's mesh")
    parts = make_particles(jnp.asarray(bed.pos, dtype), radius)
    t0_ = jnp.asarray(0.0, dtype)
    slots0, _ = tool.assign_slots(tool.empty_slots(bed.n), parts.pos, parts.radius, t0_)
    wc = tool.contacts(parts.pos, parts.radius, t0_, slots0)
    depth = float(jnp.max(jnp.where(wc.valid, wc.overlap / parts.radius[:, None], 0.0)))
    if depth > START_OVERLAP_R:
        raise InputError(f"the tool starts {depth:.2f} particle radii deep in the bed (at most "
                         f"{START_OVERLAP_R} allowed): place it above the surface, or start its "
                         "rotation farther back (RigidMotion theta0 or the mesh's own pose)")
    walls = (floor(0.0, dtype=dtype), tool)
    state = init_state(parts, params, cfg, walls)
    n_settle = int(round(settle_s / dt))
    wall_s = 0.0
    if n_settle:
        t0 = time.perf_counter()
        state = simulate(state, params, cfg, walls, n_settle, chunk=n_settle).state
        wall_s += time.perf_counter() - t0
    n_steps = max(int(round(duration_s / dt)), samples)
    seg = n_steps // samples
    torque, force, t_mid = [], [], []
    with tqdm(total=samples, desc="tool dig", unit="sample", disable=not progress) as bar:
        for k in range(samples):
            t0 = time.perf_counter()
            res = simulate(state, params, cfg, walls, seg, chunk=seg)
            state = res.state
            wall_s += time.perf_counter() - t0
            torque.append(np.mean(res.outputs.wall_torque[:, 1, :], axis=0))
            force.append(np.mean(res.outputs.wall_force[:, 1, :], axis=0))
            t_mid.append((n_settle + (k + 0.5) * seg) * dt)
            bar.update(1)
    t_mid = np.asarray(t_mid)
    angle = np.degrees(np.asarray(jax.vmap(motion.angle)(jnp.asarray(t_mid, dtype))))
    return ToolDigResult(time_s=t_mid, angle_deg=angle, torque_Nm=np.asarray(torque),
                         force_N=np.asarray(force), steps=n_settle + seg * samples,
                         particles=bed.n,
                         dt_s=float(dt), wall_s=wall_s,
                         final_pos=np.asarray(state.particles.pos))
