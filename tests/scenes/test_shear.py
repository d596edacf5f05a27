"""The virtual direct shear test on a tiny specimen, and its Mohr--Coulomb fit.

One tiny test (two normal stresses, a short travel, a fast shear: I = 3e-3) is run per module
and its runs are checked for what the test claims: the servo holds the normal stress, the shear
force the upper box and the platen exert equals what the contacts carry across the shear plane,
the records are what the files say, and a rerun resumes without recomputing.
"""

import json
import math
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith import dem
from jaxregolith.dem.forces import compute_forces, derived_quantities
from jaxregolith.scenes import shear
from jaxregolith.errors import InputError
from jaxregolith.scenes.mohr_coulomb import fit_envelope

# one xdist worker runs each of these modules whole (--dist loadgroup): their fixtures are
# a minute or more each, computed once and not waited for by the other worker
# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = [pytest.mark.xdist_group("tiny-shear"), pytest.mark.engine_opt_level(3)]

SPEC = shear.ShearSpec(scale="tiny", bulk_density=1350.0, normal_stresses=(300.0, 1000.0),
                       height_d=4.0, travel_fraction=0.03, inertial_number=3e-3)


def test_mohr_coulomb_fit_is_exact_on_a_line_and_its_errors_are_the_textbook_ones():
    sig = np.array([100.0, 300.0, 700.0, 1500.0])
    c, phi = 230.0, 31.0
    env = fit_envelope(sig, c + sig * math.tan(math.radians(phi)))
    assert env.cohesion_Pa == pytest.approx(c, abs=1e-9)
    assert env.friction_angle_deg == pytest.approx(phi, abs=1e-12)
    assert env.r2 == pytest.approx(1.0, abs=1e-14) and env.cohesion_se_Pa < 1e-9
    # with scatter: the standard errors of ordinary least squares, written out independently
    tau = c + sig * math.tan(math.radians(phi)) + np.array([12.0, -20.0, 7.0, 3.0])
    env = fit_envelope(sig, tau)
    xm = sig.mean()
    sxx = np.sum((sig - xm) ** 2)
    slope = np.sum((sig - xm) * (tau - tau.mean())) / sxx
    icpt = tau.mean() - slope * xm
    s2 = np.sum((tau - icpt - slope * sig) ** 2) / (sig.size - 2)
    assert env.cohesion_Pa == pytest.approx(icpt, rel=1e-12)
    assert math.tan(math.radians(env.friction_angle_deg)) == pytest.approx(slope, rel=1e-12)
    assert env.cohesion_se_Pa == pytest.approx(math.sqrt(s2 * (1 / sig.size + xm**2 / sxx)), rel=1e-10)
    se_slope = math.sqrt(s2 / sxx)
    assert env.friction_angle_se_deg == pytest.approx(math.degrees(se_slope / (1 + slope**2)), rel=1e-10)
    two = fit_envelope([100.0, 200.0], [50.0, 110.0])
    assert two.dof == 0 and math.isnan(two.cohesion_se_Pa) and two.cohesion_Pa == pytest.approx(-10.0)


@pytest.fixture(scope="module")
def tested(shared_dir, shared_lock):
    """The tiny test, run once per session (whichever xdist worker gets there first; the others
    read it), with the last record's state of each run kept for the force balance."""
    import pickle

    out = shared_dir / "shear"
    path = shared_dir / "shear.pkl"
    with shared_lock(shared_dir / "shear.lock"):
        if path.is_file():
            return pickle.loads(path.read_bytes())
        kept = {}
        original = shear.shear_once

        def keep_last(spec, sp, sigma, **kw):
            def record(k, state, walls, t):
                kept[sigma] = (k, state, walls, t, int(state.pairs.capacity),
                               dem.rollout_jit._cache_size())
            return original(spec, sp, sigma, record_state=record, **kw)

        shear.shear_once = keep_last
        try:
            result = shear.run_shear(SPEC, out, replicates=1)
        finally:
            shear.shear_once = original
        path.write_bytes(pickle.dumps((out, result, kept)))
        return out, result, kept


