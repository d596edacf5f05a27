"""Contact laws as pure pair functions (arrays of pairs in, arrays of pairs out).

Every function here works elementwise on arrays of contacts of any shape ``[...]``; vectors are
stored *component-first*, shape ``[3, ...]`` (structure of arrays: XLA fuses and vectorises the
per-component arithmetic about 3x better than ``[3, ...]`` here), and everything follows the
dtype of its inputs. Nothing loops over
particles or pairs. Which laws run is decided at trace time by a static :class:`Features`; a law
that is off is not computed at all.

Sign conventions (one contact between body ``i`` and body ``j``, ``j`` may be a wall):

* ``n``: unit normal from ``i`` towards ``j``; ``delta``: overlap [m] (> 0 in contact);
* ``v_rel``: velocity of ``i``'s contact point relative to ``j``'s [m/s]; ``v_rel . n > 0``
  means approaching (d delta/dt = v_rel . n);
* ``w_rel = omega_i - omega_j`` [rad/s];
* returned forces and rolling torques act on ``i``; ``j`` receives the opposite.

Laws (their sources and the choices between codes: docs/dem-contact-laws.md):

* Hertz normal force with restitution damping (LIGGGHTS ``normal_model_hertz.h``)::

    a = sqrt(R* delta), S_n = 2 E* a, F_ne = 4 E* a^3 / (3 R*),
    F_n = F_ne + gamma_n d(delta)/dt, gamma_n = -2 sqrt(5/6) beta sqrt(S_n m*)

  F_n is *not* clamped at 0 (the small attraction at the end of a contact keeps the restitution
  exact).
* JKR as EDEM defines it (EDEM help, "Hertz-Mindlin with JKR")::

    F_JKR = -4 sqrt(pi Gamma E*) a^{3/2} + 4 E* a^3 / (3 R*),
    delta = a^2 / R* - sqrt(4 pi Gamma a / E*),
    a_c^3 = (9 pi Gamma R*^2 / (2 E*)) (3/4 - 1/sqrt 2),  delta_c = delta(a_c)

  acting for delta > delta_c (< 0), on the stable (larger-a) branch, loading and unloading
  alike; a(delta) in closed form (Ferrari/Cardano, see :func:`jkr_contact_radius`). The
  tensile force is largest, -3 pi Gamma R*, at a = (9 pi Gamma R*^2 / (4 E*))^{1/3}; EDEM's
  documented "pull-out" -1.5 pi Gamma R* is F_JKR(a_c). Damping and Mindlin use the JKR contact
  radius a; the Coulomb cap and rolling friction use the repulsive (Hertzian) part
  4 E* a^3 / (3 R*).
* Mindlin tangential spring with history, Coulomb cap, reset on separation (LIGGGHTS
  ``tangential_model_history.h``)::

    xi <- xi - (xi . n) n + v_t dt,  S_t = 8 G* a,  F_t = -S_t xi - gamma_t v_t,
    gamma_t = -2 sqrt(5/6) beta sqrt(S_t m*)
    if |S_t xi| > mu_s |F_n,rep|: xi <- xi mu_s |F_n,rep| / |S_t xi|, F_t = -S_t xi (no damping)

* Rolling friction, constant directional torque (EDEM standard, LIGGGHTS ``rolling_model_cdt.h``)::

    tau_r = -mu_r F_ne R* w_t / |w_t|,  w_t = w_rel - (w_rel . n) n

* Rolling friction, elastic--plastic spring--dashpot (LIGGGHTS ``rolling_model_epsd.h``)::

    k_r = 2.25 k_n mu_r^2 R*^2 (k_n = 2/3 S_n),  M <- M - (M . n) n - k_r w_t dt,
    |M| <= mu_r R* F_ne (then no damping), else tau_r = M - 2 eta_r sqrt(I_r k_r) w_t,
    I_r = 1.4 (m_i R_i^2 m_j R_j^2) / (m_i R_i^2 + m_j R_j^2)

All norms and square roots are "double-where" safe: values and gradients are finite at zero
distance, zero spring, zero relative rotation and zero overlap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxregolith.dem.materials import PairMaterial
from jaxregolith.errors import InputError

__all__ = [
    "Features",
    "ContactGeometry",
    "ContactResult",
    "safe_norm",
    "cross",
    "safe_normalize",
    "safe_sqrt",
    "hertz",
    "cbrt_pos",
    "jkr_scale",
    "jkr_contact_radius",
    "jkr_force",
    "JKR_K_CRIT",
    "JKR_D_CRIT",
    "jkr_critical_overlap",
    "damping_coefficient",
    "mindlin_tangential",
    "rolling_cdt",
    "rolling_epsd",
    "contact_law",
    "hertz_energy",
]

ROLLING_MODELS = ("none", "cdt", "epsd")
COHESION_MODELS = ("none", "jkr")

#: k_c = a_c / a_0 with a_0^3 = pi Gamma R*^2 / E*: k_c^3 = (9/2)(3/4 - 1/sqrt 2).
JKR_K_CRIT = (4.5 * (0.75 - 1.0 / math.sqrt(2.0))) ** (1.0 / 3.0)
#: Dimensionless critical overlap D_c = delta_c R* / a_0^2 = k_c^2 - 2 sqrt(k_c).
JKR_D_CRIT = JKR_K_CRIT**2 - 2.0 * math.sqrt(JKR_K_CRIT)


@dataclass(frozen=True)
class Features:
    """Static switches: which laws are traced. Hashable; part of the static configuration.

    Attributes:
      friction: Mindlin tangential force with history (False: no tangential force at all).
      damping: restitution damping (normal and tangential).
      rolling: ``"none"``, ``"cdt"`` (constant directional torque) or ``"epsd"``.
      cohesion: ``"none"`` (Hertz) or ``"jkr"`` (EDEM's JKR).
      wall_rolling_torque: whether the torque a wall reports includes the reaction of its
        contacts' rolling-friction torques. False (default) as EDEM since 2018 (its "Apply the
        torque resulting from the rolling friction model to the Geometry elements" is off by
        default: it makes the tool torque depend on the mesh size) and LIGGGHTS; the particles'
        motion is the same either way (docs/dem-contact-laws.md).
    """

    friction: bool = True
    damping: bool = True
    rolling: str = "none"
    cohesion: str = "none"
    wall_rolling_torque: bool = False

    def __post_init__(self):
        if self.rolling not in ROLLING_MODELS:
            raise InputError(
                f"rolling = {self.rolling!r} is not a rolling-friction model; choose one of "
                + ", ".join(ROLLING_MODELS)
            )
        if self.cohesion not in COHESION_MODELS:
            raise InputError(
                f"cohesion = {self.cohesion!r} is not a cohesion model; choose one of "
                + ", ".join(COHESION_MODELS)
            )


class ContactGeometry(NamedTuple):
    """Kinematics of a batch of candidate contacts, shapes ``[...]`` / ``[3, ...]``.

    Attributes:
      n: unit normal from i to j. delta: overlap [m]. valid: bool, the slot holds a real
      candidate (padding is False). v_rel: contact-point velocity of i relative to j [m/s].
      w_rel: omega_i - omega_j [rad/s]. r_star: R* [m]. m_star: m* [kg].
      inertia_r: EPSD rolling inertia I_r [kg m^2] (only read by EPSD).
    """

    n: jax.Array
    delta: jax.Array
    valid: jax.Array
    v_rel: jax.Array
    w_rel: jax.Array
    r_star: jax.Array
    m_star: jax.Array
    inertia_r: jax.Array


class ContactResult(NamedTuple):
    """Output of :func:`contact_law`: force and rolling torque on i, updated history.

    Attributes:
      force: [3, ...] N. torque_r: rolling torque on i [3, ...] N m (zeros without rolling).
      tangential: spring xi [3, ...] m. rolling: EPSD spring torque M [3, ...] N m.
      active: bool [...], the pair is in contact (force acting).
      f_normal: signed normal force magnitude [...] N (> 0 repulsive).
    """

    force: jax.Array
    torque_r: jax.Array
    tangential: jax.Array
    rolling: jax.Array
    active: jax.Array
    f_normal: jax.Array


# --------------------------------------------------------------------------------------------
# Safe primitives
# --------------------------------------------------------------------------------------------


def safe_sqrt(x):
    """sqrt(max(x, 0)) with a finite gradient (0) at and below 0 (double where)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def safe_norm(v, axis=0, keepdims=False):
    """|v| along ``axis``; value and gradient finite (0) at v = 0."""
    return safe_sqrt(jnp.sum(v * v, axis=axis, keepdims=keepdims))


