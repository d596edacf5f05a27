"""The excavation scene end to end on a tiny bed (about 800 spheres of 5 mm, 60 deg/s), and
``dem excavate``'s resume after a kill and an interruption.

One bed is poured per session (conftest.py) and reused; the sweeps are short (0.4 s).
"""

import _thread
import json
import math
import os
import pickle
import random
import shutil
import signal
import subprocess
import sys
import threading
import time

import jax.numpy as jnp
import numpy as np
import pytest

from jaxregolith.cli import Terminated, main
from jaxregolith.excavation import kinematics
from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.scenes import bed as bed_mod
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import bed_path, prepare_bed
from jaxregolith.scenes.dig import run_sweep

# one xdist worker runs each of these modules whole (--dist loadgroup): their fixtures are
# a minute or more each, computed once and not waited for by the other worker
# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = [pytest.mark.xdist_group("tiny-dig"), pytest.mark.engine_opt_level(3)]

ENTRY = 10.0


@pytest.fixture(scope="module")
def scene(tiny_scene):
    assert math.degrees(tiny_scene.entry_angle) == pytest.approx(ENTRY)
    return tiny_scene


@pytest.fixture(scope="module")
def bed(scene, tiny_bed_cache):
    bed = prepare_bed(scene, cache_dir=tiny_bed_cache)
    assert (tiny_bed_cache / f"bed-{scene.bed_key()}.npz").is_file()  # the shared pour
    return bed


@pytest.fixture(scope="module")
def culled(tiny_culled):
    return tiny_culled


@pytest.fixture(scope="module")
def full(tiny_full):
    return tiny_full


def test_bed_reaches_the_bulk_density_the_paper_way(scene, bed):
    assert bed.n == bed_mod.particle_count(scene.bed)
    assert 0.3 < bed.solid_fraction < 0.7
    assert bed.bulk_density == pytest.approx(1524.0, rel=1e-12)
    assert bed.particle_density * bed.solid_fraction == pytest.approx(1524.0, rel=1e-12)
    assert np.all(bed.pos[:, 2] - bed.radius > -1e-4)  # on the floor, not through it


def test_particle_count_and_mass_conserved(culled, full, bed):
    for res in (culled, full):
        assert res.final_pos.shape == bed.pos.shape
        assert np.all(np.isfinite(res.final_pos))
        np.testing.assert_array_equal(res.radius, bed.radius)  # same particles, same masses
        assert res.info["below_floor"] == 0


def _cohesive_energy_bound(scene, bed):
    """An upper bound [J] on the energy JKR bonds can release as contacts form: each bond's
    attractive force is at most the curve's minimum 3 pi Gamma R* and acts over less than
    twice the critical separation |delta_c| (from delta_c to the overlap where the force turns
    repulsive, which is smaller than |delta_c| on the JKR curve); a random packing holds
    fewer than 6 contacts per particle, the floor and the scoop fewer than 2 more."""
    from jaxregolith import dem
    from jaxregolith.dem.contact import jkr_critical_overlap

    p = ex.scene_params(scene, bed.particle_density)
    e_star, _ = dem.effective_moduli(p.particle, p.particle)
    r_star = 0.5 * float(np.max(bed.radius))
    gamma = scene.surface_energy
    dc = abs(float(jkr_critical_overlap(r_star, float(e_star), gamma)[0]))
    e_wall, _ = dem.effective_moduli(p.particle, p.walls["tool"].elastic)
    dcw = abs(float(jkr_critical_overlap(2 * r_star, float(e_wall), gamma)[0]))
    per_bond = 3 * np.pi * gamma * 2 * r_star * 2 * max(dc, dcw)
    return 8 * bed.n * per_bond


