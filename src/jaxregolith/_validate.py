"""Input checks that raise clear errors for concrete (non-traced) values.

Inside ``jit``/``vmap``/``grad`` the values are tracers and cannot be checked in Python; each model
documents what it returns for out-of-range traced input instead.
"""

from __future__ import annotations

import math

import jax
import numpy as np
from jaxregolith.errors import InputError


def is_concrete(x) -> bool:
    """True when ``x`` holds concrete values (not a JAX tracer)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def check_range(
    name: str,
    value,
    lo: float,
    hi: float,
    *,
    unit: str = "",
    lo_open: bool = False,
    hi_open: bool = False,
    to_display=None,
    hint: str | None = None,
) -> None:
    """Raise :class:`InputError` if a concrete ``value`` (scalar or array) leaves [lo, hi].

    ``to_display`` converts values for the message (e.g. ``math.degrees`` for angles held in
    radians but shown to users in degrees). Traced values are not checked.
    """
    if not is_concrete(value):
        return
    # device arrays are fetched first: NumPy turns an exception raised while it converts a
    # sequence's elements (a Ctrl-C landing in a jax.Array's __float__) into a ValueError,
    # and the run would crash instead of saving its checkpoint (seen in the resume test)
    arr = np.asarray(jax.device_get(value), dtype=np.float64)
    conv = to_display or (lambda v: v)
    bad = ~np.isfinite(arr)
    bad |= (arr <= lo) if lo_open else (arr < lo)
    bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        offending = float(arr[bad].flat[0]) if arr.ndim else float(arr)
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        u = f" {unit}" if unit else ""
        valid = f"{lb}{conv(lo):g}, {conv(hi):g}{rb}{u}"
        err = InputError(
            f"{name} = {conv(offending):g}{u} is outside the valid range {valid}"
            + (f" ({hint})" if hint else ""),
            parameter=name, value=conv(offending), valid_range=valid, hint=hint,
        )
        raise err


def check_range_deg(name: str, value_rad, lo_deg: float, hi_deg: float, **kw) -> None:
    """Like :func:`check_range` for an angle held in radians, reported in degrees."""
    check_range(
        name,
        value_rad,
        math.radians(lo_deg),
        math.radians(hi_deg),
        unit="deg",
        to_display=math.degrees,
        **kw,
    )
