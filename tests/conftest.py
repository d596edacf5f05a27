"""Strict test configuration: float64 available, strict dtype promotion (no silent casts).

Float32 tests pass float32 inputs explicitly; with x64 enabled JAX keeps them float32. Strict
promotion turns any accidental float32/float64 mix into an error instead of a hidden cast.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