def test_the_servo_holds_the_normal_stress(tested):
    """Consolidation reaches the target (within 2 % for ten servo intervals), and over the
    shear the interval-mean normal stress is within 5 % of it on average (measured: 0.6 % at
    300 Pa, 3.7 % at 1000 Pa; without the integral part of the control 7.5 %). A small
    specimen sheared fast collapses now and then -- the shear stress drops, and the normal
    stress with it by up to 30 % for a few intervals until the platen has followed: that is the
    soil, and ``servo_error_rel`` reports it."""
    _, result, _ = tested
    for run in result.runs[0]:
        assert run.info["consolidated"]
        err = np.abs(run.normal_stress_measured_Pa - run.normal_stress_Pa) / run.normal_stress_Pa
        assert np.mean(err) < 0.05, (run.normal_stress_Pa, err.mean())
        assert run.servo_error_rel == pytest.approx(np.max(err))
        assert run.inertial_number <= 3e-3 * (1 + 1e-12)


def test_the_wall_shear_force_equals_the_contacts_across_the_shear_plane(tested):
    """At the last record: the horizontal force the particles above the shear plane get from
    the walls (the upper box and the platen push them) balances the force they get from the
    particles below through the contacts across the plane, to within their inertia (a few %
    at I = 3e-3); and the walls' part is the shear force the test reports."""
    _, result, kept = tested
    for run in result.runs[0]:
        k, state, walls, t, _, _ = kept[run.normal_stress_Pa]
        p = state.particles
        params = SPEC.mats.to_params(density=result.specimens[0].particle_density,
                                     gravity=(0.0, 0.0, 0.0))
        _, _, width, height = shear._geometry(SPEC)
        cfg = dem.make_config(1e-6, dem.Box((0, 0, 0), (width, width, 2 * height),
                                            (False, False, False)),
                              p.radius, params, rolling=SPEC.rolling, cohesion=SPEC.cohesion,
                              check_dt=False, wall_lists=False)
        derived = derived_quantities(p, params)
        f_pp, *_ = compute_forces(p, state.pairs, (), (), params, cfg, (), t, derived, 0.0)
        f_all = p.force
        above = np.asarray(p.pos[:, 2]) > 0.5 * height
        across = float(jnp.sum(jnp.where(above, f_pp[:, 0], 0.0)))       # from below
        from_walls = float(jnp.sum(jnp.where(above, f_all[:, 0] - f_pp[:, 0], 0.0)))
        assert from_walls > 0 and across < 0
        assert abs(across + from_walls) < 0.1 * from_walls, (across, from_walls)
        area = width * width
        # the walls' force on the upper part is the shear force the test reports (the record
        # is the mean over the last servo interval, the state its last step: within 30 %)
        assert from_walls / area == pytest.approx(run.shear_stress_Pa[-1], rel=0.3)


def test_one_compile_for_the_whole_shear(tested):
    """The servo changes the walls' values, not their shapes: no recompiles between the
    shear's records while the pair list keeps its capacity."""
    _, result, kept = tested
    for sigma, (k, state, walls, t, cap, cache) in kept.items():
        assert cache >= 1
    caps = {v[4] for v in kept.values()}
    sizes = [v[5] for v in kept.values()]
    if len(caps) == 1:
        assert sizes[0] == sizes[-1]


