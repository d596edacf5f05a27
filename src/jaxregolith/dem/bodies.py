"""Rigid tool bodies with prescribed motion: sphere-plate contact and the loads on the body.

This module is the excavation scene's contribution to :mod:`jaxregolith.dem` (it adds a module and
edits none of the engine's). It turns the analytic closest points of
:mod:`jaxregolith.scenes.shovel` into Hertz-Mindlin contact forces between each particle and each
plate of the scoop, with the particle-scoop coefficients of Table 5, and returns the force and the
torque about the pivot that the particles exert on the tool.

Contact law (``shared/notes/dem-contact-laws.md``; LIGGGHTS hertz/history, wall: R* = R_i,
m* = m_i):

    1/E* = (1-nu_p^2)/E_p + (1-nu_w^2)/E_w,    1/G* = 2(2-nu_p)(1+nu_p)/E_p + 2(2-nu_w)(1+nu_w)/E_w
    S_n = 2 E* sqrt(R delta),  F_n = (2/3) S_n delta + gamma_n d(delta)/dt,
    gamma_n = -2 sqrt(5/6) beta_e sqrt(S_n m)
    xi += v_t dt (kept in the tangent plane),  S_t = 8 G* sqrt(R delta),
    F_t = -S_t xi - gamma_t v_t,  capped at mu_s |F_n| (spring reset to the cap, no damping when sliding)
    rolling (constant directional torque): M_r = -mu_r (2/3 S_n delta) R w_rel / |w_rel|_eps

``|w|_eps = sqrt(|w|^2 + eps^2)`` with ``eps`` = ``rolling_eps`` rad/s regularises the direction
of the constant-torque model at zero spin (gradient-safe; no NaN). The normal damping is kept
at the end of a contact (not clamped), as the note recommends. No JKR cohesion acts on the tool
unless ``surface_energy`` > 0 (Table 5 gives the JKR surface energy for particle pairs only);
when it is on, the EDEM/JKR force of ``jaxregolith`` is not duplicated here: a constant
pull-off force ``-1.5 pi Gamma R`` acts while in contact (a simple stand-in, stated in the
report).

Shapes: N particles, P plates. History ``xi`` has shape [N, P, 3]; it is zeroed when a contact
ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxregolith.scenes import shovel as _sh

__all__ = ["ToolMaterial", "tool_material_from_table5", "ToolLoads", "shovel_contact"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ToolMaterial:
    """Particle-tool contact parameters.

    Attributes:
      e_star: effective Young's modulus E* [Pa].
      g_star: effective shear modulus G* [Pa].
      friction: particle-tool static friction mu_s [-] (Table 5: 0.5).
      rolling_friction: particle-tool rolling friction mu_r [-] (Table 5: 0.5).
      beta_e: damping ratio ln(e)/sqrt(ln^2 e + pi^2) from the restitution e (Table 5: 0.5).
      surface_energy: particle-tool JKR surface energy [J/m^2] (0: off).
      rolling_eps: spin [rad/s] below which the rolling torque's direction is smoothed.
    """

    e_star: jax.Array
    g_star: jax.Array
    friction: jax.Array
    rolling_friction: jax.Array
    beta_e: jax.Array
    surface_energy: jax.Array = 0.0
    rolling_eps: jax.Array = 1e-3


def _effective(Gp, nup, Gw, nuw):
    Ep, Ew = 2.0 * Gp * (1.0 + nup), 2.0 * Gw * (1.0 + nuw)
    e_star = 1.0 / ((1.0 - nup**2) / Ep + (1.0 - nuw**2) / Ew)
    g_star = 1.0 / (2.0 * (2.0 - nup) * (1.0 + nup) / Ep + 2.0 * (2.0 - nuw) * (1.0 + nuw) / Ew)
    return e_star, g_star


def tool_material_from_table5(particle_shear_modulus=1.35e7, particle_poisson=0.39,
                              tool_shear_modulus=1e8, tool_poisson=0.5, friction=0.5,
                              rolling_friction=0.5, restitution=0.5, surface_energy=0.0,
                              dtype=None) -> ToolMaterial:
    """Particle-scoop contact from Table 5 (moduli read as Pa, see ``data/README.md``)."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution = {restitution} is outside the valid range (0, 1]")
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64) if dtype is None else dtype
    e_star, g_star = _effective(particle_shear_modulus, particle_poisson, tool_shear_modulus,
                                tool_poisson)
    le = math.log(restitution)
    beta = le / math.sqrt(le * le + math.pi**2)
    f = lambda v: jnp.asarray(v, dtype)
    return ToolMaterial(f(e_star), f(g_star), f(friction), f(rolling_friction), f(beta),
                        f(surface_energy), f(1e-3))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ToolLoads:
    """What the particles do to the tool, and what the tool does to the particles.

    Attributes:
      particle_force: force on each particle [N, 3] (N).
      particle_torque: torque on each particle about its centre [N, 3] (N m).
      body_force: total force of the particles on the tool [3] (N).
      body_torque: total torque of the particles on the tool about the pivot [3] (N m).
      history: updated tangential springs [N, P, 3] (m).
      n_contacts: number of particle-plate contacts.
    """

    particle_force: jax.Array
    particle_torque: jax.Array
    body_force: jax.Array
    body_torque: jax.Array
    history: jax.Array
    n_contacts: jax.Array