def test_torque_sign_and_energy_balance(culled, full, scene, bed):
    """The soil resists the rotation, and the work the shovel does on it is at least the
    potential energy it gains (energy conservation: the tool's work goes into the soil's
    kinetic, potential, elastic and cohesive energy and into dissipation; the floor and the
    frozen particles do no work). The bound is exact up to the elastic and JKR energies, which
    are bounded here by the pull-off work of every contact that can form (below), and up to
    the approach, where the parked scoop swings to the entry angle and may graze a surface
    peak (the recorded torque starts at entry); the tiny bed's torque is a handful of contacts,
    so a comparison with a continuum model is not asked for (the CPU-scale comparison is
    notebook 02's)."""
    g = 9.8
    for res in (culled, full):
        tq = res.torque_Nm
        assert np.all(np.isfinite(tq))
        assert np.mean(tq) > 0 and tq.max() > 0
        mass = bed.particle_density * 4.0 / 3.0 * np.pi * bed.radius**3
        d_pe = float(np.sum(mass * g * (res.final_pos[:, 2] - bed.pos[:, 2])))
        slack = _cohesive_energy_bound(scene, bed)
        print(f"work {res.work_J:.4g} J, potential energy gained {d_pe:.4g} J, "
              f"cohesive bound {slack:.3g} J")
        assert res.work_J > d_pe - slack, (res.work_J, d_pe, slack)
        # the scoop lifted soil: particles rose by more than a diameter. (The bed as a whole
        # may still sink, settling at its new particle density during the short relaxation,
        # which makes the bound above loose on the 132 mm bed; on the old 91 mm bed it was
        # tight, lifted by particles the scoop kicked through their periodic images.)
        rose = res.final_pos[:, 2] - bed.pos[:, 2] > 2 * float(np.max(bed.radius))
        assert rose.sum() >= 3 and res.work_J > 2 * slack
    # the samples tile the sweep [-alpha, alpha]; depth follows the shared kinematics exactly
    assert culled.rotation_deg[0] == pytest.approx(-ENTRY + 0.5, abs=0.05)
    assert culled.rotation_deg[-1] < ENTRY
    np.testing.assert_allclose(culled.depth_m, kinematics.depth(
        np.radians(culled.rotation_deg), scene.entry_angle, 0.205), atol=1e-15)


def test_culling_freezes_only_soil_the_dig_leaves_at_rest(scene, culled, full, bed):
    """What culling claims, checked exactly: the frozen particles do not move at all, fewer
    particles are integrated, and the flow the scoop makes dies out before the frozen region
    (the mobile particles within one diameter of the margin moved less than a tenth of a
    diameter in the full run, so freezing them changes the boundary the flow sees, not the
    flow). How much culling changes the torque is a statistical question, measured with
    replicates at the CPU scale by benchmarks/excavation_culling.py (docs/culling.md): on
    this bed two runs that differ only in float summation order already differ by ~50 %."""
    from jaxregolith.scenes import shovel as sh
    from jaxregolith.scenes.culling import select_particles

    assert culled.mobile < full.mobile and culled.kept <= full.kept
    tool = sh.paper_shovel(scene.entry_angle, surface_z=bed.surface_z,
                           pivot_xy=(0.5 * bed.length, 0.5 * bed.width))
    mobile, kept = select_particles(scene, bed, tool, 0.5 * float(np.max(bed.radius)))
    moved = np.linalg.norm(culled.final_pos - bed.pos, axis=1)
    assert np.all(moved[~mobile] == 0.0)
    # distance of each particle to the swept volume: the band just inside the margin
    x = jnp.asarray(bed.pos)
    per = jnp.asarray([bed.length, bed.width, 0.0])
    from jaxregolith.dem import minimum_image

    dist = np.asarray(sh.swept_distance(tool, tool.pivot + minimum_image(x - tool.pivot, per),
                                        -tool.entry_angle, tool.entry_angle))
    d = 2 * scene.bed.radius_mean
    band = (dist > scene.cull_margin - d) & (dist <= scene.cull_margin)
    assert band.sum() > 10
    moved_full = np.linalg.norm(full.final_pos - bed.pos, axis=1)
    # the bed's own settling during the relaxation moves every particle a little: compare
    # with the particles farthest from the scoop
    far = dist >= np.quantile(dist, 0.9)
    assert np.max(moved_full[band]) < 0.1 * d + np.max(moved_full[far]), (
        np.max(moved_full[band]) / d, np.max(moved_full[far]) / d)


