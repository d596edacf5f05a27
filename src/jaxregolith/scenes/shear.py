"""The virtual direct shear test (ASTM D3080 split box) of Table 3, built on :mod:`jaxregolith.dem`
(one piece: the specimen, its consolidation and its shear are one state machine; its files and
fit live in :mod:`.shear_files` and :mod:`.mohr_coulomb`).

The test, as a geotechnical laboratory runs it:

1. **Specimen.** A square box ``width_d`` largest diameters wide (default 10, ASTM D3080's
   minimum), filled to ``height_d`` largest diameters (default 6) by pouring a loose lattice under
   gravity and letting it settle -- the excavation bed's method: with ``method="paper"`` the
   packing the pour gives is kept and the particle density set to bulk density / solid
   fraction, so the specimen has the state's bulk density exactly.
2. **Consolidation.** A flat platen is lowered onto the specimen and servo-controlled to the
   normal stress; gravity is switched off, so that the normal stress is the platen's everywhere
   in the specimen (the stresses of interest, 0.1--2 kPa, are of the order of the specimen's own
   weight, ``rho g H`` = 0.5 kPa at 6 cm; the material's c and phi do not depend on how the
   stress is applied).
3. **Shear.** The upper half of the box and the platen move along x at a constant speed, the
   lower half and the floor stay; the platen's servo holds the normal stress and the platen's
   rise is the dilation. The shear stress is the horizontal force the upper half and the platen
   exert, over the nominal area (width^2; ASTM's area correction is not applied).
4. **Envelope.** Peak (the largest shear stress, averaged over a window of 2 % of the travel)
   and residual (the mean over the last 20 % of the travel) against the normal stress, with
   :func:`~jaxregolith.scenes.mohr_coulomb.fit_envelope`.

**Shear speed.** Quasi-static means an inertial number ``I = gamma_dot d / sqrt(sigma / rho_p)``
at most 1e-3; the strain rate is taken over a shear band 10 mean diameters thick
(``gamma_dot = v / (10 d)``), so ``v = I 10 sqrt(sigma / rho_p)`` for each normal stress (the
report gives ``I`` for each run).

**Normal stresses.** By default the excavation's range: the shovel cuts at most 37 mm deep,
where the overburden is ``rho_b g z`` = 0.1--0.6 kPa on Earth, and the soil ahead of the tool
is loaded to a few times that (:data:`EXCAVATION_STRESSES_PA`). The laboratory's range
(:data:`LAB_STRESSES_PA`, 25--200 kPa) gives the c and phi a shear box at the usual loads
measures; with JKR cohesion the two differ, because the Bond number (pull-off force over the
normal force per particle, ``Bo = F_po / (sigma d^2)`` with EDEM's ``F_po = 1.5 pi Gamma R*``,
``R* = R/2``) is of order one at excavation stresses and small at lab stresses.

**The servo.** Every ``servo_steps`` steps the platen's velocity is set to
``G (sigma_measured - sigma_target)``, with ``G`` from an estimate of the specimen's stiffness
(:class:`~jaxregolith.scenes.servo.PlatenServo`) and capped; the mean normal stress over each interval is recorded.

Each (replicate, normal stress) run starts from its replicate's pour (poured once, cached) and
is saved when it ends: a test run again skips finished runs.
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
from tqdm.auto import tqdm

from jaxregolith import dem
from jaxregolith._validate import check_range
from jaxregolith.dem.plates import box_sides
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials
from jaxregolith.scenes import bed as _bed
from jaxregolith.scenes.run_files import load_run, save_run
from jaxregolith.scenes.mohr_coulomb import (Envelope, fit_envelope, peak_window,
                                             residual_window)
from jaxregolith.scenes.scales import get_scale, scale_materials
from jaxregolith.scenes.servo import PlatenServo, stiffness_estimate
from jaxregolith.scenes.tasks import run_or_raise, runs_here

__all__ = ["ShearSpec", "ShearRun", "ShearResult", "EXCAVATION_STRESSES_PA", "LAB_STRESSES_PA",
           "run_shear", "prepare_specimen", "shear_once", "bond_number"]

#: Default normal stresses [Pa]: the excavation's range (module docstring).
EXCAVATION_STRESSES_PA = (100.0, 300.0, 700.0, 1500.0)
#: The laboratory's usual range [Pa].
LAB_STRESSES_PA = (25e3, 50e3, 100e3, 200e3)
#: A shear band's thickness in mean diameters (the strain rate's length).
BAND_D = 10.0
#: Pour gravity [m/s^2] (Earth: the laboratory's).
PREP_GRAVITY = 9.8


@dataclass(frozen=True)
class ShearSpec:
    """One direct shear test (hashable; SI units).

    Attributes:
      scale: ``"cpu"``, ``"paper"`` or ``"tiny"`` (:mod:`jaxregolith.scenes.scales`).
      bulk_density: the state's bulk density [kg/m^3] (Table 2: 1290 / 1350 / 1430).
      normal_stresses: the normal stresses [Pa], at least two (four for a test of record).
      width_d, height_d: box width and specimen height in largest particle diameters.
      inertial_number: the shear's inertial number (sets the speed per normal stress).
      travel_fraction: shear displacement over the box width.
      materials: :class:`~jaxregolith.io.materials.Materials` (default: Table 5 at the scale).
      method: ``"paper"`` (constant packing, particle density set) -- the only one here.
      rolling, cohesion: contact laws.
      seed: the pour's random seed (replicates add their index to it).
      servo_steps: steps between two servo updates (and records).
      pour_surface_energy: the surface energy [J/m^2] the specimen is poured with (None: the
        test's). Tests at several surface energies with one value here shear the same packing:
        with the paper's density method a stickier pour is looser, so changing the surface
        energy of the pour and of the test together changes packing and cohesion at once.
    """

    scale: str = "cpu"
    bulk_density: float = 1350.0
    normal_stresses: tuple = EXCAVATION_STRESSES_PA
    width_d: float = 10.0
    height_d: float = 6.0
    inertial_number: float = 1e-3
    travel_fraction: float = 0.15
    materials: Materials | None = None
    method: str = "paper"
    rolling: str = "epsd"
    cohesion: str = "jkr"
    seed: int = 0
    servo_steps: int = 50
    pour_surface_energy: float | None = None

    def validate(self) -> "ShearSpec":
        get_scale(self.scale)
        check_range("bulk_density", self.bulk_density, 500.0, 3000.0, unit="kg/m^3")
        sig = tuple(float(s) for s in self.normal_stresses)
        if len(set(sig)) < 2:
            raise InputError(f"normal stresses = {list(sig)} Pa: give at least two different "
                             "normal stresses (four for a test of record)")
        for s in sig:
            check_range("normal_stress", s, 1.0, 1e6, unit="Pa")
        check_range("box_width_d", self.width_d, 10.0, 100.0,
                    hint="largest particle diameters; ASTM D3080: at least 10")
        check_range("height_d", self.height_d, 4.0, self.width_d,
                    hint="largest particle diameters, up to the box width")
        check_range("inertial_number", self.inertial_number, 0.0, 1e-2, lo_open=True,
                    hint="quasi-static: at most 1e-3")
        check_range("travel_fraction", self.travel_fraction, 0.0, 0.3, lo_open=True,
                    hint="shear displacement over the box width")
        if self.method != "paper":
            raise InputError(f"method = {self.method!r}: the shear specimen is made the paper's "
                             "way (constant packing, particle density set), choose 'paper'")
        if not (isinstance(self.servo_steps, int) and self.servo_steps >= 1):
            raise InputError(f"servo_steps = {self.servo_steps!r} must be an integer >= 1")
        if self.pour_surface_energy is not None:
            self.pour_mats  # the materials' own range check, naming the value
        return self

    @property
    def mats(self) -> Materials:
        return self.materials or scale_materials(self.scale)

    @property
    def pour_mats(self) -> Materials:
        """The materials the specimen is poured with (:attr:`pour_surface_energy`)."""
        if self.pour_surface_energy is None:
            return self.mats
        return self.mats.with_contact(surface_energy_J_m2=self.pour_surface_energy)

    def pour_key(self, replicate: int) -> str:
        """What a replicate's pour depends on (names its cache file: a test whose pour
        materials equal another test's materials shares that test's pour)."""
        txt = repr((self.scale, self.width_d, self.height_d, self.pour_mats, self.rolling,
                    self.cohesion, self.seed + replicate))
        return hashlib.sha1(txt.encode()).hexdigest()[:12]


def _geometry(spec: ShearSpec):
    s = get_scale(spec.scale)
    bspec = _bed.BedSpec(length=1.0, width=1.0, height=1.0, radius_mean=s.radius_mean)
    d_max = 2.0 * bspec.radius_max
    width = spec.width_d * d_max
    height = spec.height_d * d_max
    return s, d_max, width, height


def bond_number(spec: ShearSpec, sigma):
    """Bo = F_po / (sigma d^2): EDEM's pull-off force 1.5 pi Gamma R* (R* = R/2 of two mean
    spheres) over the normal force per particle at ``sigma`` [Pa]."""
    r = get_scale(spec.scale).radius_mean
    gamma = spec.mats.particle_particle.surface_energy_J_m2 if spec.cohesion == "jkr" else 0.0
    return 1.5 * math.pi * gamma * (0.5 * r) / (np.asarray(sigma, float) * (2 * r) ** 2)


# ---------------------------------------------------------------------------------------------
# The specimen
# ---------------------------------------------------------------------------------------------


@dataclass
class Specimen:
    """A poured, settled specimen in the box (NumPy arrays, SI units)."""

    pos: np.ndarray
    radius: np.ndarray
    width: float
    surface_z: float
    solid_fraction: float
    particle_density: float
    pour_steps: int

    def save(self, path):
        tmp = Path(path).with_suffix(".tmp.npz")
        np.savez(tmp, pos=self.pos, radius=self.radius,
                 meta=np.array(json.dumps({k: v for k, v in asdict(self).items()
                                           if k not in ("pos", "radius")})))
        os.replace(tmp, path)

    @staticmethod
    def load(path) -> "Specimen":
        with np.load(path) as z:
            return Specimen(pos=z["pos"], radius=z["radius"], **json.loads(str(z["meta"])))


def _walls(width, h_half, z_top, dtype, upper_velocity=(0.0, 0.0, 0.0), t0=0.0,
           upper_offset=0.0):
    """Floor, lower box sides (z in [0, h_half]) and upper box sides (z in [h_half, z_top]),
    each half acting on the spheres whose centre is in it (the ideal joint,
    :class:`~jaxregolith.dem.plates.Plates`); the upper half displaced by ``upper_offset`` [m]
    along x at time ``t0`` and moving at ``upper_velocity``."""
    floor = dem.floor(0.0, dtype=dtype)
    big = 1e3 * z_top
    lower = box_sides((0.0, 0.0), (width, width), 0.0, h_half, z_centres=(-big, h_half),
                      dtype=dtype)
    v = np.asarray(upper_velocity, float)
    x0 = upper_offset - v[0] * t0
    upper = box_sides((x0, 0.0), (x0 + width, width), h_half, z_top, velocity=v,
                      z_centres=(h_half, big), dtype=dtype)
    return floor, lower, upper


def prepare_specimen(spec: ShearSpec, replicate: int = 0, cache_dir=None, progress=False,
                     dtype=None) -> Specimen:
    """Pour the replicate's specimen into the box and let it settle (cached in ``cache_dir``)."""
    path = None if cache_dir is None else Path(cache_dir) / f"pour-{spec.pour_key(replicate)}.npz"
    if path is not None and path.is_file():
        return _with_density(spec, Specimen.load(path))
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    s, d_max, width, height = _geometry(spec)
    bspec = _bed.BedSpec(length=width, width=width, height=height, radius_mean=s.radius_mean,
                         seed=spec.seed + replicate).validate()
    key_r, key_x = jax.random.split(jax.random.PRNGKey(bspec.seed))
    n = _bed.particle_count(bspec)
    r = _bed.sample_radii(key_r, n, bspec, dtype)
    x, top = _bed.lattice_positions(key_x, n, bspec, dtype=dtype)
    mats = spec.pour_mats
    params = mats.to_params(gravity=(0.0, 0.0, -PREP_GRAVITY), dtype=dtype)
    dt = dem.suggest_timestep(params, r, s.dt_fraction)
    z_top = top + 2 * d_max
    box = dem.Box((0.0, 0.0, 0.0), (width, width, z_top), (False, False, False))
    skin = None if s.skin_r is None else s.skin_r * float(jnp.max(r))
    cfg = dem.make_config(dt, box, r, params, rolling=spec.rolling, cohesion=mats.cohesion_law(spec.cohesion),
                          skin=skin)
    walls = _walls(width, 0.5 * height, z_top, dtype)
    state = dem.init_state(dem.make_particles(x, r), params, cfg, walls)
    seg = max(int(round(0.02 / dt)), 1)
    bar = tqdm(total=int(1.5 / dt), unit="step", desc="pour specimen") if progress else None
    try:
        state, steps, vmax = _bed._settle(state, params, cfg, walls, 0, seg, 5e-3, 1.5, bar)
    finally:
        if bar is not None:
            bar.close()
    if vmax >= 5e-3:
        raise RuntimeError(f"the specimen did not settle within 1.5 s (99 % of the particles "
                           f"slower than {vmax:.3g} m/s, not 5 mm/s)")
    pos = np.asarray(state.particles.pos)
    rad = np.asarray(state.particles.radius)
    phi, _, surface = _bed.measure_packing(pos, rad, width, width, 2 * float(rad.max()))
    sp = Specimen(pos, rad, width, surface, phi, float(params.density), steps)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        sp.save(path)
    return _with_density(spec, sp)


