"""Every model against an independent float64 NumPy evaluation of its formula at random points.

The reference formulas below are written from the paper (Jin et al. 2025, Eqs 1-6) and
``docs/excavation-model.md``, not from the library: each model is written in its own
published form (Swick-Perumpral's Eq 1, the paper's Eq 4-6, McKyes' D-form, Reece's N-factors).
"""

import math
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.excavation import ModelConfig, mckyes, response, swick_perumpral
from jaxregolith.params import Operation, Soil, Tool

RAD = math.pi / 180.0
RTOL = 1e-12


# ----------------------------------------------------------------------------------------------
# NumPy reference (independent transcription)
# ----------------------------------------------------------------------------------------------


def np_depth(theta, alpha, L):
    return np.maximum(L * (np.cos(theta) - np.cos(alpha)), 0.0)


def np_rake(theta, alpha, law, floor_deg=5.0):
    if law == "entry":
        return np.full_like(theta, alpha)
    return np.hypot(theta, floor_deg * RAD)


def np_rho(rule, phi):
    return {"paper": 45 * RAD + phi / 2, "passive": 45 * RAD - phi / 2}[rule]


def cot(x):
    return np.cos(x) / np.sin(x)


def np_swick_perumpral(c, phi, gam, delta, Ca, q, w, d, beta, v, g, rho):
    """Eq 1 term by term (adhesion, weight, surcharge, cohesion, inertia), each times w d/sin(eta)."""
    k = w * d / np.sin(beta + phi + rho + delta)
    terms = dict(
        adhesion=-Ca * np.cos(beta + phi + rho) / np.sin(beta) * k,
        weight=(g * gam * d / 2) * (cot(beta) + cot(rho)) * np.sin(phi + rho) * k,
        surcharge=g * q * (cot(beta) + cot(rho)) * np.sin(phi + rho) * k,
        cohesion=c * np.cos(phi) / np.sin(rho) * k,
        inertia=gam * v**2 * np.sin(beta) * np.cos(phi) / np.sin(beta + rho) * k,
    )
    return terms


def np_mckyes(c, phi, gam, delta, Ca, q, w, d, beta, v, g, rho):
    D = np.cos(beta + delta) + np.sin(beta + delta) * cot(rho + phi)
    return dict(
        weight=w * d * g * gam * d * (cot(beta) + cot(rho)) / (2 * D),
        surcharge=w * d * g * q * (cot(beta) + cot(rho)) / D,
        cohesion=w * d * c * (1 + cot(rho) * cot(rho + phi)) / D,
        adhesion=w * d * Ca * (1 - cot(beta) * cot(rho + phi)) / D,
        inertia=w
        * d
        * gam
        * v**2
        * (np.tan(rho) + cot(rho + phi))
        / ((1 + np.tan(rho) * cot(beta)) * D),
    )


def np_reece(c, phi, gam, delta, Ca, q, w, d, beta, v, g, rho):
    eta = delta + beta + phi + rho
    Ng = (cot(beta) + cot(rho)) * np.sin(phi + rho) / (2 * np.sin(eta))
    Nc = np.cos(phi) / (np.sin(rho) * np.sin(eta))
    Nq = (cot(beta) + cot(rho)) * np.sin(phi + rho) / np.sin(eta)
    Na = -np.cos(beta + phi + rho) / (np.sin(beta) * np.sin(eta))
    return dict(
        weight=w * g * gam * d**2 * Ng,
        cohesion=w * c * d * Nc,
        surcharge=w * g * q * d * Nq,
        adhesion=w * Ca * d * Na,
        inertia=np.zeros_like(d),
    )


def np_paper(c, phi, gam, delta, w, L, d, beta, g, rho):
    """Eqs 5-6 as we read them (cot beta for the printed 'cos beta'), factors 3 and 2 as printed."""
    lever = 2 * w * d * L / np.sin(phi + delta + beta + rho)
    t1 = 3 * g * gam * d / 2 * (cot(beta) + cot(rho)) * np.sin(phi + rho) * lever
    t2 = c * np.cos(phi) / (2 * np.sin(rho)) * lever
    return t1, t2


def np_model(model, rule, law, p, theta):
    """Reference (torque, t1, t2, force) along the sweep angles ``theta``."""
    c, phi, gam, delta, Ca, q = p["c"], p["phi"], p["gam"], p["delta"], p["Ca"], p["q"]
    w, L, alpha, omega, g = p["w"], p["L"], p["alpha"], p["omega"], p["g"]
    d = np_depth(theta, alpha, L)
    beta = np_rake(theta, alpha, law)
    rho = np_rho(rule, phi)
    v = omega * L
    fn = {"paper": np_swick_perumpral, "swick-perumpral": np_swick_perumpral,
          "mckyes": np_mckyes, "reece": np_reece}[model]
    terms = fn(c, phi, gam, delta, Ca, q, w, d, beta, v, g, rho)
    force = sum(terms.values())
    if model == "paper":
        t1, t2 = np_paper(c, phi, gam, delta, w, L, d, beta, g, rho)
        return t1 + t2, t1, t2, force
    # Drive torque: minus the power of the soil force -F (sin(beta+delta), cos(beta+delta)) on
    # the tip moving along (cos theta, sin theta), per unit angular speed.
    arm = L * (np.sin(beta + delta) * np.cos(theta) + np.cos(beta + delta) * np.sin(theta))
    t1 = (terms["weight"] + terms["surcharge"]) * arm
    t2 = terms["cohesion"] * arm
    return force * arm, t1, t2, force


