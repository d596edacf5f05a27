"""The truncated-window torque gradient (scenes/dig_gradient.py) on the tiny dig: reverse mode
against central differences of the same window, forward mode in stretches with fresh lists
against reverse mode (and the restarted tangent against a run from the stretch's start), one
compile for new values, a window that fell short is never a silent answer, bad inputs named. (The engine's step is checked with
jax.test_util.check_grads, orders 1 and 2, in tests/dem/test_gradients.py; through this window
order 2 cost 3.5 minutes of compiling.)"""

from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.errors import InputError
from jaxregolith.scenes import dig_gradient as dg
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.dig import setup_rig

# one xdist worker runs this module whole (--dist loadgroup): the dig is run forward once
# the engine's programs at LLVM level 3 (tests/conftest.py): the tolerances here are the
# agreement measured at the engine's production level
pytestmark = [pytest.mark.xdist_group("dig-gradient"), pytest.mark.engine_opt_level(3)]

#: Steps of the window: a few contact times, where one trajectory's derivative is still
#: smooth at the finite differences' step (rolling friction's cap makes the torque kinked at
#: relative changes of 1e-4 over 20 steps: measured, docs/dem-gradients.md).
STEPS = 4
#: The window opens this many sample intervals (degrees) after entry: soil is on the scoop
#: (0.12 N m) and every derivative is large enough for central differences to resolve (four
#: intervals in, behind the scoop's approach at the dig speed, d torque / d mu was 5e-6 of the
#: torque per unit: its differences met rounding at 6e-4, measured).
SAMPLE = 2


@pytest.fixture(scope="module")
def window(tiny_scene, tiny_bed_cache):
    scene = replace(tiny_scene, wall_list_margin_d=2.0)
    rig = setup_rig(scene, prepare_bed(scene, cache_dir=tiny_bed_cache), jnp.float64)
    state = dg.advance(rig, None, rig.params, SAMPLE)
    return dg.TorqueWindow(rig, state, rig.params, SAMPLE, STEPS)


def test_reverse_mode_equals_central_differences_of_the_window(window):
    x0 = window.x0()
    np.testing.assert_array_equal(x0, [window.params.pp.surface_energy,
                                       window.params.pp.static_friction,
                                       window.params.pp.rolling_friction])
    v, g = window.value_and_grad(x0)
    assert v == pytest.approx(window.value(x0), rel=1e-12)
    assert np.all(np.abs(g) > 0)
    for k in range(3):
        # a relative step of 3e-5: these derivatives are small against the torque (Gamma's,
        # mu's and mu_r's 0.6 %, 0.01 % and 3 % of it per unit), so smaller steps meet the
        # rounding of the window's sum (measured, mu: 7e-6 off at 1e-5, 6e-4 at 1e-6), while
        # from 1e-4 to 3e-5 the differences agree with the gradient to 3e-6 or better: no
        # contact crosses mu_r's cap (over 20 steps one did at 1e-4, docs/dem-gradients.md)
        h = 3e-5 * float(x0[k])
        e = np.zeros(3)
        e[k] = h
        fd = (window.value(x0 + e) - window.value(x0 - e)) / (2 * h)
        assert g[k] == pytest.approx(fd, rel=1e-5), window.names[k]


def test_new_values_reuse_the_compiled_gradient(window):
    x0 = window.x0()
    window.value_and_grad(x0)
    n = dg._value_and_grad._cache_size()
    v1, g1 = window.value_and_grad(x0 * 1.01)
    v2, _ = window.value_and_grad(x0 * 0.99)
    assert dg._value_and_grad._cache_size() == n
    assert v1 != v2 and np.all(np.isfinite(g1))


def test_forward_mode_in_stretches_equals_reverse_mode_of_the_window(window):
    """Forward mode along the window in two stretches, each with the lists of its own start,
    gives the reverse-mode gradient of the one-list window; the value run the same torques."""
    rig, x0 = window.rig, window.x0()
    _, g_rev = window.value_and_grad(x0)
    sens = dg.torque_along(rig, window.state, window.params, SAMPLE, STEPS, window.names,
                           horizon=None, stretch_steps=STEPS // 2)
    assert sens.stretches == 2 and sens.d_torque.shape == (STEPS, 3)
    v, g = sens.window(STEPS)
    assert v == pytest.approx(window.value(x0), rel=1e-12)
    np.testing.assert_allclose(g, g_rev, rtol=1e-9)
    plain = dg.torque_along(rig, window.state, window.params, SAMPLE, STEPS, horizon=STEPS // 2)
    np.testing.assert_array_equal(plain.torque, sens.torque)
    assert plain.d_torque is None and plain.window(1)[1] is None
    # restarted every two steps (the default estimator's form): the second stretch's
    # derivatives are those of a run that starts from the first stretch's end state
    again = dg.torque_along(rig, window.state, window.params, SAMPLE, STEPS, window.names,
                            horizon=STEPS // 2)
    np.testing.assert_array_equal(again.d_torque[:STEPS // 2], sens.d_torque[:STEPS // 2])
    first = dg.torque_along(rig, window.state, window.params, SAMPLE, STEPS // 2, window.names,
                            horizon=None, stretch_steps=STEPS // 2)
    second = dg.torque_along(rig, first.final, window.params, SAMPLE, STEPS // 2, window.names,
                             horizon=None, stretch_steps=STEPS // 2)
    np.testing.assert_allclose(again.d_torque[STEPS // 2:], second.d_torque, rtol=1e-9)
    assert not np.allclose(again.d_torque[STEPS // 2:], sens.d_torque[STEPS // 2:], rtol=1e-3)
    with pytest.raises(InputError, match="window of 5 steps: choose 1 to 4"):
        sens.window(5)


def test_a_window_that_fell_short_raises():
    ok = (np.bool_(False), np.float64(1e-4), np.int32(-1))
    dg.TorqueWindow._checked(ok)
    with pytest.raises(RuntimeError, match="overflowed"):
        dg.TorqueWindow._checked((np.bool_(True),) + ok[1:])
    with pytest.raises(RuntimeError, match="shorter window"):
        dg.TorqueWindow._checked((ok[0], np.float64(-1e-6), ok[2]))
    with pytest.raises(RuntimeError, match="diverged at step 7"):
        dg.TorqueWindow._checked(ok[:2] + (np.int32(7),))


def test_bad_inputs_are_named(window):
    with pytest.raises(InputError, match="'cohesion'.*surface_energy"):
        dg.TorqueWindow(window.rig, window.state, window.params, 4, STEPS, names=("cohesion",))
    with pytest.raises(InputError, match="n_steps = 0"):
        dg.TorqueWindow(window.rig, window.state, window.params, 2, 0)
    with pytest.raises(InputError, match="one per name"):
        window.value(jnp.ones(2))
    with pytest.raises(InputError, match="stretch_steps = 0"):
        dg.torque_along(window.rig, window.state, window.params, SAMPLE, STEPS, horizon=None,
                        stretch_steps=0)
    with pytest.raises(InputError, match="horizon = -1"):
        dg.torque_along(window.rig, window.state, window.params, SAMPLE, STEPS, horizon=-1)
    with pytest.raises(InputError, match="with horizon=None"):
        dg.torque_along(window.rig, window.state, window.params, SAMPLE, STEPS, stretch_steps=2)
    with pytest.raises(InputError, match="'cohesion'"):
        dg.torque_along(window.rig, window.state, window.params, SAMPLE, STEPS, names=("cohesion",))
