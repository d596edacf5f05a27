"""Skipping what the excavation does not need: which particles move, which are simulated at
all, and which the scoop and the floor are tested against in each stretch of the sweep.

* :func:`select_particles` -- particles farther than ``scene.cull_margin`` from the volume the
  scoop sweeps are frozen (not integrated, no frozen--frozen pairs, no rebuilds triggered);
  frozen particles farther than the margin + a shell (4 largest radii + the skin) are dropped
  from the simulated system (they can only touch other frozen particles) and rejoin the bed
  for the measurements. The margin is chosen in docs/culling.md.
* :func:`parking_angle` -- where the scoop waits, clear of the rough surface, before it turns.
* :class:`WallLists` -- with ``scene.wall_list_margin_d`` set, the scoop's and the floor's
  candidate lists per stretch (the engine's ``Wall.candidates``), redone with a doubled margin
  when an unlisted particle could have reached the wall; by default (None) the engine lists
  both walls itself, at every neighbour build.
"""

from __future__ import annotations

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.boundaries import minimum_image
from jaxregolith.dem.capacity import ladder_capacity
from jaxregolith.dem.driver import simulate
from jaxregolith.scenes import shovel as _sh
from jaxregolith.scenes.shovel_body import ShovelBody

__all__ = ["select_particles", "parking_angle", "WallLists"]


def _period(bed) -> np.ndarray:
    """[3] periods of the bed's box (x, y periodic; z not)."""
    return np.array([bed.length, bed.width, 0.0])


def select_particles(scene, bed, shovel: _sh.Shovel, skin: float):
    """(mobile [N] bool, kept [N] bool) for the scene's culling margin (module docstring);
    every particle is mobile and kept when ``scene.cull_margin`` is None."""
    x = jnp.asarray(bed.pos)
    d = minimum_image(x - shovel.pivot, jnp.asarray(_period(bed), x.dtype))
    dist = np.asarray(_sh.swept_distance(shovel, shovel.pivot + d, -shovel.entry_angle,
                                         shovel.entry_angle))
    if scene.cull_margin is None:
        every = np.ones(bed.n, bool)
        return every, every
    mobile = dist <= scene.cull_margin
    shell = 4.0 * float(np.max(bed.radius)) + skin
    kept = dist <= scene.cull_margin + shell
    return mobile, kept


def parking_angle(shovel, bed, radius, kept, dtype, step_deg: float = 0.25):
    """Largest rotation <= -alpha at which the scoop is clear (gap >= 10 % of the smallest
    radius) of every particle: the rough surface stands above its mean, where the tip enters."""
    x = jnp.asarray(bed.pos[kept], dtype)  # frozen particles feel no wall: only mobile ones count
    r = radius[np.nonzero(kept)[0]]
    gap = 0.1 * float(np.min(bed.radius))
    theta = -float(shovel.entry_angle)
    period = jnp.asarray(_period(bed), dtype)
    for _ in range(400):
        body = ShovelBody(shovel, jnp.asarray(0.0, dtype), period,
                          theta_park=jnp.asarray(theta, dtype))
        c = body.contacts(x, r, jnp.asarray(-1e6, dtype))  # parked: theta = theta_park
        if float(jnp.max(c.overlap)) < -gap:
            return theta
        theta -= math.radians(step_deg)
    raise RuntimeError("no parking angle clear of the bed was found within 100 deg")