def random_params(rng):
    return dict(
        c=rng.uniform(0, 1350),
        phi=rng.uniform(20, 35) * RAD,
        gam=rng.uniform(1000, 1500),
        delta=rng.uniform(20, 40) * RAD,
        Ca=rng.uniform(0, 500),
        q=rng.uniform(0, 20),
        w=rng.uniform(0.02, 0.08),
        L=rng.uniform(0.1, 0.3),
        alpha=rng.uniform(20, 40) * RAD,
        omega=rng.uniform(0, 2.0),
        g=rng.uniform(1.6, 9.8),
    )


def to_pytrees(p):
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    soil = Soil(f(p["c"]), f(p["phi"]), f(p["gam"]), f(p["delta"]), f(p["Ca"]), f(p["q"]))
    tool = Tool(f(p["w"]), f(0.145), f(p["L"]))
    op = Operation(f(p["alpha"]), f(p["omega"]), f(p["g"]))
    return soil, tool, op


@pytest.mark.parametrize("law", ["entry", "geometric"])
@pytest.mark.parametrize("rule", ["paper", "passive"])
@pytest.mark.parametrize("model", ["paper", "swick-perumpral", "mckyes", "reece"])
def test_model_matches_numpy_reference(model, rule, law):
    rng = np.random.default_rng(zlib.crc32(f"{model}/{rule}/{law}".encode()))
    config = ModelConfig(model=model, failure_angle=rule, rake_law=law)
    fn = jax.jit(lambda s, t, o, th: response(config, s, t, o, th))
    for _ in range(5):
        p = random_params(rng)
        # Random interior angles plus the deepest point and the ends.
        theta = np.concatenate(
            [rng.uniform(-p["alpha"], p["alpha"], 9), [0.0, -p["alpha"], p["alpha"]]]
        )
        ref = np_model(model, rule, law, p, theta)
        out = fn(*to_pytrees(p), jnp.asarray(theta))
        scale = np.max(np.abs(ref[0]))
        assert scale > 0
        for name, got, want in zip(("torque", "t1", "t2", "force"),
                                   (out.torque, out.t1, out.t2, out.force), ref):
            np.testing.assert_allclose(
                np.asarray(got), want, rtol=RTOL, atol=RTOL * np.max(np.abs(want)), err_msg=name
            )


def test_mckyes_equals_swick_perumpral_on_same_failure_angle():
    """D = sin(eta)/sin(rho+phi) makes McKyes' equation Swick-Perumpral's, term by term."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = random_params(rng)
        soil, tool, op = to_pytrees(p)
        d = jnp.asarray(rng.uniform(0, 0.05, 7))
        beta = jnp.asarray(rng.uniform(5, 45, 7) * RAD)
        rho = jnp.asarray(rng.uniform(15, 70, 7) * RAD)
        v, g = op.angular_speed * tool.radius, op.gravity
        a = swick_perumpral.reaction(soil, tool.width, d, beta, v, g, rho)
        b = mckyes.force(soil, tool.width, d, beta, v, g, rho)
        for f in ("total", "weight", "surcharge", "cohesion", "adhesion", "inertia"):
            x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
            np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12 * np.max(np.abs(x)), err_msg=f)


@pytest.mark.parametrize("rule", ["paper", "passive", "critical"])
def test_reece_equals_swick_perumpral_without_inertia(rule):
    rng = np.random.default_rng(2)
    resp_sp = jax.jit(lambda *a: response(ModelConfig("swick-perumpral", rule), *a))
    resp_re = jax.jit(lambda *a: response(ModelConfig("reece", rule), *a))
    for _ in range(3):
        p = random_params(rng)
        p["omega"] = 0.0  # no inertia: the two are the same equation
        soil, tool, op = to_pytrees(p)
        theta = jnp.asarray(rng.uniform(-p["alpha"], p["alpha"], 11))
        a = resp_sp(soil, tool, op, theta)
        b = resp_re(soil, tool, op, theta)
        np.testing.assert_allclose(np.asarray(b.torque), np.asarray(a.torque), rtol=1e-10)
        np.testing.assert_allclose(np.asarray(b.force), np.asarray(a.force), rtol=1e-10)
        # ... and with inertia Reece is exactly SP minus its inertia term.
        p["omega"] = 2.0
        soil, tool, op = to_pytrees(p)
        a = resp_sp(soil, tool, op, theta)
        b = resp_re(soil, tool, op, theta)
        if rule != "critical":  # the critical angle itself depends on the inertia term
            np.testing.assert_allclose(
                np.asarray(b.torque), np.asarray(a.torque - a.t_inertia), rtol=1e-10
            )
            assert np.all(np.asarray(a.t_inertia)[np.asarray(a.depth) > 0] > 0)
