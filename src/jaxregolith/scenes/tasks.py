"""Independent DEM runs (a study's cases, an excavation's replicates) as tasks on Dask.

:func:`run_tasks` runs ``fn(*args)`` for every task and returns the results by key, with the
tasks that failed (each with its error) apart, so that one bad case costs only itself:

* ``workers = 1`` and no scheduler: in this process, one after another (no cluster to start;
  the task's own progress bars show).
* ``workers = k > 1``: a Dask ``LocalCluster`` of k worker processes, one thread each, each
  pinned to its own share of this process's CPUs with one XLA CPU device per CPU of its share
  and this process's float64 setting. XLA's intra-op threads do little for scenes of this size
  (on a 2-core Xeon a benchmark step took 3.1-3.6 ms pinned to one core and 3.5 ms on both),
  so k = the number of cores runs about k cases in the time of one.
* ``scheduler = "tcp://host:8786"``: an existing Dask cluster (``dask scheduler`` and
  ``dask worker``, or dask-jobqueue's ``SLURMCluster``; README). Its workers are used as they
  are configured (no pinning), and they must see the same files as this process (a shared file
  system): every task writes its own folder, and reads the beds poured here. Each task runs
  with this process's float64 setting.

A failed task is retried once (Dask's ``retries``; in-process the same); a task that fails
twice is returned in the failures, the others are kept. Results do not depend on where a task
ran: a case in a worker pinned to one CPU (one device) equals, bit for bit, the same case run
in a process with one device (tested). A progress bar counts finished tasks.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

from tqdm.auto import tqdm

from jaxregolith._xla import enable_compile_cache, usable_cores
from jaxregolith.errors import InputError

__all__ = ["run_tasks", "run_or_raise", "TaskFailure", "TasksFailed", "cpu_sets",
           "default_workers", "pin_process", "runs_here"]


@dataclass(frozen=True)
class TaskFailure:
    """A task that failed twice: its key and the last error, as ``Type: message``."""

    key: str
    error: str


class TasksFailed(RuntimeError):
    """Some tasks failed twice (the others' results are kept on disk): ``failures`` maps
    each failed task's name to its error."""

    def __init__(self, failures: dict[str, str]):
        self.failures = dict(failures)
        lines = "; ".join(f"{k}: {v}" for k, v in self.failures.items())
        super().__init__(f"{len(self.failures)} task(s) failed twice ({lines}); the others "
                         "finished and are kept: run the same command again to retry")


def default_workers() -> int:
    """One worker per usable core (this process's affinity mask)."""
    return usable_cores()


def runs_here(workers: int | None, scheduler: str | None, tasks: int) -> bool:
    """Whether :func:`run_tasks` runs ``tasks`` tasks in this process (then they may show
    their own progress bars)."""
    if workers is None:
        workers = default_workers()
    return scheduler is None and min(len(cpu_sets(workers)), tasks) <= 1


def cpu_sets(workers: int) -> list[set[int]]:
    """This process's CPUs split round-robin into ``workers`` disjoint, non-empty sets."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else list(
        range(os.cpu_count() or 1))
    workers = max(1, min(workers, len(cpus)))
    return [set(cpus[k::workers]) for k in range(workers)]


def pin_process(cpus: set[int]) -> None:
    """Pin every thread of this process to ``cpus`` (Linux; elsewhere nothing): threads started
    later (XLA's pool) inherit the mask of the thread that starts them."""
    if not hasattr(os, "sched_setaffinity"):
        return
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile
            pass


def _with_parents_config(fn, x64: bool, cache_dir, args):
    """``fn(*args)`` in a worker with the submitting process's float64 setting and compilation
    cache folder (a cluster's workers are not started by it; a worker with its own cache folder
    keeps it)."""
    import jax

    jax.config.update("jax_enable_x64", x64)
    if cache_dir is not None and jax.config.jax_compilation_cache_dir is None:
        enable_compile_cache(cache_dir, min_compile_s=jax.config.
                             jax_persistent_cache_min_compile_time_secs)
    return fn(*args)


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _serial(fn, tasks, retries, bar):
    results, failures = {}, {}
    for key, args in tasks.items():
        for attempt in range(retries + 1):
            try:
                results[key] = fn(*args)
                break
            except Exception as exc:  # noqa: BLE001 -- reported, the other tasks go on
                if attempt == retries:
                    failures[key] = TaskFailure(key, _error(exc))
        if bar is not None:
            bar.update(1)
    return results, failures


def run_tasks(fn, tasks: dict, *, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, desc: str = "cases", retries: int = 1):
    """Run ``fn(*args)`` for every ``key: args`` of ``tasks``; returns ``(results, failures)``,
    two dicts by key (a :class:`TaskFailure` for each task that failed ``retries + 1`` times).

    ``fn`` must be importable by the workers (a module-level function of an installed module;
    or registered with ``cloudpickle.register_pickle_by_value``). ``workers``: local worker
    processes (default: one per usable core; 1 runs here, serially); ``scheduler``: the address
    of an existing Dask scheduler instead. KeyboardInterrupt stops the run (the cluster is shut
    down; a DEM case saves checkpoints every 30 s and resumes when run again).
    """
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not (isinstance(workers, int) and workers >= 1):
        raise InputError(f"workers = {workers!r} must be an integer >= 1 (worker processes)",
                         parameter="workers")
    keys = list(tasks)
    if not keys:
        return {}, {}
    sets = cpu_sets(workers)
    local = min(len(sets), len(keys))
    here = runs_here(workers, scheduler, len(keys))
    bar = None
    if progress:
        where = "here" if here else (scheduler or f"{local} workers")
        bar = tqdm(total=len(keys), desc=f"{desc} ({where})", unit="task")
    try:
        if here:
            return _serial(fn, tasks, retries, bar)
        return _distributed(fn, tasks, scheduler, sets[:local], retries, bar)
    finally:
        if bar is not None:
            bar.close()


def run_or_raise(fn, tasks: dict, **kwargs) -> dict:
    """:func:`run_tasks` for runs that save their own results (a lab test's runs, the
    replicates): the results by key, or :class:`TasksFailed` naming every task that failed
    twice after the others have finished (``tasks``' keys are the names it gives)."""
    results, failures = run_tasks(fn, tasks, **kwargs)
    if failures:
        raise TasksFailed({k: f.error for k, f in failures.items()})
    return results


def _distributed(fn, tasks, scheduler, sets, retries, bar):
    import jax
    from dask.distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        client, cluster = Client(scheduler), None
    else:
        # no memory limit: a DEM case's memory is its scene's, and a nanny that kills a worker
        # at a fraction of the machine's memory would only turn a large scene into a retry
        cluster = LocalCluster(n_workers=len(sets), threads_per_worker=1, processes=True,
                               memory_limit=0, scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL)
        client = Client(cluster)
    try:
        if cluster is not None:
            from jaxregolith.scenes._dask_worker import PinnedJaxWorker

            client.register_plugin(PinnedJaxWorker(sets))
        x64, cache_dir = bool(jax.config.jax_enable_x64), jax.config.jax_compilation_cache_dir
        futures = {client.submit(_with_parents_config, fn, x64, cache_dir, args,
                                 key=f"jaxregolith-{key}",
                                 retries=retries, pure=False): key for key, args in tasks.items()}
        results, failures = {}, {}
        for fut in as_completed(futures):
            key = futures[fut]
            if fut.status == "finished":
                results[key] = fut.result()
            else:
                failures[key] = TaskFailure(key, _error(fut.exception()))
            if bar is not None:
                bar.update(1)
        return results, failures
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
