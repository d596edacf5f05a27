"""Replicates of an excavation: N pours from seeds ``seed, seed + 1, ...`` dug by the same
shovel, run as independent tasks (:mod:`.tasks`), and their mean with error bars.

Two pours of one bed differ by 5-13 % in peak torque (the flow is chaotic), so one run is one
sample. ``dem excavate --replicates N`` (and ``dem study --replicates N``, case by case) writes

* ``replicate_<k>/``: replicate k's own files, as one ``dem excavate`` run writes them
  (seed ``seed + k``; its own bed, checkpoints and snapshots; resumable);
* ``torque.csv``: the calibration schema with ``torque_Nm`` the mean curve, then
  ``torque_std_Nm``, ``torque_ci95_Nm`` and every replicate's curve
  (``torque_replicate_<k>_Nm``), and the mean resistance (every replicate samples the same
  rotation angles: the sample grid follows from the scene, not the pour);
* ``torque.png``: the mean curve with its 95 % band and the replicates faint;
* ``summary.json``: every numeric scalar of the replicates' summaries as ``<name>_mean``,
  ``<name>_std`` (sample standard deviation), ``<name>_ci95`` (half-width of the 95 %
  confidence interval of the mean, Student's t with N - 1 degrees of freedom) and
  ``<name>_replicates`` (the list), with two scalars of the curve added to each replicate's:
  ``mean_torque_Nm`` (over the sweep) and ``first_5deg_torque_Nm`` (the mean over the first
  5 degrees of rotation after entry, where culling's bias shows first); plus ``replicates``,
  ``seeds``, and the first replicate's scene, materials and provenance.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from jaxregolith.errors import InputError
from jaxregolith.io.torque_csv import read_torque_csv, write_torque_csv
from jaxregolith.scenes.plots import plot_sweep_band
from jaxregolith.scenes.tasks import run_or_raise, runs_here
from jaxregolith.scenes.workflow import json_default, run_one

__all__ = ["replicate_dir", "curve_scalars", "aggregate", "write_replicate_outputs",
           "run_replicates", "finished_summary", "ci95_halfwidth", "FIRST_DEG"]

#: The opening stretch of rotation whose mean torque is reported apart [deg].
FIRST_DEG = 5.0

#: Summary entries that describe the run rather than measure it (kept from replicate 0).
_DESCRIPTIVE = ("command", "jaxregolith_version", "git_commit", "materials", "scene", "bed",
                "scale_report", "snapshots", "pivot_m")


def ci95_halfwidth(std, n: int):
    """Half-width of the 95 % confidence interval of a mean of ``n`` samples with sample
    standard deviation ``std`` (Student's t, n - 1 degrees of freedom; NaN for n = 1)."""
    if n < 2:
        return std * math.nan
    return float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n)


def replicate_dir(out, k: int) -> Path:
    """Replicate ``k``'s own output folder inside ``out``."""
    return Path(out) / f"replicate_{k}"


def curve_scalars(rotation_deg, torque_Nm, entry_angle_deg: float) -> dict:
    """The curve's mean torque and its mean over the first :data:`FIRST_DEG` degrees after
    entry (samples whose angle lies within that stretch of ``-entry_angle_deg``)."""
    th = np.asarray(rotation_deg, dtype=np.float64)
    tq = np.asarray(torque_Nm, dtype=np.float64)
    first = th <= -entry_angle_deg + FIRST_DEG
    return {"mean_torque_Nm": float(np.mean(tq)) if tq.size else math.nan,
            "first_5deg_torque_Nm": float(np.mean(tq[first])) if first.any() else math.nan}


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def aggregate(summaries: list[dict]) -> dict:
    """Every numeric scalar shared by ``summaries`` as ``*_mean``, ``*_std``, ``*_ci95`` and
    ``*_replicates`` (std and ci95 are NaN for one replicate: one sample has no spread)."""
    n = len(summaries)
    if n < 1:
        raise InputError("aggregate needs at least one replicate's summary")
    keys = [k for k, v in summaries[0].items() if _numeric(v) and k not in _DESCRIPTIVE
            and all(_numeric(s.get(k)) for s in summaries)]
    out = {}
    for k in keys:
        vals = np.array([float(s[k]) for s in summaries])
        std = float(np.std(vals, ddof=1)) if n > 1 else math.nan
        out[f"{k}_mean"] = float(np.mean(vals))
        out[f"{k}_std"] = std
        out[f"{k}_ci95"] = ci95_halfwidth(std, n)
        out[f"{k}_replicates"] = [s[k] for s in summaries]
    return out


