"""Validation cases against analytic references (used by the tests and ``jaxregolith dem validate``).

Every case returns a :class:`Case` with the measured value, the analytic reference, the relative
error and the tolerance. All run in float64 on tiny scenes (seconds each on a laptop CPU).

=========================  ==================================================  =============
name                       measured / reference                                tolerance
=========================  ==================================================  =============
restitution_e{e}           -v_rel,out/v_rel,in of a head-on two-sphere impact  1%
                           vs the input e (0.3, 0.5, 0.84)
hertz_contact_time         impact duration at e = 1 vs the exact Hertz time    2%
                           2 (delta_max/v) (2/5) B(2/5, 1/2)
jkr_pull_off               largest tensile force in a quasi-static pull-apart  2%
                           of two JKR spheres vs 3 pi Gamma R* (the minimum
                           of EDEM's F(a); see below)
energy_drift               max |E(t) - E(0)| / E(0) over 10^4 steps, damping   1e-3 (abs.)
                           and friction off (reference 0)
floor_force_over_weight    mean floor force / bed weight, settled bed          0.5%
incline_stick_speed        sphere on a plane tilted below the Coulomb limit:   1e-3 (abs.)
                           final slope speed / (g sin(theta) T)  (ref. 0)
incline_slide_acceleration above the limit: acceleration vs                    1%
                           g (sin(theta) - mu_s cos(theta))
=========================  ==================================================  =============

Pull-off: EDEM documents F_pullout = -1.5 pi Gamma R*, the value of its F(a) at a_c. The same
F(a) reaches its minimum -3 pi Gamma R* at a = (9 pi Gamma R*^2 / (4 E*))^{1/3}, which lies on
the stable branch inside the cohesive range, so a slow pull-apart measures 3 pi Gamma R* as the
largest tensile force; that is the reference here. The contact then breaks at delta_c, where
our stable-branch force is about -1.83 pi Gamma R* (reported in ``details``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.dem.boundaries import Box, floor
from jaxregolith.dem.contact import jkr_critical_overlap
from jaxregolith.dem.config import hertz_contact_time, make_config, rayleigh_time
from jaxregolith.dem.driver import simulate
from jaxregolith.dem.forces import compute_forces
from jaxregolith.dem.integrate import energy, init_state
from jaxregolith.dem.materials import DEMParams, Elastic, Interaction, WallMaterial, effective_moduli
from jaxregolith.dem.state import make_particles, mass_and_inertia

__all__ = [
    "Case",
    "uniform_params",
    "restitution",
    "hertz_contact_time_case",
    "jkr_pull_off",
    "energy_drift",
    "floor_force",
    "incline",
    "run_all",
]

F64 = jnp.float64
RADIUS = 1.5e-3  # Table 5 / Section 3.2: mean diameter 3 mm


@dataclass
class Case:
    """One validation result."""

    name: str
    measured: float
    reference: float
    rel_error: float
    tolerance: float
    passed: bool
    details: dict = field(default_factory=dict)
    unit: str = "1"  # of measured and reference ("1": dimensionless)

    def as_json(self) -> dict:
        d = asdict(self)
        return d


def _case(name, measured, reference, tol, absolute=False, unit="1", **details):
    measured, reference = float(measured), float(reference)
    err = abs(measured - reference) if absolute else abs(measured - reference) / abs(reference)
    return Case(name, measured, reference, err, tol, bool(err <= tol), details, unit)


def uniform_params(restitution=0.5, static_friction=0.0, rolling_friction=0.0, surface_energy=0.0,
                   rolling_damping=0.0, gravity=(0.0, 0.0, 0.0), shear_modulus=1.35e7,
                   poisson_ratio=0.39, density=2900.0, dtype=F64) -> DEMParams:
    """Parameters with the same interaction for particle pairs and the ``"floor"`` wall (whose
    solid equals the particles'); Table 5's particle solid by default."""
    solid = Elastic(shear_modulus, poisson_ratio)
    inter = Interaction(restitution, static_friction, rolling_friction, surface_energy,
                        rolling_damping)
    return DEMParams(solid, density, inter, {"floor": WallMaterial(solid, inter)},
                     tuple(float(g) for g in gravity)).astype(dtype)


def _t_r(params, r=RADIUS):
    return float(rayleigh_time(r, float(params.density), float(params.particle.shear_modulus),
                               float(params.particle.poisson_ratio)))


# --------------------------------------------------------------------------------------------
# Two-sphere impact
# --------------------------------------------------------------------------------------------

_IMPACT_SPEED = 0.5  # relative approach speed [m/s]


def _impact(e: float):
    params = uniform_params(restitution=e)
    r = RADIUS
    gap = 2e-6
    pos = jnp.asarray([[0.01, 0.01, 0.01], [0.01 + 2 * r + gap, 0.01, 0.01]], F64)
    v = 0.5 * _IMPACT_SPEED
    vel = jnp.asarray([[v, 0.0, 0.0], [-v, 0.0, 0.0]], F64)
    parts = make_particles(pos, r, vel=vel)
    box = Box((0, 0, 0), (0.02, 0.02, 0.02), (False, False, False))
    dt = 0.01 * _t_r(params)
    cfg = make_config(dt, box, parts.radius, params, friction=False)
    state = init_state(parts, params, cfg)
    n_steps = 800
    res = simulate(state, params, cfg, (), n_steps, chunk=n_steps)
    vf = np.asarray(res.state.particles.vel)
    e_out = (vf[1, 0] - vf[0, 0]) / _IMPACT_SPEED
    contact_steps = int(np.sum(res.outputs.n_contacts))
    if int(res.outputs.n_contacts[-1]) != 0:
        raise RuntimeError("impact not finished within the simulated steps")
    m, _ = mass_and_inertia(r, float(params.density))
    e_star, _ = effective_moduli(params.particle, params.particle)
    return e_out, contact_steps * dt, dict(r_star=r / 2, m_star=float(m) / 2,
                                          e_star=float(e_star), dt=dt)


def restitution(e: float) -> Case:
    """Head-on impact of two equal spheres (R = 1.5 mm, 0.5 m/s): returned vs input restitution."""
    e_out, t_c, info = _impact(e)
    return _case(f"restitution_e{e:g}", e_out, e, 0.01, contact_time_s=t_c, dt_s=info["dt"])


def hertz_contact_time_case() -> Case:
    """Impact duration at e = 1 (no damping) vs the exact Hertz contact time."""
    _, t_c, info = _impact(1.0)
    ref = float(hertz_contact_time(info["r_star"], info["m_star"], info["e_star"], _IMPACT_SPEED))
    return _case("hertz_contact_time", t_c, ref, 0.02, unit="s", dt_s=info["dt"],
                 resolution=info["dt"] / ref)


# --------------------------------------------------------------------------------------------
# JKR pull-off
# --------------------------------------------------------------------------------------------


def jkr_pull_off(n_points: int = 4001) -> Case:
    """Quasi-static pull-apart of two JKR spheres through the engine's force routine.

    The pair is moved apart in ``n_points`` steps from +2 um overlap to beyond delta_c, the full
    force pipeline (pair list, pair law, summation) is evaluated at each separation with zero
    velocities, and the largest tensile force is compared with 3 pi Gamma R*.
    """
    gamma = 0.1  # Table 5 surface energy [J/m^2]
    params = uniform_params(restitution=0.5, static_friction=0.5, surface_energy=gamma)
    r = RADIUS
    r_star = r / 2
    e_star, _ = effective_moduli(params.particle, params.particle)
    delta_c, _ = jkr_critical_overlap(r_star, float(e_star), gamma)
    delta_c = float(delta_c)
    box = Box((0, 0, 0), (0.02, 0.02, 0.02), (False, False, False))
    pos0 = jnp.asarray([[0.01, 0.01, 0.01], [0.01 + 2 * r, 0.01, 0.01]], F64)
    parts = make_particles(pos0, r)
    cfg = make_config(0.1 * _t_r(params), box, parts.radius, params, cohesion="jkr")
    state = init_state(parts, params, cfg)
    derived = mass_and_inertia(parts.radius, params.density)
    overlaps = jnp.linspace(2e-6, 1.5 * delta_c, n_points, dtype=F64)

    def force_x(delta):
        pos = pos0.at[1, 0].set(0.01 + 2 * r - delta)
        p = make_particles(pos, r)
        f, *_ = compute_forces(p, state.pairs, state.wall_tangential, state.wall_rolling, params,
                               cfg, (), 0.0, derived, 0.0)
        return f[1, 0]  # > 0: repulsive

    forces = np.asarray(jax.jit(jax.vmap(force_x))(overlaps))
    ref = 3.0 * math.pi * gamma * r_star
    attached = forces != 0.0
    last = np.nonzero(attached)[0][-1]
    return _case(
        "jkr_pull_off", -forces.min(), ref, 0.02, unit="N",
        pull_off_value="3 pi Gamma R* (minimum of EDEM's F(a)); EDEM's F(a_c) = 1.5 pi Gamma R*",
        break_overlap_m=float(overlaps[last]), delta_c_m=delta_c,
        force_at_break_over_pi_gamma_r=float(forces[last] / (math.pi * gamma * r_star)),
    )


# --------------------------------------------------------------------------------------------
# Energy conservation
# --------------------------------------------------------------------------------------------


def _lattice(nx, ny, nz, spacing, z0, jitter, seed, dtype=F64):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    pos = g.reshape(-1, 3) * spacing + np.array([0.5 * spacing, 0.5 * spacing, z0])
    pos = pos + rng.uniform(-jitter, jitter, pos.shape)
    return jnp.asarray(pos, dtype), rng


def energy_drift(n_steps: int = 10_000) -> Case:
    """27 spheres bouncing under gravity on a floor, periodic in x and y, damping and friction
    off, dt = 10% of T_R: largest relative deviation of the total energy (potential measured
    from the floor) over ``n_steps``, sampled every 500 steps."""
    params = uniform_params(restitution=1.0, gravity=(0.0, 0.0, -9.81))
    side = 0.012
    pos, rng = _lattice(3, 3, 3, side / 3, 2e-3, 3e-4, seed=1)
    vel = jnp.asarray(rng.normal(0.0, 0.2, pos.shape), F64)
    parts = make_particles(pos, RADIUS, vel=vel)
    box = Box((0, 0, 0), (side, side, 0.03), (True, True, False))
    cfg = make_config(0.1 * _t_r(params), box, parts.radius, params, friction=False,
                      damping=False)
    walls = (floor(0.0),)
    state = init_state(parts, params, cfg, walls)
    e0 = float(energy(state, params, cfg, walls)["total"])
    totals = []
    res = simulate(state, params, cfg, walls, n_steps, chunk=500,
                   on_chunk=lambda s, _o: totals.append(float(energy(s, params, cfg, walls)["total"])))
    dev = max(abs(t - e0) for t in totals) / abs(e0)
    return _case("energy_drift", dev, 0.0, 1e-3, absolute=True, steps=n_steps,
                 n_contacts_total=int(np.sum(res.outputs.n_contacts)), e0_J=e0)


# --------------------------------------------------------------------------------------------
# Settled bed
# --------------------------------------------------------------------------------------------


def floor_force(settle_steps: int = 10000, average_steps: int = 4000) -> Case:
    """54 spheres settle on a floor (periodic x, y; e = 0.1, mu_s = 0.5, Table 5 solid,
    dt = 1.5e-5 s); the floor force averaged over ``average_steps`` vs the bed's weight."""
    g = 9.81
    params = uniform_params(restitution=0.1, static_friction=0.5, gravity=(0.0, 0.0, -g))
    side = 0.0105
    pos, _ = _lattice(3, 3, 6, side / 3, 2e-3, 3e-4, seed=2)
    parts = make_particles(pos, RADIUS)
    box = Box((0, 0, 0), (side, side, 0.03), (True, True, False))
    cfg = make_config(1.5e-5, box, parts.radius, params)
    walls = (floor(0.0),)
    state = init_state(parts, params, cfg, walls)
    res = simulate(state, params, cfg, walls, settle_steps + average_steps, chunk=2000)
    fz = -np.mean(res.outputs.wall_force[settle_steps:, 0, 2])
    m, _ = mass_and_inertia(RADIUS, float(params.density))
    weight = pos.shape[0] * float(m) * g
    return _case("floor_force_over_weight", fz / weight, 1.0, 0.005, n_particles=pos.shape[0])


# --------------------------------------------------------------------------------------------
# Sphere on an inclined plane
# --------------------------------------------------------------------------------------------


def incline(ratio: float, n_steps: int = 4000) -> Case:
    """A sphere on a plane with gravity tilted so that tan(theta) = ``ratio`` mu_s.

    mu_s = 0.5; EPSD rolling friction mu_r = 1 (> mu_s, so the sphere cannot roll and behaves
    as a block); e = 0.3. It starts at rest at its Hertz equilibrium overlap. ratio < 1: the
    sphere must stick (reference speed 0, reported relative to g sin(theta) T); ratio > 1 it
    slides with a = g (sin theta - mu_s cos theta) (measured over the second half of the run).
    """
    mu, g = 0.5, 9.81
    theta = math.atan(ratio * mu)
    grav = (g * math.sin(theta), 0.0, -g * math.cos(theta))
    params = uniform_params(restitution=0.3, static_friction=mu, rolling_friction=1.0,
                            rolling_damping=0.3, gravity=grav)
    r = RADIUS
    m, _ = mass_and_inertia(r, float(params.density))
    e_star, _ = effective_moduli(params.particle, params.particle)
    fn = float(m) * g * math.cos(theta)
    delta_eq = (3.0 * fn / (4.0 * float(e_star) * math.sqrt(r))) ** (2.0 / 3.0)
    pos = jnp.asarray([[0.01, 0.01, r - delta_eq]], F64)
    parts = make_particles(pos, r)
    box = Box((0, 0, -0.01), (0.02, 0.02, 0.02), (True, True, False))
    dt = 1.5e-5
    cfg = make_config(dt, box, parts.radius, params, rolling="epsd")
    walls = (floor(0.0),)
    state = init_state(parts, params, cfg, walls)
    half = n_steps // 2
    mid = simulate(state, params, cfg, walls, half, chunk=half).state
    end = simulate(mid, params, cfg, walls, n_steps - half, chunk=n_steps - half).state
    v_mid = float(mid.particles.vel[0, 0])
    v_end = float(end.particles.vel[0, 0])
    if ratio < 1:
        scale = g * math.sin(theta) * n_steps * dt
        return _case("incline_stick_speed", abs(v_end) / scale, 0.0, 1e-3, absolute=True,
                     theta_deg=math.degrees(theta), v_end=v_end)
    acc = (v_end - v_mid) / ((n_steps - half) * dt)
    ref = g * (math.sin(theta) - mu * math.cos(theta))
    return _case("incline_slide_acceleration", acc, ref, 0.01, unit="m/s^2",
                 theta_deg=math.degrees(theta))


def run_all() -> list[Case]:
    """All cases, in the order the CLI prints them."""
    cases = [restitution(e) for e in (0.3, 0.5, 0.84)]
    cases.append(hertz_contact_time_case())
    cases.append(jkr_pull_off())
    cases.append(energy_drift())
    cases.append(floor_force())
    cases.append(incline(0.8))
    cases.append(incline(1.2))
    return cases
