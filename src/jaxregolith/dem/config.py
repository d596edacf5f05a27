"""Static configuration of a DEM run and its time step.

* :class:`DEMConfig` (hashable: changing it recompiles) and :func:`make_config`, which builds it
  from concrete radii and parameters: the cut-off (2 R_max, plus the JKR range with cohesion),
  the neighbour skin, the laws that are traced (:class:`~jaxregolith.dem.contact.Features`),
  the pair list's blocks and the devices that share the force loop.
* Time step: Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) of the smallest
  particle. :func:`suggest_timestep` returns 20% of T_R (EDEM's automatic choice);
  :func:`check_timestep` refuses dt > 40% of T_R (the top of the usual 10-40% range) with an
  :class:`~jaxregolith.errors.InputError`. :func:`hertz_contact_time` is the duration of an
  undamped Hertz impact (the validation reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith._validate import check_range, is_concrete
from jaxregolith.dem import neighbors
from jaxregolith.dem.boundaries import Box
from jaxregolith.dem.contact import JKR_D_CRIT, Features, jkr_scale
from jaxregolith.dem.materials import DEMParams, effective_moduli
from jaxregolith.errors import InputError

__all__ = [
    "DEMConfig",
    "make_config",
    "rayleigh_time",
    "hertz_contact_time",
    "suggest_timestep",
    "check_timestep",
    "DEFAULT_DT_FRACTION",
    "MAX_DT_FRACTION",
]

#: Fraction of the Rayleigh time :func:`suggest_timestep` uses (EDEM's automatic step).
DEFAULT_DT_FRACTION = 0.2
#: Largest fraction of the Rayleigh time a run accepts.
MAX_DT_FRACTION = 0.4


@dataclass(frozen=True)
class DEMConfig:
    """Static configuration of a DEM run (hashable; changing it recompiles).

    Attributes:
      dt: time step [s].
      box: :class:`Box`.
      cutoff: largest centre distance at which two particles interact [m]
        (2 R_max, plus the JKR range |delta_c| with cohesion).
      skin: neighbour-list skin [m]; pairs closer than cutoff + skin are listed (with
        ``pair_range``: closer than r_i + r_j + pair_range + skin).
      features: :class:`Features` (which laws are traced).
      pair_blocks: how many blocks the pair list is laid out in, and the force loop run over
        (:class:`~jaxregolith.dem.state.PairList`; used when the list is allocated); 0: chosen
        from the list's capacity when it is allocated (:func:`neighbors.auto_blocks`).
      wall_lists: walls that bound their travel and have no list of their own (planes,
        plates, tools of revolution, a scene's rigid tool) test only the particles within
        reach (:func:`neighbors.listed_walls`); False: every particle, every step.
      wall_range: largest gap at which a particle--wall contact acts [m] (the JKR range with
        cohesion, else 0); a wall's list holds the particles closer than skin + wall_range.
      pair_range: largest gap at which a particle--particle contact acts [m] (the JKR range
        with cohesion, else 0): a pair is listed closer than r_i + r_j + pair_range + skin, as
        LIGGGHTS lists granular pairs, so that a polydisperse bed's list leaves out the pairs
        only its largest spheres could close (cutoff + skin, which sizes the cells, is still
        the farthest listed). None: every pair closer than cutoff + skin (one reach for all).
        :func:`make_config` sets it.
      devices: how many of JAX's local devices share the particle--particle force loop
        (:func:`pair_shards`): each computes the forces of a contiguous share of the pair
        list's blocks and the sums are added over them (``jax.shard_map``, ``psum``); the
        rest of the step is computed alike on each. On a CPU the devices are XLA host
        devices, which :func:`jaxregolith.cpu_devices` makes, one per core.
    """

    dt: float
    box: Box
    cutoff: float
    skin: float
    features: Features = field(default_factory=Features)
    pair_blocks: int = 1
    wall_lists: bool = True
    wall_range: float = 0.0
    devices: int = 1
    pair_range: float | None = None

    def __post_init__(self):
        for name in ("dt", "cutoff", "skin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} = {v!r} must be a positive finite number (SI units)")
            object.__setattr__(self, name, float(v))
        if not (isinstance(self.pair_blocks, int) and 0 <= self.pair_blocks <= 64):
            raise InputError(f"pair_blocks = {self.pair_blocks!r} must be an integer in [0, 64] "
                             "(0: automatic)")
        if not (isinstance(self.wall_range, (int, float)) and math.isfinite(self.wall_range)
                and self.wall_range >= 0):
            raise InputError(f"wall_range = {self.wall_range!r} must be a finite number >= 0 [m]")
        object.__setattr__(self, "wall_range", float(self.wall_range))
        if self.pair_range is not None:
            if not (isinstance(self.pair_range, (int, float)) and math.isfinite(self.pair_range)
                    and 0 <= self.pair_range < self.cutoff):
                raise InputError(f"pair_range = {self.pair_range!r} must be a finite number in "
                                 f"[0, cutoff = {self.cutoff:g}) [m], or None")
            object.__setattr__(self, "pair_range", float(self.pair_range))
        object.__setattr__(self, "wall_lists", bool(self.wall_lists))
        if not (isinstance(self.devices, int) and self.devices >= 1):
            raise InputError(f"devices = {self.devices!r} must be an integer >= 1")
        neighbors.cell_grid(self.box, self.list_cutoff)  # raises for too small periodic boxes

    @property
    def list_cutoff(self) -> float:
        return self.cutoff + self.skin

    @property
    def pair_margin(self) -> float | None:
        """What a listed pair's centres may be apart beyond r_i + r_j [m]: skin + pair_range
        (None: the list uses :attr:`list_cutoff` for every pair)."""
        return None if self.pair_range is None else self.skin + self.pair_range

    @property
    def wall_margin(self) -> float:
        """Gap [m] under which a particle is put on a wall's list: skin + wall_range."""
        return self.skin + self.wall_range


def make_config(dt, box: Box, radius, params: DEMParams, *, rolling="none", cohesion="none",
                friction=True, damping=True, skin=None, check_dt=True,
                pair_blocks=None, wall_lists=True, devices=None,
                wall_rolling_torque=False) -> DEMConfig:
    """Build a :class:`DEMConfig` from concrete radii and parameters.

    The cut-off is 2 R_max (+ the largest JKR range with ``cohesion="jkr"``); the default skin
    is 5% of the largest diameter (chosen by measurement on the benchmark's settled bed of 10k
    spheres, float32, 1000 steps: skin 3% / 5% / 10% of d gave 4.6 / 4.6 / 6.7 CPU s with
    11 / 6 / 3 rebuilds; the list shrinks 34k -> 27k pairs and fewer candidates per cell are
    tested, which outweighs the extra rebuilds; fast flows rebuild more often, pass ``skin``
    then). ``dt`` is checked against the Rayleigh bound
    (:func:`check_timestep`) unless ``check_dt`` is False. ``pair_blocks``: the pair list's
    blocks (:class:`DEMConfig`); default on a CPU backend 0, automatic (one block per
    ~6,400 pair slots, at most 4: :func:`neighbors.auto_blocks`), and 1 on an accelerator,
    where one large kernel is best. ``wall_lists``: walls with a ``travel`` bound test only the
    particles within reach (:class:`DEMConfig`). ``devices``: how many local devices share the
    particle--particle force loop (:class:`DEMConfig`); default: all of a CPU backend's
    devices (one unless the process asked XLA for more, :func:`jaxregolith.cpu_devices`), 1 on
    an accelerator. ``wall_rolling_torque``: :class:`~.contact.Features` (default False, as
    EDEM and LIGGGHTS: a wall's torque leaves out its contacts' rolling torques).
    """
    features = Features(friction=bool(friction), damping=bool(damping), rolling=rolling,
                        cohesion=cohesion, wall_rolling_torque=bool(wall_rolling_torque))
    radius = np.asarray(radius, np.float64)
    r_max = float(radius.max())
    check_range("radius", radius, 0.0, 10.0, unit="m", lo_open=True)
    cutoff = 2.0 * r_max
    if cohesion == "jkr":
        gamma = float(np.max(np.asarray(params.pp.surface_energy)))
        if not gamma > 0:
            raise InputError(
                f"pp.surface_energy = {gamma:g} J/m^2 must be > 0 with cohesion='jkr' "
                "(use cohesion='none' for no cohesion)"
            )
        e_star, _ = effective_moduli(params.particle, params.particle)
        r_star = 0.5 * r_max
        a0 = float(jkr_scale(r_star, float(e_star), gamma))
        cutoff += 1.01 * abs(JKR_D_CRIT) * a0**2 / r_star
    wall_range = 0.0
    if cohesion == "jkr":
        for wm in params.walls.values():  # particle--wall: R* = R, largest for R_max
            g_w = float(np.max(np.asarray(wm.interaction.surface_energy)))
            if g_w > 0:
                e_w, _ = effective_moduli(params.particle, wm.elastic)
                a_w = float(jkr_scale(r_max, float(e_w), g_w))
                wall_range = max(wall_range, 1.01 * abs(JKR_D_CRIT) * a_w**2 / r_max)
    skin = 0.1 * r_max if skin is None else float(skin)
    if pair_blocks is None:
        pair_blocks = 0 if jax.default_backend() == "cpu" else 1
    if devices is None:
        devices = jax.local_device_count() if jax.default_backend() == "cpu" else 1
    if not (isinstance(devices, int) and 1 <= devices <= jax.local_device_count()):
        raise InputError(f"devices = {devices!r} must be an integer from 1 to the "
                         f"{jax.local_device_count()} local devices")
    cfg = DEMConfig(dt=dt, box=box, cutoff=cutoff, skin=skin, features=features,
                    pair_blocks=pair_blocks, wall_lists=wall_lists, wall_range=wall_range,
                    devices=devices, pair_range=cutoff - 2.0 * r_max)
    if check_dt:
        check_timestep(dt, params, radius)
    return cfg


def rayleigh_time(radius, density, shear_modulus, poisson_ratio):
    """Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s]."""
    return math.pi * radius * jnp.sqrt(density / shear_modulus) / (0.1631 * poisson_ratio + 0.8766)


def hertz_contact_time(r_star, m_star, e_star, v):
    """Duration of an undamped Hertz impact at relative speed v [s] (exact integral).

    t = 2 (delta_max / v) * (2/5) B(2/5, 1/2) with delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^{2/5};
    equals 2.868 (m*^2 / (R* E*^2 v))^{1/5}.
    """
    beta_fn = math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
    d_max = (15.0 * m_star * v**2 / (16.0 * e_star * jnp.sqrt(r_star))) ** 0.4
    return 2.0 * d_max / v * 0.4 * beta_fn


def suggest_timestep(params: DEMParams, radius, fraction: float = DEFAULT_DT_FRACTION) -> float:
    """``fraction`` (default 20%) of the Rayleigh time of the smallest particle [s]."""
    r_min = float(np.min(np.asarray(radius)))
    t_r = rayleigh_time(r_min, float(params.density), float(params.particle.shear_modulus),
                        float(params.particle.poisson_ratio))
    return float(fraction * t_r)


def check_timestep(dt, params: DEMParams, radius, max_fraction: float = MAX_DT_FRACTION) -> None:
    """Raise InputError if dt exceeds ``max_fraction`` of the smallest particle's Rayleigh time.

    Skipped for traced parameters (inside ``jit``/``grad``).
    """
    if not (is_concrete(params) and is_concrete(radius)):
        return
    t_r = suggest_timestep(params, radius, 1.0)
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt = {dt!r} s must be a positive finite number")
    if dt > max_fraction * t_r:
        raise InputError(
            f"dt = {dt:g} s exceeds the stability bound {max_fraction:g} x Rayleigh time = "
            f"{max_fraction * t_r:g} s (T_R = {t_r:g} s for the smallest particle); use dt <= "
            f"{max_fraction * t_r:g} s, e.g. suggest_timestep() = {DEFAULT_DT_FRACTION * t_r:g} s"
        )