def write_replicate_outputs(out, summaries: list[dict], seeds: list[int]) -> dict:
    """The replicates' combined torque.csv, torque.png and summary.json in ``out`` (each
    replicate's files already in :func:`replicate_dir`; at least two); returns the summary."""
    out = Path(out)
    n = len(summaries)
    if n < 2:
        raise InputError(f"{n} replicate: combined files need at least two")
    curves = [read_torque_csv(replicate_dir(out, k) / "torque.csv") for k in range(n)]
    th = curves[0].rotation_deg
    # a sample's angle is its window's mean rotation, a whole number of steps; two beds' steps
    # differ (the time step follows each bed's smallest sphere) and so do their parking angles:
    # at the CPU scale the windows drift 0.02 deg apart over 50 samples. The same samples are
    # those within a tenth of the sample spacing; the combined curve is at their mean angle
    tol = 0.1 * (float(np.min(np.diff(th))) if th.size > 1 else 1.0)
    for k, c in enumerate(curves[1:], 1):
        if c.rotation_deg.shape != th.shape or not np.allclose(c.rotation_deg, th, rtol=0,
                                                               atol=tol):
            raise InputError(f"replicate {k}'s torque curve is sampled at other rotation angles "
                             f"than replicate 0's ({replicate_dir(out, k) / 'torque.csv'}): "
                             "replicates must be the same scene; delete that folder and rerun")
    th = np.mean([c.rotation_deg for c in curves], axis=0)
    entry = curves[0].metadata["entry_angle_deg"]
    tq = np.stack([c.torque_Nm for c in curves])
    res = np.stack([c.columns["resistance_N"] for c in curves])
    std = np.std(tq, axis=0, ddof=1)
    ci = ci95_halfwidth(std, n)
    cols = {"rotation_deg": th, "depth_m": np.mean([c.columns["depth_m"] for c in curves], axis=0),
            "torque_Nm": tq.mean(axis=0), "torque_std_Nm": std, "torque_ci95_Nm": ci,
            **{f"torque_replicate_{k}_Nm": tq[k] for k in range(n)},
            "resistance_N": res.mean(axis=0)}
    text = dict(curves[0].text)
    text.update({"replicates": str(n), "seeds": " ".join(str(s) for s in seeds),
                 "torque_Nm": f"mean of {n} replicates (torque_std_Nm: their standard "
                              "deviation; torque_ci95_Nm: the 95 % interval's half-width)"})
    write_torque_csv(out / "torque.csv", cols, curves[0].metadata, text)
    rows = [dict(s, **curve_scalars(c.rotation_deg, c.torque_Nm, entry))
            for s, c in zip(summaries, curves)]
    summary = {"replicates": n, "seeds": list(seeds), **aggregate(rows),
               "complete": all(s.get("complete", False) for s in summaries)}
    summary.update({k: summaries[0][k] for k in _DESCRIPTIVE if k in summaries[0]})
    plot_sweep_band(out / "torque.png", th, tq, cols["torque_Nm"], ci,
                    title=f"DEM: mean of {n} replicates (seeds {seeds[0]}-{seeds[-1]}), "
                          f"entry {entry:g} deg, band: 95 % interval of the mean")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary



def finished_summary(folder) -> dict | None:
    """The summary of a finished run in ``folder`` (None when it has not finished)."""
    path = Path(folder) / "summary.json"
    if path.is_file():
        s = json.loads(path.read_text())
        if s.get("complete"):
            return s
    return None


def _run_replicate(kwargs: dict, out, progress: bool, command) -> dict:
    """One replicate (module level: worker processes import it)."""
    return run_one(out=out, progress=progress, command=command, **kwargs)


def run_replicates(run_one_kwargs: dict, out, replicates: int, *, workers=None, scheduler=None,
                   progress=True, command=None) -> dict:
    """Run ``replicates`` pours of one excavation (seeds ``seed + k``; ``run_one_kwargs`` as
    :meth:`~.scene_run.ExcavationCase.run_one_kwargs` gives them) as tasks, then write the
    combined files; returns the combined summary. Finished replicates are read back; a
    replicate that fails twice raises :class:`~.tasks.TasksFailed` after the others finish."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seed0 = run_one_kwargs["seed"]
    seeds = [seed0 + k for k in range(replicates)]
    summaries = {k: finished_summary(replicate_dir(out, k)) for k in range(replicates)}
    pending = [k for k, s in summaries.items() if s is None]
    serial = runs_here(workers, scheduler, len(pending))
    tasks = {f"replicate {k} (seed {seeds[k]})": (dict(run_one_kwargs, seed=seeds[k]),
                                                  replicate_dir(out, k), progress and serial,
                                                  command) for k in pending}
    results = run_or_raise(_run_replicate, tasks, workers=workers, scheduler=scheduler,
                           progress=progress, desc="replicates")
    summaries.update({k: results[f"replicate {k} (seed {seeds[k]})"] for k in pending})
    return write_replicate_outputs(out, [summaries[k] for k in range(replicates)], seeds)