class WallLists:
    """The scoop's and the floor's candidate lists for each stretch of a sweep (skip the
    particle--tool tests that cannot touch; :attr:`ExcavationScene.wall_list_margin_d`).

    For a stretch in which the scoop turns from ``th0`` to ``th1``, the scoop's list holds the
    mobile particles within ``r + margin`` of the volume it sweeps (``shovel.swept_distance``,
    positions at the stretch's start, taken to the minimum image about the pivot); the floor's
    those within ``r + margin`` of z = 0. Every other particle gets its distance to that volume
    (or the floor) minus its radius as ``slack``; the engine reports whether one moved farther
    than its slack (``untested_room`` < 0), and then the stretch is redone from its start with
    the margin doubled. Each stretch's list is padded to the rung of a doubling ladder that
    holds it (:func:`~jaxregolith.dem.capacity.ladder_capacity`, no growth room: a stretch's
    list never grows): one compile per rung a run uses, and a stretch redone with a wide
    margin does not leave every later stretch testing that wide list (with one capacity for the
    whole run, grown and never shrunk, a CPU-scale dig tested 3,040 particles against the scoop
    every step where its lists held 688 on average). The doubling ladder: the CPU-scale dig's
    scoop list runs from ~150 to ~2,000 particles, eight rungs of the sqrt(2) ladder with
    room x 1.25 (each a 6-8 s compile of the step), four or five of this one, for about the
    same padding (x 1.44 against x 1.49 expected for sizes spread evenly on a log scale).
    """

    #: Rungs of the lists' ladder per doubling of their length (1: 64, 128, 256, ...).
    RUNGS_PER_DOUBLING = 1
    #: The margin [mean diameters] of a mesh scoop's lists when the scene sets none: the engine
    #: does not list a mesh wall (its slots keep their own triangles), so without these lists it
    #: would test every particle every step.
    MESH_MARGIN_D = 2.0

    def __init__(self, scene, bed, shovel, radius, mobile, dtype):
        margin_d = scene.wall_list_margin_d
        if margin_d is None and scene.tool == "mesh":
            margin_d = self.MESH_MARGIN_D
        self.enabled = margin_d is not None
        self.margin = 0.0 if not self.enabled else float(margin_d) * 2.0 * scene.bed.radius_mean
        self.shovel = shovel
        self.radius = np.asarray(radius, np.float64)
        self.mobile = np.asarray(mobile, bool)
        self.n = self.radius.size
        self.dtype = dtype
        self.period = _period(bed)
        self.redone = 0
        self.capacity = [None, None]  # floor, scoop
        self.sizes = []
        self._dist = jax.jit(_sh.swept_distance)

    def _gaps(self, pos, th0, th1):
        x = np.asarray(pos, np.float64)
        pivot = np.asarray(self.shovel.pivot, np.float64)
        d = minimum_image(x - pivot, self.period)
        lo, hi = min(th0, th1), max(th0, th1)
        dist = np.asarray(self._dist(self.shovel, jnp.asarray(d + pivot, self.dtype),
                                     jnp.asarray(lo, self.dtype), jnp.asarray(hi, self.dtype)))
        return x[:, 2] - self.radius, dist - self.radius  # floor, tool

    def _padded(self, ids, capacity):
        out = np.full(capacity, self.n, np.int32)
        out[:ids.size] = ids
        return jnp.asarray(out)

    def walls(self, walls, pos, th0, th1, margin=None):
        """``walls`` with the lists of the stretch [th0, th1] set (unchanged if disabled)."""
        if not self.enabled:
            return walls
        margin = self.margin if margin is None else margin
        gaps = self._gaps(pos, th0, th1)
        ids = [np.nonzero(self.mobile & (g <= margin))[0] for g in gaps]
        for k, i in enumerate(ids):
            self.capacity[k] = min(ladder_capacity(i.size, growth=1.0,
                                                   per_doubling=self.RUNGS_PER_DOUBLING),
                                   max(self.n, 1))
        self.sizes.append(ids[1].size)
        ref = jnp.asarray(pos, self.dtype)
        return tuple(replace(w, candidates=self._padded(i, c), ref_pos=ref,
                             slack=jnp.asarray(g, self.dtype))
                     for w, i, g, c in zip(walls, ids, gaps, self.capacity))

    def stretch(self, walls, pos, th0, th1, run):
        """``run(walls with the lists of [th0, th1])`` -> (result, least untested room), redone
        with the margin doubled while a particle outside the lists could have reached a wall
        (room < 0). Returns (result, the walls it ran with)."""
        margin = self.margin
        while True:
            w = self.walls(walls, pos, th0, th1, margin)
            res, room = run(w)
            if not self.enabled or float(room) >= 0.0:
                return res, w
            self.redone += 1
            margin *= 2.0

    def simulate(self, state, params, cfg, walls, n_steps, th0, th1):
        """The engine's ``simulate`` over one stretch with the lists, redone while they were
        too short."""
        def run(w):
            res = simulate(state, params, cfg, w, n_steps=n_steps, chunk=n_steps)
            return res, np.min(res.outputs.untested_room)

        return self.stretch(walls, state.particles.pos, th0, th1, run)[0]

    def info(self) -> dict:
        if not self.enabled:
            return {"wall_list_margin_m": None}
        return {"wall_list_margin_m": self.margin, "wall_list_capacity": self.capacity[1],
                "floor_list_capacity": self.capacity[0],
                "wall_list_mean": float(np.mean(self.sizes)) if self.sizes else 0.0,
                "wall_lists_redone": self.redone}
