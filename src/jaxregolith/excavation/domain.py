"""Where the analytic models apply: the wedge formulas' domain, the tool's geometry, the paper's tests.

Three nested limits, from the mathematical to the experimental:

1. **The wedge formulas' domain** (Eqs 1-6 are defined): rake 0 < beta < 90 deg, failure angle
   0.5 < rho < 89.5 deg, wedge angle eta = beta + phi + rho + delta < 180 deg - 0.5 deg
   (:data:`ANGLE_MARGIN`). Concrete input outside raises (:func:`~jaxregolith.excavation.check_inputs`);
   traced input gives NaN with zero gradient. :func:`max_friction_angle` is the largest friction
   angle inside it for a sweep.
2. **The tool's geometry**: the wedge picture is a plate of length l cutting a layer of depth d
   and pushing a wedge up to the surface in front of it. The plate spans radii L - l ... L of the
   arm; at the sweep's deepest point (theta = 0) its upper end lies at depth
   d_max - l = L (1 - cos alpha) - l. Once d_max > l the whole plate is below the surface and
   the arm itself digs, which no model here describes. So alpha <= arccos(1 - l/L)
   (:func:`max_entry_angle`; 72.98 deg for the paper's shovel, w = 0.04, l = 0.145, L = 0.205 m).
   :func:`check_geometry` raises beyond it (the command line and the curve loader call it; the
   library's model functions do not, they are the formulas).
3. **The paper's tests** (Table 1): digging (entry) angle 20-40 deg, tool depth 0-0.05 m (for
   the paper's shovel the same limit: d_max(40 deg) = 48 mm). Outside them the model is
   extrapolated: :func:`extrapolation_notes` says so (a warning, not an error).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from jaxregolith import params
from jaxregolith._validate import is_concrete
from jaxregolith.errors import InputError
from jaxregolith.excavation._safe import ANGLE_MARGIN

if TYPE_CHECKING:  # annotations only (torque imports this module)
    from jaxregolith.excavation.torque import ModelConfig

__all__ = [
    "ANGLE_MARGIN",
    "check_inputs",
    "max_rake",
    "max_friction_angle",
    "max_entry_angle",
    "check_geometry",
    "paper_test_range",
    "extrapolation_notes",
]


def max_rake(config, entry_angle):
    """The largest rake angle beta [rad] of a sweep under ``config.rake_law``: alpha for the
    entry law, sqrt(alpha^2 + floor^2) for the geometric one (NumPy, any shape)."""
    alpha = np.asarray(entry_angle, np.float64)
    if config.rake_law == "entry":
        return alpha
    return np.hypot(alpha, math.radians(config.rake_floor_deg))


def max_friction_angle(config, entry_angle, external_friction_angle, clearance: float = 0.0):
    """The largest friction angle phi [rad] that keeps the wedge angle of a whole sweep below
    180 deg - :data:`ANGLE_MARGIN` - ``clearance`` [rad] (the bound
    :func:`~jaxregolith.excavation.check_inputs` enforces, for ``clearance = 0``).

    eta = beta_max + phi + rho(phi) + delta with rho = 45 + phi/2 (``"paper"``), 45 - phi/2
    (``"passive"``), or, for ``"critical"``, the 2 deg the angle search needs at least. NumPy,
    broadcasting over arrays of entry angles and deltas.
    """
    room = (
        math.pi
        - ANGLE_MARGIN
        - clearance
        - max_rake(config, entry_angle)
        - np.asarray(external_friction_angle, np.float64)
    )
    if config.failure_angle == "paper":
        return (room - math.pi / 4) / 1.5
    if config.failure_angle == "passive":
        return (room - math.pi / 4) / 0.5
    return room - 4.0 * ANGLE_MARGIN


def max_entry_angle(tool) -> float:
    """The largest entry angle [rad] at which the tool's plate still reaches the surface at the
    sweep's deepest point: L (1 - cos alpha) <= l, i.e. alpha <= arccos(1 - l/L) (90 deg when
    l >= L: then every entry angle the formulas accept is within the geometry)."""
    ratio = 1.0 - float(tool.length) / float(tool.radius)
    return math.acos(max(ratio, 0.0))


def check_geometry(tool, entry_angle, *, name: str = "entry_angle") -> None:
    """Raise :class:`~jaxregolith.errors.InputError` when a concrete entry angle [rad] (scalar or
    array) cuts deeper than the tool's plate: L (1 - cos alpha) > l (see the module docstring).
    ``name`` is how the message calls the entry angle (e.g. the command-line option)."""
    alpha = np.asarray(entry_angle, np.float64)
    limit = max_entry_angle(tool)
    bad = alpha > limit * (1.0 + 1e-12)
    if np.any(bad):
        a = float(alpha[bad].flat[0]) if alpha.ndim else float(alpha)
        depth = float(tool.radius) * (1.0 - math.cos(a))
        err = InputError(
            f"{name} {math.degrees(a):g} deg cuts {1e3 * depth:.0f} mm deep at the lowest point "
            f"(L (1 - cos alpha), L = {float(tool.radius):g} m), deeper than the shovel's plate "
            f"(l = {1e3 * float(tool.length):.0f} mm): the whole plate would be below the surface "
            "and the arm would dig, which the wedge models do not describe; the tool's geometry "
            f"allows entry angles up to {math.degrees(limit):.2f} deg (the paper tested "
            f"{_deg_range()} deg)",
            parameter=name, value=math.degrees(a),
            valid_range=f"(0, {math.degrees(limit):.2f}] deg",
        )
        raise err


def paper_test_range() -> dict[str, tuple[float, float]]:
    """The paper's test ranges from Table 1 (``data/tables``): ``entry_angle_deg`` (the digging
    angle, which the entry rake law equates with alpha) and ``depth_m``."""
    rows = {r["quantity"]: r for r in params.read_table("table1_model_parameters")}
    out = {}
    for key, quantity in (("entry_angle_deg", "digging_angle"), ("depth_m", "tool_depth")):
        out[key] = (float(rows[quantity]["value_min"]), float(rows[quantity]["value_max"]))
    return out


def _deg_range() -> str:
    lo, hi = paper_test_range()["entry_angle_deg"]
    return f"{lo:g}-{hi:g}"


def extrapolation_notes(tool, entry_angle) -> list[str]:
    """Plain-text notes for a concrete entry angle [rad] outside the paper's tested range
    (entry angle, or the deepest cut L (1 - cos alpha) beyond Table 1's depth range); empty
    inside it. The model still applies there (geometry permitting), but is extrapolated."""
    rng = paper_test_range()
    a_lo, a_hi = rng["entry_angle_deg"]
    d_hi = rng["depth_m"][1]
    out = []
    for a in sorted({float(x) for x in np.atleast_1d(np.asarray(entry_angle, np.float64))}):
        deg = math.degrees(a)
        depth = float(tool.radius) * (1.0 - math.cos(a))
        parts = []
        if not a_lo - 1e-9 <= deg <= a_hi + 1e-9:
            parts.append(f"outside the paper's tested entry angles {a_lo:g}-{a_hi:g} deg")
        if depth > d_hi * (1 + 1e-9):
            parts.append(
                f"its deepest cut {1e3 * depth:.0f} mm is beyond the tested depths "
                f"(0-{1e3 * d_hi:.0f} mm)"
            )
        if parts:
            out.append(
                f"entry angle {deg:g} deg is " + "; ".join(parts) + ": the model is extrapolated"
            )
    return out


def check_inputs(config: ModelConfig, soil, tool, operation, *, names=None) -> None:
    """Raise ``ValueError`` naming the parameter, its value and the valid range, for concrete
    inputs outside the documented domain. Traced inputs are not checked (see ``response``).

    Domain: each pytree's own ranges (``Soil.validate`` etc.), entry angle in (0, 90) deg, and a
    wedge angle eta = beta + phi + rho + delta below 180 deg - 0.5 deg over the whole sweep, with
    the largest rake of ``config.rake_law`` (entry: alpha; geometric: sqrt(alpha^2 + floor^2)).
    Leaves may be arrays (a batch): every entry is checked. ``names`` maps parameter names
    (``entry_angle``, ``friction_angle``, ``external_friction_angle``) to what the messages about
    combinations should call them (e.g. the command-line options); single out-of-range values
    carry ``parameter``, ``value`` and ``valid_range`` (:class:`~jaxregolith.errors.InputError`) for the same purpose.

    The raised error is an :class:`~jaxregolith.errors.InputError` (a ``ValueError``).
    """
    soil.validate()
    tool.validate()
    operation.validate()
    if not is_concrete((soil, operation)):
        return
    call = {"entry_angle": "the entry angle", "friction_angle": "friction_angle",
            "external_friction_angle": "external_friction_angle", **(names or {})}
    alpha = np.asarray(operation.entry_angle, np.float64)
    phi = np.asarray(soil.friction_angle, np.float64)
    delta = np.asarray(soil.external_friction_angle, np.float64)
    beta_max = max_rake(config, alpha)
    limit = math.pi - ANGLE_MARGIN
    if config.failure_angle == "paper":
        rho = 0.25 * math.pi + 0.5 * phi
        what = "rake + 1.5 * friction_angle + external_friction_angle + 45 deg"
    elif config.failure_angle == "passive":
        rho = 0.25 * math.pi - 0.5 * phi
        what = "rake + 0.5 * friction_angle + external_friction_angle + 45 deg"
    else:
        rho = 4.0 * ANGLE_MARGIN  # the smallest angle the critical search needs room for
        what = "rake + friction_angle + external_friction_angle (+ 2 deg bracket)"
    eta = beta_max + phi + rho + delta
    if np.any(eta >= limit):
        worst = float(np.max(eta))
        raise InputError(
            f"wedge angle eta = {what} = {math.degrees(worst):.2f} deg is outside the valid range "
            f"(0, {math.degrees(limit):.1f}) deg: reduce {call['entry_angle']}, "
            f"{call['friction_angle']} or {call['external_friction_angle']}"
        )
    if np.any(beta_max >= 0.5 * math.pi):
        # The rake must stay below 90 deg at every point. With the entry law beta = alpha (and
        # Operation.validate already requires alpha < 90 deg); the geometric law's
        # sqrt(alpha^2 + floor^2) reaches 90 deg before alpha does.
        worst = float(np.max(alpha))
        limit_deg = math.degrees(math.sqrt((0.5 * math.pi) ** 2 - math.radians(
            config.rake_floor_deg if config.rake_law == "geometric" else 0.0) ** 2))
        err = InputError(
            f"entry_angle = {math.degrees(worst):g} deg is outside the valid range "
            f"(0, {limit_deg:.4g}) deg for the {config.rake_law} rake law (the rake angle must "
            "stay below 90 deg)",
            parameter="entry_angle", value=math.degrees(worst),
            valid_range=f"(0, {limit_deg:.4g}) deg (the {config.rake_law} rake law)",
        )
        raise err
