"""Torque curves as fitting data: one measured sweep, and several stacked for a joint fit.

A :class:`TorqueCurve` holds one sweep in the library's units (radians, SI): the rotation angles
``theta`` [rad], the measured torque [N m], and the operation it was measured under (entry angle,
angular speed, gravity) and the tool. A :class:`CurveSet` stacks ``m`` curves of possibly
different lengths into padded ``(m, n_max)`` arrays with a 0/1 ``mask`` so that a fit over several
curves (different entry angles, soil states, gravities) is one array program: no Python loop over
curves or samples runs inside the fit.

Curves are read from the torque-curve CSV format of :mod:`jaxregolith.io.torque_csv` (the files
``jaxregolith predict --csv`` writes) by :func:`load_curves`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxregolith import params
from jaxregolith.excavation import check_geometry, kinematics
from jaxregolith.io.torque_csv import TorqueCurveFile, read_torque_csv
from jaxregolith.errors import InputError

__all__ = [
    "TorqueCurve",
    "CurveSet",
    "curve_from_file",
    "load_curves",
    "stack_curves",
    "curve_labels",
]


def _f64():
    return jax.dtypes.canonicalize_dtype(jnp.float64)


@dataclass(frozen=True)
class TorqueCurve:
    """One torque curve, in library units (NumPy float64 arrays; radians).

    Attributes:
      theta: rotation angles [rad], shape ``(n,)``.
      torque: measured drive torque [N m], shape ``(n,)``.
      entry_angle: entry angle alpha [rad].
      gravity: g [m/s^2].
      angular_speed: omega [rad/s].
      tool: the shovel (:class:`jaxregolith.params.Tool`, float leaves).
      external_friction_angle: soil-tool friction delta [rad] the curve states (or Table 1's).
      truth: soil parameters the curve was made with, if the file states them (library units:
        ``cohesion`` Pa, ``friction_angle`` rad, ``density`` kg/m^3, ``adhesion`` Pa,
        ``surcharge`` kg/m^2); empty for measured data. A fit holds a parameter it does not fit
        at this value when the files agree (:mod:`jaxregolith.calibrate.fixed`).
      label: a short name (the file name, or what the caller gives).
      source: provenance (the file's ``source`` metadata: ``synthetic``, ``ground-test``,
        ``model:paper``, ...; empty if not stated).
      path: the file it was read from (empty if none).
    """

    theta: np.ndarray
    torque: np.ndarray
    entry_angle: float
    gravity: float
    angular_speed: float
    tool: params.Tool
    external_friction_angle: float
    truth: dict
    label: str = ""
    source: str = ""
    path: str = ""

    def __post_init__(self):
        theta = np.asarray(self.theta, np.float64)
        torque = np.asarray(self.torque, np.float64)
        if theta.ndim != 1 or theta.shape != torque.shape:
            raise InputError(
                f"curve {self.label!r}: theta and torque must be 1-D of one length, got shapes "
                f"{theta.shape} and {torque.shape}"
            )
        if theta.size == 0:
            raise InputError(f"curve {self.label!r} has no samples")
        for name, arr in (("theta", theta), ("torque", torque)):
            if not np.all(np.isfinite(arr)):
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise InputError(f"curve {self.label!r}: {name}[{i}] = {arr[i]} is not finite")
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "torque", torque)
        params.Operation(self.entry_angle, self.angular_speed, self.gravity).validate()
        self.tool.validate()

    @property
    def n(self) -> int:
        return int(self.theta.size)

    @property
    def operation(self) -> params.Operation:
        return params.Operation(
            entry_angle=self.entry_angle, angular_speed=self.angular_speed, gravity=self.gravity
        )


def curve_from_file(f: TorqueCurveFile, label: str | None = None) -> TorqueCurve:
    """Convert a parsed torque-curve file (degrees, as stored) to a :class:`TorqueCurve`."""
    md = f.metadata
    default_tool = params.shovel_preset()
    tool = params.Tool(
        width=float(md.get("tool_width_m", float(default_tool.width))),
        length=float(md.get("tool_length_m", float(default_tool.length))),
        radius=float(md.get("tool_radius_m", float(default_tool.radius))),
    )
    delta_deg = md.get(
        "external_friction_angle_deg",
        math.degrees(float(params.soil_preset("medium").external_friction_angle)),
    )
    truth = {}
    for name, key in (("cohesion", "cohesion_Pa"), ("friction_angle", "friction_angle_deg"),
                      ("density", "density_kg_m3"), ("adhesion", "adhesion_Pa"),
                      ("surcharge", "surcharge_kg_m2")):
        if key in md:
            truth[name] = math.radians(md[key]) if name == "friction_angle" else md[key]
    where = f"{f.path}" if f.path is not None else "torque curve"
    try:
        curve = TorqueCurve(
            theta=np.radians(f.rotation_deg),
            torque=f.torque_Nm,
            entry_angle=math.radians(md["entry_angle_deg"]),
            gravity=float(md["gravity_m_s2"]),
            angular_speed=math.radians(md.get("angular_speed_deg_s", 10.0)),
            tool=tool,
            external_friction_angle=math.radians(delta_deg),
            truth=truth,
            label=label if label is not None else (f.path.name if f.path is not None else ""),
            source=f.text.get("source", ""),
            path=str(f.path) if f.path is not None else "",
        )
        # The wedge models describe a plate cutting in front of it: not a curve whose sweep
        # buries the whole plate (see jaxregolith.excavation.domain).
        check_geometry(tool, curve.entry_angle, name="entry_angle_deg =")
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from None
    return curve


def load_curves(paths: Sequence[str | Path]) -> list[TorqueCurve]:
    """Read torque-curve CSV files (schema 1 of :mod:`jaxregolith.io.torque_csv`).

    Raises :class:`~jaxregolith.io.torque_csv.TorqueCurveFormatError` (an ``InputError``, so a
    ``ValueError``) naming the file, line and column of anything malformed; ``InputError`` if no
    path is given, or if one file is given twice (by two names, or as two copies with the same
    content): it would count twice in the fit, doubling its weight.
    """
    if len(paths) == 0:
        raise InputError("no torque-curve files given")
    files = [read_torque_csv(p) for p in paths]
    _refuse_duplicates([Path(p) for p in paths])
    return [curve_from_file(f) for f in files]


def _refuse_duplicates(paths: list[Path]) -> None:
    seen: dict[tuple, Path] = {}
    for p in paths:
        st = p.stat()
        for key in (("file", st.st_dev, st.st_ino), ("content", hashlib.sha256(p.read_bytes()).digest())):
            if key in seen:
                how = "the same file as" if key[0] == "file" else "a copy (same content) of"
                raise InputError(
                    f"torque-curve file {p} is {how} {seen[key]}: it would count twice and double "
                    "its weight in the fit; give each curve once"
                )
            seen[key] = p


def curve_labels(curves: Sequence[TorqueCurve]) -> list[str]:
    """A human label per curve: ``label (alpha = 30 deg, g = 9.8 m/s^2)``."""
    return [
        f"{c.label or f'curve {i}'} (alpha = {math.degrees(c.entry_angle):g} deg, "
        f"g = {c.gravity:g} m/s^2)"
        for i, c in enumerate(curves)
    ]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CurveSet:
    """``m`` curves stacked and padded to ``n_max`` samples (a pytree of arrays; jit/vmap-able).

    Attributes:
      theta, torque, mask: ``(m, n_max)``; ``mask`` is 1 on real samples and 0 on padding (padding
        has theta = 0 and torque = 0 and is excluded from every sum).
      entry_angle, gravity, angular_speed: ``(m,)`` [rad, m/s^2, rad/s].
      tool: :class:`~jaxregolith.params.Tool` with ``(m,)`` leaves.
      depth: ``(m, n_max)`` tool depth d(theta) [m] of each sample
        (:func:`jaxregolith.excavation.kinematics.depth`), computed once when stacking: it does not
        depend on the soil, so the fit's inner loop does not recompute it.
    """

    theta: jax.Array
    torque: jax.Array
    mask: jax.Array
    entry_angle: jax.Array
    gravity: jax.Array
    angular_speed: jax.Array
    tool: params.Tool
    depth: jax.Array

    @property
    def n_curves(self) -> int:
        return int(self.theta.shape[-2])

    @property
    def n_samples(self):
        """Number of real (unpadded) samples, summed over curves."""
        return jnp.sum(self.mask, axis=(-2, -1))

    def with_torque(self, torque) -> "CurveSet":
        """The same design with other torque values (e.g. noisy replicates, shape ``(m, n_max)``)."""
        return CurveSet(
            theta=self.theta,
            torque=jnp.asarray(torque, self.theta.dtype) * self.mask,
            mask=self.mask,
            entry_angle=self.entry_angle,
            gravity=self.gravity,
            angular_speed=self.angular_speed,
            tool=self.tool,
            depth=self.depth,
        )


def stack_curves(curves: Sequence[TorqueCurve], pad_to: int | None = None, dtype=None) -> CurveSet:
    """Stack curves into a padded :class:`CurveSet` (float64 when x64 is enabled).

    ``pad_to`` fixes ``n_max`` (so that data sets of different lengths share one compiled fit);
    it must be at least the longest curve.
    """
    if len(curves) == 0:
        raise InputError("no torque curves to fit")
    dtype = dtype or _f64()
    n_max = max(c.n for c in curves)
    if pad_to is not None:
        if pad_to < n_max:
            raise InputError(f"pad_to = {pad_to} is outside the valid range [{n_max}, inf)")
        n_max = pad_to
    m = len(curves)
    theta = np.zeros((m, n_max))
    torque = np.zeros((m, n_max))
    mask = np.zeros((m, n_max))
    for i, c in enumerate(curves):  # Python time, once per data set (not in the fit)
        theta[i, : c.n] = c.theta
        torque[i, : c.n] = c.torque
        mask[i, : c.n] = 1.0
    arr = lambda x: jnp.asarray(np.asarray(x, np.float64), dtype)  # noqa: E731
    alpha = arr([c.entry_angle for c in curves])
    radius = arr([float(c.tool.radius) for c in curves])
    depth = kinematics.depth(arr(theta), alpha[:, None], radius[:, None]) * arr(mask)
    return CurveSet(
        theta=arr(theta),
        torque=arr(torque),
        mask=arr(mask),
        entry_angle=arr([c.entry_angle for c in curves]),
        gravity=arr([c.gravity for c in curves]),
        angular_speed=arr([c.angular_speed for c in curves]),
        tool=params.Tool(
            width=arr([float(c.tool.width) for c in curves]),
            length=arr([float(c.tool.length) for c in curves]),
            radius=radius,
        ),
        depth=depth,
    )
