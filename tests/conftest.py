"""Strict test configuration: float64 available, strict dtype promotion (no silent casts).

Float32 tests pass float32 inputs explicitly; with x64 enabled JAX keeps them float32. Strict
promotion turns any accidental float32/float64 mix into an error instead of a hidden cast.
"""

import os

import jax

# One CPU device for the whole session, whichever test runs first: the command line asks for
# one per core (jaxregolith.cpu_devices), and a CLI test run in-process before JAX's first
# computation would otherwise give every later test two devices. Two devices are tested in a
# subprocess (tests/dem/test_devices.py).
os.environ.setdefault("JAXREGOLITH_CPU_DEVICES", "1")
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