def safe_normalize(v, axis=0):
    """v / |v|, and 0 (with zero gradient) where v = 0."""
    sq = jnp.sum(v * v, axis=axis, keepdims=True)
    pos = sq > 0
    # sqrt(1/x), not rsqrt(x) (or 1/sqrt(x), which XLA rewrites to rsqrt): XLA's CPU rsqrt is
    # not vectorised, ~4x slower than a divide and a sqrt
    inv = jnp.where(pos, jnp.sqrt(1.0 / jnp.where(pos, sq, 1.0)), 0.0)
    return v * inv


def _dot(a, b):
    """a . b for component-first vectors [3, ...]."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """a x b for component-first vectors [3, ...]."""
    return jnp.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


# --------------------------------------------------------------------------------------------
# Normal laws
# --------------------------------------------------------------------------------------------


def hertz(delta, r_star, e_star):
    """Hertz contact: radius a = sqrt(R* delta) [m], S_n = 2 E* a [N/m], F_ne = 4 E* a^3/(3 R*) [N].

    Zero (with zero gradient) for delta <= 0.
    """
    a = safe_sqrt(r_star * delta)
    return a, 2.0 * e_star * a, (4.0 / 3.0) * e_star * a**3 / r_star


def hertz_energy(delta, r_star, e_star):
    """Elastic energy of a Hertz contact, U = 8/15 E* sqrt(R*) delta^{5/2} [J] (0 for delta <= 0)."""
    a = safe_sqrt(r_star * delta)
    return (8.0 / 15.0) * e_star * a**5 / r_star**2


def cbrt_pos(x):
    """x^{1/3} for x > 0 as exp(log(x)/3) (0, with zero gradient, for x <= 0).

    XLA's CPU ``cbrt`` is a scalar library call, ~7x slower than exp and log together
    (0.42 ms vs 0.06 ms for 31k float32 values); the relative error, |log x| ulp, is below
    3e-6 (float32) and 5e-15 (float64) for the arguments met here.
    """
    pos = x > 0
    return jnp.where(pos, jnp.exp(jnp.log(jnp.where(pos, x, 1.0)) * (1.0 / 3.0)), 0.0)


def jkr_scale(r_star, e_star, gamma):
    """JKR length scale a_0 = (pi Gamma R*^2 / E*)^{1/3} [m] (Gamma > 0)."""
    return cbrt_pos(math.pi * gamma * r_star**2 / e_star)


def jkr_critical_overlap(r_star, e_star, gamma):
    """EDEM's critical overlap delta_c (< 0) [m] and contact radius a_c [m]."""
    a0 = jkr_scale(r_star, e_star, gamma)
    return JKR_D_CRIT * a0**2 / r_star, JKR_K_CRIT * a0