def test_wall_lists_reproduce_the_full_wall_tests(scene, bed, culled, tmp_path):
    """The scoop and floor tested only against listed particles -- the engine's lists (the
    default: the particles within skin + contact range, rebuilt before the scoop turns skin/2
    at its tip) and the scene's per-stretch lists (``wall_list_margin_d``) -- give the run that
    tests every particle, up to round-off that the bed's chaos amplifies (an e-fold per ~70-100
    steps: from 1e-16 at the start to 1e-13 of the torque after 800 steps of the scoop's
    approach through the surface's peaks, and 1e-6 at entry, 2,196 steps, measured); a
    particle missed by a list would change the torque at order one at the step it is missed."""
    from dataclasses import replace

    from jaxregolith.scenes.dig import setup_rig

    rig = setup_rig(scene, bed, jnp.float64)
    every = replace(rig, cfg=replace(rig.cfg, wall_lists=False))
    n = 800  # the scoop grazes the surface's peaks from step ~150 on
    runs = [r.lists.simulate(r.initial_state(), r.params, r.cfg, r.walls, n, r.theta_park,
                             -scene.entry_angle) for r in (every, rig)]
    assert not any(runs[0].state.pairs.wall_capacity)  # every particle tested, both walls
    floor_cap, scoop_cap = runs[1].state.pairs.wall_capacity
    assert 0 < scoop_cap < rig.idx.size and 0 < floor_cap < rig.idx.size
    listed = np.asarray(runs[1].state.pairs.wall_idx[1])
    assert 0 < np.sum(listed < rig.idx.size) < rig.idx.size
    torque = [np.asarray(r.outputs.wall_torque[:, 1, 1]) for r in runs]
    floor_z = [np.asarray(r.outputs.wall_force[:, 0, 2]) for r in runs]
    assert np.count_nonzero(torque[0]) > 100  # the scoop touched soil
    np.testing.assert_allclose(torque[1], torque[0], rtol=0, atol=1e-10 * np.max(np.abs(torque[0])))
    np.testing.assert_allclose(floor_z[1], floor_z[0], rtol=0,
                               atol=1e-10 * np.max(np.abs(floor_z[0])))
    # the scene's lists, per stretch, against the engine's: the first sample after entry
    lists = run_sweep(replace(scene, wall_list_margin_d=2.0), bed, stop_after_samples=1,
                      checkpoint_dir=tmp_path / "lists", checkpoint_every_s=1e9)
    assert lists.info["wall_list_capacity"] > 0 and "wall_list_capacity" not in culled.info
    assert lists.info["wall_list_mean"] < lists.mobile
    engine = np.asarray(culled.torque_Nm)[: len(lists.torque_Nm)]
    assert len(lists.torque_Nm) >= 1
    np.testing.assert_allclose(lists.torque_Nm, engine, rtol=1e-4,
                               atol=1e-4 * np.max(np.abs(engine)))


ARGS = ["dem", "excavate", "--entry-angle", "10", "--bulk-density", "1524", "--gravity", "earth",
        "--scale", "tiny", "--no-progress", "--checkpoint-every", "1", "--no-cull"]


@pytest.fixture(scope="module")
def bed_file(tiny_bed_cache, bed):
    """The tiny scene's bed file (conftest.py pours it once; every CLI run below finds it in
    its checkpoint folder)."""
    path = bed_path(ex.make_scene(10.0, 1524.0, "earth", "tiny"), tiny_bed_cache)
    assert path.is_file()
    return path


def _seeded_out(path, bed_file):
    (path / "checkpoint").mkdir(parents=True)
    shutil.copy(bed_file, path / "checkpoint" / bed_file.name)
    return path


def _done(out) -> int:
    ck = list((out / "checkpoint").glob("sweep-*.ckpt"))
    if not ck:
        return -1
    try:
        with open(ck[0], "rb") as fh:
            return len(pickle.load(fh)["torque"])
    except (EOFError, pickle.UnpicklingError, OSError):  # pragma: no cover - replaced meanwhile
        return -1


