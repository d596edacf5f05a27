"""An excavation scene as a LIGGGHTS 3.8 input deck: a second opinion in a code users trust.

:func:`export_liggghts` writes, for the features both codes share, what LIGGGHTS needs to run the
same dig: the settled bed as a ``read_data`` file (``bed.data``: every sphere's diameter,
density and position), the scoop as an STL (``tool.stl``, metres, at its parking angle) and the
deck (``in.liggghts``): Hertz with restitution damping, Mindlin tangential history, the scene's
rolling law (``cdt`` or ``epsd``), the floor as a ``wall/gran`` plane, the scoop as
``mesh/surface/stress`` (its force and its torque about the pivot) moved by ``move/mesh rotate``
through the same schedule as ours: parked for the relaxation, the approach, then the sweep
at omega, whose torque and force LIGGGHTS averages over the same 1-degree intervals as we do
(``torque.txt``). :func:`read_liggghts_torque` reads them back as our sweep's curve.

What is not shared, and how it is handled:

* **JKR cohesion.** LIGGGHTS 3.8 has only a simplified JKR (``cohesion sjkr``), a different law:
  the deck runs without cohesion and the export warns (returned in ``warnings``).
* **Periodic x and y with a tool longer than the period.** LIGGGHTS refuses mesh elements
  outside its box even along periodic directions, and the scoop's sweep is longer than the CPU
  bed's period. The bed is therefore tiled (copied whole periods along x and y) until the box
  holds the mesh at every angle of its sweep: the same periodic soil, seen in a longer box.
* **Culling.** The deck holds the whole bed, every sphere integrated: the reference run that our
  culled run (frozen spheres far from the cut) approximates.

Particle types: 1 the spheres, 2 the scoop, 3 the floor (their pair coefficients are the
scene's particle--particle, particle--tool and particle--floor interactions).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxregolith.scenes.bed_cache import prepare_bed
from jaxregolith.scenes.dig import Rig, setup_rig
from jaxregolith.scenes.shovel_mesh import N_ARC, shovel_triangles

__all__ = ["export_excavation", "write_liggghts", "deck_text", "read_liggghts_torque", "DECK", "TORQUE"]

#: The files :func:`write_liggghts` writes, and the one LIGGGHTS writes the sweep's curve to.
DECK, DATA, STL, INFO, TORQUE = "in.liggghts", "bed.data", "tool.stl", "export.json", "torque.txt"
# LIGGGHTS' names of our rolling laws (pair_style gran ... rolling_friction NAME)
_ROLLING = {"cdt": "cdt", "epsd": "epsd"}


def _materials(params):
    """Per-type Young's moduli and Poisson ratios, and per-pair interactions, types 1-3."""
    tool, flo = params.walls["tool"], params.walls["floor"]
    el = [params.particle, tool.elastic, flo.elastic]
    young = [float(e.youngs_modulus) for e in el]
    poisson = [float(e.poisson_ratio) for e in el]
    inter = {(1, 1): params.pp, (1, 2): tool.interaction, (1, 3): flo.interaction}
    return young, poisson, inter


def _pair_matrix(inter, name: str) -> str:
    """A 3x3 peratomtypepair matrix; the wall--wall entries (never used) take the pp value."""
    def value(i, j):
        return float(getattr(inter.get((min(i, j), max(i, j)), inter[(1, 1)]), name))
    return " ".join(f"{value(i, j)!r}" for i in (1, 2, 3) for j in (1, 2, 3))