def jkr_contact_radius(delta, r_star, e_star, gamma):
    """JKR contact radius a(delta) [m] on the stable branch, closed form, for delta > delta_c.

    Nondimensionally (a = k a_0, delta = D a_0^2 / R*) EDEM's relation reads D = k^2 - 2 sqrt(k),
    a quartic u^4 - 2u - D = 0 in u = sqrt(k). Ferrari: the resolvent cubic y^3 + D y - 1/2 = 0
    has the real root y = (1/2) / (s^2 + s t + t^2) with s = cbrt(1/4 + sqrt(1/16 + D^3/27)),
    t = D/(3 s) (Cardano written without cancellation), and
    u = (sqrt(2y) + sqrt(4/sqrt(2y) - 2y)) / 2. Valid for D > -(27/16)^{1/3} (the turning point
    of delta(a), below D_c); evaluate only where delta > delta_c.
    """
    a0 = jkr_scale(r_star, e_star, gamma)
    d = delta * r_star / a0**2
    disc = 1.0 / 16.0 + d**3 / 27.0
    s = cbrt_pos(0.25 + safe_sqrt(disc))
    t = d / (3.0 * s)
    y = 0.5 / (s * s + s * t + t * t)
    w = jnp.sqrt(2.0 * y)
    u = 0.5 * (w + safe_sqrt(4.0 / w - 2.0 * y))
    return a0 * u * u


def jkr_force(a, r_star, e_star, gamma):
    """EDEM's JKR force F = -4 sqrt(pi Gamma E*) a^{3/2} + 4 E* a^3/(3 R*) [N] and its repulsive part."""
    rep = (4.0 / 3.0) * e_star * a**3 / r_star
    coh = -4.0 * jnp.sqrt(math.pi * gamma * e_star) * a * jnp.sqrt(a)
    return coh + rep, rep


def damping_coefficient(beta, stiffness, m_star):
    """gamma = -2 sqrt(5/6) beta sqrt(S m*) [N s/m] (>= 0 since beta <= 0)."""
    return -2.0 * math.sqrt(5.0 / 6.0) * beta * safe_sqrt(stiffness * m_star)


# --------------------------------------------------------------------------------------------
# Tangential and rolling laws
# --------------------------------------------------------------------------------------------


def mindlin_tangential(xi, v_t, n, s_t, gamma_t, f_cap, dt):
    """Mindlin spring with history and Coulomb cap (LIGGGHTS tangential_model_history).

    Args: xi [3,...] spring [m]; v_t [3,...] tangential relative velocity [m/s]; n [3,...];
      s_t [...] stiffness 8 G* a [N/m]; gamma_t [...] damping [N s/m] (or None: no damping);
      f_cap [...] mu_s |F_n,rep| [N]; dt [s].
    Returns: (F_t on i [3,...] N, new spring [3,...] m).
    """
    xi = xi - _dot(xi, n) * n + v_t * dt
    f_spring = -s_t * xi
    mag = safe_norm(f_spring)
    slide = mag > f_cap
    scale = jnp.where(slide, f_cap / jnp.where(slide, mag, 1.0), 1.0)
    xi = xi * scale
    f_t = f_spring * scale
    if gamma_t is not None:
        f_t = f_t - jnp.where(slide, 0.0, gamma_t) * v_t
    return f_t, xi