def test_files_and_resume(tested, monkeypatch, capsys):
    from jaxregolith.scenes.shear_files import write_shear_outputs

    out, result, _ = tested
    summary = write_shear_outputs(out, result, command="test")
    for key in ("cohesion_Pa", "cohesion_se_Pa", "friction_angle_deg", "friction_angle_se_deg",
                "r2", "normal_stresses_Pa", "peak_shear_stresses_Pa", "residual_cohesion_Pa",
                "residual_friction_angle_deg", "bulk_density_kg_m3", "solid_fraction",
                "inertial_number_max", "bond_numbers", "particles", "steps", "wall_s",
                "materials", "seed", "commit"):
        assert key in summary
    assert summary["normal_stresses_Pa"] == [300.0, 1000.0]
    assert summary["runs_wall_s"] == pytest.approx(sum(r.wall_s for r in result.runs[0]), rel=1e-12)
    # Bo = 1.5 pi Gamma R* / (sigma d^2): inversely proportional to the normal stress
    from jaxregolith.scenes.scales import get_scale

    r = get_scale("tiny").radius_mean
    gamma = SPEC.mats.particle_particle.surface_energy_J_m2
    assert summary["bond_numbers"][0] == pytest.approx(1.5 * math.pi * gamma * r / 2 / (300.0 * 4 * r * r), rel=1e-12)
    assert summary["bond_numbers"][0] == pytest.approx(summary["bond_numbers"][1] * 1000 / 300, rel=1e-12)
    rows = (out / "shear.csv").read_text().splitlines()
    assert rows[1] == "replicate,normal_stress_Pa,displacement_m,shear_stress_Pa,normal_stress_measured_Pa,dilation_m"
    assert len(rows) - 2 == sum(r.displacement_m.size for r in result.runs[0])
    assert (out / "shear.png").stat().st_size > 10_000
    json.loads((out / "summary.json").read_text())
    import meshio

    snap = meshio.read(out / "snapshots" / "rep0_300Pa.vtu")
    np.testing.assert_array_equal(snap.points, result.runs[0][0].final_pos)
    upper = snap.point_data["upper"].astype(bool)
    assert 0 < upper.sum() < upper.size   # both halves of the box hold particles
    # a rerun finds every run finished and computes nothing
    monkeypatch.setattr(shear, "shear_once", lambda *a, **k: pytest.fail("recomputed a finished run"))
    again = shear.run_shear(SPEC, out, replicates=1)
    assert (again.peak.cohesion_Pa, again.peak.friction_angle_deg) == (
        result.peak.cohesion_Pa, result.peak.friction_angle_deg)
    np.testing.assert_array_equal(again.runs[0][1].shear_stress_Pa, result.runs[0][1].shear_stress_Pa)


def test_replicate_statistics_cover_every_scalar(tested, tmp_path):
    """With two replicates every scalar is also given as *_mean, *_std and the per-replicate
    list (two copies of the tiny test: the means are its values, the spreads zero)."""
    from dataclasses import replace as dc_replace

    from jaxregolith.scenes.shear_files import write_shear_outputs

    _, result, _ = tested
    twice = dc_replace(result, runs=[result.runs[0]] * 2,
                       per_replicate=[result.per_replicate[0]] * 2,
                       specimens=[result.specimens[0]] * 2)
    s = write_shear_outputs(tmp_path, twice, command="test")
    for key in ("cohesion_Pa", "friction_angle_deg", "r2", "residual_cohesion_Pa",
                "residual_friction_angle_deg", "solid_fraction", "inertial_number_max"):
        assert s[f"{key}_std"] == 0.0 and len(s[f"{key}_replicates"]) == 2
    assert s["cohesion_Pa_mean"] == pytest.approx(result.per_replicate[0][0].cohesion_Pa, rel=1e-12)
    assert s["peak_shear_stresses_Pa_mean"] == [r.peak_Pa for r in result.runs[0]]
    assert s["peak_shear_stresses_Pa_std"] == [0.0, 0.0]


def test_a_pour_surface_energy_shares_the_pour_of_the_test_at_that_energy():
    """Tests at several surface energies with one pour surface energy shear one specimen: the
    pour's cache key is the key of the test whose own surface energy that is."""
    base = shear.ShearSpec(scale="tiny")
    at = lambda g: replace(base, materials=base.mats.with_contact(surface_energy_J_m2=g))  # noqa: E731
    fixed = [replace(at(g), pour_surface_energy=0.2).validate() for g in (0.0, 0.4)]
    assert {s.pour_key(0) for s in fixed} == {at(0.2).pour_key(0)}
    assert at(0.0).pour_key(0) != at(0.2).pour_key(0)  # without it each pours its own
    assert fixed[0].mats.particle_particle.surface_energy_J_m2 == 0.0  # the test keeps its own
    with pytest.raises(InputError, match="surface_energy"):
        replace(base, pour_surface_energy=-1.0).validate()


