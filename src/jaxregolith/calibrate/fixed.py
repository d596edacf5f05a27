"""Where the values of the parameters that are *not* fitted come from, and saying so.

A fit holds every soil parameter it does not fit at a value, and a wrong one biases the fitted
ones without a word (a density from the wrong soil state moves the fitted cohesion). So each
non-fitted parameter of :data:`~jaxregolith.calibrate.problem.PARAMETERS` takes, in this order:

1. the value the user gives (``fixed=`` / ``--fixed``);
2. the value the curve files state in their metadata (``cohesion_Pa``, ``friction_angle_deg``,
   ``density_kg_m3``), when every file that states it agrees (to 1e-9 relative); files that
   disagree are an error naming them and their values;
3. the JLU-6 preset the user names (``soil=`` / ``--soil``);

and otherwise the fit stops with an error that says what to pass: there is no silent default.
Adhesion and surcharge (not in the paper's torque) follow the same order and default to 0.
Every value carries its source (:class:`FixedValue`), which the report prints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

from jaxregolith import params
from jaxregolith.errors import InputError

__all__ = ["FixedValue", "FIXABLE", "resolve_fixed"]

# Parameters a fit can hold fixed, with their display units, the file metadata key that states
# each and the Soil field it sets (friction_angle in degrees at the edges, radians inside).
FIXABLE = {
    "cohesion": ("Pa", "cohesion_Pa"),
    "friction_angle": ("deg", "friction_angle_deg"),
    "density": ("kg/m^3", "density_kg_m3"),
    "adhesion": ("Pa", "adhesion_Pa"),
    "surcharge": ("kg/m^2", "surcharge_kg_m2"),
}
_DEFAULT_ZERO = ("adhesion", "surcharge")

# How messages call the ways of giving a value (the command line passes its option names).
LIBRARY_NAMES = {"fixed": "fixed=", "soil": "soil=", "free": "free="}


@dataclass(frozen=True)
class FixedValue:
    """A non-fitted parameter's value in display units (Pa, deg, kg/m^3) and where it came from.

    ``source`` is ``"fixed"`` (given by the user), ``"metadata"`` (the curve files),
    ``"preset"`` (the named JLU-6 preset) or ``"default"`` (0, adhesion and surcharge only);
    ``detail`` says which files or preset, for the report."""

    name: str
    value: float
    source: str
    detail: str = ""

    def describe(self, names: Mapping[str, str] = LIBRARY_NAMES) -> str:
        """Where the value came from, in words (``names``: how to call ``fixed``/``soil``)."""
        if self.source == "fixed":
            return f"given with {names['fixed']}"
        if self.source == "metadata":
            return f"from the files' metadata: {self.detail}"
        if self.source == "preset":
            return f"from the preset {self.detail!r} ({names['soil']})"
        return "default 0, not in the paper's torque"


def _display(name: str, library_value: float) -> float:
    return math.degrees(library_value) if name == "friction_angle" else float(library_value)


def _stated(curves, name: str, unit: str, key: str) -> FixedValue | None:
    """The value every curve that states ``name`` agrees on, or None; error if they disagree."""
    said = [(c.label or f"curve {i}", _display(name, c.truth[name]))
            for i, c in enumerate(curves) if name in c.truth]
    if not said:
        return None
    ref = said[0][1]
    if any(not math.isclose(v, ref, rel_tol=1e-9, abs_tol=1e-12) for _, v in said):
        listed = ", ".join(f"{lab} {v:g} {unit}" for lab, v in said)
        raise InputError(
            f"the curve files disagree on {name} ({key}: {listed}) and it is not fitted: one fit "
            f"is one soil; fit {name}, or give the value to hold it at"
        )
    labels = [lab for lab, _ in said]
    detail = f"{len(labels)} of {len(curves)} files state {key} = {ref:g}"
    if len(labels) < len(curves):
        missing = [c.label or f"curve {i}" for i, c in enumerate(curves) if name not in c.truth]
        detail += f"; not stated in {', '.join(missing)}"
    return FixedValue(name, ref, "metadata", detail)


def resolve_fixed(
    curves: Sequence,
    free: Sequence[str],
    fixed: Mapping[str, float] | None = None,
    soil: str | None = None,
    *,
    names: Mapping[str, str] = LIBRARY_NAMES,
) -> dict[str, FixedValue]:
    """The value and source of every parameter of :data:`FIXABLE` that is not in ``free``.

    Args:
      curves: the :class:`~jaxregolith.calibrate.curves.TorqueCurve` s of the fit (their
        ``truth`` holds what the files state).
      free: the fitted parameter names.
      fixed: values given by the user, display units.
      soil: a JLU-6 preset name (``loose``, ``medium``, ``dense``) for what nothing else gives.
      names: how messages call ``fixed``, ``soil`` and ``free`` (the command line's options).

    Raises :class:`~jaxregolith.errors.InputError` for an unknown name, a parameter both fitted
    and fixed, files that disagree, a value out of its range (naming where it came from), or a
    fitted-or-fixed parameter that nothing gives a value.
    """
    fixed = dict(fixed or {})
    for name in fixed:
        if name not in FIXABLE:
            raise InputError(
                f"unknown fixed parameter {name!r} ({names['fixed']}); choose from "
                f"{', '.join(sorted(FIXABLE))}"
            )
        if name in free:
            unit = FIXABLE[name][0]
            raise InputError(
                f"{name} is both fitted ({names['free']}) and fixed ({names['fixed']} "
                f"{name}={fixed[name]:g} {unit}): fit it or fix it, not both"
            )
    preset = params.soil_preset(soil) if soil is not None else None
    out: dict[str, FixedValue] = {}
    for name, (unit, key) in FIXABLE.items():
        if name in free:
            continue
        if name in fixed:
            fv = FixedValue(name, float(fixed[name]), "fixed")
        elif (stated := _stated(curves, name, unit, key)) is not None:
            fv = stated
        elif preset is not None:
            fv = FixedValue(name, _display(name, float(getattr(preset, name))), "preset", soil)
        elif name in _DEFAULT_ZERO:
            fv = FixedValue(name, 0.0, "default")
        else:
            raise InputError(
                f"{name} is not fitted and nothing gives its value: the curve files do not state "
                f"it (metadata '{key}'); give it ({names['fixed']} {name}=VALUE in {unit}), name a "
                f"soil preset for it ({names['soil']} {'|'.join(params.SOIL_PRESETS)}), or fit it "
                f"({names['free']})"
            )
        _check_range(fv, names)
        out[name] = fv
    return out


def _check_range(fv: FixedValue, names) -> None:
    """The value's own physical range (Soil.validate), naming its source when not user-given."""
    value = math.radians(fv.value) if fv.name == "friction_angle" else fv.value
    probe = replace(params.soil_preset("medium"), **{fv.name: value})
    try:
        probe.validate()
    except InputError as exc:
        if fv.source == "fixed":
            raise  # the message names the parameter; the command line names its option
        raise InputError(f"{exc} (the value {fv.describe(names)})") from None
