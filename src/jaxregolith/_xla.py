"""XLA compile options for the DEM's hot loops, and a ``jit`` that applies them.

On the CPU backend two of XLA's (jaxlib 0.10) defaults are slow for the DEM's per-pair
arithmetic (gathers, a few hundred flops per pair, one scatter), so they are switched off:

* ``xla_cpu_experimental_ynn_fusion_type = ""``: XLA hands large elementwise fusions to its
  YNNPACK library emitter by default; on the 2-core benchmark bed
  (``benchmarks/dem_throughput.py``, 10,000 spheres, float32) a step took 2.5 ms with the
  library fusions off against 3.4 ms with them (5.5 -> 4.3 ms in float64).
* ``xla_cpu_use_fusion_emitters = False``: XLA's newer MLIR fusion emitters; with its classic
  loop emitter a float32 step is 11-12% faster (median 3.41 -> 3.03 ms over 9 runs of 200
  steps in one process, another 2-core Xeon; float64 unchanged, 5.13 ms either way).

The options are set per compilation (``compiler_options``), never through the process-wide
``XLA_FLAGS``, so nothing else a user runs is affected.

``JAXREGOLITH_XLA_OPT_LEVEL=0..3`` sets the LLVM optimization level of the engine's programs
(unset: XLA's, 3 unless ``XLA_FLAGS`` says otherwise). Level 0 compiles about twice as fast and
runs about twice as slow: for a scene of a few hundred spheres stepped briefly, where compiling
is most of the time. On one core of the 2-core EPYC, the whole test suite (nearly all of it tiny
scenes) at level 0 against 3: the two-device test 88 -> 43 s, the DEM's list and integrator
tests 198 -> 103 s; the run-bound tiny dig, shear and penetration tests 318 -> 687 s. The
variable is read at each call (a process may switch: the test suite does, module by module);
each level is its own compiled program.

* :func:`compiler_options` is ``None`` on other backends or when ``JAXREGOLITH_XLA_DEFAULTS=1``
  asks for XLA's defaults; options the installed XLA does not know are left out (each is
  probed once).
* :func:`jit` is ``jax.jit`` with those options, built on first use (the backend is only known
  then). Use ``jax.jit(f, compiler_options=jaxregolith.dem.compiler_options())`` for your own
  jitted functions around the engine (e.g. a gradient of a rollout).

:func:`enable_compile_cache` turns on JAX's persistent compilation cache (the command line does,
and so do its Dask workers): a DEM step takes 6-8 s to compile on the 2-core CPU and the CPU dig
compiles one per rung of its scoop list, ~40 s of a 5-minute run; a second run of a scene of the
same shapes (the same bed, a replicate, a study's next case on the same worker) loads them.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import jax
from jaxregolith.errors import InputError

__all__ = ["compiler_options", "jit", "CPU_OPTIONS", "OPT_LEVEL_ENV", "cpu_devices",
           "usable_cores", "compile_cache_dir", "enable_compile_cache", "COMPILE_CACHE_MAX_BYTES"]

#: The persistent compilation cache's size limit (JAX evicts the least recently used entries
#: beyond it); a CPU-scale dig writes ~5 step executables of a few MB each.
COMPILE_CACHE_MAX_BYTES = 2 << 30

#: Options applied on the CPU backend.
CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": "", "xla_cpu_use_fusion_emitters": False}


#: The environment variable naming the engine's LLVM optimization level (0-3; unset: XLA's).
OPT_LEVEL_ENV = "JAXREGOLITH_XLA_OPT_LEVEL"


def compiler_options() -> dict | None:
    """The compile options for the current default backend (None: XLA's defaults), with the
    optimization level of ``JAXREGOLITH_XLA_OPT_LEVEL`` where it is set (read at each call)."""
    return _options(os.environ.get("JAXREGOLITH_XLA_DEFAULTS", ""),
                    os.environ.get(OPT_LEVEL_ENV, "").strip())


@functools.cache
def _options(defaults: str, level: str) -> dict | None:
    if level and level not in ("0", "1", "2", "3"):
        raise InputError(f"{OPT_LEVEL_ENV} = {level!r} must be 0, 1, 2 or 3 (LLVM's "
                         "optimization level of the DEM's programs; unset: XLA's default, 3)")
    if defaults not in ("", "0"):
        return None
    if jax.default_backend() != "cpu":
        return None
    wanted = dict(CPU_OPTIONS)
    if level:
        wanted["xla_backend_optimization_level"] = int(level)
    known = {}
    for key, value in wanted.items():
        try:
            jax.jit(lambda x: x + 1.0, compiler_options={key: value}).lower(1.0).compile()
        except Exception:  # an XLA without this option: keep its default
            continue
        known[key] = value
    return known or None


#: forget the probed options (tests that change the backend's answers)
compiler_options.cache_clear = _options.cache_clear


class _LazyJit:
    """``jax.jit(fun, compiler_options=compiler_options(), **kwargs)``, built at first use, and
    again for other options (another ``JAXREGOLITH_XLA_OPT_LEVEL``)."""

    def __init__(self, fun, kwargs):
        self._fun = fun
        self._kwargs = kwargs
        self._jitted = {}
        functools.update_wrapper(self, fun)

    def _get(self):
        opts = compiler_options()
        key = None if opts is None else tuple(sorted(opts.items()))
        jitted = self._jitted.get(key)
        if jitted is None:
            jitted = self._jitted[key] = jax.jit(self._fun, compiler_options=opts, **self._kwargs)
        return jitted

    def __call__(self, *args, **kwargs):
        return self._get()(*args, **kwargs)

    def lower(self, *args, **kwargs):
        return self._get().lower(*args, **kwargs)

    def _cache_size(self) -> int:
        """How many compiled versions the jitted function holds (0 before its first call):
        ``jax.jit``'s own count, summed over the option sets it was built for, for
        one-compile-per-shape tests."""
        return sum(j._cache_size() for j in self._jitted.values())


def jit(fun=None, **kwargs):
    """``jax.jit`` with :func:`compiler_options`; usable as ``jit(f, ...)`` or ``@jit(...)``."""
    if fun is None:
        return lambda f: _LazyJit(f, kwargs)
    return _LazyJit(fun, kwargs)


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask; ``os.cpu_count()`` where the
    platform has none)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def cpu_devices(n: int | None = None) -> int:
    """Ask JAX for ``n`` CPU devices (default: one per usable core); returns the number there is.

    The DEM shares its particle--particle force loop over the local devices
    (``DEMConfig.devices``), and XLA runs each device's share on its own thread: on the
    2-core benchmark bed (``benchmarks/dem_throughput.py``, three runs) two devices made a
    float32 step 5-28% faster than one. This must run before JAX's first computation (it sets
    ``jax_num_cpu_devices``); called later it changes nothing and returns the count already
    fixed. The environment variable ``JAXREGOLITH_CPU_DEVICES=k`` overrides ``n``
    (``=1`` keeps one device). The command line calls it first thing.
    """
    env = os.environ.get("JAXREGOLITH_CPU_DEVICES", "")
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise InputError(f"JAXREGOLITH_CPU_DEVICES = {env!r} must be an integer >= 1 "
                             "(the number of XLA CPU devices; 1 keeps one)")
    elif n is None:
        n = usable_cores()
    if not (isinstance(n, int) and n >= 1):
        raise InputError(f"n = {n!r} CPU devices: must be an integer >= 1 "
                         "(from JAXREGOLITH_CPU_DEVICES where it is set)")
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX has already started its backends: the count is fixed
        pass
    try:
        return len(jax.devices("cpu"))
    except RuntimeError:  # no CPU backend
        return 0


def compile_cache_dir() -> Path | None:
    """Where :func:`enable_compile_cache` keeps compiled programs: ``JAXREGOLITH_COMPILE_CACHE``
    (a folder; ``0``, ``off`` or ``none``: no cache), else ``$XDG_CACHE_HOME/jaxregolith/xla``
    (``~/.cache/jaxregolith/xla``)."""
    env = os.environ.get("JAXREGOLITH_COMPILE_CACHE", "").strip()
    if env.lower() in ("0", "off", "none", "false"):
        return None
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "jaxregolith" / "xla"


def enable_compile_cache(path: Path | str | None = ..., *, min_compile_s: float = 1.0):
    """Turn on JAX's persistent compilation cache in ``path`` (default :func:`compile_cache_dir`;
    None: leave it off) for programs that took at least ``min_compile_s`` to compile. Returns
    the folder used, or None. A folder that cannot be made leaves the cache off with a one-line
    note on stderr (the run goes on, compiling as without a cache). Called with the default
    where JAX already has a cache folder (``JAX_COMPILATION_CACHE_DIR``, or set in the
    process), it keeps that one and its settings."""
    if path is ...:
        if jax.config.jax_compilation_cache_dir:
            return Path(jax.config.jax_compilation_cache_dir)
        path = compile_cache_dir()
    if path is None:
        return None
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"jaxregolith: compile cache off: cannot create {path} ({exc.strerror}); set "
              "JAXREGOLITH_COMPILE_CACHE to a writable folder, or to 0", file=sys.stderr)
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_s))
    jax.config.update("jax_compilation_cache_max_size", COMPILE_CACHE_MAX_BYTES)
    return path