def test_a_run_as_a_dask_task_equals_the_run_here(tested, tmp_path, monkeypatch):
    """The one run not yet done (1000 Pa; 300 Pa is copied in as done) is sheared as a task
    on a pinned single-device Dask worker (forced: one task would otherwise run here), from
    the pour cached here: it equals this process's run bit for bit, and the envelope is the
    same."""
    import shutil

    out, result, _ = tested
    shutil.copytree(out / "checkpoint", tmp_path / "checkpoint")
    done = shear._run_path(tmp_path, SPEC, 0, 300.0)
    done.parent.mkdir()
    shutil.copy(shear._run_path(out, SPEC, 0, 300.0), done)
    calls = []
    real = shear.run_or_raise
    monkeypatch.setattr(shear, "runs_here", lambda *a: False)
    monkeypatch.setattr(shear, "run_or_raise", lambda fn, tasks, **k: calls.append(
        list(tasks)) or real(fn, tasks, **k))
    tasks = shear.run_shear(SPEC, tmp_path, replicates=1, workers=2)
    assert calls == [["pour 0"], ["replicate 0 at 1000 Pa"]]
    for here, there in zip(result.runs[0], tasks.runs[0]):
        assert there.normal_stress_Pa == here.normal_stress_Pa
        np.testing.assert_array_equal(there.shear_stress_Pa, here.shear_stress_Pa)
        np.testing.assert_array_equal(there.final_pos, here.final_pos)
    assert tasks.peak.cohesion_Pa == result.peak.cohesion_Pa


def test_the_box_s_wall_lists_equal_testing_every_particle_chunk_by_chunk(tested):
    """The engine lists the box's plates and the servo platen (whose speed changes every servo
    interval: the lists are remade from each wall's summed travel). From the same state, each
    interval run with the lists gives the forces of the run that tests every particle."""
    out, _, _ = tested
    sp = shear.prepare_specimen(SPEC, 0, cache_dir=out / "checkpoint")
    worst, listed = [], []

    def advance(state, params, cfg, walls, n, shearing):
        caps = state.pairs.wall_capacity
        every = replace(state, pairs=replace(state.pairs, wall_idx=tuple(
            jnp.zeros((0,), jnp.int32) for _ in caps)))
        a = dem.simulate(state, params, cfg, walls, n_steps=n, chunk=n)
        b = dem.simulate(every, params, cfg, walls, n_steps=n, chunk=n)
        fa, fb = np.asarray(a.outputs.wall_force), np.asarray(b.outputs.wall_force)
        worst.append(float(np.max(np.abs(fa - fb)) / np.max(np.abs(fb))))
        idx = a.state.pairs.wall_idx
        listed.append([int(np.sum(np.asarray(i) < sp.radius.size)) for i in idx])
        return a.state, fa

    shear.shear_once(replace(SPEC, travel_fraction=0.002), sp, 1000.0, advance=advance)
    assert len(worst) > 20 and max(worst) < 1e-9
    lists = np.array(listed)  # [interval, wall]: floor, lower box, upper box, platen
    assert np.all(lists > 0) and np.all(lists < sp.radius.size)


# ---------------------------------------------------------------------------------------------
# The peak's derivative (scenes/shear_gradient.py): the records are the plain test's, and the
# forward-mode tangent of a servo interval is the central difference of that interval
# ---------------------------------------------------------------------------------------------

NAMES = ("surface_energy", "static_friction", "rolling_friction")


@pytest.fixture(scope="module")
def sensitivity(tested):
    from jaxregolith.scenes import shear_gradient as sg

    out, result, _ = tested
    sp = shear.prepare_specimen(SPEC, 0, cache_dir=out / "checkpoint")
    spec = replace(SPEC, travel_fraction=0.006)
    first = {}
    runner = sg._Runner(NAMES, 2)

    def advance(state, params, cfg, walls, n, shearing):
        if shearing and not first:
            first.update(state=state, params=params, cfg=cfg, walls=tuple(walls), n=n)
        return runner(state, params, cfg, walls, n, shearing)

    traced = shear.shear_once(spec, sp, 300.0, advance=advance)
    two_pass = sg.shear_sensitivity(spec, sp, 300.0, NAMES, horizon=100,
                                    windows=("peak", "residual"))
    # the plain test's run at 300 Pa: the same consolidation and speed, a longer travel, so
    # its first records are this run's
    plain = next(r for r in result.runs[0] if r.normal_stress_Pa == 300.0)
    return spec, sp, plain, traced, runner, first, two_pass


