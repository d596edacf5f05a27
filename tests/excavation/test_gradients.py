"""jax.test_util.check_grads (float64, forward and reverse mode) of the torque and the force with
respect to cohesion, friction angle, density, external friction angle and entry angle.

Matrix (chosen to keep the suite's run time modest; check_grads' cost is mostly XLA compiles):

* every model, paper failure angle: orders 1 and 2;
* every model, critical failure angle: order 1; the paper model: order 2 (second derivatives
  through custom_root); the implicit derivative is also checked against finite differences in
  test_critical_angle.py;
* passive failure angle (the paper rule's code path with another closed-form rho): order 1 for
  the paper model and Swick-Perumpral (whose code McKyes and Reece share in structure);
* the geometric rake law: order 1 for Swick-Perumpral (its rake enters every term and the
  mechanical lever arm).
"""

import math

import jax
import jax.numpy as jnp
import pytest
from jax.test_util import check_grads

from jaxregolith import params
from jaxregolith.excavation import ModelConfig, torque_curve

N_POINTS = 9  # includes the entry/exit points (d = 0) and the deepest point


def make_fn(config):
    tool = params.shovel_preset()
    base = params.soil_preset("medium")

    @jax.jit
    def fn(cohesion, friction_angle, density, external_friction_angle, entry_angle):
        soil = params.Soil(
            cohesion, friction_angle, density, external_friction_angle, base.adhesion, base.surcharge
        )
        op = params.Operation(entry_angle, jnp.asarray(math.radians(10.0)), jnp.asarray(9.8))
        curve = torque_curve(config, soil, tool, op, N_POINTS)
        return jnp.concatenate([curve.torque, curve.force])

    return fn


ARGS = tuple(
    jnp.asarray(v, jnp.float64)
    for v in (640.0, math.radians(27.4), 1350.0, math.radians(32.0), math.radians(30.0))
)


MODELS = ["paper", "swick-perumpral", "mckyes", "reece"]


@pytest.mark.parametrize("model", MODELS)
def test_check_grads_order_2_paper_failure_angle(model):
    fn = make_fn(ModelConfig(model=model, failure_angle="paper"))
    check_grads(fn, ARGS, order=2, modes=("fwd", "rev"))


@pytest.mark.parametrize("model", MODELS)
def test_check_grads_order_1_critical_failure_angle(model):
    fn = make_fn(ModelConfig(model=model, failure_angle="critical"))
    check_grads(fn, ARGS, order=1, modes=("fwd", "rev"))


@pytest.mark.parametrize("model", ["paper", "swick-perumpral"])
def test_check_grads_order_1_passive_failure_angle(model):
    fn = make_fn(ModelConfig(model=model, failure_angle="passive"))
    check_grads(fn, ARGS, order=1, modes=("fwd", "rev"))


@pytest.mark.slow
def test_check_grads_order_2_critical_angle():
    """Second derivatives through the implicit (custom_root) critical angle."""
    fn = make_fn(ModelConfig(model="paper", failure_angle="critical"))
    check_grads(fn, ARGS, order=2, modes=("fwd", "rev"))


def test_check_grads_geometric_rake_law():
    """The geometric law's regularised rake sqrt(theta^2 + floor^2) is smooth through theta = 0."""
    fn = make_fn(ModelConfig(model="swick-perumpral", rake_law="geometric"))
    check_grads(fn, ARGS, order=1, modes=("fwd", "rev"))


def test_gradient_is_not_trivially_zero():
    """check_grads would also pass for a constant function: the torque really depends on each."""
    fn = make_fn(ModelConfig())
    jac = jax.jacfwd(lambda *a: jnp.sum(fn(*a)[:N_POINTS]), argnums=tuple(range(5)))(*ARGS)
    assert all(float(jnp.abs(j)) > 0 for j in jac)
    # d T / d cohesion > 0, d T / d density > 0 (T2 and T1 grow with them)
    assert float(jac[0]) > 0 and float(jac[2]) > 0