def _with_density(spec: ShearSpec, sp: Specimen) -> Specimen:
    """The paper's method: the particle density that gives the state's bulk density."""
    return replace(sp, particle_density=spec.bulk_density / sp.solid_fraction)


# ---------------------------------------------------------------------------------------------
# One shear run
# ---------------------------------------------------------------------------------------------


@dataclass
class ShearRun:
    """One normal stress of one replicate (NumPy arrays, SI units).

    Attributes:
      normal_stress_Pa: the target. displacement_m, shear_stress_Pa, normal_stress_measured_Pa,
      dilation_m: [K] records (one per servo interval of the shear).
      peak_Pa, residual_Pa: peak and residual shear stress. speed_m_s: shear speed.
      inertial_number: of the shear. solid_fraction: after consolidation (platen height).
      bulk_density_kg_m3: particle density x that solid fraction. steps, wall_s.
      servo_error_rel: largest |sigma - target| / target of the shear's records.
      final_pos: [N, 3] the particles at the end of the shear [m] (for the VTK snapshot).
    """

    normal_stress_Pa: float
    displacement_m: np.ndarray
    shear_stress_Pa: np.ndarray
    normal_stress_measured_Pa: np.ndarray
    dilation_m: np.ndarray
    peak_Pa: float
    residual_Pa: float
    speed_m_s: float
    inertial_number: float
    solid_fraction: float
    bulk_density_kg_m3: float
    steps: int
    wall_s: float
    servo_error_rel: float
    info: dict = field(default_factory=dict)
    final_pos: np.ndarray | None = None