def _swept_box(rig: Rig, n_arc: int, pad: float):
    """Bounding box [m] of the scoop's mesh over its whole schedule (parked to +alpha)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for th in np.linspace(rig.theta_park, float(rig.scene.entry_angle), 181):
        v, _ = shovel_triangles(rig.shovel, n_arc, theta=float(th))
        lo, hi = np.minimum(lo, v.min(0)), np.maximum(hi, v.max(0))
    return lo - pad, hi + pad


def _tiled(pos, arrays, length, width, lo, hi):
    """The periodic bed copied by whole periods to fill [lo, hi) in x and y: (pos, arrays)."""
    out_p, out_a = [], [[] for _ in arrays]
    for kx in range(math.floor(lo[0] / length), math.ceil(hi[0] / length)):
        for ky in range(math.floor(lo[1] / width), math.ceil(hi[1] / width)):
            p = pos + np.array([kx * length, ky * width, 0.0])
            inside = ((p[:, 0] >= lo[0]) & (p[:, 0] < hi[0]) & (p[:, 1] >= lo[1])
                      & (p[:, 1] < hi[1]))
            out_p.append(p[inside])
            for o, a in zip(out_a, arrays):
                o.append(a[inside])
    return np.concatenate(out_p), [np.concatenate(o) for o in out_a]


def deck_text(rig: Rig, *, header: str = "") -> str:
    """The LIGGGHTS input deck of ``rig``'s dig (module docstring)."""
    scene, params, sh = rig.scene, rig.params, rig.shovel
    young, poisson, inter = _materials(params)
    rolling = _ROLLING.get(scene.rolling)
    g = np.asarray(params.gravity, np.float64)
    g_mag = float(np.linalg.norm(g))
    px, py, pz = (float(v) for v in np.asarray(sh.pivot))
    origin = f"origin {px!r} {py!r} {pz!r} axis 0 -1 0"
    omega = float(sh.angular_speed)
    fast = scene.approach_speedup * omega
    model = "model hertz tangential history" + (f" rolling_friction {rolling}" if rolling else "")
    lines = [f"# {header}" if header else "",
             "# Written by jaxregolith (scenes/liggghts_deck.py) for LIGGGHTS 3.8: "
             f"liggghts -in {DECK}",
             "atom_style granular", "atom_modify map array", "boundary p p f", "newton off",
             "communicate single vel yes", "units si", f"read_data {DATA}",
             f"neighbor {float(rig.cfg.skin)!r} bin", "neigh_modify delay 0"]
    lines += [
        f"fix m1 all property/global youngsModulus peratomtype {' '.join(map(repr, young))}",
        f"fix m2 all property/global poissonsRatio peratomtype {' '.join(map(repr, poisson))}",
        "fix m3 all property/global coefficientRestitution peratomtypepair 3 "
        + _pair_matrix(inter, "restitution"),
        "fix m4 all property/global coefficientFriction peratomtypepair 3 "
        + _pair_matrix(inter, "static_friction"),
        "fix m5 all property/global coefficientRollingFriction peratomtypepair 3 "
        + _pair_matrix(inter, "rolling_friction"),
        ("fix m6 all property/global coefficientRollingViscousDamping peratomtypepair 3 "
         + _pair_matrix(inter, "rolling_damping")) if rolling == "epsd" else "",
        f"pair_style gran {model}", "pair_coeff * *", f"timestep {float(rig.dt)!r}",
        (f"fix gravi all gravity {g_mag!r} vector "
         + " ".join(repr(float(v) / g_mag) for v in g)) if g_mag > 0 else "",
        f"fix floor all wall/gran {model} primitive type 3 zplane 0.0",
        f"fix tool all mesh/surface/stress file {STL} type 2 reference_point {px!r} {py!r} {pz!r}",
        f"fix toolwall all wall/gran {model} mesh n_meshes 1 meshes tool",
        "fix integr all nve/sphere",
        "thermo 1000", "thermo_modify lost ignore norm no",
        f"# relaxation, the scoop parked at {math.degrees(rig.theta_park):.4f} deg",
        f"run {rig.n_relax}",
        f"# the approach, at {scene.approach_speedup:g} x omega, to the entry angle",
        f"fix turn1 all move/mesh mesh tool rotate {origin} period {2 * math.pi / fast!r}",
        f"run {rig.n_approach}", "unfix turn1",
        "# the sweep at omega: force and torque (about the pivot) on the scoop, averaged over "
        "each sample interval",
        "reset_timestep 0",
        f"fix turn2 all move/mesh mesh tool rotate {origin} period {2 * math.pi / omega!r}",
        f"fix avg all ave/time 1 {rig.seg} {rig.seg} f_tool[1] f_tool[2] f_tool[3] f_tool[4] "
        f"f_tool[5] f_tool[6] file {TORQUE}",
        f"run {rig.seg * rig.n_samples}",
        "write_dump all custom final.dump id type radius x y z modify sort id",
    ]
    return "\n".join(ln for ln in lines if ln) + "\n"


