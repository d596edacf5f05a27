"""The paper's DEM full-factorial study (Table 6) on the virtual test bed.

Digging angles 30/50/70 deg (read as the total sweep 2 alpha: entry angles 15/25/35 deg) x bulk
densities 1314/1524/1787 kg/m^3, for each gravity asked for (Earth, Moon). Every case uses one
bed, sized for the largest angle and poured once (the paper's way: the bulk density is set by the
particle density at constant packing), so cases differ only in what the factors change. With
``replicates = N`` every case is dug in N beds (seeds ``seed + k``, one bed per seed shared by
the cases), each in the case's ``replicate_<k>/``, and the case's row is their mean with its
standard deviation and 95 % interval (:mod:`.replicates`).

Cases are not vmapped: each step's neighbour-list rebuild is a data-dependent ``lax.cond``,
which ``vmap`` turns into a rebuild on every step, several times slower than running the cases
in turn; and the mobile set differs with the angle. They run as independent tasks
(:func:`~.tasks.run_tasks`: a Dask LocalCluster of one pinned single-threaded worker per core by
default, or an existing cluster). The beds are poured once, here, before the tasks start.
Finished runs are skipped when the study is run again (their ``summary.json`` is read back), an
interrupted one resumes from its checkpoint, and a case that fails twice is reported
(:class:`~.tasks.TasksFailed`) after the others have finished and been written.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from jaxregolith.io.torque_csv import read_torque_csv
from jaxregolith.params import resolve_gravity
from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.excavation import DEFAULT_CULL_MARGIN_D, make_scene
from jaxregolith.scenes.plots import plot_study
from jaxregolith.scenes.replicates import finished_summary, replicate_dir, write_replicate_outputs
from jaxregolith.scenes.tasks import TasksFailed, run_tasks, runs_here
from jaxregolith.scenes.workflow import run_one
from jaxregolith.errors import InputError

__all__ = ["run_study", "RESULT_COLUMNS", "SPREAD_COLUMNS"]

RESULT_COLUMNS = ("digging_angle_deg", "entry_angle_deg", "bulk_density_kg_m3", "gravity",
                  "gravity_m_s2", "peak_torque_Nm", "peak_resistance_N", "work_J",
                  "sampled_mass_kg", "particles", "simulated_particles", "steps", "wall_s")
#: With replicates: the physics scalars' spread, as ``<name>_std`` and ``<name>_ci95`` columns.
SPREAD_COLUMNS = ("peak_torque_Nm", "peak_resistance_N", "work_J", "sampled_mass_kg")


def _gname(g) -> str:
    return str(g).strip().lower()


def _run_case(runner, entry, rho, g, scale, case, kw):
    """One run, here or in a worker process (module level, so that workers can import it)."""
    return (runner or run_one)(entry, rho, g, scale, case, **kw)


def run_study(out, digging_angles_deg=(30.0, 50.0, 70.0), bulk_densities=(1314.0, 1524.0, 1787.0),
              gravities=("earth", "moon"), *, scale="cpu", method="paper",
              cull_margin_d: float | None = DEFAULT_CULL_MARGIN_D,
              seed=0, replicates=1, progress=True, workers=None, scheduler=None, runner=None,
              materials=None):
    """Run every case; write ``results.csv``, ``results.json`` and ``study.png`` in ``out``.

    ``workers``, ``scheduler``: where the runs go (:func:`~.tasks.run_tasks`: default one local
    worker process per core; 1 runs them here, one after another); the files are those of a
    serial run with the same device count. ``replicates``: beds per case (seeds ``seed + k``).
    ``runner``: a module-level function with :func:`jaxregolith.scenes.workflow.run_one`'s
    signature that runs one case (default ``run_one``). ``materials``: every case's
    :class:`~jaxregolith.io.materials.Materials` (default: Table 5 at the scale). Raises
    :class:`~.tasks.TasksFailed` after writing the table of the others if a run failed twice.
    """
    out = Path(out)
    for a in digging_angles_deg:
        if not 2.0 <= a <= 90.0:
            raise InputError(f"digging angle = {a} deg is outside [2, 90] deg (total sweep 2 alpha)")
    if isinstance(replicates, bool) or not (isinstance(replicates, int) and replicates >= 1):
        raise InputError(f"replicates = {replicates!r} must be an integer >= 1 (beds per case)",
                         parameter="replicates")
    margin = cull_margin_d  # as make_scene: None simulates every particle
    out.mkdir(parents=True, exist_ok=True)
    bed_alpha = max(digging_angles_deg) / 2.0
    cases = [(g, a, rho, out / f"{_gname(g)}_{a:g}deg_{rho:g}")
             for g in gravities for a in digging_angles_deg for rho in bulk_densities]
    # every run: (case folder, replicate) -> its own folder and seed
    runs = {(case, k): (replicate_dir(case, k) if replicates > 1 else case, seed + k)
            for *_, case in cases for k in range(replicates)}
    params = {case: (g, a, rho) for g, a, rho, case in cases}

    def run_args(case, k):
        g, a, rho = params[case]
        folder, s = runs[(case, k)]
        kw = dict(method=method, cull_margin_d=margin, seed=s, progress=progress and here,
                  materials=materials, bed_entry_angle_deg=bed_alpha, bed_cache=out / "beds",
                  command=(f"jaxregolith dem study --scale {scale} --method {method} (case "
                           f"{a:g} deg, {rho:g} kg/m3, {g}"
                           + (f", replicate {k}, seed {s})" if replicates > 1 else ")")),
                  snapshots=False)
        return (runner, a / 2.0, rho, g, scale, folder, kw)

    summaries = {key: finished_summary(folder) for key, (folder, _) in runs.items()}
    pending = [key for key, s in summaries.items() if s is None]
    here = runs_here(workers, scheduler, len(pending))
    if runner is None and pending:  # one pour per distinct bed, before the tasks read it
        beds = {}
        for case, k in pending:
            g, a, rho = params[case]
            scene = make_scene(a / 2.0, rho, g, scale, method=method, seed=runs[(case, k)][1],
                               cull_margin_d=margin, bed_entry_angle_deg=bed_alpha,
                               materials=materials)
            beds.setdefault(scene.bed_key(), scene)
        for scene in beds.values():
            prepare_bed(scene, cache_dir=out / "beds", progress=progress)
    results, failures = run_tasks(_run_case, {key: run_args(*key) for key in pending},
                                  workers=workers, scheduler=scheduler, progress=progress,
                                  desc="study runs")
    summaries.update(results)
    rows = []
    for g, a, rho, case in cases:
        if any((case, k) in failures for k in range(replicates)):
            continue
        reps = [summaries[(case, k)] for k in range(replicates)]
        if replicates > 1:
            summary = write_replicate_outputs(case, reps, [seed + k for k in range(replicates)])
        else:
            summary = reps[0]
        rows.append(_row(g, a, rho, case, summary, replicates))
    _write(out, rows, scale, method, replicates)
    plot_study(out / "study.png", rows,
               title=f"DEM study (scale {scale}, method {method}): Table 6 factors"
                     + (f", mean of {replicates} beds" if replicates > 1 else ""))
    if failures:
        raise TasksFailed({f"case {params[case][1]:g} deg, {params[case][2]:g} kg/m3, "
                           f"{params[case][0]}" + (f", replicate {k}" if replicates > 1 else ""):
                           f.error for (case, k), f in failures.items()})
    return rows


def _row(g, a, rho, case, summary, replicates) -> dict:
    """The table's row of one case: its summary's scalars (the replicates' means, with their
    spread) and its curve (the mean curve)."""
    def value(name):
        return summary[f"{name}_mean"] if replicates > 1 else summary[name]

    curve = read_torque_csv(case / "torque.csv")
    row = {"digging_angle_deg": a, "entry_angle_deg": a / 2.0, "bulk_density_kg_m3": rho,
           "gravity": _gname(g), "gravity_m_s2": resolve_gravity(g),
           **{c: value(c) for c in RESULT_COLUMNS[5:]}}
    if replicates > 1:
        row["replicates"] = replicates
        for c in SPREAD_COLUMNS:
            row[f"{c}_std"] = summary[f"{c}_std"]
            row[f"{c}_ci95"] = summary[f"{c}_ci95"]
            row[f"{c}_replicates"] = summary[f"{c}_replicates"]
    row.update({"rotation_deg": np.asarray(curve.rotation_deg).tolist(),
                "torque_Nm": np.asarray(curve.torque_Nm).tolist(),
                "resistance_N": np.asarray(curve.columns["resistance_N"]).tolist()})
    return row


def _write(out, rows, scale, method, replicates):
    columns = list(RESULT_COLUMNS)
    if replicates > 1:
        columns += ["replicates"] + [f"{c}_{s}" for c in SPREAD_COLUMNS for s in ("std", "ci95")]
    with open(out / "results.csv", "w", newline="") as fh:
        fh.write(f"# jaxregolith dem study, scale = {scale}, method = {method}"
                 + (f", the mean of {replicates} beds per case" if replicates > 1 else "")
                 + "; synthetic DEM data\n")
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([r[c] for c in columns])
    (out / "results.json").write_text(json.dumps(rows, indent=1))