def shear_once(spec: ShearSpec, sp: Specimen, sigma: float, *, progress=False, dtype=None,
               record_state=None, advance=None) -> ShearRun:
    """Consolidate the specimen at ``sigma`` [Pa] and shear it (module docstring).
    ``advance(state, params, cfg, walls, n_steps, shearing) -> (state, wall_force [n, W, 3])``
    replaces the engine's :func:`~jaxregolith.dem.simulate` for each servo interval (the
    derivative's runner of :mod:`.shear_gradient`)."""
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    t_wall = time.perf_counter()
    s, d_max, width, height = _geometry(spec)
    area = width * width
    rho = sp.particle_density
    params = spec.mats.to_params(density=rho, gravity=(0.0, 0.0, 0.0), dtype=dtype)
    r = jnp.asarray(sp.radius, dtype)
    dt = dem.suggest_timestep(params, r, s.dt_fraction)
    h_half = 0.5 * height
    z_top = max(sp.surface_z + 2 * d_max, height + 2 * d_max)
    box = dem.Box((0.0, 0.0, 0.0), (width, width, z_top + d_max), (False, False, False))
    skin = None if s.skin_r is None else s.skin_r * float(jnp.max(r))
    cfg = dem.make_config(dt, box, r, params, rolling=spec.rolling, cohesion=spec.mats.cohesion_law(spec.cohesion),
                          skin=skin)
    n_servo = spec.servo_steps
    d_mean = 2 * get_scale(spec.scale).radius_mean
    speed = spec.inertial_number * BAND_D * math.sqrt(sigma / rho)
    servo = PlatenServo(sigma, stiffness_estimate(spec.mats, sigma, height), n_servo * dt,
                   v_approach=d_mean / 0.2, v_cap=d_mean / 0.1)

    top_particle = float(np.max(sp.pos[:, 2] + sp.radius))

    def platen(z, vz, t, vx=0.0):
        """The platen at height ``z`` at time ``t``, moving at (vx, 0, vz)."""
        return dem.Plane(point=jnp.asarray([0.0, 0.0, z - vz * t], dtype),
                         normal=jnp.asarray([0.0, 0.0, -1.0], dtype),
                         velocity=jnp.asarray([vx, 0.0, vz], dtype),
                         torque_center=jnp.zeros(3, dtype), material="floor")

    floor, lower, upper = _walls(width, h_half, z_top, dtype)
    z_p, v_z = top_particle + 0.02 * d_max, 0.0
    walls = (floor, lower, upper, platen(z_p, v_z, 0.0))
    state = dem.init_state(dem.make_particles(jnp.asarray(sp.pos, dtype), r), params, cfg, walls)
    steps = 0

    def servo_chunk(state, walls, z_p, v_z, t0, shearing=False):
        if advance is None:
            res = dem.simulate(state, params, cfg, walls, n_steps=n_servo, chunk=n_servo)
            state, f = res.state, res.outputs.wall_force  # [n, 4, 3]: force each wall receives
        else:
            state, f = advance(state, params, cfg, walls, n_servo, shearing)
        sig = float(np.mean(f[:, 3, 2])) / area
        t1 = t0 + n_servo * dt
        z_new = z_p + v_z * n_servo * dt
        return state, f, sig, z_new, servo.velocity(z_new, sig), t1

    # consolidation: until the stress is within 2 % of the target for 10 servo intervals, and
    # at most 2 s (reported)
    t = 0.0
    ok_streak = 0
    v_z = -servo.v_approach
    max_consol = int(math.ceil(2.0 / (n_servo * dt)))
    for _ in range(max_consol):
        walls = (floor, lower, upper, platen(z_p, v_z, t))
        state, _, sig, z_p, v_z, t = servo_chunk(state, walls, z_p, v_z, t)
        steps += n_servo
        ok_streak = ok_streak + 1 if abs(sig - sigma) <= 0.02 * sigma else 0
        if ok_streak >= 10:
            break
    consolidation_s, consolidated = t, ok_streak >= 10
    solid = float(np.sum(4.0 / 3.0 * np.pi * sp.radius**3)) / (area * z_p)
    # shear: the upper box and the platen move along +x
    travel = spec.travel_fraction * width
    n_chunks = int(math.ceil(travel / speed / (n_servo * dt)))
    t_shear0, z_shear0 = t, z_p
    floor, lower, upper = _walls(width, h_half, z_top, dtype, upper_velocity=(speed, 0.0, 0.0),
                                 t0=t_shear0)
    disp, tau, sig_rec, dil = [], [], [], []
    bar = tqdm(total=n_chunks, desc=f"shear {sigma:g} Pa", unit="chunk") if progress else None
    try:
        for k in range(n_chunks):
            walls = (floor, lower, upper, platen(z_p, v_z, t, speed))
            state, f, sig, z_p, v_z, t = servo_chunk(state, walls, z_p, v_z, t, True)
            steps += n_servo
            fx = np.mean(f[:, 2, 0] + f[:, 3, 0])  # upper box and platen, force received
            disp.append(speed * (t - t_shear0))
            tau.append(-fx / area)
            sig_rec.append(sig)
            dil.append(z_p - z_shear0)
            if record_state is not None:
                record_state(k, state, walls, t)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    tau = np.asarray(tau)
    disp = np.asarray(disp)
    peak_at, tail = peak_window(tau), residual_window(disp)
    peak, residual = float(np.mean(tau[peak_at])), float(np.mean(tau[tail]))
    sig_rec = np.asarray(sig_rec)
    i_num = (speed / (BAND_D * d_mean)) * d_mean / math.sqrt(sigma / rho)
    return ShearRun(
        normal_stress_Pa=float(sigma), displacement_m=disp, shear_stress_Pa=tau,
        normal_stress_measured_Pa=sig_rec, dilation_m=np.asarray(dil), peak_Pa=peak,
        residual_Pa=residual, speed_m_s=speed, inertial_number=i_num, solid_fraction=solid,
        bulk_density_kg_m3=rho * solid, steps=steps, wall_s=time.perf_counter() - t_wall,
        servo_error_rel=float(np.max(np.abs(sig_rec - sigma)) / sigma),
        info={"dt_s": dt, "consolidation_s": consolidation_s, "consolidated": consolidated,
              "servo_stiffness_Pa_m": servo.k,
              "particles": int(sp.pos.shape[0]), "box_width_m": width,
              "shear_plane_z_m": h_half,
              "specimen_height_m": float(z_shear0), "servo_steps": n_servo,
              "servo_error_rel_mean": float(np.mean(np.abs(sig_rec - sigma)) / sigma)},
        final_pos=np.asarray(state.particles.pos))


