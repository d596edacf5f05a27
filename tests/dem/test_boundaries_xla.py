"""Periodic wrapping (written without XLA's slow CPU remainder) and the engine's compile options."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import _xla
from jaxregolith.errors import InputError
from jaxregolith.dem import Box


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_wrap_maps_into_half_open_box(dtype):
    box = Box((-0.01, 0.0, 0.0), (0.06, 0.07, 0.1), (True, True, False))
    lx = 0.07
    xs = np.array([-0.01, 0.06, 0.06 - 1e-12, -0.01 - 1e-12, 0.2, -0.3, 0.0, 0.059999])
    pos = np.stack([xs, xs + 0.01, xs], axis=1)
    out = np.asarray(box.wrap(jnp.asarray(pos, dtype)), np.float64)
    for k, (lo, hi) in enumerate([(-0.01, 0.06), (0.0, 0.07)]):
        assert np.all(out[:, k] >= lo) and np.all(out[:, k] < hi), out[:, k]
        # the same point modulo the period (float64 reference)
        ref = lo + np.mod(pos[:, k].astype(np.asarray(0, dtype).dtype) - lo, lx)
        d = (out[:, k] - ref + 0.5 * lx) % lx - 0.5 * lx
        np.testing.assert_allclose(d, 0.0, atol=1e-6 if dtype == jnp.float32 else 1e-14)
    np.testing.assert_array_equal(out[:, 2], pos[:, 2].astype(np.asarray(0, dtype).dtype))


def test_compiler_options_cpu_and_opt_out(monkeypatch):
    _xla.compiler_options.cache_clear()
    try:
        monkeypatch.delenv(_xla.OPT_LEVEL_ENV, raising=False)
        if jax.default_backend() == "cpu":
            assert _xla.compiler_options() == _xla.CPU_OPTIONS
        monkeypatch.setenv("JAXREGOLITH_XLA_DEFAULTS", "1")
        _xla.compiler_options.cache_clear()
        assert _xla.compiler_options() is None
    finally:
        monkeypatch.delenv("JAXREGOLITH_XLA_DEFAULTS", raising=False)
        _xla.compiler_options.cache_clear()


def test_the_engine_s_optimization_level_is_read_at_each_call(monkeypatch):
    """JAXREGOLITH_XLA_OPT_LEVEL adds LLVM's level to the options; a jit of the engine's keeps
    one compiled program per level, and the same function gives the same numbers at both."""
    if jax.default_backend() != "cpu":
        pytest.skip("the options are the CPU backend's")
    f = _xla.jit(lambda x: jnp.sin(x) * x + 1.0)
    x = jnp.linspace(0.0, 1.0, 7)
    values = []
    for level in ("0", "3"):
        monkeypatch.setenv(_xla.OPT_LEVEL_ENV, level)
        assert _xla.compiler_options() == {**_xla.CPU_OPTIONS,
                                           "xla_backend_optimization_level": int(level)}
        values.append(np.asarray(f(x)))
    assert f._cache_size() == 2
    np.testing.assert_allclose(values[0], values[1], rtol=1e-15)
    monkeypatch.setenv(_xla.OPT_LEVEL_ENV, "3")
    f(x)
    assert f._cache_size() == 2  # the level seen before: its program, not a new one
    monkeypatch.setenv(_xla.OPT_LEVEL_ENV, "fast")
    with pytest.raises(InputError, match="JAXREGOLITH_XLA_OPT_LEVEL = 'fast' must be 0, 1, 2 or 3"):
        _xla.compiler_options()


def test_lazy_jit_keeps_static_arguments_and_lowering():
    f = _xla.jit(lambda x, k: x * k, static_argnums=(1,))
    assert float(f(jnp.asarray(2.0), 3)) == 6.0
    compiled = f.lower(jnp.asarray(2.0), 4).compile()
    assert float(compiled(jnp.asarray(2.0))) == 8.0