def write_liggghts(rig: Rig, out, *, n_arc: int = N_ARC, header: str = "") -> dict:
    """Write the deck, the bed and the mesh of ``rig``'s dig into the folder ``out``; returns
    what was written (also ``export.json``), with ``warnings`` for what LIGGGHTS cannot run."""
    out = Path(out)
    scene, bed = rig.scene, rig.bed
    notes = []
    if scene.cohesion != "none" and float(np.max(np.asarray(rig.params.pp.surface_energy))) > 0:
        notes.append("JKR cohesion is not exported (LIGGGHTS 3.8 has only the simplified "
                     "sjkr, a different law): the deck runs without cohesion; compare it with "
                     "a run at --surface-energy 0")
    if scene.rolling not in _ROLLING and scene.rolling != "none":
        raise ValueError(f"rolling law {scene.rolling!r} has no LIGGGHTS counterpart")
    out.mkdir(parents=True, exist_ok=True)
    pos = np.asarray(bed.pos, np.float64)
    radius = np.asarray(bed.radius, np.float64)
    density = np.broadcast_to(np.asarray(bed.particle_density, np.float64), radius.shape)
    lo_t, hi_t = _swept_box(rig, n_arc, pad=2.0 * float(radius.max()) + float(rig.cfg.skin))
    # whole periods along x and y (the tiled box keeps the bed's period) holding the mesh
    lo, hi = np.zeros(3), np.zeros(3)
    for i, period in ((0, bed.length), (1, bed.width)):
        lo[i] = math.floor(min(0.0, lo_t[i]) / period) * period
        hi[i] = lo[i] + math.ceil((max(period, hi_t[i]) - lo[i]) / period - 1e-9) * period
    hi[2] = max(float(np.max(pos[:, 2] + radius)), hi_t[2]) + 0.05
    tiles = (round((hi[0] - lo[0]) / bed.length), round((hi[1] - lo[1]) / bed.width))
    pos, (radius, density) = _tiled(pos, [radius, density], bed.length, bed.width, lo, hi)
    with open(out / DATA, "w") as fh:
        fh.write(f"jaxregolith bed ({header or scene.key()})\n\n{pos.shape[0]} atoms\n"
                 "3 atom types\n\n"
                 + "".join(f"{float(lo[i])!r} {float(hi[i])!r} {a}lo {a}hi\n"
                           for i, a in enumerate("xyz")) + "\nAtoms\n\n")
        rows = np.column_stack([np.arange(1, pos.shape[0] + 1), np.ones(pos.shape[0]),
                                2.0 * radius, density, pos])
        np.savetxt(fh, rows, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.17g"])
    from jaxregolith.io.mesh import write_mesh

    write_mesh(out / STL, *shovel_triangles(rig.shovel, n_arc, theta=float(rig.theta_park)))
    (out / DECK).write_text(deck_text(rig, header=header))
    info = {"deck": DECK, "data": DATA, "mesh": STL, "torque_file": TORQUE,
            "atoms": int(pos.shape[0]), "bed_particles": int(bed.n), "tiles_xy": list(tiles),
            "box_lo_m": lo.tolist(), "box_hi_m": hi.tolist(), "dt_s": float(rig.dt),
            "relax_steps": rig.n_relax, "approach_steps": rig.n_approach,
            "steps_per_sample": rig.seg, "samples": rig.n_samples,
            "entry_angle_deg": math.degrees(float(scene.entry_angle)),
            "angular_speed_deg_s": math.degrees(float(rig.shovel.angular_speed)),
            "theta_park_deg": math.degrees(rig.theta_park), "mesh_facets_arc": n_arc,
            "warnings": notes}
    (out / INFO).write_text(json.dumps(info, indent=2))
    return info


def read_liggghts_torque(folder) -> dict:
    """The sweep's curve LIGGGHTS wrote (``torque.txt`` and ``export.json`` in ``folder``):
    rotation at each sample's middle [deg], torque about the pivot on the scoop (the y
    component, our ``torque_Nm``'s sign) [N m] and force [N] per sample."""
    folder = Path(folder)
    info = json.loads((folder / INFO).read_text())
    rows = np.loadtxt(folder / TORQUE, comments="#", ndmin=2)
    rows = rows[rows[:, 0] > 0]  # ave/time also writes the sweep's step 0 (no average yet)
    k = np.round(rows[:, 0] / info["steps_per_sample"]).astype(int) - 1
    dt, seg = info["dt_s"], info["steps_per_sample"]
    rot = (-info["entry_angle_deg"] + info["angular_speed_deg_s"] * (k + 0.5) * seg * dt)
    return {"rotation_deg": rot, "torque_Nm": rows[:, 5], "force_N": rows[:, 1:4],
            "info": info}


def export_excavation(case, out, *, bed_cache=None, progress: bool = False) -> dict:
    """:func:`write_liggghts` for an excavation case (:class:`~.scene_run.ExcavationCase`, what
    a scene file or ``dem excavate``'s options describe): its bed from ``bed_cache`` (a folder
    of cached beds, e.g. a run's ``checkpoint/``; poured there if it holds none; default
    ``out/bed-cache``), its rig in float64, the files in ``out``."""
    scene = case.scene()
    bed = prepare_bed(scene, cache_dir=bed_cache or Path(out) / "bed-cache", progress=progress)
    rig = setup_rig(scene, bed, jnp.float64)
    return write_liggghts(rig, out, header=f"jaxregolith excavation scene {scene.key()}")