# ---------------------------------------------------------------------------------------------
# The test: replicates x normal stresses, and the envelopes
# ---------------------------------------------------------------------------------------------


@dataclass
class ShearResult:
    """A whole test: every run and the Mohr--Coulomb envelopes."""

    spec: ShearSpec
    runs: list  # [replicate][stress] ShearRun
    peak: Envelope
    residual: Envelope
    per_replicate: list  # [(peak Envelope, residual Envelope)] per replicate
    specimens: list


def _run_path(out: Path, spec: ShearSpec, rep: int, sigma: float) -> Path:
    key = hashlib.sha1(repr((spec, rep, sigma)).encode()).hexdigest()[:10]
    return out / "runs" / f"rep{rep}_sigma{sigma:g}Pa_{key}.npz"


def _pour_task(spec: ShearSpec, rep: int, out: Path) -> None:
    """A replicate's pour, cached in ``out/checkpoint`` (a task: module level)."""
    prepare_specimen(spec, rep, cache_dir=out / "checkpoint")


def _shear_task(spec: ShearSpec, rep: int, sigma: float, out: Path) -> None:
    """One (replicate, normal stress) run from its cached pour, saved (a task)."""
    sp = prepare_specimen(spec, rep, cache_dir=out / "checkpoint")
    save_run(_run_path(out, spec, rep, sigma), shear_once(spec, sp, sigma))


