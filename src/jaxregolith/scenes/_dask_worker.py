"""The Dask worker plugin of :mod:`.tasks` (a module of its own: importing ``distributed`` takes
a second, and only a run with worker processes needs it)."""

from __future__ import annotations

from distributed import WorkerPlugin

from jaxregolith._xla import cpu_devices
from jaxregolith.scenes.tasks import pin_process

__all__ = ["PinnedJaxWorker"]


class PinnedJaxWorker(WorkerPlugin):
    """Pin the worker process to its CPU set (chosen by the worker's name, 0..k-1 in a
    LocalCluster) with one XLA CPU device per CPU, and the parent's float64 setting, before
    the worker's first JAX computation."""

    name = "jaxregolith-pinned-jax"

    def __init__(self, sets: list[set[int]], x64: bool):
        self.sets = [sorted(s) for s in sets]
        self.x64 = x64

    def setup(self, worker):
        import jax

        try:
            index = int(worker.name)
        except (TypeError, ValueError):
            index = 0
        cpus = set(self.sets[index % len(self.sets)])
        pin_process(cpus)
        cpu_devices(len(cpus))
        jax.config.update("jax_enable_x64", self.x64)
