"""The virtual test bed: the paper's swing-arm shovel digging a JKR regolith bed in the DEM.

Jin et al., Aerospace 2025, Section 3.2 and Tables 5-6, rebuilt on :mod:`jaxregolith.dem`:

1. a bed of polydisperse spheres poured and settled in a box periodic in x (digging direction)
   and y (across) (:mod:`jaxregolith.scenes.bed`);
2. the shovel (:mod:`jaxregolith.scenes.shovel`, as an engine body
   :class:`jaxregolith.scenes.shovel_body.ShovelBody`) turning about its pivot at ``omega``
   (10 deg/s) from entry (``theta = -alpha``) to exit (``theta = +alpha``);
3. measurements: torque about the pivot and the force on the shovel, averaged over each
   rotation interval, work, sampled mass (particles inside the scoop at exit), trench profile.

This module defines the scene (:class:`ExcavationScene`, :func:`make_scene`, its engine
parameters and the numbers behind the scale choice). The bed and its cache are in
:mod:`.bed_cache`, the culling and the tool's candidate lists in :mod:`.culling`, the sweep
itself in :mod:`.dig`, and one case with all its output files in :mod:`.workflow`.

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
against the full simulation; :data:`DEFAULT_CULL_MARGIN_D` is chosen from it (docs/culling.md).

**Scales** (:func:`make_scene`; the particle sizes, materials, time step and skin of each
scale are :mod:`jaxregolith.scenes.scales`'s):

* ``"paper"``: the paper's bed, 300 (x) x 100 (y) x 75 mm of 3 mm spheres, ~84,000 particles:
  a GPU run.
* ``"cpu"``: the CPU default, one sweep in minutes on a 2-core CPU, coarse-grained twice (the
  tool's 40 mm width is 6.7 particles), in a bed no larger than the shovel needs: length
  ``2 L sin(alpha) + 2 m``, width ``w + 2 m``, depth ``d_max + m`` with ``m = max(d_max, 4 d)``
  (the failure zone reaches about one cut depth beyond the tool; at least four particles of
  undisturbed soil on every side), capped at the paper's bed. The shovel speed stays 10 deg/s:
  the inertial number at the cut, ``I = (v/d_max) d / sqrt(P/rho_p)`` with
  ``P = rho_b g d_max/2``, is 0.05 (Earth) and 0.12 (Moon) for the 50 deg case at this size --
  already in the dense-flow range because of the coarse graining (``scene_report`` prints it).
* ``"fine"``: the cpu scale's bed and rules with 4.5 mm spheres (coarse-grained 1.5x): its
  accuracy reference, about three times its cost.
* ``"tiny"``: about a thousand particles, a shallow cut and a fast shovel (60 deg/s): for the
  tests only, not for physics.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, replace

import jax
import jax.numpy as jnp

from jaxregolith._validate import check_range
from jaxregolith.dem.config import rayleigh_time
from jaxregolith.errors import InputError
from jaxregolith.excavation import kinematics
from jaxregolith.io.materials import Materials
from jaxregolith.params import read_table, resolve_gravity
from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes.scales import SCALES, get_scale, scale_materials
from jaxregolith.scenes.shovel import paper_dimensions

__all__ = [
    "ExcavationScene",
    "SCALES",
    "DEFAULT_CULL_MARGIN_D",
    "TOOLS",
    "POUR_DT_FRACTION",
    "make_scene",
    "scene_params",
    "scene_report",
]


#: Default culling margin in mean particle diameters, chosen from
#: ``benchmarks/excavation_culling.py --scale cpu`` (entry 25 deg, 1524 kg/m^3, Earth; README):
#: the smallest margin whose peak-torque and work errors (5 d: 3.6 %, 4.2 %) are within the
#: spread of two full runs that differ only in float summation order (4.5 %, 5.1 %); 4 d
#: raised the peak torque by 30 % (the soil jams against the frozen region).
DEFAULT_CULL_MARGIN_D = 5.0

#: How the scoop is represented: its exact plates, or the same scoop as a triangle mesh.
TOOLS = ("analytic", "mesh")

#: Time step of the pour, as a fraction of the Rayleigh time (the sweep's is the scene's).
POUR_DT_FRACTION = 0.25


@dataclass(frozen=True)
class ExcavationScene:
    """Static description of one excavation run (hashable; SI units, radians).

    Attributes:
      entry_angle: alpha [rad]. bulk_density: target bulk density [kg/m^3].
      gravity: gravitational acceleration [m/s^2] (pointing -z).
      scale: ``"cpu"``, ``"fine"``, ``"paper"`` or ``"tiny"``.
      bed: :class:`jaxregolith.scenes.bed.BedSpec` of the bed.
      materials: every material parameter (:class:`jaxregolith.io.materials.Materials`; the
        particles' density is the pour's, see :mod:`.bed_cache`); default: Table 5 at the
        scene's scale (:func:`jaxregolith.scenes.scales.scale_materials`).
      angular_speed: omega [rad/s]. dt_fraction: dt over the smallest particle's Rayleigh time.
      cull_margin: culling margin [m] (None: every particle mobile, none dropped).
      sample_deg: rotation interval [deg] over which torque and force are averaged.
      relax_time: time [s] the bed relaxes under the scene's gravity and density before entry.
      rolling, cohesion: contact laws (engine ``Features``). Rolling friction is the EPSD
        spring-dashpot (its viscous ratio is in the materials, not given by the paper): with
        the constant-torque model (EDEM's standard, ``"cdt"``) a poured bed kept creeping
        (mean speed 3 mm/s after 0.6 s, the packing still rising), with EPSD it came to rest
        (0.6 mm/s after 0.4 s) -- the behaviour docs/dem-contact-laws.md warns of.
      settle_gravity: gravity [m/s^2] the bed is poured under (one bed for Earth and Moon).
      push_height: radial height of the scoop's pushing and side plates [m].
      skin_r: neighbour-list skin in largest radii (None: the engine's default, 0.2).
      pair_blocks: the sweep's pair-list blocks (None: the engine's default,
        :func:`jaxregolith.dem.make_config`).
      tool: ``"analytic"`` (the scoop's exact plates, :mod:`.shovel_body`) or ``"mesh"`` (the
        same scoop written as triangles and dug as a mesh tool, :mod:`.shovel_mesh`: the check
        of the engine's mesh walls against the analytic tool).
      approach_speedup: the parked scoop turns to the entry angle this many times faster
        than it digs (the torque is recorded from theta = -alpha on). Default 1: the ground
        test's shovel turns at one speed, and the approach is not in the air -- the scoop
        parks just clear of the highest surface particle (:func:`.culling.parking_angle`), so
        the whole approach (3.5 deg at the CPU scale's 25 deg entry, 7 deg at the tiny 10 deg)
        pushes through the peaks standing above the mean surface. At 5x (the default until
        2026-12-18) it flung them (tiny scale: 63 mobile particles faster than 0.2 m/s at entry,
        up to 1.3 m/s; at 1x: 11, 0.24 m/s) and cleared the tip's path: the tiny curve's first
        5 deg fell by 75 % +- 13 %, the CPU scale's peak torque and work by 14 and 11 % +- 5 %
        (docs/performance.md, "The approach's speed"). 1x costs 5 % more steps at the CPU scale.
      wall_list_margin_d: None (the default): the scoop and the floor are tested only against
        the engine's lists of them, the mobile particles within skin + contact range, remade
        at every neighbour build (a build comes before the scoop's tip travels skin/2:
        ``ShovelBody.travel``). A number: the scene's own lists instead, per stretch of the
        run (the approach, every sample interval), of the mobile particles within this many
        mean diameters (+ their radius) of the volume the scoop sweeps in it, or of the floor
        (the engine's ``Wall.candidates``); a stretch in which an unlisted particle moved
        fast enough to cover the margin is redone with the margin doubled. The scene's lists
        hold the soil inside the scoop, which no plate can touch: at 2 diameters the CPU
        dig's scoop list grew to ~1,200 particles where the engine's holds ~200
        (docs/roofline.md, "The scoop's list").
    """

    entry_angle: float
    bulk_density: float
    gravity: float
    scale: str
    bed: _bed.BedSpec
    materials: Materials
    angular_speed: float = math.radians(10.0)
    dt_fraction: float = 0.2
    cull_margin: float | None = None
    sample_deg: float = 1.0
    relax_time: float = 0.05
    rolling: str = "epsd"
    cohesion: str = "jkr"
    settle_gravity: float = 9.8
    push_height: float = 0.05
    skin_r: float | None = None
    wall_list_margin_d: float | None = None
    pair_blocks: int | None = None
    approach_speedup: float = 1.0
    tool: str = "analytic"

    def key(self) -> str:
        """Short hash of the scene (names checkpoints). ``tool`` at its default is left out, so
        that the scenes made before the field existed keep their checkpoints' names."""
        txt = repr(self)
        if self.tool == "analytic":
            txt = txt.replace(", tool='analytic')", ")")
        return hashlib.sha1(txt.encode()).hexdigest()[:12]

    def bed_key(self) -> str:
        """Short hash of what the bed depends on (names cached beds)."""
        b = replace(self.bed, bulk_density=0.0) if self.bed.method == "paper" else self.bed
        txt = repr((b, self.materials, self.settle_gravity, self.rolling, self.cohesion,
                    POUR_DT_FRACTION))
        return hashlib.sha1(txt.encode()).hexdigest()[:12]

    @property
    def surface_energy(self) -> float:
        """The particle--particle JKR surface energy [J/m^2]."""
        return self.materials.particle_particle.surface_energy_J_m2

    def to_dict(self) -> dict:
        d = asdict(self)
        d["materials"] = self.materials.to_dict()
        d["entry_angle_deg"] = math.degrees(self.entry_angle)
        d["angular_speed_deg_s"] = math.degrees(self.angular_speed)
        return d


#: The paper's bed, 300 (x) x 100 (y) x 75 mm (Section 3.2): the largest a scene makes [m].
PAPER_BED = (0.3, 0.1, 0.075)


def _d_max(entry_angle) -> float:
    """Deepest cut of the sweep [m] (the shared kinematics, for the paper's shovel), in float64
    whatever JAX's default float: the bed's size and cache key must not depend on it."""
    with jax.enable_x64(True):
        return float(kinematics.max_depth(float(entry_angle), paper_dimensions().radius))


def scoop_reach_x(entry_angle: float, r_max: float) -> float:
    """How far from the pivot along x [m] the scoop can touch a particle of the bed (radius up
    to ``r_max``) in a sweep entering at ``entry_angle`` [rad].

    Not the tip's reach R sin(alpha): the cutting plate lies on the tip's own circle and trails
    it, so behind the tip it runs just above the surface -- within reach of every particle that
    stands up to a diameter above the mean surface -- out to where the circle has risen 2 r_max
    above it, cos(phi) = cos(alpha) - 2 r_max / R. At the tiny scale's 10 deg entry that is 60 mm,
    against the tip's 36 mm; a bed shorter than twice it let the plate see a particle's other
    periodic image when the particle crossed the box's end (a 16 m/s kick, measured)."""
    tool = paper_dimensions()
    c = max(math.cos(entry_angle) - 2.0 * r_max / tool.radius, 0.0)
    return tool.radius * math.sin(math.acos(min(c, 1.0))) + r_max


def _radius_max(radius_mean: float) -> float:
    """The largest particle radius [m] of a bed of ``radius_mean`` (the bed's own rule)."""
    return _bed.BedSpec(length=1.0, width=1.0, height=1.0, radius_mean=radius_mean,
                        bulk_density=1000.0).radius_max


def _bed_size(entry_angle, d_mean):
    """The CPU scale's bed: no larger than the shovel needs (module docstring): the sweep and
    margins, and at least twice the scoop's reach (:func:`scoop_reach_x`); capped at the
    paper's bed."""
    tool = paper_dimensions()
    d_max = _d_max(entry_angle)
    m = max(d_max, 4.0 * d_mean)
    reach = scoop_reach_x(entry_angle, _radius_max(0.5 * d_mean))
    length = min(max(2.0 * tool.radius * math.sin(entry_angle) + 2.0 * m, 2.0 * reach + d_mean),
                 PAPER_BED[0])
    return length, min(tool.width + 2.0 * m, PAPER_BED[1]), min(d_max + m, PAPER_BED[2])


def make_scene(entry_angle_deg: float, bulk_density: float, gravity, scale: str = "cpu", *,
               method: str = "paper", particle_density: float | None = None,
               cull_margin_d: float | None = DEFAULT_CULL_MARGIN_D, bed_entry_angle_deg=None,
               seed: int = 0, materials: Materials | None = None,
               **overrides) -> ExcavationScene:
    """The scene at one of :data:`SCALES` (module docstring), with the culling margin in mean
    particle diameters (None: no culling). ``bed_entry_angle_deg`` sizes the bed for another
    (larger) entry angle, so that one bed serves a whole study. ``materials``: default Table 5
    at the scale (:func:`~jaxregolith.scenes.scales.scale_materials`; a materials file's values
    are used as they are, at any scale). ``overrides``: any :class:`ExcavationScene` field."""
    sc = get_scale(scale)
    check_range("entry_angle", entry_angle_deg, 1.0, 45.0, unit="deg",
                hint="the paper's digging angles 30/50/70 deg are entry angles 15/25/35 deg")
    if bed_entry_angle_deg is not None:
        check_range("bed_entry_angle", bed_entry_angle_deg, entry_angle_deg, 45.0, unit="deg",
                    hint="the bed is sized for an entry angle at least the scene's")
    check_range("bulk_density", bulk_density, 500.0, 3000.0, unit="kg/m^3")
    g = resolve_gravity(gravity)
    check_range("gravity", g, 0.0, 100.0, unit="m/s^2", lo_open=True,
                hint="a bed needs gravity to rest on its floor")
    alpha = math.radians(entry_angle_deg)
    alpha_bed = math.radians(bed_entry_angle_deg) if bed_entry_angle_deg else alpha
    r_mean = sc.radius_mean
    kw = {"dt_fraction": sc.dt_fraction, "skin_r": sc.skin_r}
    if scale == "paper":
        length, width, height = PAPER_BED
    elif scale in ("cpu", "fine"):
        length, width, height = _bed_size(alpha_bed, 2 * SCALES["cpu"].radius_mean)
    else:  # tiny: a test bed (thin layers, fast shovel)
        d = 2 * r_mean
        tool = paper_dimensions()
        length = max(2 * tool.radius * math.sin(alpha_bed) + 4 * d,
                     2 * scoop_reach_x(alpha_bed, _radius_max(r_mean)) + d)
        width, height = tool.width + 4 * d, _d_max(alpha_bed) + 3 * d
        kw.update({"angular_speed": math.radians(60.0), "relax_time": 0.005, "sample_deg": 1.0})
    if method == "compaction" and particle_density is None:
        particle_density = _table6_particle_density(bulk_density)
    spec = _bed.BedSpec(length=length, width=width, height=height, radius_mean=r_mean,
                        bulk_density=float(bulk_density), method=method,
                        particle_density=particle_density, seed=seed).validate()
    margin = None if cull_margin_d is None else float(cull_margin_d) * 2.0 * r_mean
    kw.update(overrides)
    scene = ExcavationScene(entry_angle=alpha, bulk_density=float(bulk_density), gravity=g,
                            scale=scale, bed=spec,
                            materials=materials or scale_materials(scale),
                            cull_margin=margin, **kw)
    check_range("approach_speedup", scene.approach_speedup, 1.0, 20.0,
                hint="how many times faster than the dig the parked scoop turns to the entry")
    if scene.tool not in TOOLS:
        raise InputError(f"tool = {scene.tool!r} is not one of {', '.join(TOOLS)}",
                         parameter="tool", value=scene.tool, valid_range=", ".join(TOOLS))
    _check_fits(scene)
    return scene


def _table6_particle_density(bulk_density: float) -> float:
    rows = read_table("table6_dem_test_scheme")
    best = min(rows, key=lambda r: abs(float(r["bulk_density_kg_m3"]) - bulk_density))
    return float(best["particle_density_kg_m3"])


def _check_fits(scene: ExcavationScene) -> None:
    """The scoop must stay clear of the periodic images (minimum image about the pivot)."""
    tool = paper_dimensions()
    reach_x = scoop_reach_x(scene.entry_angle, scene.bed.radius_max)
    if reach_x > 0.5 * scene.bed.length:
        raise InputError(
            f"bed length = {scene.bed.length:g} m is too short for entry angle "
            f"{math.degrees(scene.entry_angle):g} deg: the scoop reaches particles "
            f"+-{reach_x:.4g} m about the pivot (its cutting plate trails the tip just above "
            "the surface), which must fit in half the periodic length",
            parameter="bed_length", value=scene.bed.length,
            valid_range=f">= {2 * reach_x:.4g} m")
    if 0.5 * tool.width + 2 * scene.bed.radius_max > 0.5 * scene.bed.width:
        raise InputError(f"bed width = {scene.bed.width:g} m must exceed the tool width "
                         f"{tool.width:g} m plus two particle diameters on each side")


def scene_params(scene: ExcavationScene, particle_density: float, gravity: float | None = None,
                 dtype=None):
    """Engine parameters: the scene's materials at ``particle_density`` [kg/m^3] and its gravity
    (or ``gravity`` [m/s^2], pointing -z)."""
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    g = scene.gravity if gravity is None else gravity
    return scene.materials.to_params(density=particle_density, gravity=(0.0, 0.0, -float(g)),
                                     dtype=dtype).validate()


def scene_report(scene: ExcavationScene, particle_density: float | None = None) -> dict:
    """The numbers behind the scale choice: particle size vs tool width, inertial number, bed
    size vs swept volume, time step and steps."""
    rho_p = particle_density or scene.bulk_density / scene.bed.solid_fraction_guess
    tool = paper_dimensions()
    a = scene.entry_angle
    d = 2 * scene.bed.radius_mean
    d_max = _d_max(a)
    v = float(kinematics.tip_speed(scene.angular_speed, tool.radius))
    p_mid = scene.bulk_density * scene.gravity * d_max / 2
    inertial = (v / d_max) * d / math.sqrt(p_mid / rho_p)
    solid = scene.materials.particle
    t_r = float(rayleigh_time(scene.bed.radius_min, rho_p, solid.shear_modulus_Pa,
                              solid.poisson_ratio))
    dt = scene.dt_fraction * t_r
    sweep = 2 * a / scene.angular_speed
    vol_bed = scene.bed.length * scene.bed.width * scene.bed.height
    swept = float(kinematics.swept_volume(a, tool.radius, tool.width))
    return {"tool_width_over_diameter": tool.width / d, "cut_depth_over_diameter": d_max / d,
            "inertial_number": inertial, "tip_speed_m_s": v, "max_depth_m": d_max,
            "rayleigh_time_s": t_r, "dt_s": dt, "sweep_time_s": sweep,
            "sweep_steps": int(math.ceil((sweep + scene.relax_time) / dt)),
            "bed_volume_m3": vol_bed, "swept_volume_m3": swept,
            "bed_over_swept_volume": vol_bed / swept,
            "particles_estimate": _bed.particle_count(scene.bed)}