def run_shear(spec: ShearSpec, out=None, replicates: int = 1, progress=False, workers=1,
              scheduler=None) -> ShearResult:
    """Run the test: ``replicates`` pours (seeds ``spec.seed + k``), each sheared at every
    normal stress, and fit the envelopes. With ``out``, finished runs are saved in ``out/runs``
    (a rerun skips them), pours cached in ``out/checkpoint``, and the runs not yet done are
    Dask tasks, the pours first (:func:`~.tasks.run_tasks`: ``workers`` local processes,
    None: one per core, or the cluster at ``scheduler``; the default 1 runs them here)."""
    spec.validate()
    if not (isinstance(replicates, int) and replicates >= 1):
        raise InputError(f"replicates = {replicates!r} must be an integer >= 1")
    out = None if out is None else Path(out)
    if out is not None:
        pending = [(rep, float(sigma)) for rep in range(replicates)
                   for sigma in spec.normal_stresses
                   if not _run_path(out, spec, rep, float(sigma)).is_file()]
        if pending and not runs_here(workers, scheduler, len(pending)):
            where = dict(workers=workers, scheduler=scheduler, progress=progress)
            run_or_raise(_pour_task, {f"pour {rep}": (spec, rep, out)
                                      for rep in sorted({r for r, _ in pending})},
                         desc="pours", **where)
            run_or_raise(_shear_task, {f"replicate {rep} at {sigma:g} Pa": (spec, rep, sigma, out)
                                       for rep, sigma in pending}, desc="shear runs", **where)
    runs, specimens = [], []
    for rep in range(replicates):
        sp = prepare_specimen(spec, rep, cache_dir=None if out is None else out / "checkpoint",
                              progress=progress)
        specimens.append(sp)
        runs.append([])
        for sigma in map(float, spec.normal_stresses):
            path = None if out is None else _run_path(out, spec, rep, sigma)
            if path is not None and path.is_file():
                runs[-1].append(load_run(path, ShearRun))
                continue
            runs[-1].append(shear_once(spec, sp, sigma, progress=progress))
            if path is not None:
                save_run(path, runs[-1][-1])
    sig = [r.normal_stress_Pa for row in runs for r in row]
    peak = fit_envelope(sig, [r.peak_Pa for row in runs for r in row])
    resid = fit_envelope(sig, [r.residual_Pa for row in runs for r in row])
    per = [(fit_envelope([r.normal_stress_Pa for r in row], [r.peak_Pa for r in row]),
            fit_envelope([r.normal_stress_Pa for r in row], [r.residual_Pa for r in row]))
           for row in runs]
    return ShearResult(spec, runs, peak, resid, per, specimens)
