"""XLA compile options for the DEM's hot loops, and a ``jit`` that applies them.

On the CPU backend, XLA (jaxlib 0.10) hands large elementwise fusions to its YNNPACK library
emitter by default. For the DEM's per-pair arithmetic (gathers, a few hundred flops per pair,
one scatter) that is slower than XLA's own loop emitter: on the 2-core benchmark bed
(``benchmarks/dem_throughput.py``, 10,000 spheres, float32) a step takes 2.5 ms with
``xla_cpu_experimental_ynn_fusion_type = ""`` (library fusions off) against 3.4 ms with the
default (5.5 -> 4.3 ms in float64). The option is set per compilation (``compiler_options``),
never through the process-wide ``XLA_FLAGS``, so nothing else a user runs is affected.

* :func:`compiler_options` is ``None`` on other backends, when the installed XLA does not know
  the option (probed once), or when ``JAXREGOLITH_XLA_DEFAULTS=1`` asks for XLA's defaults.
* :func:`jit` is ``jax.jit`` with those options, built on first use (the backend is only known
  then). Use ``jax.jit(f, compiler_options=jaxregolith.dem.compiler_options())`` for your own
  jitted functions around the engine (e.g. a gradient of a rollout).
"""

from __future__ import annotations

import functools
import os

import jax

__all__ = ["compiler_options", "jit", "CPU_OPTIONS"]

#: Options applied on the CPU backend.
CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


@functools.cache
def compiler_options() -> dict | None:
    """The compile options for the current default backend (None: XLA's defaults)."""
    if os.environ.get("JAXREGOLITH_XLA_DEFAULTS", "") not in ("", "0"):
        return None
    if jax.default_backend() != "cpu":
        return None
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=dict(CPU_OPTIONS)).lower(1.0).compile()
    except Exception:  # an XLA without the option: keep its defaults
        return None
    return dict(CPU_OPTIONS)


class _LazyJit:
    """``jax.jit(fun, compiler_options=compiler_options(), **kwargs)``, built at first use."""

    def __init__(self, fun, kwargs):
        self._fun = fun
        self._kwargs = kwargs
        self._jitted = None
        functools.update_wrapper(self, fun)

    def _get(self):
        if self._jitted is None:
            self._jitted = jax.jit(self._fun, compiler_options=compiler_options(), **self._kwargs)
        return self._jitted

    def __call__(self, *args, **kwargs):
        return self._get()(*args, **kwargs)

    def lower(self, *args, **kwargs):
        return self._get().lower(*args, **kwargs)


def jit(fun=None, **kwargs):
    """``jax.jit`` with :func:`compiler_options`; usable as ``jit(f, ...)`` or ``@jit(...)``."""
    if fun is None:
        return lambda f: _LazyJit(f, kwargs)
    return _LazyJit(fun, kwargs)