def _safe_norm(v, axis=-1):
    s = jnp.sum(v * v, axis=axis)
    ok = s > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, s, 1.0)), 0.0), ok


def shovel_contact(shovel, theta, x, v, w, radius, mass, history, dt, mat: ToolMaterial,
                   active=None) -> ToolLoads:
    """Contact of N spheres with the scoop's plates at rotation ``theta``.

    Args:
      shovel: :class:`jaxregolith.scenes.shovel.Shovel`.
      theta: rotation angle [rad] (scalar).
      x, v, w: particle positions [m], velocities [m/s], angular velocities [rad/s], [N, 3],
        positions already unwrapped to the minimum image about the pivot.
      radius, mass: [N].
      history: tangential springs [N, P, 3].
      dt: time step [s] (advances the tangential spring).
      mat: :class:`ToolMaterial`.
      active: optional [N] bool; inactive particles (frozen) get no tool contact.
    """
    q = _sh.to_local(shovel, theta, x)
    cp_local = _sh.closest_points(shovel, q)                     # [N, P, 3]
    cp = _sh.from_local(shovel, theta, cp_local)                 # world
    d = x[:, None, :] - cp                                       # closest point -> centre
    dist, ok = _safe_norm(d)
    n_geo = _sh.from_local(shovel, theta, _sh.plate_normals_local(shovel, q)) - shovel.pivot
    n = jnp.where(ok[..., None], d / jnp.where(ok, dist, 1.0)[..., None], n_geo)
    R = radius[:, None]
    delta = R - dist
    touching = delta > 0
    if active is not None:
        touching = touching & active[:, None]
    dpos = jnp.where(touching, delta, 0.0)
    m = mass[:, None]
    # relative velocity of the particle's contact point against the tool's surface point
    v_tool = _sh.point_velocity(shovel, theta, cp)
    v_p = v[:, None, :] + jnp.cross(w[:, None, :], -R[..., None] * n)
    v_rel = v_p - v_tool
    vn = jnp.sum(v_rel * n, axis=-1)
    v_t = v_rel - vn[..., None] * n
    sq = jnp.sqrt(R * dpos)
    S_n = 2.0 * mat.e_star * sq
    S_t = 8.0 * mat.g_star * sq
    c = -2.0 * math.sqrt(5.0 / 6.0) * mat.beta_e
    gamma_n = c * jnp.sqrt(S_n * m)
    gamma_t = c * jnp.sqrt(S_t * m)
    fn_elastic = (2.0 / 3.0) * S_n * dpos
    fn = fn_elastic + gamma_n * (-vn)
    fn = fn - jnp.where(touching, 1.5 * math.pi * mat.surface_energy * R, 0.0)
    # tangential spring in the tangent plane
    xi = history + v_t * dt
    xi = xi - jnp.sum(xi * n, axis=-1, keepdims=True) * n
    ft = -S_t[..., None] * xi - gamma_t[..., None] * v_t
    ft_mag, _ = _safe_norm(ft)
    cap = mat.friction * jnp.abs(fn_elastic)
    slide = ft_mag > cap
    scale = jnp.where(slide, cap / jnp.where(slide, ft_mag, 1.0), 1.0)
    ft_slide = ft * scale[..., None]
    ft = jnp.where(slide[..., None], ft_slide, ft)
    xi = jnp.where(slide[..., None], -ft / jnp.where(S_t > 0, S_t, 1.0)[..., None], xi)
    f = jnp.where(touching[..., None], fn[..., None] * n + ft, 0.0)
    xi = jnp.where(touching[..., None], xi, 0.0)
    # rolling resistance (constant directional torque against the spin relative to the tool)
    w_rel = w[:, None, :] - jnp.array([0.0, -1.0, 0.0], dtype=x.dtype) * shovel.angular_speed
    w_rel = w_rel - jnp.sum(w_rel * n, axis=-1, keepdims=True) * n  # no twist
    wmag = jnp.sqrt(jnp.sum(w_rel * w_rel, axis=-1) + mat.rolling_eps**2)
    m_roll = -(mat.rolling_friction * fn_elastic * R / wmag)[..., None] * w_rel
    m_roll = jnp.where(touching[..., None], m_roll, 0.0)
    lever = -R[..., None] * n
    tq = jnp.cross(lever, f) + m_roll
    body_force = -jnp.sum(f, axis=(0, 1))
    body_torque = -jnp.sum(jnp.cross(cp - shovel.pivot, f), axis=(0, 1)) - jnp.sum(m_roll, axis=(0, 1))
    return ToolLoads(jnp.sum(f, axis=1), jnp.sum(tq, axis=1), body_force, body_torque, xi,
                     jnp.sum(touching))
