"""The particle engine: a differentiable sphere DEM (Hertz--Mindlin, JKR, rolling friction).

Pure functions over pytrees; static configuration (:class:`DEMConfig`: dt, box, cut-off, skin,
which laws are on) is kept apart from the differentiable parameters (:class:`DEMParams`:
moduli, Poisson ratios, restitution, friction, rolling friction, surface energy, density,
gravity; per particle--particle and per particle--wall pair).

Typical use::

    from jaxregolith import dem
    params = dem.table5_params(2900.0, gravity="moon")
    parts = dem.make_particles(pos, radius=1.5e-3)
    box = dem.Box(lo=(0, 0, 0), hi=(0.07, 0.07, 0.05), periodic=(True, True, False))
    cfg = dem.make_config(1.5e-5, box, parts.radius, params, rolling="cdt")
    walls = (dem.floor(0.0),)
    state = dem.init_state(parts, params, cfg, walls)
    result = dem.simulate(state, params, cfg, walls, n_steps=10_000, progress=True)
    # differentiable: dem.rollout(state, params, cfg, walls, n_steps, checkpoint_every=k)
    # go on in other laws or another dtype, keeping the contact springs:
    # state2 = dem.reconfigure(result.state, params2, cfg2, walls)

Layouts: particle arrays are [N, 3] (user-facing); per-pair and per-wall-slot contact histories
are stored component-first, [3, P] and [3, N, S], because the pair kernel works on structure-of-
arrays vectors (see :mod:`.contact`).

Several cores: ``jaxregolith.cpu_devices()`` before JAX's first computation makes one XLA host
device per core (the command line does it), and :func:`make_config` then shares the
particle--particle force loop of lists of at least ``neighbors.SHARD_MIN_SLOTS`` slots over them
(``DEMConfig.devices``, :func:`pair_shards`; a ``shard_map`` whose force sums are added over the
devices). Runs on different device counts agree to round-off, which a granular flow amplifies:
``JAXREGOLITH_CPU_DEVICES=1`` reproduces a one-device run.

Modules: :mod:`.materials` (parameters, Table 5 preset), :mod:`.contact` (pure pair laws),
:mod:`.state`, :mod:`.neighbors` (cell list, half pair list, overflow) and :mod:`.wall_lists`,
:mod:`.boundaries` (box, minimum image, walls), :mod:`.config` (static configuration, time
step), :mod:`.forces` (pair loop, walls), :mod:`.integrate` (step, rollouts: the pure core),
:mod:`.driver` (chunked runs, overflow and divergence handling, progress, checkpoints),
:mod:`.validate` (the analytic validation cases). Tool bodies are built by the scenes that use
them (the paper's shovel: :mod:`jaxregolith.scenes.shovel_body`).

Extension points (for the excavation test bed)
----------------------------------------------
(a) **Walls and rigid bodies.** Anything with the members of :class:`Wall` can be passed in the
    ``walls`` tuple: ``n_slots`` (static int), ``material`` (static key into
    ``params.walls``), ``torque_center`` ([3] array) and a pure
    ``contacts(pos [N,3], radius [N], t) -> WallContact`` returning, for every particle, ``S``
    slots of unit normal (particle -> wall), overlap, contact point, wall velocity and angular
    velocity at the point, and a validity mask. The engine runs those slots through the same
    pair laws as particle--particle contacts (:func:`contact.contact_law`), keeps a Mindlin and
    an EPSD history per particle and slot (``DEMState.wall_tangential[w]``, reset when the slot
    is not in contact), and reports the force and torque (about ``torque_center``) the wall
    receives. :class:`Plane` is implemented exactly this way; a triangle mesh with a prescribed
    rigid motion is a pytree whose ``contacts`` computes the closest point on (the nearest ``S``)
    triangles at time ``t`` -- keep the slot -> triangle assignment stable while a contact lasts,
    or its tangential history is attributed to a different triangle. A wall that bounds its
    motion (``travel``: :class:`Plane`, plates, tools of revolution) and has no
    ``candidates`` of its own is tested only against the particles the engine lists near it,
    with the pairs (:func:`neighbors.listed_walls`; ``make_config(wall_lists=False)``: all).
(b) **Frozen particles.** ``Particles.mobile`` [N] bool: frozen particles are not integrated
    (position and velocity kept), get no gravity and no wall contacts, still exert contacts on
    mobile neighbours, and frozen--frozen pairs are never put in the pair list (nor do they
    trigger rebuilds).
(c) **Per-step outputs.** :func:`rollout` returns a :class:`StepOutput` stacked over steps:
    ``wall_force`` [steps, W, 3], ``wall_torque`` [steps, W, 3] (one row per entry of
    ``walls``, e.g. floor and tool), ``n_contacts``, ``max_overlap``; :func:`simulate` returns
    them as numpy arrays.
"""

from jaxregolith._xla import compiler_options, cpu_devices
from jaxregolith.dem.boundaries import Box, Plane, Wall, WallContact, floor, minimum_image
from jaxregolith.dem.config import (
    DEFAULT_DT_FRACTION,
    MAX_DT_FRACTION,
    DEMConfig,
    check_timestep,
    hertz_contact_time,
    make_config,
    rayleigh_time,
    suggest_timestep,
)
from jaxregolith.dem.contact import Features, contact_law
from jaxregolith.dem.driver import (
    DEMDivergenceError,
    SimulationResult,
    load_state,
    rollout_jit,
    save_state,
    simulate,
)
from jaxregolith.dem.forces import StepOutput, compute_forces, pair_shards
from jaxregolith.dem.integrate import energy, init_state, reconfigure, rollout, step
from jaxregolith.dem.materials import (
    DEMParams,
    Elastic,
    Interaction,
    PairMaterial,
    WallMaterial,
    effective_moduli,
    pair_material,
    table5_params,
)
from jaxregolith.dem.state import DEMState, PairList, Particles, make_particles, mass_and_inertia, sort_by_cell

__all__ = [
    "Box", "Plane", "Wall", "WallContact", "floor", "minimum_image",
    "Features", "contact_law",
    "DEFAULT_DT_FRACTION", "MAX_DT_FRACTION", "DEMConfig", "DEMDivergenceError",
    "SimulationResult", "StepOutput", "check_timestep", "compute_forces", "energy",
    "hertz_contact_time", "init_state", "load_state", "make_config", "pair_shards",
    "rayleigh_time",
    "reconfigure", "rollout", "rollout_jit",
    "save_state", "simulate", "step", "suggest_timestep",
    "DEMParams", "Elastic", "Interaction", "PairMaterial", "WallMaterial", "effective_moduli",
    "pair_material", "table5_params",
    "DEMState", "PairList", "Particles", "make_particles", "mass_and_inertia", "sort_by_cell",
    "compiler_options",
    "cpu_devices",
]
