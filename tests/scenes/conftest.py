"""The tiny excavation bed and its two sweeps, computed once per test session and shared.

Under pytest-xdist the workers share one folder above their own temporary folders; the first
worker to get the lock computes there (the pour takes a minute on this CPU, each sweep about
as long), the others read what it wrote -- once per session, whichever worker runs which test.
The tiny bed itself is the one data/beds ships (scripts/make_shipped_bed.py pours it with
today's code; tests/scenes/test_shipped_bed.py fails when it is stale): the tests start from it
instead of pouring it again. The pour itself is tested where the penetration test pours its bed
(the same ``scenes.bed.pour``).
"""

import contextlib
import fcntl
import pickle
import shutil
from dataclasses import replace

import pytest

from jaxregolith._data import data_dir
from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import bed_path, prepare_bed
from jaxregolith.scenes.dig import run_sweep

#: The tiny scene of the dig tests: entry 10 deg, a 4-diameter culling margin (the default,
#: 5 d, leaves every particle of this small bed mobile, and the culled run would not differ
#: from the full one).
TINY_SCENE = ex.make_scene(10.0, 1524.0, "earth", "tiny", cull_margin_d=4.0)


@pytest.fixture(scope="session")
def tiny_scene():
    return TINY_SCENE


@pytest.fixture(scope="session")
def shared_dir(tmp_path_factory, worker_id):
    root = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # xdist: the workers' folders share this parent
        root = root.parent
    d = root / "shared-fixtures"
    d.mkdir(exist_ok=True)
    return d


@contextlib.contextmanager
def _locked(path):
    with open(path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def shared_lock():
    """``with shared_lock(path):`` -- a file lock the xdist workers share."""
    return _locked


@pytest.fixture(scope="session")
def tiny_bed_cache(shared_dir):
    cache = shared_dir / "tiny-bed-cache"
    cache.mkdir(exist_ok=True)
    with _locked(shared_dir / "bed.lock"):
        shipped = bed_path(TINY_SCENE, data_dir() / "beds")
        if shipped.is_file() and not (cache / shipped.name).is_file():
            shutil.copy(shipped, cache / shipped.name)
        # the tiny bed does not depend on the culling margin: every tiny scene of the tests
        # at entry 10 deg, 1524 kg/m^3, has this bed
        prepare_bed(TINY_SCENE, cache_dir=cache)
    return cache


def _shared_sweep(shared_dir, tiny_bed_cache, name, scene):
    path = shared_dir / f"{name}.pkl"
    with _locked(shared_dir / f"{name}.lock"):
        if path.is_file():
            return pickle.loads(path.read_bytes())
        res = run_sweep(scene, prepare_bed(scene, cache_dir=tiny_bed_cache))
        path.write_bytes(pickle.dumps(res))
        return res


@pytest.fixture(scope="session")
def tiny_culled(shared_dir, tiny_bed_cache):
    """The tiny sweep at the 4-diameter culling margin."""
    return _shared_sweep(shared_dir, tiny_bed_cache, "culled", TINY_SCENE)


@pytest.fixture(scope="session")
def tiny_full(shared_dir, tiny_bed_cache):
    """The tiny sweep with every particle simulated."""
    return _shared_sweep(shared_dir, tiny_bed_cache, "full", replace(TINY_SCENE, cull_margin=None))
