"""Strict test configuration: float64 available, strict dtype promotion (no silent casts).

Float32 tests pass float32 inputs explicitly; with x64 enabled JAX keeps them float32. Strict
promotion turns any accidental float32/float64 mix into an error instead of a hidden cast.
"""

import atexit
import os
import shutil
import tempfile

import pytest

# One persistent compilation cache for the whole test session, shared by the xdist workers and
# by the subprocesses the CLI tests start (they inherit the environment): a program another
# process already compiled is read back instead of compiled again (a killed and resumed CLI run,
# the README's commands). Made fresh for each session by the controller, as on a fresh
# machine, and removed at its end; a cache the user set is used as it is.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="jaxregolith-test-jit-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
# Every program goes into that cache, not only those that took a second to compile (JAX's
# default): the eager operations and small programs a test compiles are then compiled once for
# the session, not once in each xdist worker and each subprocess.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

# The engine compiles its own hot loops with XLA options of its own (jaxregolith._xla: the
# classic loop emitter, no YNNPACK fusions); the tests' own programs -- gradients of rollouts,
# check_grads' nested transforms, the analytic model -- get the same options here, for the
# whole session and its subprocesses, and LLVM's optimization level 0: most of the suite's time
# is compiling (measured per test with jax.monitoring: 63 % backend compile on the DEM, model
# and calibration tests), and its programs run for milliseconds after compiling for seconds.
# The engine's own programs compile at the level each test module asks for (below).
# A user's XLA_FLAGS are kept; options already in them win.
from jaxregolith._xla import CPU_OPTIONS, OPT_LEVEL_ENV  # noqa: E402  (imports jax, no backend yet)

_flags = os.environ.get("XLA_FLAGS", "")
_extra = [f"--{k}={str(v).lower() if isinstance(v, bool) else v}"
          for k, v in {**CPU_OPTIONS, "xla_backend_optimization_level": 0}.items()
          if f"--{k}=" not in _flags]
os.environ["XLA_FLAGS"] = " ".join([_flags, *_extra]).strip()

# The engine's programs (jaxregolith._xla.jit: the DEM's rollouts, gradient windows and
# tangent stretches) compile at LLVM level 0 too (JAXREGOLITH_XLA_OPT_LEVEL), except in the
# modules marked ``engine_opt_level(3)``: those step scenes long enough that running is most
# of their time (the tiny dig, shear, penetration and repose tests, the notebooks), and the
# two whose tolerances are the agreement measured at the engine's production level (a
# trajectory against one with other lists, a window's gradient against central differences).
# Measured on one core of the 2-core EPYC, each module alone at level 0 or 3 for everything:
# the suite 1,446 s at 3, 1,563 s at 0, about 1,160 s with each module at its faster level.
# Set per test before its fixtures, so that a session fixture is computed at the level of the
# first test that needs it; a user's JAXREGOLITH_XLA_OPT_LEVEL wins.
_USER_ENGINE_LEVEL = os.environ.get(OPT_LEVEL_ENV)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    if _USER_ENGINE_LEVEL is None:
        mark = item.get_closest_marker("engine_opt_level")
        os.environ[OPT_LEVEL_ENV] = str(mark.args[0]) if mark else "0"


import jax  # noqa: E402  (after the cache's environment variable)

# One CPU device for the whole session, whichever test runs first: the command line asks for
# one per core (jaxregolith.cpu_devices), and a CLI test run in-process before JAX's first
# computation would otherwise give every later test two devices. Two devices are tested in a
# subprocess (tests/dem/test_devices.py).
os.environ.setdefault("JAXREGOLITH_CPU_DEVICES", "1")
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
