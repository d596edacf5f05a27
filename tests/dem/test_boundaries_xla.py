"""Periodic wrapping (written without XLA's slow CPU remainder) and the engine's compile options."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import _xla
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
        if jax.default_backend() == "cpu":
            assert _xla.compiler_options() == _xla.CPU_OPTIONS
        monkeypatch.setenv("JAXREGOLITH_XLA_DEFAULTS", "1")
        _xla.compiler_options.cache_clear()
        assert _xla.compiler_options() is None
    finally:
        monkeypatch.delenv("JAXREGOLITH_XLA_DEFAULTS", raising=False)
        _xla.compiler_options.cache_clear()


def test_lazy_jit_keeps_static_arguments_and_lowering():
    f = _xla.jit(lambda x, k: x * k, static_argnums=(1,))
    assert float(f(jnp.asarray(2.0), 3)) == 6.0
    compiled = f.lower(jnp.asarray(2.0), 4).compile()
    assert float(compiled(jnp.asarray(2.0))) == 8.0
