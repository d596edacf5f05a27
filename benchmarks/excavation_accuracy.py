"""Run time against error of the DEM dig: the scene's knobs, with replicates (issue 15, item 2).

For each setting of a knob (the others at the scale's defaults) the excavation (default: the
CPU scale, entry 25 deg, 1524 kg/m^3, Earth) is dug in N beds (seeds ``seed .. seed+N-1``, the
same beds for every setting whose bed is the same: only the shear modulus changes the pour),
and each metric's bias against the reference setting (every knob at its default) is reported
with its combined standard error sqrt(s1^2/n1 + s2^2/n2): a bias counts only beyond it.

Knobs (``--knob NAME=V1,V2,...``, repeatable; the reference value is always run):
  speed   the shovel's angular speed as a multiple of the scale's (cpu: 10 deg/s); the
          inertial number at the cut is reported (``scale_report``)
  dt      the time step as a fraction of the Rayleigh time (cpu default 0.3; engine limit 0.4)
  shear   the particles' shear modulus divisor against Table 5 (cpu default 4)
  margin  the culling margin in mean diameters (default 5; inf: no culling, every particle)
  approach  how many times faster than the dig the parked scoop turns to the entry angle
          (default 1, the ground test's single speed)

Metrics: peak torque, work, sampled mass, the mean torque over the first 5 degrees after
entry, and the cost (stepping wall time per run, particle-steps). All (setting, replicate) runs
are tasks on a Dask LocalCluster (one pinned worker per core: ``--workers``); the beds are
poured first, one task each. ``--work DIR`` keeps every run (rerun: finished runs are read
back). Prints a table; ``--json PATH`` and ``--plot PATH`` (error against wall time, the
Pareto front).

The particle scale is a separate run (``--scale fine``: the cpu scale's bed and rules with 4.5
mm spheres), and ``--against fine.json`` gives every row's bias against that run's reference
too: the error against the finest affordable setting.

    python benchmarks/excavation_accuracy.py --knob speed=2,4,8 --replicates 3 \
        --work runs/acc --json benchmarks/results/excavation_accuracy.json \
        --plot benchmarks/results/excavation_accuracy.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

METRICS = ("peak_torque_Nm", "work_J", "sampled_mass_kg", "first_5deg_torque_Nm")
KNOBS = ("speed", "dt", "shear", "margin", "approach")


def _pour(scene_kwargs, cache):
    """One bed (a task): the pour of the scene these ``make_scene`` arguments describe."""
    from jaxregolith.scenes import excavation as ex
    from jaxregolith.scenes.bed_cache import prepare_bed

    prepare_bed(ex.make_scene(**scene_kwargs), cache_dir=cache)
    return True


def _dig(kwargs, out):
    """One run (a task): :func:`run_one` into ``out``."""
    from jaxregolith.scenes.workflow import run_one

    return run_one(out=out, progress=False, command="benchmarks/excavation_accuracy.py",
                   **kwargs)


def _settings(knobs: dict, scale: str, reference: bool = True) -> list[tuple[str, str, float]]:
    """(name, knob, value) of every setting: the reference first (unless ``reference`` is
    False: ``--skip-reference``)."""
    out = [("reference", "", math.nan)] if reference else []
    for knob, values in knobs.items():
        for v in values:
            out.append((f"{knob}={v:g}", knob, v))
    return out


def _case(args, knob, value, gravity, materials_of):
    from jaxregolith.scenes import excavation as ex
    from jaxregolith.scenes.scales import get_scale
    from jaxregolith.scenes.scene_run import ExcavationCase

    sc = get_scale(args.scale)
    kw = dict(entry_angle_deg=args.entry_angle, bulk_density_kg_m3=args.bulk_density,
              gravity_m_s2=gravity, scale=args.scale, snapshots=False,
              cull_margin_d=ex.DEFAULT_CULL_MARGIN_D)
    ref_speed = ExcavationCase(**kw).resolved().angular_speed_deg_s
    if knob == "speed":
        kw["angular_speed_deg_s"] = value * ref_speed
    elif knob == "dt":
        kw["dt_fraction"] = value
    elif knob == "margin":
        kw["cull_margin_d"] = None if math.isinf(value) else value  # inf: no culling
    elif knob == "approach":
        kw["approach_speedup"] = value
    kw["materials"] = materials_of(value if knob == "shear" else sc.shear_divisor)
    return ExcavationCase(**kw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n", 2)[2])
    ap.add_argument("--scale", default="cpu", choices=("cpu", "fine", "tiny"))
    ap.add_argument("--entry-angle", type=float, default=25.0, metavar="DEG")
    ap.add_argument("--bulk-density", type=float, default=1524.0, metavar="KG_M3")
    ap.add_argument("--gravity", action="append", metavar="earth|moon",
                    help="repeatable (default: earth)")
    ap.add_argument("--knob", action="append", default=[], metavar="NAME=V1,V2",
                    help=f"a knob ({', '.join(KNOBS)}) and the values to try")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None, help="default: one per core")
    ap.add_argument("--work", default="runs/excavation_accuracy", metavar="DIR")
    ap.add_argument("--float32", action="store_true", help="run the engine in float32")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--plot", metavar="PATH")
    ap.add_argument("--against", metavar="JSON",
                    help="another run of this script (e.g. --scale fine): every row's bias is "
                         "also given against that file's reference of the same gravity")
    ap.add_argument("--against-setting", default="reference", metavar="NAME",
                    help="which setting of --against's file is its reference (default: "
                         "reference; e.g. margin=inf for a file of unculled runs)")
    ap.add_argument("--skip-reference", action="store_true",
                    help="do not run the reference setting (its runs are in --against's file): "
                         "the rows' biases are then only those against that file")
    ap.add_argument("--rows-from", metavar="JSON",
                    help="run nothing: read the rows of an earlier --json and print them (with "
                         "--against: their biases against that file's reference)")
    args = ap.parse_args(argv)
    if args.skip_reference and not args.against:
        ap.error("--skip-reference needs --against (the file whose reference the rows meet)")
    if args.rows_from:
        rows = json.loads(Path(args.rows_from).read_text())["rows"]
        _print(rows)
        if args.against:
            _against(rows, json.loads(Path(args.against).read_text()), args.against,
                     args.against_setting)
        return 0

    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    import numpy as np

    from jaxregolith.io.materials import Solid
    from jaxregolith.io.torque_csv import read_torque_csv
    from jaxregolith.params import resolve_gravity
    from jaxregolith.scenes.replicates import curve_scalars, finished_summary
    from jaxregolith.scenes.scales import get_scale, scale_materials
    from jaxregolith.scenes.tasks import run_tasks

    knobs = {}
    for k in args.knob:
        name, _, vals = k.partition("=")
        if name not in KNOBS:
            ap.error(f"--knob {k}: the knobs are {', '.join(KNOBS)}")
        knobs[name] = [float(v) for v in vals.split(",") if v.strip()]
    base_mat = scale_materials(args.scale)
    divisor0 = get_scale(args.scale).shear_divisor
    g_table5 = base_mat.particle.shear_modulus_Pa * divisor0

    def materials_of(divisor):
        return replace(base_mat, particle=Solid(g_table5 / divisor,
                                                base_mat.particle.poisson_ratio),
                       name=base_mat.name + (f"; shear modulus / {divisor:g} (benchmark)"
                                             if divisor != divisor0 else ""))

    work = Path(args.work)
    beds = work / "beds"
    beds.mkdir(parents=True, exist_ok=True)
    gravities = args.gravity or ["earth"]
    settings = _settings(knobs, args.scale, reference=not args.skip_reference)
    runs = {}
    for g in gravities:
        for name, knob, value in settings:
            case = _case(args, knob, value, resolve_gravity(g), materials_of)
            for k in range(args.replicates):
                c = replace(case, seed=args.seed + k)
                runs[(g, name, k)] = (c, work / g / name.replace("=", "_") / f"replicate_{k}")
    pending = {key: v for key, v in runs.items() if finished_summary(v[1]) is None}
    pours = {}
    for c, _ in pending.values():
        sc = c.scene()
        kw = dict(entry_angle_deg=c.entry_angle_deg, bulk_density=c.bulk_density_kg_m3,
                  gravity=c.gravity_m_s2, scale=c.scale, seed=c.seed, materials=c.materials)
        pours.setdefault(sc.bed_key(), kw)
    pours = {k: v for k, v in pours.items() if not (beds / f"bed-{k}.npz").is_file()}
    _, failed = run_tasks(_pour, {k: (v, beds) for k, v in pours.items()},
                          workers=args.workers, desc="beds")
    if failed:
        print(f"pours failed: {failed}", file=sys.stderr)
        return 1
    tasks = {"/".join(map(str, key)): (dict(c.run_one_kwargs(), bed_cache=beds), out)
             for key, (c, out) in pending.items()}
    _, failed = run_tasks(_dig, tasks, workers=args.workers, desc="digs")
    if failed:
        print(f"runs failed: {failed}", file=sys.stderr)

    rows = []
    for g in gravities:
        ref = None
        for name, knob, value in settings:
            per = []
            for k in range(args.replicates):
                c, out = runs[(g, name, k)]
                s = finished_summary(out)
                if s is None:
                    continue
                curve = read_torque_csv(out / "torque.csv")
                s.update(curve_scalars(curve.rotation_deg, curve.torque_Nm, args.entry_angle))
                s["particle_steps"] = s["steps"] * s["simulated_particles"]
                per.append(s)
            if not per:
                continue
            row = {"gravity": g, "setting": name, "knob": knob, "value": value,
                   "replicates": len(per),
                   "inertial_number": per[0]["scale_report"]["inertial_number"],
                   "dt_s": per[0]["dt_s"]}
            for m in METRICS + ("wall_s", "particle_steps", "steps"):
                v = np.array([p[m] for p in per], dtype=float)
                row[m] = v.tolist()
                row[f"{m}_mean"] = float(v.mean())
                row[f"{m}_std"] = float(v.std(ddof=1)) if v.size > 1 else math.nan
            if name == "reference":
                ref = row
            if ref is not None:
                for m in METRICS:
                    bias, se = _bias(row, ref, m)
                    row[f"{m}_bias"] = bias
                    row[f"{m}_bias_rel"] = bias / ref[f"{m}_mean"]
                    row[f"{m}_se"] = se
                row["speedup"] = ref["wall_s_mean"] / row["wall_s_mean"]
            rows.append(row)
    _print(rows)
    against = None
    if args.against:
        against = _against(rows, json.loads(Path(args.against).read_text()), args.against,
                           args.against_setting)
    meta = {"scale": args.scale, "entry_angle_deg": args.entry_angle,
            "bulk_density_kg_m3": args.bulk_density, "replicates": args.replicates,
            "float": "float32" if args.float32 else "float64", "knobs": knobs,
            "devices_per_run": 1, "workers": args.workers,
            "reference_run": not args.skip_reference}
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows, "against": against},
                                              indent=1))
    if args.plot:
        _plot(args.plot, rows)
    return 0


def _bias(row, ref, m):
    """(mean difference, combined standard error sqrt(s1^2/n1 + s2^2/n2)) of metric ``m``
    between two rows."""
    se = math.sqrt(row[f"{m}_std"] ** 2 / row["replicates"]
                   + ref[f"{m}_std"] ** 2 / ref["replicates"])
    return row[f"{m}_mean"] - ref[f"{m}_mean"], se


def _against(rows, other, path, setting="reference"):
    """Each row's bias against ``other``'s row ``setting`` (its reference) of the same gravity
    (mean difference relative to that row's mean, with the combined standard error); printed,
    returned."""
    refs = {r["gravity"]: r for r in other["rows"] if r["setting"] == setting}
    out = []
    print(f"against {path} ({other['meta']['scale']} scale's {setting}):")
    for r in rows:
        ref = refs.get(r["gravity"])
        if ref is None:
            continue
        cells, entry = [], {"gravity": r["gravity"], "setting": r["setting"],
                            "particle_steps_ratio": r["particle_steps_mean"]
                            / ref["particle_steps_mean"]}
        for m in METRICS:
            bias, se = _bias(r, ref, m)
            entry.update({f"{m}_bias": bias, f"{m}_bias_rel": bias / ref[f"{m}_mean"],
                          f"{m}_se": se, f"{m}_se_rel": se / abs(ref[f"{m}_mean"])})
            cells.append(f"{100 * bias / ref[f'{m}_mean']:+7.1f}% ± "
                         f"{100 * se / abs(ref[f'{m}_mean']):5.1f}%"
                         + ("*" if abs(bias) > se else " "))
        print(f"{r['gravity']:>7} {r['setting']:>11}  particle-steps "
              f"{entry['particle_steps_ratio']:5.2f}x  " + " ".join(f"{c:>17}" for c in cells))
        out.append(entry)
    return {"path": str(path), "scale": other["meta"]["scale"], "setting": setting, "rows": out}


def _print(rows):
    head = (f"{'gravity':>7} {'setting':>11} {'n':>2} {'I':>8} {'wall [s]':>9} {'x faster':>8} "
            + " ".join(f"{m.split('_')[0] + ' bias ± SE':>22}" for m in METRICS))
    print(head)
    for r in rows:
        cells = []
        for m in METRICS:
            if f"{m}_bias" in r:
                flag = "*" if abs(r[f"{m}_bias"]) > r[f"{m}_se"] else " "
                cells.append(f"{100 * r[f'{m}_bias_rel']:+7.1f}% ± "
                             f"{100 * r[f'{m}_se'] / abs(r[f'{m}_mean'] - r[f'{m}_bias']):5.1f}%{flag}")
            else:
                cells.append(f"{'':>22}")
        print(f"{r['gravity']:>7} {r['setting']:>11} {r['replicates']:>2} "
              f"{r['inertial_number']:8.2e} {r['wall_s_mean']:9.1f} {r.get('speedup', 1.0):8.2f} "
              + " ".join(f"{c:>22}" for c in cells))
    print("bias: the setting's mean minus the reference's, relative to the reference's mean; "
          "± the combined standard error; * beyond one SE")


def _plot(path, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6),
                             constrained_layout=True)
    for ax, m in zip(axes, METRICS):
        for r in rows:
            if f"{m}_bias" not in r:
                continue
            ref_mean = r[f"{m}_mean"] - r[f"{m}_bias"]
            ax.errorbar(r["wall_s_mean"], 100 * abs(r[f"{m}_bias_rel"]),
                        yerr=100 * r[f"{m}_se"] / abs(ref_mean), fmt="o", capsize=3)
            ax.annotate(f"{r['setting']} ({r['gravity']})", (r["wall_s_mean"],
                                                             100 * abs(r[f"{m}_bias_rel"])),
                        fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("wall time per run [s] (one core)")
        ax.set_ylabel(f"|bias| of {m} [% of the reference]")
    fig.suptitle("DEM dig: run time against error (bars: combined standard error)", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
