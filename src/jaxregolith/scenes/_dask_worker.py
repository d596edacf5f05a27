"""The Dask worker plugin of :mod:`.tasks` (a module of its own: importing ``distributed`` takes
a second, and only a run with worker processes needs it)."""

from __future__ import annotations

from distributed import WorkerPlugin

from jaxregolith._xla import cpu_devices
from jaxregolith.scenes.tasks import pin_process

__all__ = ["PinnedJaxWorker"]


class PinnedJaxWorker(WorkerPlugin):
    """Pin the worker process to its CPU set (chosen by the worker's name, 0..k-1 in a
    LocalCluster) with one XLA CPU device per CPU, before the worker's first JAX computation
    (the float64 setting comes with each task: :func:`~.tasks.run_tasks`)."""

    name = "jaxregolith-pinned-jax"

    def __init__(self, sets: list[set[int]]):
        self.sets = [sorted(s) for s in sets]

    def setup(self, worker):
        try:
            index = int(worker.name)
        except (TypeError, ValueError):
            index = 0
        cpus = set(self.sets[index % len(self.sets)])
        pin_process(cpus)
        cpu_devices(len(cpus))
