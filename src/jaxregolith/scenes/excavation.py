"""The virtual test bed: the paper's swing-arm shovel digging a JKR regolith bed in the DEM.

Jin et al., Aerospace 2025, Section 3.2 and Tables 5-6, rebuilt on :mod:`jaxregolith.dem`:

1. a bed of polydisperse spheres poured and settled in a box periodic in x (digging direction)
   and y (across) (:mod:`jaxregolith.scenes.bed`);
2. the shovel (:mod:`jaxregolith.scenes.shovel`, as an engine body
   :class:`jaxregolith.dem.bodies.ShovelBody`) turning about its pivot at ``omega`` (10 deg/s)
   from entry (``theta = -alpha``) to exit (``theta = +alpha``);
3. measurements: torque about the pivot and the force on the shovel, averaged over each
   rotation interval, work, sampled mass (particles inside the scoop at exit), trench profile.

**Digging angle.** A scene takes the entry angle ``alpha``. The paper's DEM "digging angles"
30/50/70 deg are read as the total sweep ``2 alpha`` (entry angles 15/25/35 deg), see
:func:`jaxregolith.scenes.shovel.entry_angle_from_digging_angle` and ``data/README.md``.

**Skipping what the scene does not need** (``cull_margin``):

* particles farther than ``cull_margin`` from the volume the scoop sweeps are *frozen*: not
  integrated, no gravity, no wall contacts, no frozen--frozen pairs, no neighbour rebuilds
  triggered (the engine's ``mobile`` mask);
* frozen particles farther than ``cull_margin + shell`` from the swept volume are *dropped* from
  the simulated system altogether (they can only touch other frozen particles); ``shell`` =
  4 largest radii + the neighbour skin, so every frozen particle a mobile one could reach in the
  sweep is kept as a rigid, contact-giving boundary. The dropped ones rejoin the bed for the
  final measurements and snapshots (they did not move);
* a static bed needs no rebuilds: the pair list is rebuilt only when a mobile particle has moved
  more than half the skin;
* laws that are off are not traced (:class:`jaxregolith.dem.contact.Features`).

``benchmarks/excavation_culling.py`` measures the speed-up and the torque error of the margin
against the full simulation; :data:`DEFAULT_CULL_MARGIN_D` is chosen from it.

**Scales** (:func:`make_scene`):

* ``"paper"``: the paper's bed, 300 (x) x 100 (y) x 75 mm, mean diameter 3 mm, Table 5's
  moduli and surface energy, dt = 20 % of the Rayleigh time. ~84,000 particles: a GPU run.
* ``"cpu"``: the CPU default, one sweep in minutes on a 2-core CPU. Coarse-grained twice
  (mean diameter 6 mm: the tool's 40 mm width is 6.7 particles), surface energy scaled with the
  particle size (Gamma x 2) so the bulk cohesion, which scales as Gamma/R, is kept; shear
  modulus / 4 (overlaps stay below 1 % of the radius under the bed's own weight and the tool's
  loads, and the time step doubles); dt = 30 % of the Rayleigh time (EDEM's usual 20-30 %;
  the engine accepts up to 40 %); neighbour skin half the largest radius (rebuilds, triggered by
  the fastest particle, cost more than the extra pairs); the bed no larger than the
  shovel needs: length ``2 L sin(alpha) + 2 m``, width ``w + 2 m``, depth ``d_max + m`` with
  ``m = max(d_max, 4 d)`` (the failure zone reaches about one cut depth beyond the tool;
  at least four particles of undisturbed soil on every side), capped at the paper's bed. The
  shovel speed stays 10 deg/s: the inertial number at the cut,
  ``I = (v/d_max) d / sqrt(P/rho_p)`` with ``P = rho_b g d_max/2``, is 0.05 (Earth) and 0.12
  (Moon) for the 50 deg case at this size -- already in the dense-flow range because of the
  coarse graining, so the speed is not raised (``scene_report`` prints the numbers).
* ``"tiny"``: about a thousand particles (mean diameter 5 mm), a shallow cut and a fast shovel
  (60 deg/s): for the tests only, not for physics.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes import measure as _measure
from jaxregolith.scenes import shovel as _sh
from jaxregolith.errors import InputError

__all__ = [
    "ExcavationScene",
    "SweepResult",
    "SCALES",
    "DEFAULT_CULL_MARGIN_D",
    "make_scene",
    "scene_params",
    "scene_report",
    "prepare_bed",
    "select_particles",
    "run_sweep",
]

SCALES = ("cpu", "paper", "tiny")

#: Default culling margin in mean particle diameters, chosen from
#: ``benchmarks/excavation_culling.py --scale cpu`` (entry 25 deg, 1524 kg/m^3, Earth; README):
#: the smallest margin whose peak-torque and work errors (5 d: 3.6 %, 4.2 %) are within the
#: spread of two full runs that differ only in float summation order (4.5 %, 5.1 %); 4 d
#: raised the peak torque by 30 % (the soil jams against the frozen region).
DEFAULT_CULL_MARGIN_D = 5.0

#: Time step of the pour, as a fraction of the Rayleigh time (the sweep's is the scene's).
POUR_DT_FRACTION = 0.25
#: The parked scoop swings to the entry angle this many times faster than it digs (it only
#: grazes surface peaks on the way; the torque is recorded from theta = -alpha on).
APPROACH_SPEEDUP = 5.0

_PAPER_RADIUS = 1.5e-3
_PAPER_G = 1.35e7
_PAPER_GAMMA = 0.1


@dataclass(frozen=True)
class ExcavationScene:
    """Static description of one excavation run (hashable; SI units, radians).

    Attributes:
      entry_angle: alpha [rad]. bulk_density: target bulk density [kg/m^3].
      gravity: gravitational acceleration [m/s^2] (pointing -z).
      scale: ``"cpu"``, ``"paper"`` or ``"tiny"``.
      bed: :class:`jaxregolith.scenes.bed.BedSpec` of the bed.
      shear_modulus: particle shear modulus [Pa]. surface_energy: JKR surface energy [J/m^2]
        (particle--particle and particle--tool). tool_shear_modulus [Pa].
      angular_speed: omega [rad/s]. dt_fraction: dt over the smallest particle's Rayleigh time.
      cull_margin: culling margin [m] (None: every particle mobile, none dropped).
      sample_deg: rotation interval [deg] over which torque and force are averaged.
      relax_time: time [s] the bed relaxes under the scene's gravity and density before entry.
      rolling, cohesion: contact laws (engine ``Features``). Rolling friction is the EPSD
        spring-dashpot (``rolling_damping`` = its viscous ratio, not given by the paper): with
        the constant-torque model (EDEM's standard, ``"cdt"``) a poured bed kept creeping
        (mean speed 3 mm/s after 0.6 s, the packing still rising), with EPSD it came to rest
        (0.6 mm/s after 0.4 s) -- the behaviour ``shared/notes/dem-contact-laws.md`` warns of.
      settle_gravity: gravity [m/s^2] the bed is poured under (one bed for Earth and Moon).
      push_height: radial height of the scoop's pushing and side plates [m].
      skin_r: neighbour-list skin in largest radii (None: the engine's default, 0.2).
      pair_blocks: the sweep's pair-list blocks (None: the engine's default,
        :func:`jaxregolith.dem.make_config`).
      wall_list_margin_d: in each stretch of the run (the approach, every sample interval) the
        scoop and the floor are tested only against the mobile particles within this many mean
        diameters (+ their radius) of the volume the scoop sweeps in it, or of the floor
        (the engine's ``Wall.candidates``); a stretch in which an unlisted particle moved fast
        enough to cover the margin is redone with the margin doubled. None: test every
        particle (the full computation).
    """

    entry_angle: float
    bulk_density: float
    gravity: float
    scale: str
    bed: _bed.BedSpec
    shear_modulus: float
    surface_energy: float
    tool_shear_modulus: float = 1e8
    angular_speed: float = math.radians(10.0)
    dt_fraction: float = 0.2
    cull_margin: float | None = None
    sample_deg: float = 1.0
    relax_time: float = 0.05
    rolling: str = "epsd"
    rolling_damping: float = 0.3
    cohesion: str = "jkr"
    settle_gravity: float = 9.8
    push_height: float = 0.05
    skin_r: float | None = None
    wall_list_margin_d: float | None = 2.0
    pair_blocks: int | None = None

    def key(self) -> str:
        """Short hash of the scene (names checkpoints)."""
        return hashlib.sha1(repr(self).encode()).hexdigest()[:12]

    def bed_key(self) -> str:
        """Short hash of what the bed depends on (names cached beds)."""
        b = replace(self.bed, bulk_density=0.0) if self.bed.method == "paper" else self.bed
        txt = repr((b, self.shear_modulus, self.surface_energy, self.settle_gravity,
                    self.rolling, self.rolling_damping, self.cohesion, POUR_DT_FRACTION))
        return hashlib.sha1(txt.encode()).hexdigest()[:12]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["entry_angle_deg"] = math.degrees(self.entry_angle)
        d["angular_speed_deg_s"] = math.degrees(self.angular_speed)
        return d


def _bed_size(entry_angle, d_mean, radius_L=0.205, width=0.04):
    d_max = radius_L * (1.0 - math.cos(entry_angle))
    m = max(d_max, 4.0 * d_mean)
    length = min(2.0 * radius_L * math.sin(entry_angle) + 2.0 * m, 0.3)
    return length, min(width + 2.0 * m, 0.1), min(d_max + m, 0.075)


def make_scene(entry_angle_deg: float, bulk_density: float, gravity, scale: str = "cpu", *,
               method: str = "paper", particle_density: float | None = None,
               cull_margin_d: float | None = DEFAULT_CULL_MARGIN_D, bed_entry_angle_deg=None,
               seed: int = 0, **overrides) -> ExcavationScene:
    """The scene at one of :data:`SCALES` (module docstring), with the culling margin in mean
    particle diameters (None: no culling). ``bed_entry_angle_deg`` sizes the bed for another
    (larger) entry angle, so that one bed serves a whole study. ``overrides``: any
    :class:`ExcavationScene` field."""
    from jaxregolith.params import resolve_gravity

    if scale not in SCALES:
        raise InputError(f"scale = {scale!r} is not a scale; choose one of {', '.join(SCALES)}")
    if not (math.isfinite(entry_angle_deg) and 1.0 <= entry_angle_deg <= 45.0):
        raise InputError(f"entry angle = {entry_angle_deg!r} deg is outside the valid range "
                         "[1, 45] deg (the paper's digging angles 30/50/70 deg are entry angles "
                         "15/25/35 deg)")
    if not (math.isfinite(bulk_density) and 500.0 <= bulk_density <= 3000.0):
        raise InputError(f"bulk density = {bulk_density!r} kg/m^3 is outside [500, 3000] kg/m^3")
    g = resolve_gravity(gravity)
    if g <= 0:
        raise InputError(f"gravity = {g} m/s^2 must be > 0 for a bed to rest on its floor")
    alpha = math.radians(entry_angle_deg)
    alpha_bed = math.radians(bed_entry_angle_deg) if bed_entry_angle_deg else alpha
    if scale == "paper":
        r_mean, shear, gamma, dtf = _PAPER_RADIUS, _PAPER_G, _PAPER_GAMMA, 0.2
        length, width, height = 0.3, 0.1, 0.075
        kw = {}
    elif scale == "cpu":
        k = 2.0
        r_mean, shear, gamma, dtf = k * _PAPER_RADIUS, _PAPER_G / 4.0, k * _PAPER_GAMMA, 0.3
        length, width, height = _bed_size(alpha_bed, 2 * r_mean)
        kw = {"skin_r": 0.5}
    else:  # tiny: a test bed (coarse-grained 5/3, thin layers, fast shovel)
        k = 5.0 / 3.0
        r_mean, shear, gamma, dtf = k * _PAPER_RADIUS, _PAPER_G / 4.0, k * _PAPER_GAMMA, 0.25
        d = 2 * r_mean
        d_max = 0.205 * (1 - math.cos(alpha_bed))
        length = 2 * 0.205 * math.sin(alpha_bed) + 4 * d
        width, height = 0.04 + 4 * d, d_max + 3 * d
        kw = {"angular_speed": math.radians(60.0), "relax_time": 0.005, "sample_deg": 1.0,
              "skin_r": 0.5, "wall_list_margin_d": None}  # the lists would hold most particles
    if method == "compaction" and particle_density is None:
        particle_density = _table6_particle_density(bulk_density)
    spec = _bed.BedSpec(length=length, width=width, height=height, radius_mean=r_mean,
                        bulk_density=float(bulk_density), method=method,
                        particle_density=particle_density, seed=seed).validate()
    margin = None if cull_margin_d is None else float(cull_margin_d) * 2.0 * r_mean
    kw.update(overrides)
    scene = ExcavationScene(entry_angle=alpha, bulk_density=float(bulk_density), gravity=g,
                            scale=scale, bed=spec, shear_modulus=shear, surface_energy=gamma,
                            dt_fraction=dtf, cull_margin=margin, **kw)
    _check_fits(scene)
    return scene


def _table6_particle_density(bulk_density: float) -> float:
    from jaxregolith.params import read_table

    rows = read_table("table6_dem_test_scheme")
    best = min(rows, key=lambda r: abs(float(r["bulk_density_kg_m3"]) - bulk_density))
    return float(best["particle_density_kg_m3"])


def _check_fits(scene: ExcavationScene) -> None:
    """The scoop must stay clear of the periodic images (minimum image about the pivot)."""
    L = 0.205
    reach_x = L * math.sin(scene.entry_angle) + 2 * scene.bed.radius_max
    if reach_x > 0.5 * scene.bed.length:
        raise InputError(
            f"bed length = {scene.bed.length:g} m is too short for entry angle "
            f"{math.degrees(scene.entry_angle):g} deg: the tip's reach in the soil, "
            f"+-{reach_x:.4g} m about the pivot, must fit in half the periodic length")
    if 0.02 + 2 * scene.bed.radius_max > 0.5 * scene.bed.width:
        raise InputError(f"bed width = {scene.bed.width:g} m must exceed the tool width 0.04 m "
                         "plus two particle diameters on each side")


def scene_params(scene: ExcavationScene, particle_density: float, gravity: float | None = None,
                 dtype=None):
    """Engine parameters: Table 5 (our SI reading) with the scene's moduli and surface energy."""
    from jaxregolith import dem

    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    p = dem.table5_params(2900.0, gravity="earth")
    g = scene.gravity if gravity is None else gravity
    tool = p.walls["tool"]
    tool = replace(tool, elastic=replace(tool.elastic, shear_modulus=scene.tool_shear_modulus),
                   interaction=replace(tool.interaction, surface_energy=scene.surface_energy,
                                       rolling_damping=scene.rolling_damping))
    p = replace(p, particle=replace(p.particle, shear_modulus=scene.shear_modulus),
                density=float(particle_density),
                pp=replace(p.pp, surface_energy=scene.surface_energy,
                           rolling_damping=scene.rolling_damping),
                walls={"floor": tool, "tool": tool}, gravity=(0.0, 0.0, -float(g)))
    return p.astype(dtype).validate()


def scene_report(scene: ExcavationScene, particle_density: float | None = None) -> dict:
    """The numbers behind the scale choice: particle size vs tool width, inertial number, bed
    size vs swept volume, time step and steps."""
    from jaxregolith.dem import integrate

    rho_p = particle_density or scene.bulk_density / scene.bed.solid_fraction_guess
    L, w = 0.205, 0.04
    a = scene.entry_angle
    d = 2 * scene.bed.radius_mean
    d_max = L * (1 - math.cos(a))
    v = scene.angular_speed * L
    p_mid = scene.bulk_density * scene.gravity * d_max / 2
    inertial = (v / d_max) * d / math.sqrt(p_mid / rho_p)
    t_r = float(integrate.rayleigh_time(scene.bed.radius_min, rho_p, scene.shear_modulus, 0.39))
    dt = scene.dt_fraction * t_r
    sweep = 2 * a / scene.angular_speed
    vol_bed = scene.bed.length * scene.bed.width * scene.bed.height
    swept = w * 0.5 * L * L * (2 * a - math.sin(2 * a))
    return {"tool_width_over_diameter": w / d, "cut_depth_over_diameter": d_max / d,
            "inertial_number": inertial, "tip_speed_m_s": v, "max_depth_m": d_max,
            "rayleigh_time_s": t_r, "dt_s": dt, "sweep_time_s": sweep,
            "sweep_steps": int(math.ceil((sweep + scene.relax_time) / dt)),
            "bed_volume_m3": vol_bed, "swept_volume_m3": swept,
            "bed_over_swept_volume": vol_bed / swept,
            "particles_estimate": _bed.particle_count(scene.bed)}


# ---------------------------------------------------------------------------------------------
# Bed
# ---------------------------------------------------------------------------------------------


def prepare_bed(scene: ExcavationScene, cache_dir=None, progress: bool = False) -> _bed.Bed:
    """Pour and settle the scene's bed (cached as ``bed-<key>.npz`` in ``cache_dir``).

    With ``method="paper"`` the bed's geometry does not depend on the target bulk density (only
    the particle density does), so one cached pour serves all bulk densities.
    """
    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"bed-{scene.bed_key()}.npz"
        if path.is_file():
            b = _bed.Bed.load(path)
            return _with_bulk(scene, b)
    spec = scene.bed
    rho_pour = (spec.particle_density if spec.method == "compaction"
                else spec.bulk_density / spec.solid_fraction_guess)
    if spec.method == "paper":
        rho_pour = 2900.0  # pour at Table 5's middle density; the packing is kept
    params = scene_params(scene, rho_pour, gravity=scene.settle_gravity)
    b = _bed.pour(spec, params, rolling=scene.rolling, cohesion=scene.cohesion,
                  dt_fraction=POUR_DT_FRACTION, progress=progress)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        b.save(tmp)
        os.replace(tmp, path)
    return _with_bulk(scene, b)


def _with_bulk(scene, b: _bed.Bed) -> _bed.Bed:
    if scene.bed.method == "paper":
        rho_p = scene.bulk_density / b.solid_fraction
        return replace(b, particle_density=rho_p, bulk_density=scene.bulk_density)
    return b


# ---------------------------------------------------------------------------------------------
# Culling
# ---------------------------------------------------------------------------------------------


def select_particles(scene: ExcavationScene, bed: _bed.Bed, shovel: _sh.Shovel, skin: float):
    """(mobile [N] bool, kept [N] bool) for the culling margin (module docstring)."""
    x = jnp.asarray(bed.pos)
    per = jnp.asarray([bed.length, bed.width, 0.0], x.dtype)
    d = x - shovel.pivot
    d = jnp.where(per > 0, d - per * jnp.round(d / jnp.where(per > 0, per, 1.0)), d)
    dist = np.asarray(_sh.swept_distance(shovel, shovel.pivot + d, -shovel.entry_angle,
                                         shovel.entry_angle))
    if scene.cull_margin is None:
        every = np.ones(bed.n, bool)
        return every, every
    mobile = dist <= scene.cull_margin
    shell = 4.0 * float(np.max(bed.radius)) + skin
    kept = dist <= scene.cull_margin + shell
    return mobile, kept


def _parking_angle(shovel, bed, radius, kept, dtype, step_deg: float = 0.25):
    """Largest rotation <= -alpha at which the scoop is clear (gap >= 10 % of the smallest
    radius) of every particle: the rough surface stands above its mean, where the tip enters."""
    from jaxregolith.dem.bodies import ShovelBody

    x = jnp.asarray(bed.pos[kept], dtype)  # frozen particles feel no wall: only mobile ones count
    r = radius[np.nonzero(kept)[0]]
    gap = 0.1 * float(np.min(bed.radius))
    theta = -float(shovel.entry_angle)
    for _ in range(400):
        body = ShovelBody(shovel, jnp.asarray(0.0, dtype), jnp.asarray([bed.length, bed.width, 0.0], dtype),
                          theta_park=jnp.asarray(theta, dtype))
        c = body.contacts(x, r, jnp.asarray(-1e6, dtype))  # parked: theta = theta_park
        if float(jnp.max(c.overlap)) < -gap:
            return theta
        theta -= math.radians(step_deg)
    raise RuntimeError("no parking angle clear of the bed was found within 100 deg")


# ---------------------------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------------------------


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
      steps: time steps of the run. wall_s: wall-clock seconds of the stepping.
      final_pos: [N, 3] final positions of the whole bed. radius: [N].
      info: scene, bed and run metadata (JSON-able).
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


class _WallLists:
    """The scoop's and the floor's candidate lists for each stretch of a sweep (skip the
    particle--tool tests that cannot touch; :attr:`ExcavationScene.wall_list_margin_d`).

    For a stretch in which the scoop turns from ``th0`` to ``th1``, the scoop's list holds the
    mobile particles within ``r + margin`` of the volume it sweeps (``shovel.swept_distance``,
    positions at the stretch's start, taken to the minimum image about the pivot); the floor's
    those within ``r + margin`` of z = 0. Every other particle gets its distance to that volume
    (or the floor) minus its radius as ``slack``; the engine reports whether one moved farther
    than its slack (``untested_room`` < 0), and then the stretch is redone from its start with
    the margin doubled. One capacity per wall for the whole run (1.25 x its first list, grown
    when a stretch needs more: one compile per growth).
    """

    def __init__(self, scene, bed, shovel, radius, mobile, dtype):
        self.enabled = scene.wall_list_margin_d is not None
        self.margin = (0.0 if not self.enabled
                       else float(scene.wall_list_margin_d) * 2.0 * scene.bed.radius_mean)
        self.shovel = shovel
        self.radius = np.asarray(radius, np.float64)
        self.mobile = np.asarray(mobile, bool)
        self.n = self.radius.size
        self.dtype = dtype
        self.period = np.array([bed.length, bed.width, 0.0])
        self.redone = 0
        self.capacity = [None, None]  # floor, scoop
        self.sizes = []
        self._dist = jax.jit(_sh.swept_distance)

    def _gaps(self, pos, th0, th1):
        x = np.asarray(pos, np.float64)
        pivot = np.asarray(self.shovel.pivot, np.float64)
        per = self.period
        d = x - pivot
        d = np.where(per > 0, d - per * np.round(d / np.where(per > 0, per, 1.0)), d)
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
            if self.capacity[k] is None or i.size > self.capacity[k]:
                self.capacity[k] = int(math.ceil(1.25 * max(i.size, 8)))
        self.sizes.append(ids[1].size)
        ref = jnp.asarray(pos, self.dtype)
        return tuple(replace(w, candidates=self._padded(i, c), ref_pos=ref,
                             slack=jnp.asarray(g, self.dtype))
                     for w, i, g, c in zip(walls, ids, gaps, self.capacity))

    def simulate(self, state, params, cfg, walls, n_steps, th0, th1):
        """``dem.simulate`` over one stretch with the lists, redone while they were too short."""
        from jaxregolith import dem

        margin = self.margin
        while True:
            w = self.walls(walls, state.particles.pos, th0, th1, margin)
            res = dem.simulate(state, params, cfg, w, n_steps=n_steps, chunk=n_steps)
            if not self.enabled or float(np.min(res.outputs.untested_room)) >= 0.0:
                return res
            self.redone += 1
            margin *= 2.0

    def info(self) -> dict:
        if not self.enabled:
            return {"wall_list_margin_m": None}
        return {"wall_list_margin_m": self.margin, "wall_list_capacity": self.capacity[1],
                "floor_list_capacity": self.capacity[0],
                "wall_list_mean": float(np.mean(self.sizes)) if self.sizes else 0.0,
                "wall_lists_redone": self.redone}


def _atomic_save(path: Path, **arrays):
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def run_sweep(scene: ExcavationScene, bed: _bed.Bed, *, checkpoint_dir=None,
              checkpoint_every_s: float = 30.0, progress: bool = False, on_sample=None,
              snapshot_fn=None, stop_after_samples: int | None = None, dtype=None) -> SweepResult:
    """Run the sweep on a settled bed and measure it.

    Args:
      scene, bed: from :func:`make_scene` and :func:`prepare_bed`.
      checkpoint_dir: if given, the run's state and everything measured so far are written
        there (``sweep-<scene key>.pkl``/``.npz``) at most every ``checkpoint_every_s``
        wall-clock seconds and at the end; a run started again with the same scene and bed
        resumes from the last checkpoint and gives the same result as an uninterrupted run.
      progress: tqdm bar over the sample intervals.
      on_sample: ``f(k, n_samples, state, theta)`` called after each sample interval.
      snapshot_fn: ``f(tag, positions [N,3], theta)`` called at entry, mid-sweep and exit with
        the whole bed's positions (e.g. to write VTK).
      stop_after_samples: stop (after checkpointing) once this many intervals are done: for
        testing resume; the result then holds the partial curve.
    """
    from jaxregolith import dem
    from jaxregolith.dem import integrate
    from jaxregolith.dem.bodies import ShovelBody

    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    params = scene_params(scene, bed.particle_density, dtype=dtype)
    shovel = _sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                              pivot_xy=(0.5 * bed.length, 0.5 * bed.width),
                              angular_speed=scene.angular_speed, push_height=scene.push_height,
                              dtype=dtype)
    radius = jnp.asarray(bed.radius, dtype)
    dt = integrate.suggest_timestep(params, radius, scene.dt_fraction)
    top = float(np.max(bed.pos[:, 2] + bed.radius))
    box = dem.Box((0.0, 0.0, 0.0), (bed.length, bed.width, max(top, float(shovel.pivot[2])) + 0.01),
                  (True, True, False))
    skin = None if scene.skin_r is None else scene.skin_r * float(np.max(bed.radius))
    cfg = dem.make_config(dt, box, radius, params, rolling=scene.rolling, cohesion=scene.cohesion,
                          skin=skin, pair_blocks=scene.pair_blocks)
    mobile, kept = select_particles(scene, bed, shovel, cfg.skin)
    idx = np.nonzero(kept)[0]
    theta_park = _parking_angle(shovel, bed, radius, mobile, dtype)
    n_relax = int(math.ceil(scene.relax_time / dt))
    # the scoop waits at theta_park during the relaxation, then turns; theta = -alpha (entry,
    # the first sample's start) after n_relax + n_approach steps
    n_approach = int(math.ceil((-scene.entry_angle - theta_park)
                               / (APPROACH_SPEEDUP * scene.angular_speed) / dt))
    t_start = (n_relax + n_approach) * dt
    body = ShovelBody(shovel, jnp.asarray(t_start, dtype),
                      jnp.asarray([bed.length, bed.width, 0.0], dtype),
                      theta_park=jnp.asarray(theta_park, dtype),
                      approach_speedup=jnp.asarray(APPROACH_SPEEDUP, dtype))
    walls = (dem.floor(0.0, dtype=dtype), body)
    lists = _WallLists(scene, bed, shovel, radius[idx], mobile[idx], dtype)

    sweep_t = 2.0 * scene.entry_angle / scene.angular_speed
    # whole sample intervals that end at (or within one step before) theta = +alpha
    n_samples = max(int(round(math.degrees(2.0 * scene.entry_angle) / scene.sample_deg)), 1)
    seg = max(int(math.floor(sweep_t / n_samples / dt)), 1)

    ckpt_state = ckpt_rec = None
    if checkpoint_dir is not None:
        cdir = Path(checkpoint_dir)
        cdir.mkdir(parents=True, exist_ok=True)
        tag = f"sweep-{scene.key()}-{hashlib.sha1(bed.pos.tobytes()).hexdigest()[:8]}"
        ckpt_state, ckpt_rec = cdir / f"{tag}.pkl", cdir / f"{tag}.npz"

    full_pos = np.array(bed.pos)

    def whole(state):
        out = full_pos.copy()
        out[idx] = np.asarray(state.particles.pos)
        return out

    torque, force, done, wall_used = [], [], 0, 0.0
    if ckpt_state is not None and ckpt_state.is_file() and ckpt_rec.is_file():
        state = integrate.load_state(ckpt_state)
        with np.load(ckpt_rec) as z:
            torque = list(z["torque"])
            force = list(z["force"])
            done = int(z["done"])
            wall_used = float(z["wall_s"])
    else:
        parts = dem.make_particles(jnp.asarray(bed.pos[idx], dtype), radius[idx],
                                   mobile=jnp.asarray(mobile[idx]))
        state = dem.init_state(parts, params, cfg, lists.walls(walls, parts.pos, theta_park,
                                                                -scene.entry_angle))
        t0 = time.perf_counter()
        if n_relax + n_approach:
            state = lists.simulate(state, params, cfg, walls, n_relax + n_approach,
                                   theta_park, -scene.entry_angle).state
        wall_used += time.perf_counter() - t0
        if snapshot_fn is not None:
            snapshot_fn("entry", whole(state), -scene.entry_angle)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_samples, initial=done, unit="deg" if scene.sample_deg == 1 else "sample",
                   desc=f"dig {math.degrees(scene.entry_angle):.0f} deg")
    last_ckpt = time.perf_counter()

    def checkpoint():
        if ckpt_state is None:
            return
        integrate.save_state(ckpt_state.with_name(ckpt_state.name + ".tmp"), state)
        os.replace(ckpt_state.with_name(ckpt_state.name + ".tmp"), ckpt_state)
        _atomic_save(ckpt_rec, torque=np.asarray(torque).reshape(-1),
                     force=np.asarray(force).reshape(-1, 3), done=done, wall_s=wall_used)

    try:
        while done < n_samples:
            t0 = time.perf_counter()
            th0 = -scene.entry_angle + scene.angular_speed * done * seg * dt
            res = lists.simulate(state, params, cfg, walls, seg, th0,
                                 th0 + scene.angular_speed * seg * dt)
            state = res.state
            wt = res.outputs.wall_torque[:, 1, :]
            wf = res.outputs.wall_force[:, 1, :]
            torque.append(float(np.mean(wt[:, 1])))
            force.append(np.mean(wf, axis=0))
            done += 1
            wall_used += time.perf_counter() - t0
            if bar is not None:
                bar.update(1)
            theta = -scene.entry_angle + scene.angular_speed * done * seg * dt
            if on_sample is not None:
                on_sample(done, n_samples, state, theta)
            if snapshot_fn is not None and done == n_samples // 2:
                snapshot_fn("middle", whole(state), theta)
            if time.perf_counter() - last_ckpt > checkpoint_every_s:
                checkpoint()
                last_ckpt = time.perf_counter()
            if stop_after_samples is not None and done >= stop_after_samples and done < n_samples:
                checkpoint()
                break
        else:
            checkpoint()
    finally:
        if bar is not None:
            bar.close()

    k = np.arange(len(torque))
    t_mid = (k + 0.5) * seg * dt
    theta_mid = -scene.entry_angle + scene.angular_speed * t_mid
    final = whole(state)
    theta_end = -scene.entry_angle + scene.angular_speed * len(torque) * seg * dt
    rho_p = bed.particle_density
    mass = rho_p * 4.0 / 3.0 * np.pi * bed.radius**3
    per = np.array([bed.length, bed.width, 0.0])
    rel = final - np.asarray(shovel.pivot)
    rel = np.where(per > 0, rel - per * np.round(rel / np.where(per > 0, per, 1.0)), rel)
    m_in, _ = _measure.sampled_mass(shovel, jnp.asarray(theta_end, dtype),
                                    jnp.asarray(rel) + shovel.pivot, jnp.asarray(mass))
    cell = 2.0 * float(np.max(bed.radius))
    prof_kw = dict(box_lo=(0.0, 0.0), box_hi=(bed.length, bed.width), cell=cell, floor_z=0.0,
                   x_centre=0.5 * bed.length, x_halfwidth=cell, y_centre=0.5 * bed.width,
                   y_halfwidth=0.5 * 0.04)
    before = _measure.trench_profile(jnp.asarray(bed.pos), jnp.asarray(bed.radius), **prof_kw)
    after = _measure.trench_profile(jnp.asarray(final), jnp.asarray(bed.radius), **prof_kw)
    profile = {"y": before["y"], "across_before": before["across"],
               "across_after": after["across"], "x": before["x"],
               "along_before": before["along"], "along_after": after["along"]}
    if snapshot_fn is not None and len(torque) == n_samples:
        snapshot_fn("exit", final, theta_end)
    tq = np.asarray(torque, np.float64)
    work = float(_measure.work_from_torque(jnp.asarray(theta_mid), jnp.asarray(tq))) if tq.size > 1 else 0.0
    depth = np.maximum(0.205 * (np.cos(theta_mid) - math.cos(scene.entry_angle)), 0.0)
    escaped = int(np.sum(final[idx][:, 2] < -1e-3))
    info = {"dt_s": dt, "samples": len(torque), "samples_planned": n_samples,
            "steps_per_sample": seg, "relax_steps": n_relax, "approach_steps": n_approach,
            "theta_park_deg": math.degrees(theta_park), "complete": len(torque) == n_samples,
            "particle_density_kg_m3": rho_p, "solid_fraction": bed.solid_fraction,
            "bulk_density_kg_m3": bed.bulk_density, "surface_z_m": bed.surface_z,
            "pivot_m": [float(v) for v in np.asarray(shovel.pivot)],
            "below_floor": escaped, "pair_capacity": int(state.pairs.capacity),
            "neighbour_builds": int(state.pairs.n_builds), **lists.info()}
    return SweepResult(
        rotation_deg=np.degrees(theta_mid), depth_m=depth, torque_Nm=tq,
        force_N=np.asarray(force, np.float64).reshape(-1, 3), work_J=work,
        sampled_mass_kg=float(m_in), profile=profile, particles=bed.n, mobile=int(mobile.sum()),
        kept=int(kept.sum()), steps=n_relax + n_approach + len(torque) * seg, wall_s=wall_used,
        final_pos=final, radius=np.asarray(bed.radius), info=info)
