"""The paper's DEM full-factorial study (Table 6) on the virtual test bed.

Digging angles 30/50/70 deg (read as the total sweep 2 alpha: entry angles 15/25/35 deg) x bulk
densities 1314/1524/1787 kg/m^3, for each gravity asked for (Earth, Moon). Every case uses one
bed, sized for the largest angle and poured once (the paper's way: the bulk density is set by the
particle density at constant packing), so cases differ only in what the factors change.

Cases are not vmapped: each step's neighbour-list rebuild is a data-dependent ``lax.cond``,
which ``vmap`` turns into a rebuild on every step, several times slower than running the cases
in turn; and the mobile set differs with the angle. They run one after another, or with
``jobs = k`` in k worker processes, each pinned to its own share of the CPUs: XLA's intra-op
threads do little for arrays of this size (on a 2-core Xeon a benchmark step took 3.1-3.6 ms
pinned to one core and 3.5 ms on both), so k = number of cores runs about k cases in the time
of one. The bed is poured once, in the parent, before the workers start.
Finished cases are skipped when the study is run again (their ``summary.json`` is read back) and
an interrupted case resumes from its checkpoint.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxregolith._xla import cpu_devices
from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.params import resolve_gravity
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.excavation import DEFAULT_CULL_MARGIN_D, make_scene
from jaxregolith.scenes.plots import plot_study
from jaxregolith.scenes.workflow import run_one
from jaxregolith.errors import InputError

__all__ = ["run_study", "cpu_sets", "RESULT_COLUMNS"]

RESULT_COLUMNS = ("digging_angle_deg", "entry_angle_deg", "bulk_density_kg_m3", "gravity",
                  "gravity_m_s2", "peak_torque_Nm", "peak_resistance_N", "work_J",
                  "sampled_mass_kg", "particles", "simulated_particles", "steps", "wall_s")


def _gname(g) -> str:
    return str(g).strip().lower()


def _pin_worker(cpu_queue):
    """Worker initialiser (where a worker process starts): take a CPU set from the queue and
    pin this process to it, one XLA host device per CPU of the set, float64 as in the parent."""
    cpus = cpu_queue.get()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cpus)
    cpu_devices(len(cpus))
    jax.config.update("jax_enable_x64", True)


def _run_case(args):
    """One case, here or in a worker process (module level, so that ``spawn`` can import it)."""
    runner, (entry, rho, g, scale, case, kw) = args
    return (runner or run_one)(entry, rho, g, scale, case, **kw)


def cpu_sets(jobs: int) -> list[set[int]]:
    """This process's CPUs split round-robin into ``jobs`` disjoint, non-empty sets."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else list(
        range(os.cpu_count() or 1))
    jobs = max(1, min(jobs, len(cpus)))
    return [set(cpus[k::jobs]) for k in range(jobs)]


