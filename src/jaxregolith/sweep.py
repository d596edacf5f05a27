"""Batched parameter sweeps of the analytic engine: one jit-compiled, vmapped call for a whole batch
of parameter sets, optionally sharded over all local devices.

A *batch* is a :class:`Cases` pytree: a :class:`~jaxregolith.params.Soil`, a
:class:`~jaxregolith.params.Tool` and an :class:`~jaxregolith.params.Operation` whose leaves all
have shape ``(B,)``, one entry per parameter set. Build it with :func:`grid` (Cartesian product of
value lists, SI units and radians) or :func:`stack` (an explicit list of parameter sets), then::

    cases = sweep.grid(params.soil_preset("medium"), params.shovel_preset(), op,
                       entry_angle=np.radians([25, 30, 35]), gravity=[9.8, 1.633])
    result = sweep.evaluate(ModelConfig(), cases, n_points=201)        # (B=6, 201) curves
    result.summary.peak_torque                                          # (6,)

Every curve uses the rake law and failure-angle rule of its :class:`ModelConfig` (default: the
entry rake law, beta = alpha; see :mod:`jaxregolith.excavation.kinematics`).

Compilation: :func:`evaluate` jit-compiles once per (config, n_points, batch shape, dtype,
sharding); a second call with the same shapes reuses the compiled program.

Sharding: ``evaluate(..., shard=True)`` pads the batch (by repeating its last parameter set) to a
multiple of the local device count, places it with a :class:`jax.sharding.NamedSharding` over a
1-D mesh ``('batch',)``, and runs the same program SPMD; the results are trimmed back to ``B``
(when ``B`` is already a multiple, or with ``trim=False``, they stay sharded across the devices).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields, replace
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith.excavation import (
    DEFAULT_POINTS,
    ModelConfig,
    Response,
    Summary,
    check_inputs,
    summarize,
    torque_curve,
)
from jaxregolith.params import Operation, Soil, Tool
from jaxregolith.errors import InputError

__all__ = [
    "Cases",
    "SweepResult",
    "GRID_AXES",
    "grid",
    "stack",
    "evaluate",
    "batch_mesh",
    "shard_cases",
]

# Axes :func:`grid` accepts, and which pytree field each one sets.
GRID_AXES = {
    "cohesion": ("soil", "cohesion"),
    "friction_angle": ("soil", "friction_angle"),
    "density": ("soil", "density"),
    "external_friction_angle": ("soil", "external_friction_angle"),
    "adhesion": ("soil", "adhesion"),
    "surcharge": ("soil", "surcharge"),
    "width": ("tool", "width"),
    "length": ("tool", "length"),
    "radius": ("tool", "radius"),
    "entry_angle": ("operation", "entry_angle"),
    "angular_speed": ("operation", "angular_speed"),
    "gravity": ("operation", "gravity"),
}


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Cases:
    """A batch of ``B`` parameter sets: every leaf of ``soil``, ``tool`` and ``operation`` has
    shape ``(B,)`` (SI units, radians)."""

    soil: Soil
    tool: Tool
    operation: Operation

    @property
    def size(self) -> int:
        return int(jnp.shape(self.operation.entry_angle)[0])

    def take(self, index) -> "Cases":
        """The parameter set(s) at ``index`` (an int gives scalar leaves)."""
        return jax.tree_util.tree_map(lambda x: x[index], self)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SweepResult:
    """Curves (:class:`~jaxregolith.excavation.Response`, arrays ``(B, n_points)``) and their
    summaries (:class:`~jaxregolith.excavation.Summary`, arrays ``(B,)``)."""

    curves: Response
    summary: Summary


def _dtype_of(*trees):
    """The leaves' common float dtype; Python floats are weakly typed (they follow the arrays)."""
    leaves = [x for t in trees for x in jax.tree_util.tree_leaves(t)]
    dtype = jnp.result_type(*leaves) if leaves else jnp.float64
    return jax.dtypes.canonicalize_dtype(dtype)


def stack(sets: Sequence[tuple[Soil, Tool, Operation]], dtype=None) -> Cases:
    """A batch from an explicit list of ``(soil, tool, operation)`` with scalar leaves.

    ``dtype``: the batch's float dtype (default: the inputs' common dtype)."""
    if not sets:
        raise InputError("a sweep needs at least one parameter set (got an empty list)")
    dtype = dtype or _dtype_of(*sets)
    soils, tools, ops = zip(*sets)

    def stk(objs):
        return jax.tree_util.tree_map(
            lambda *xs: jnp.stack([jnp.asarray(x, dtype) for x in xs]), *objs
        )

    return Cases(soil=stk(soils), tool=stk(tools), operation=stk(ops))


