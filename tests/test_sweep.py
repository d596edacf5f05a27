"""Batched sweeps: grid construction, one compiled call equal to per-set evaluation, no
recompilation, sharding over 4 (forced host) devices in a subprocess."""

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import params, sweep
from jaxregolith.excavation import ModelConfig, summarize, torque_curve

SRC = Path(__file__).resolve().parents[1] / "src"


def base():
    op = params.Operation(math.radians(30.0), math.radians(10.0), 9.8).astype(None)
    return params.soil_preset("medium"), params.shovel_preset(), op


def test_grid_is_the_cartesian_product_in_order():
    soil, tool, op = base()
    soils = [params.soil_preset(n) for n in params.SOIL_PRESETS]
    cases = sweep.grid(soils, tool, op, entry_angle=np.radians([25, 30]), gravity=[9.8, 1.633, 3.7])
    assert cases.size == 3 * 2 * 3
    np.testing.assert_allclose(np.degrees(cases.operation.entry_angle), np.tile(np.repeat([25, 30], 3), 3))
    np.testing.assert_array_equal(cases.operation.gravity, np.tile([9.8, 1.633, 3.7], 6))
    np.testing.assert_array_equal(cases.soil.density, np.repeat([1290.0, 1350.0, 1430.0], 6))
    assert cases.soil.cohesion.dtype == jnp.float64
    one = cases.take(5)
    assert float(one.operation.gravity) == 3.7 and float(one.soil.cohesion) == 250.0


def test_grid_rejects_unknown_axis_and_empty_values():
    soil, tool, op = base()
    with pytest.raises(ValueError, match="unknown sweep axis 'cohesion_Pa'"):
        sweep.grid(soil, tool, op, cohesion_Pa=[1.0])
    with pytest.raises(ValueError, match="sweep axis 'density' has no values"):
        sweep.grid(soil, tool, op, density=[])


@pytest.mark.parametrize("config", [ModelConfig(), ModelConfig("swick-perumpral", "critical", "geometric")])
def test_batched_equals_one_at_a_time(config):
    soil, tool, op = base()
    cases = sweep.grid(soil, tool, op, entry_angle=np.radians([22.0, 37.0]), cohesion=[0.0, 900.0],
                       friction_angle=np.radians([21.0, 33.0]), gravity=[9.8, 1.633])
    res = sweep.evaluate(config, cases, 17)
    assert res.curves.torque.shape == (16, 17) and res.summary.work.shape == (16,)
    @jax.jit
    def single(c):
        curve = torque_curve(config, c.soil, c.tool, c.operation, 17)
        return curve, summarize(curve, c.soil, c.tool, c.operation)

    for i in (0, 5, 10, 15):
        curve, s = single(cases.take(i))
        np.testing.assert_allclose(res.curves.torque[i], curve.torque, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(res.summary.peak_torque[i], s.peak_torque, rtol=1e-13)
        np.testing.assert_allclose(res.summary.work[i], s.work, rtol=1e-13)


def test_second_call_with_same_shapes_does_not_recompile():
    soil, tool, op = base()
    cfg = ModelConfig("mckyes", "passive")
    a = sweep.grid(soil, tool, op, density=[1000.0, 1200.0, 1400.0])
    b = sweep.grid(soil, tool, op, density=[1100.0, 1300.0, 1500.0])
    sweep.evaluate(cfg, a, 33)
    size = sweep._evaluate_jit._cache_size()
    out = sweep.evaluate(cfg, b, 33)
    assert sweep._evaluate_jit._cache_size() == size
    assert np.all(np.diff(np.asarray(out.summary.peak_torque)) > 0)
    sweep.evaluate(cfg, a, 35)  # another number of points: a new program
    assert sweep._evaluate_jit._cache_size() == size + 1


def test_sweep_checks_concrete_inputs():
    soil, tool, op = base()
    cases = sweep.grid(soil, tool, op, density=[1000.0, -5.0])
    with pytest.raises(ValueError, match="density = -5 kg/m"):
        sweep.evaluate(ModelConfig(), cases, 11)


def test_float32_batch_stays_float32():
    soil, tool, op = base()
    cases = sweep.grid(soil, tool, op, dtype=jnp.float32, cohesion=[100.0, 200.0])
    res = sweep.evaluate(ModelConfig(), cases, 11)
    assert res.curves.torque.dtype == jnp.float32 and res.summary.work.dtype == jnp.float32


SHARD_SCRIPT = textwrap.dedent(
    """
    import math, json
    import jax
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_numpy_dtype_promotion", "strict")
    import numpy as np
    from jaxregolith import params, sweep
    from jaxregolith.excavation import ModelConfig
    assert len(jax.devices()) == 4, jax.devices()
    op = params.Operation(math.radians(30.0), math.radians(10.0), 9.8).astype(None)
    soils = [params.soil_preset(n) for n in params.SOIL_PRESETS]
    cfg = ModelConfig("paper", "critical")
    out = {}
    for n_angles in (2, 3):  # 3 x 2 x 2 = 12 sets (a multiple of 4), 3 x 3 x 2 = 18 (padded to 20)
        cases = sweep.grid(soils, params.shovel_preset(), op,
                           entry_angle=np.radians([25, 30, 35][:n_angles]), gravity=[9.8, 1.633])
        plain = sweep.evaluate(cfg, cases, 21)
        sharded = sweep.evaluate(cfg, cases, 21, shard=True)
        padded = sweep.evaluate(cfg, cases, 21, shard=True, trim=False)
        def shards(x):
            return sorted((s.device.id, s.data.shape[0]) for s in x.addressable_shards)
        out[cases.size] = dict(
            equal=bool(np.array_equal(np.asarray(plain.curves.torque), np.asarray(sharded.curves.torque))
                       and np.array_equal(np.asarray(plain.summary.work), np.asarray(sharded.summary.work))),
            padded_equal=bool(np.array_equal(np.asarray(padded.curves.torque)[:cases.size],
                                             np.asarray(plain.curves.torque))),
            padded_size=int(padded.curves.torque.shape[0]),
            spec=str(padded.curves.torque.sharding.spec),
            padded_shards=shards(padded.curves.torque),
            summary_shards=shards(padded.summary.peak_torque),
            trimmed_shards=shards(sharded.curves.torque),
        )
    print("RESULT " + json.dumps(out))
    """
)


def test_sharded_sweep_over_four_host_devices():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-c", SHARD_SCRIPT], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    res = {int(k): v for k, v in json.loads(line[len("RESULT "):]).items()}
    # 12 sets: no padding, the output is split 3 + 3 + 3 + 3 over the 4 devices
    r = res[12]
    assert r["equal"] and r["padded_equal"] and r["padded_size"] == 12
    assert r["padded_shards"] == [[0, 3], [1, 3], [2, 3], [3, 3]]
    assert r["trimmed_shards"] == [[0, 3], [1, 3], [2, 3], [3, 3]]
    assert r["summary_shards"] == [[0, 3], [1, 3], [2, 3], [3, 3]]
    assert "batch" in r["spec"]
    # 18 sets: padded to 20 = 4 x 5; trimmed results equal the unsharded call
    r = res[18]
    assert r["equal"] and r["padded_equal"] and r["padded_size"] == 20
    assert r["padded_shards"] == [[0, 5], [1, 5], [2, 5], [3, 5]]