def test_the_derivative_run_is_the_plain_test(sensitivity):
    _, _, plain, traced, runner, _, _ = sensitivity
    k = traced.shear_stress_Pa.size
    assert len(runner.d_f) == k and 8 <= k < plain.shear_stress_Pa.size
    np.testing.assert_allclose(traced.shear_stress_Pa, plain.shear_stress_Pa[:k], rtol=1e-9)
    np.testing.assert_allclose(traced.dilation_m, plain.dilation_m[:k], rtol=1e-9, atol=1e-15)
    assert runner.forced == 0


def test_a_servo_interval_tangent_is_the_central_difference(sensitivity):
    from jaxregolith.scenes.shear_gradient import _wall_forces
    from jaxregolith.scenes.tangent import stretch_jit, zero_tangent

    _, _, _, _, runner, first, _ = sensitivity
    x0 = np.array([float(getattr(first["params"].pp, n)) for n in NAMES])
    g = runner.d_f[0]  # [P, W, 3]: the first interval, its tangent started at zero

    zero = zero_tangent(first["state"], NAMES)  # the runner's own compiled program

    def mean_force(x):
        seen, *_ = stretch_jit(first["state"], zero, first["params"], first["cfg"],
                               first["walls"], NAMES, jnp.asarray(x), first["n"], _wall_forces)
        return np.asarray(seen).mean(axis=0)

    for k in range(len(NAMES)):
        h = 1e-6 * x0[k]
        e = np.eye(len(NAMES))[k] * h
        fd = (mean_force(x0 + e) - mean_force(x0 - e)) / (2 * h)
        scale = np.max(np.abs(fd[2:, :]))  # the upper box and the platen
        assert scale > 0
        np.testing.assert_allclose(g[k, 2:, :], fd[2:, :], rtol=0, atol=1e-5 * scale)


def test_peak_and_residual_gradients_are_their_windows_means(sensitivity):
    from jaxregolith.scenes import shear_gradient as sg
    from jaxregolith.scenes.mohr_coulomb import peak_window, residual_window

    spec, _, _, traced, runner, _, two_pass = sensitivity
    area = shear._geometry(spec)[2] ** 2
    d_f = np.stack(runner.d_f)
    sens = sg.ShearSensitivity(traced, NAMES, np.zeros(3),
                               -(d_f[:, :, 2, 0] + d_f[:, :, 3, 0]) / area, d_f[:, :, 3, 2] / area,
                               100, 0)
    w = peak_window(traced.shear_stress_Pa)
    v, g = sens.peak()
    assert v == pytest.approx(traced.shear_stress_Pa[w].mean(), rel=1e-12)
    np.testing.assert_allclose(g, sens.d_tau[w].mean(axis=0))
    _, g_sigma = sens.peak(slope=0.5)
    np.testing.assert_allclose(g_sigma, g - 0.5 * sens.d_sigma[w].mean(axis=0))
    v, g = sens.residual()
    tail = residual_window(traced.displacement_m)
    assert v == pytest.approx(traced.shear_stress_Pa[tail].mean(), rel=1e-12)
    np.testing.assert_allclose(g, sens.d_tau[tail].mean(axis=0))
    assert np.all(np.isfinite(sens.d_tau)) and np.all(np.isfinite(sens.d_sigma))
    # the two-pass estimator: the same derivatives where it computes them (the windows'
    # restart blocks), NaN elsewhere, at the cost of the plain test and a few blocks
    np.testing.assert_allclose(two_pass.run.shear_stress_Pa, traced.shear_stress_Pa, rtol=1e-9)
    done = np.isfinite(two_pass.d_tau[:, 0])
    assert done[w].all() and done[tail].all() and not done.all()
    np.testing.assert_allclose(two_pass.d_tau[done], sens.d_tau[done], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(two_pass.peak(0.5)[1], g_sigma, rtol=1e-9)
    with pytest.raises(InputError, match="windows"):
        sg.shear_sensitivity(spec, None, 300.0, NAMES, windows=("middle",))
