"""``dem excavate`` killed at a random sample resumes and gives the rows of an uninterrupted run.

A subprocess runs the tiny scene with a checkpoint after every sample; it is killed with
SIGKILL once a random number of samples is done (at most the samples since the last
checkpoint are lost); the same command, in this process, resumes and is interrupted as Ctrl-C
interrupts it (``_thread.interrupt_main``: a KeyboardInterrupt in the main thread, what SIGINT
raises; it saves a checkpoint on the way out and exits 130), and the same command finishes the
run. Its torque.csv rows must equal those of an uninterrupted run, bit for
bit (one device, float64: the state is saved exactly and the same compiled code continues it),
and its summary must account for all three sessions and list every snapshot.
"""

import _thread
import csv
import json
import os
import pickle
import random
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

from jaxregolith.cli import Terminated, main
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import bed_path

ARGS = ["dem", "excavate", "--entry-angle", "10", "--bulk-density", "1524", "--gravity", "earth",
        "--scale", "tiny", "--no-progress", "--checkpoint-every", "1"]


@pytest.fixture(scope="module")
def bed_file(tiny_bed_cache):
    """The tiny scene's bed (conftest.py pours it once; every run below finds it in its
    checkpoint folder)."""
    path = bed_path(ex.make_scene(10.0, 1524.0, "earth", "tiny"), tiny_bed_cache)
    assert path.is_file()
    return path


def _seeded_out(path, bed_file):
    (path / "checkpoint").mkdir(parents=True)
    shutil.copy(bed_file, path / "checkpoint" / bed_file.name)
    return path


def _rows(out):
    with open(out / "torque.csv") as fh:
        return [r for r in csv.reader(l for l in fh if not l.startswith("#"))]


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


def test_killed_and_interrupted_runs_resume_to_the_uninterrupted_rows(tmp_path, bed_file, capsys):
    ref = _seeded_out(tmp_path / "ref", bed_file)
    assert main(ARGS + ["--out", str(ref)]) == 0
    ref_summary = json.loads((ref / "summary.json").read_text())
    n = ref_summary["samples_planned"]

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
    watcher.start()
    try:
        rc = main(ARGS + ["--out", str(out)])
    finally:
        stop.set()
        watcher.join()
    assert rc == 130 and "interrupted" in capsys.readouterr().err
    assert k2 <= _done(out) < n  # saved on the way out, not finished

    assert main(ARGS + ["--out", str(out)]) == 0
    assert _rows(out) == _rows(ref)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["sessions"] == 3
    from jaxregolith.scenes.scales import scale_materials

    assert summary["materials"] == scale_materials("tiny").to_dict()  # the full parameter set
    assert summary["steps"] == ref_summary["steps"]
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