def rolling_cdt(w_t, mu_r, f_ne, r_star):
    """Constant directional torque on i: -mu_r |F_ne| R* w_t/|w_t| [N m] (0 where w_t = 0)."""
    return -(mu_r * jnp.abs(f_ne) * r_star) * safe_normalize(w_t)


def rolling_epsd(m_spring, w_t, n, k_n, mu_r, r_star, f_ne, inertia_r, eta_r, dt):
    """EPSD rolling resistance (LIGGGHTS rolling_model_epsd). Returns (torque on i, new spring)."""
    k_r = 2.25 * k_n * (mu_r * r_star) ** 2
    m_spring = m_spring - _dot(m_spring, n) * n - (k_r * dt) * w_t
    m_max = mu_r * r_star * jnp.abs(f_ne)
    mag = safe_norm(m_spring)
    full = mag > m_max
    scale = jnp.where(full, m_max / jnp.where(full, mag, 1.0), 1.0)
    m_spring = m_spring * scale
    c_r = 2.0 * eta_r * safe_sqrt(inertia_r * k_r)
    torque = m_spring - jnp.where(full, 0.0, c_r) * w_t
    return torque, m_spring


# --------------------------------------------------------------------------------------------
# The combined law
# --------------------------------------------------------------------------------------------


def contact_law(geom: ContactGeometry, mat: PairMaterial, xi, m_roll, dt, features: Features):
    """Force and rolling torque on i for a batch of contacts, with updated history.

    Args:
      geom: :class:`ContactGeometry` of the batch.
      mat: :class:`PairMaterial` (scalars or arrays broadcasting to the batch).
      xi: tangential spring [3, ...] m (ignored without friction).
      m_roll: EPSD rolling spring [3, ...] N m (ignored unless ``rolling="epsd"``).
      dt: time step [s] (history increments; 0 evaluates forces without advancing history).
      features: static :class:`Features`.

    Returns: :class:`ContactResult`. Histories are zeroed where the contact is not active
    (reset on separation).
    """
    n, delta = geom.n, geom.delta
    r_star, m_star = geom.r_star, geom.m_star
    zeros3 = jnp.zeros_like(geom.v_rel)

    if features.cohesion == "jkr":
        a0 = jkr_scale(r_star, mat.e_star, mat.gamma)
        delta_c = JKR_D_CRIT * a0**2 / r_star
        active = geom.valid & (delta > delta_c)
        d_safe = jnp.where(active, delta, 0.0)
        a = jnp.where(active, jkr_contact_radius(d_safe, r_star, mat.e_star, mat.gamma), 0.0)
        f_ne, f_rep = jkr_force(a, r_star, mat.e_star, mat.gamma)
        s_n = 2.0 * mat.e_star * a
    else:
        active = geom.valid & (delta > 0)
        d_safe = jnp.where(active, delta, 0.0)
        a, s_n, f_ne = hertz(d_safe, r_star, mat.e_star)
        f_rep = f_ne

    v_n = _dot(geom.v_rel, n)
    f_n = f_ne
    if features.damping:
        f_n = f_n + damping_coefficient(mat.beta, s_n, m_star) * v_n
    f_n = jnp.where(active, f_n, 0.0)
    force = -f_n * n

    if features.friction:
        v_t = geom.v_rel - v_n * n
        s_t = 8.0 * mat.g_star * a
        gamma_t = damping_coefficient(mat.beta, s_t, m_star) if features.damping else None
        f_cap = mat.mu_s * jnp.abs(f_rep)
        f_t, xi_new = mindlin_tangential(xi, v_t, n, s_t, gamma_t, f_cap, dt)
        force = force + jnp.where(active, f_t, 0.0)
        xi_new = jnp.where(active, xi_new, 0.0)
    else:
        xi_new = xi

    torque_r = zeros3
    m_new = m_roll
    if features.rolling != "none":
        w_t = geom.w_rel - _dot(geom.w_rel, n) * n
        if features.rolling == "cdt":
            torque_r = rolling_cdt(w_t, mat.mu_r, f_rep, r_star)
        else:
            k_n = (2.0 / 3.0) * s_n
            torque_r, m_new = rolling_epsd(
                m_roll, w_t, n, k_n, mat.mu_r, r_star, f_rep, geom.inertia_r, mat.eta_r, dt
            )
            m_new = jnp.where(active, m_new, 0.0)
        torque_r = jnp.where(active, torque_r, 0.0)

    return ContactResult(force, torque_r, xi_new, m_new, active, f_n)