def _run_until(out, samples: int, sig, timeout: float = 300.0):
    """Run the command in a subprocess and send ``sig`` once ``samples`` samples are saved."""
    env = dict(os.environ, JAXREGOLITH_CPU_DEVICES="1")
    proc = subprocess.Popen([sys.executable, "-m", "jaxregolith.cli", *ARGS, "--out", str(out)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    try:
        while _done(out) < samples:
            if proc.poll() is not None:
                raise AssertionError(f"the run ended before it was killed: {proc.communicate()}")
            if time.monotonic() - t0 > timeout:
                raise AssertionError("the run did not reach the sample in time")
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def test_killed_and_interrupted_runs_resume_to_the_uninterrupted_rows(tmp_path, bed_file, capsys,
                                                                       full):
    """``dem excavate`` killed at a random sample resumes and gives the rows of an uninterrupted
    run. A subprocess runs the tiny scene with a checkpoint after every sample and is killed
    with SIGKILL once a random number of samples is done (at most the samples since the last
    checkpoint are lost); the same command, in this process, resumes and is interrupted as
    Ctrl-C interrupts it (``_thread.interrupt_main``: a KeyboardInterrupt in the main thread,
    what SIGINT raises; it saves a checkpoint on the way out and exits 130), and the same
    command finishes the run. Its torque must equal the uninterrupted run's (the ``full``
    fixture: ``--no-cull`` simulates every particle, so it is the same simulation) bit for
    bit -- one device, float64: the state is saved exactly and the
    same compiled code continues it -- and its summary must account for all three sessions
    and list every snapshot."""
    n = full.info["samples_planned"]

    out = _seeded_out(tmp_path / "run", bed_file)
    rng = random.Random(17)
    k1 = rng.randint(2, n // 2)
    rc, _ = _run_until(out, k1, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    lost_at_most_one = _done(out)
    assert lost_at_most_one >= k1  # the checkpoint of every sample up to the kill is there

    k2 = rng.randint(lost_at_most_one + 1, n - 2)
    stop = threading.Event()

    def interrupt_at_k2():
        while not stop.is_set():
            if _done(out) >= k2:
                _thread.interrupt_main()
                return
            time.sleep(0.01)

    watcher = threading.Thread(target=interrupt_at_k2, daemon=True)
    # interrupt_main raises KeyboardInterrupt only under Python's own SIGINT handler, as in a
    # terminal; the test runner's worker process may have another (in the whole suite on the
    # 2-core EPYC the run was then not interrupted and finished), so the test sets it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    watcher.start()
    try:
        rc = main(ARGS + ["--out", str(out)])
    finally:
        stop.set()
        watcher.join()
        signal.signal(signal.SIGINT, previous)
    assert rc == 130 and "interrupted" in capsys.readouterr().err
    assert k2 <= _done(out) < n  # saved on the way out, not finished

    assert main(ARGS + ["--out", str(out)]) == 0
    resumed = read_torque_csv(out / "torque.csv")
    np.testing.assert_array_equal(np.asarray(resumed.torque_Nm), full.torque_Nm)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["sessions"] == 3
    from jaxregolith.scenes.scales import scale_materials

    assert summary["materials"] == scale_materials("tiny").to_dict()  # the full parameter set
    assert summary["steps"] == full.steps and summary["simulated_particles"] == full.kept
    # every session's time is counted: at least the two killed sessions' stepping
    assert summary["total_wall_s"] >= summary["wall_s"] > 0
    assert [s["tag"] for s in summary["snapshots"]] == ["entry", "middle", "exit"]
    pvd = (out / "snapshots" / "series.pvd").read_text()
    for tag in ("entry", "middle", "exit"):
        assert f"particles_{tag}.vtu" in pvd and f"shovel_{tag}.vtu" in pvd


def test_sigterm_is_an_exit_143_and_the_handler_is_restored(monkeypatch, capsys):
    """The CLI turns SIGTERM into an exception (so that the sweep's loop can save its
    checkpoint, as for Ctrl-C above) only while a command runs."""
    import jaxregolith.cli.dem as dem_cli

    def self_terminate(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this returns
        return 0

    monkeypatch.setattr(dem_cli, "_validate", self_terminate)  # read when the parser is built
    before = signal.getsignal(signal.SIGTERM)
    assert main(["dem", "validate"]) == 143
    assert "jaxregolith dem validate: terminated (SIGTERM)" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before
    assert issubclass(Terminated, Exception)


def test_a_study_on_dask_workers_equals_the_serial_run(tmp_path, bed_file, full, monkeypatch):
    """A study's case on a pinned Dask worker process (one CPU, one XLA device; forced for
    one case, which would otherwise run here): its torque equals, bit for bit, the same scene
    run in this process with one device (the ``full`` fixture: no culling, as the study is
    asked here). The bed is poured (here: found) in this process
    before the worker starts. (Cases on two workers, their order and failures:
    tests/scenes/test_study_table.py, with stand-in runners.)"""
    from jaxregolith.scenes import study

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one CPU: the study runs its cases in this process, no workers to test")
    (tmp_path / "beds").mkdir()
    shutil.copy(bed_file, tmp_path / "beds" / bed_file.name)
    monkeypatch.setattr(study, "runs_here", lambda *a: False)
    rows = study.run_study(tmp_path, (20.0,), (1524.0,), ("earth",), scale="tiny",
                           progress=False, workers=2, cull_margin_d=None)
    assert [r["bulk_density_kg_m3"] for r in rows] == [1524.0]
    np.testing.assert_array_equal(rows[0]["torque_Nm"], full.torque_Nm)
    assert rows[0]["steps"] == full.steps
    assert sorted(p.name for p in (tmp_path / "beds").iterdir()) == [bed_file.name]
