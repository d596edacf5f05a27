"""The tiny excavation bed, poured once per test session and shared by every module that digs it.

Under pytest-xdist the workers share one folder above their own temporary folders; the first
worker to get the lock pours the bed there (``prepare_bed`` writes it atomically), the others
read it (one pour instead of one per module and worker: it takes a minute on this CPU).
"""

import fcntl

import pytest

from jaxregolith.scenes import excavation as ex
from jaxregolith.scenes.bed_cache import prepare_bed


@pytest.fixture(scope="session")
def tiny_bed_cache(tmp_path_factory, worker_id):
    root = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # xdist: the workers' folders share this parent
        root = root.parent
    cache = root / "tiny-bed-cache"
    cache.mkdir(exist_ok=True)
    with open(root / "tiny-bed-cache.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            # the tiny bed does not depend on the culling margin or the entry angle's sample:
            # every tiny scene of the tests at entry 10 deg, 1524 kg/m^3, has this bed
            prepare_bed(ex.make_scene(10.0, 1524.0, "earth", "tiny"), cache_dir=cache)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return cache
