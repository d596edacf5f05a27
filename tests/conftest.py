"""Strict test configuration: float64 available, strict dtype promotion (no silent casts).

Float32 tests pass float32 inputs explicitly; with x64 enabled JAX keeps them float32. Strict
promotion turns any accidental float32/float64 mix into an error instead of a hidden cast.
"""

import atexit
import os
import shutil
import tempfile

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
# whole session and its subprocesses. Most of the suite's time is compiling (measured per test
# with jax.monitoring: 63 % backend compile on the DEM, model and calibration tests), and the
# classic emitter compiles faster: a compile-bound module (tests/dem/test_gradients.py) 176 ->
# 133 s, a run-bound one (the tiny shear test) 231 -> 214 s, both on the loaded 2-core EPYC.
# On the whole suite (clean clone, quiet machine) pytest took 957 s against 939-966 s without
# them: the compile-bound tests gain, the long DEM fixtures beside them lost as much (unexplained).
# A user's XLA_FLAGS are kept; options already in them win.
from jaxregolith._xla import CPU_OPTIONS  # noqa: E402  (imports jax: no backend started yet)

_flags = os.environ.get("XLA_FLAGS", "")
_extra = [f"--{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in CPU_OPTIONS.items()
          if f"--{k}=" not in _flags]
os.environ["XLA_FLAGS"] = " ".join([_flags, *_extra]).strip()

import jax  # noqa: E402  (after the cache's environment variable)

# One CPU device for the whole session, whichever test runs first: the command line asks for
# one per core (jaxregolith.cpu_devices), and a CLI test run in-process before JAX's first
# computation would otherwise give every later test two devices. Two devices are tested in a
# subprocess (tests/dem/test_devices.py).
os.environ.setdefault("JAXREGOLITH_CPU_DEVICES", "1")
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