def grid(
    soil: Soil | Sequence[Soil],
    tool: Tool,
    operation: Operation,
    *,
    dtype=None,
    **axes,
) -> Cases:
    """Cartesian product of parameter values, as a flat batch.

    Args:
      soil: the base soil, or a sequence of soils (e.g. presets: then the soils are the first,
        slowest-varying axis of the grid).
      tool, operation: the base tool and operation (scalar leaves).
      dtype: float dtype of the batch (default: the inputs' common dtype).
      **axes: ``name=values`` for any name in :data:`GRID_AXES` (SI units, angles in radians),
        each a 1-D sequence; an axis given overrides that field of every base set. Axes vary in
        the order given, the last fastest (``itertools.product`` order).

    Returns:
      :class:`Cases` with ``B = len(soils) * prod(len(values))`` parameter sets.
    """
    unknown = sorted(set(axes) - set(GRID_AXES))
    if unknown:
        raise InputError(
            f"unknown sweep axis {unknown[0]!r}; choose from {', '.join(GRID_AXES)}"
        )
    soils = [soil] if isinstance(soil, Soil) else list(soil)
    if not soils:
        raise InputError("a sweep needs at least one soil")
    values = {}
    for name, v in axes.items():
        arr = np.asarray(v, dtype=np.float64).reshape(-1)
        if arr.size == 0:
            raise InputError(f"sweep axis {name!r} has no values")
        values[name] = arr
    sets = []
    for s in soils:
        for combo in itertools.product(*values.values()):
            parts = {"soil": s, "tool": tool, "operation": operation}
            for name, value in zip(values, combo):
                group, field = GRID_AXES[name]
                parts[group] = replace(parts[group], **{field: float(value)})
            sets.append((parts["soil"], parts["tool"], parts["operation"]))
    dtype = dtype or _dtype_of(soils, tool, operation)
    return _stack_fast(sets, dtype)


def _stack_fast(sets, dtype) -> Cases:
    # Build each leaf with one NumPy array (a grid can hold 1e5+ sets).
    def column(group_index, cls):
        return cls(
            **{
                f.name: jnp.asarray(
                    np.array([float(getattr(s[group_index], f.name)) for s in sets]), dtype
                )
                for f in fields(cls)
            }
        )

    return Cases(soil=column(0, Soil), tool=column(1, Tool), operation=column(2, Operation))


def _evaluate_impl(config: ModelConfig, n_points: int, cases: Cases) -> SweepResult:
    def one(case: Cases) -> SweepResult:
        curve = torque_curve(config, case.soil, case.tool, case.operation, n_points)
        return SweepResult(curves=curve, summary=summarize(curve, case.soil, case.tool, case.operation))

    return jax.vmap(one)(cases)


_evaluate_jit = jax.jit(_evaluate_impl, static_argnums=(0, 1))


def batch_mesh(devices=None) -> jax.sharding.Mesh:
    """A 1-D mesh with axis name ``'batch'`` over ``devices`` (default: all local devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
    return jax.sharding.Mesh(np.array(devices), ("batch",))


def shard_cases(cases: Cases, mesh: jax.sharding.Mesh) -> tuple[Cases, int]:
    """Pad ``cases`` to a multiple of the mesh size (repeating the last set) and place it with a
    ``NamedSharding(mesh, P('batch'))``. Returns ``(sharded_cases, B)``, ``B`` the unpadded size."""
    n_dev = mesh.devices.size
    size = cases.size
    pad = (-size) % n_dev

    def pad_leaf(x):
        x = jnp.asarray(x)
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)], axis=0)
        return x

    padded = jax.tree_util.tree_map(pad_leaf, cases)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    return jax.device_put(padded, sharding), size


def evaluate(
    config: ModelConfig,
    cases: Cases,
    n_points: int = DEFAULT_POINTS,
    *,
    shard: bool = False,
    mesh: jax.sharding.Mesh | None = None,
    trim: bool = True,
    check: bool = True,
) -> SweepResult:
    """Torque curves and summaries of every parameter set in one compiled call.

    Args:
      config: :class:`~jaxregolith.excavation.ModelConfig` (static: model, failure-angle rule,
        rake law).
      cases: the batch, leaves of shape ``(B,)``.
      n_points: rotation angles per curve, evenly spaced on [-alpha, alpha] (static).
      shard: split the batch over ``mesh`` (default: all local devices), padding to a multiple
        of the device count.
      mesh: a 1-D mesh with axis ``'batch'`` (see :func:`batch_mesh`); implies ``shard``.
      trim: when sharding pads the batch, cut the results back to ``B`` (the cut arrays are no
        longer split evenly, so JAX gathers them). ``trim=False`` returns the padded batch, still
        sharded over the mesh; its rows from ``B`` on repeat the last parameter set.
      check: with concrete inputs, first raise ``ValueError`` for any parameter set outside the
        documented domain (:func:`jaxregolith.excavation.check_inputs`, vectorised over the
        batch). With ``check=False`` such sets give NaN, with zero gradient.

    Returns:
      :class:`SweepResult`: curves ``(B, n_points)``, summaries ``(B,)``.
    """
    if n_points < 2:
        raise InputError(f"n_points = {n_points} is outside the valid range [2, inf)")
    if check:
        check_inputs(config, cases.soil, cases.tool, cases.operation)
    if mesh is None and not shard:
        return _evaluate_jit(config, n_points, cases)
    mesh = mesh or batch_mesh()
    sharded, size = shard_cases(cases, mesh)
    out = _evaluate_jit(config, n_points, sharded)
    if trim and sharded.size != size:
        out = jax.tree_util.tree_map(lambda x: x[:size], out)
    return out