def run_study(out, digging_angles_deg=(30.0, 50.0, 70.0), bulk_densities=(1314.0, 1524.0, 1787.0),
              gravities=("earth", "moon"), *, scale="cpu", method="paper",
              cull_margin_d: float | None = DEFAULT_CULL_MARGIN_D,
              seed=0, progress=True, jobs=1, runner=None, materials=None):
    """Run every case; write ``results.csv``, ``results.json`` and ``study.png`` in ``out``.

    ``jobs`` > 1 runs the cases in that many worker processes (at most one per CPU), each
    pinned to its own CPUs (``spawn``ed: a script calling this needs the usual
    ``if __name__ == "__main__":`` guard); the files written are those of ``jobs=1``, though not
    bit for bit (a DEM sweep is chaotic, and float rounding differs between processes).
    ``runner``: a module-level function with :func:`jaxregolith.scenes.workflow.run_one`'s
    signature that runs one case (default ``run_one``). ``materials``: every case's
    :class:`~jaxregolith.io.materials.Materials` (default: Table 5 at the scale).
    """
    out = Path(out)
    for a in digging_angles_deg:
        if not 2.0 <= a <= 90.0:
            raise InputError(f"digging angle = {a} deg is outside [2, 90] deg (total sweep 2 alpha)")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise InputError(f"jobs = {jobs!r} must be an integer >= 1 (worker processes)")
    margin = cull_margin_d  # as make_scene: None simulates every particle
    out.mkdir(parents=True, exist_ok=True)
    bed_alpha = max(digging_angles_deg) / 2.0
    cases = [(g, a, rho, out / f"{_gname(g)}_{a:g}deg_{rho:g}")
             for g in gravities for a in digging_angles_deg for rho in bulk_densities]

    def done(case):
        summ_path = case / "summary.json"
        if summ_path.is_file():
            s = json.loads(summ_path.read_text())
            if s.get("complete"):
                return s
        return None

    def case_args(g, a, rho, case, prog):
        kw = dict(method=method, cull_margin_d=margin, seed=seed, progress=prog,
                  materials=materials,
                  bed_entry_angle_deg=bed_alpha, bed_cache=out / "beds",
                  command=(f"jaxregolith dem study --scale {scale} --method "
                           f"{method} (case {a:g} deg, {rho:g} kg/m3, {g})"),
                  snapshots=False)
        return (a / 2.0, rho, g, scale, case, kw)

    def bed_scene(g, a, rho):  # the scene run_one makes for this case (it names the bed)
        return make_scene(a / 2.0, rho, g, scale, method=method, seed=seed,
                          cull_margin_d=margin, bed_entry_angle_deg=bed_alpha,
                          materials=materials)

    summaries = {case: done(case) for *_, case in cases}
    pending = [c for c in cases if summaries[c[3]] is None]
    sets = cpu_sets(jobs)
    if len(sets) > 1 and len(pending) > 1:
        summaries.update(_run_parallel(out, pending, sets, case_args, bed_scene, progress,
                                       runner))
    rows = []
    for g, a, rho, case in cases:
        summary = summaries[case]
        if summary is None:
            summary = _run_case((runner, case_args(g, a, rho, case, progress)))
        curve = read_torque_csv(case / "torque.csv")
        rows.append({
            "digging_angle_deg": a, "entry_angle_deg": a / 2.0,
            "bulk_density_kg_m3": rho, "gravity": _gname(g),
            "gravity_m_s2": resolve_gravity(g),
            "peak_torque_Nm": summary["peak_torque_Nm"],
            "peak_resistance_N": summary["peak_resistance_N"],
            "work_J": summary["work_J"], "sampled_mass_kg": summary["sampled_mass_kg"],
            "particles": summary["particles"],
            "simulated_particles": summary["simulated_particles"],
            "steps": summary["steps"], "wall_s": summary["wall_s"],
            "rotation_deg": np.asarray(curve.rotation_deg).tolist(),
            "torque_Nm": np.asarray(curve.torque_Nm).tolist(),
            "resistance_N": np.asarray(curve.columns["resistance_N"]).tolist(),
        })
        _write(out, rows, scale, method)
    plot_study(out / "study.png", rows,
               title=f"DEM study (scale {scale}, method {method}): Table 6 factors")
    return rows


def _write(out, rows, scale, method):
    with open(out / "results.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith dem study, scale = {scale}, method = {method}; synthetic DEM data\n")
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for r in rows:
            w.writerow([r[c] for c in RESULT_COLUMNS])
    (out / "results.json").write_text(json.dumps(rows, indent=1))


def _run_parallel(out, pending, sets, case_args, bed_scene, progress, runner):
    """Pour the beds the pending cases need (here), then run the cases in pinned workers."""
    if runner is None:  # the real sweep: one pour per distinct bed before the workers read it
        beds = {}
        for g, a, rho, _ in pending:
            scene = bed_scene(g, a, rho)
            beds.setdefault(scene.bed_key(), scene)
        for scene in beds.values():
            prepare_bed(scene, cache_dir=out / "beds", progress=progress)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    workers = min(len(sets), len(pending))
    for cpus in sets[:workers]:
        queue.put(cpus)
    results = {}
    bar = None
    if progress:
        bar = tqdm(total=len(pending), desc=f"study cases ({workers} workers)", unit="case")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_pin_worker,
                             initargs=(queue,)) as pool:
        futures = {pool.submit(_run_case, (runner, case_args(g, a, rho, case, False))): case
                   for g, a, rho, case in pending}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return results
