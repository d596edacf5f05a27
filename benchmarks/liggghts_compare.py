"""jaxregolith's DEM against LIGGGHTS 3.8.0 on the same scenes (physics and throughput).

Cases, each run in both codes with the same contact law (Hertz with restitution damping, Mindlin
tangential history, constant directional torque rolling friction) and the same parameters:

1. Head-on impact of two spheres (R = 1.5 mm, G = 1.35e7 Pa, nu = 0.39, rho = 2900 kg/m^3,
   approach 0.5 m/s) at e = 0.3, 0.5, 0.84 and 1: returned restitution and contact duration,
   against each other and against Hertz theory.
2. The throughput scene of ``benchmarks/dem_throughput.py`` (10,000 spheres d = 3 mm on a
   simple-cubic lattice, 0.07 m x 0.07 m periodic box, floor, gravity, e = 0.84, mu_s = 0.75,
   mu_r = 0.6 CDT, dt = 1.5e-5 s): settle 20,000 steps, then time 5,000 steps; report
   particle-steps/s and the settled bed's solid fraction from each code.

LIGGGHTS comes from Debian (``apt-get install liggghts``); without it the script says so and
exits 2. Usage::

    python benchmarks/liggghts_compare.py [--json PATH] [--skip-bed] [--timed-steps 5000]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxregolith  # noqa: E402
from jaxregolith import dem  # noqa: E402
from jaxregolith.dem import validate as dval  # noqa: E402

R = 1.5e-3
G_SHEAR = 1.35e7
NU = 0.39
RHO = 2900.0
YOUNG = 2.0 * G_SHEAR * (1.0 + NU)
V_APPROACH = 0.5
GAP = 2e-6
# LIGGGHTS wants a prime random seed above 10,000.
SEEDS = (15485863, 32452843)


def run_liggghts(script: str, workdir: Path, timeout: float = 1800.0) -> str:
    (workdir / "in.deck").write_text(script)
    proc = subprocess.run(
        ["stdbuf", "-o0", "liggghts", "-in", "in.deck", "-log", "log.txt"],
        cwd=workdir, capture_output=True, text=True, timeout=timeout,
    )
    out = proc.stdout + proc.stderr
    if proc.returncode != 0:
        errors = [ln for ln in out.splitlines() if "ERROR" in ln]
        raise RuntimeError(f"LIGGGHTS failed: {errors[0] if errors else out[-500:]}")
    return out


def impact_deck(e: float, dt: float, n_steps: int) -> str:
    x0 = R + 0.5 * GAP
    return f"""
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
region reg block -0.01 0.01 -0.01 0.01 -0.01 0.01 units box
create_box 1 reg
neighbor 0.001 bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {YOUNG!r}
fix m2 all property/global poissonsRatio peratomtype {NU!r}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {e!r}
fix m4 all property/global coefficientFriction peratomtypepair 1 0.0
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt!r}
create_atoms 1 single {-x0!r} 0 0 units box
create_atoms 1 single {x0!r} 0 0 units box
set atom 1 diameter {2 * R!r} density {RHO!r} vx {0.5 * V_APPROACH!r}
set atom 2 diameter {2 * R!r} density {RHO!r} vx {-0.5 * V_APPROACH!r}
fix integr all nve/sphere
variable vx1 equal vx[1]
variable vx2 equal vx[2]
variable gap equal x[2]-x[1]-{2 * R!r}
fix out all print 1 "${{gap}} ${{vx1}} ${{vx2}}" file impact.txt screen no
run {n_steps}
"""


def liggghts_impact(e: float, dt: float, n_steps: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        run_liggghts(impact_deck(e, dt, n_steps), Path(tmp))
        data = np.loadtxt(Path(tmp) / "impact.txt", comments="#")
    gap, v1, v2 = data[:, 0], data[:, 1], data[:, 2]
    if gap[-1] <= 0.0:
        raise RuntimeError("LIGGGHTS impact did not finish within the simulated steps")
    e_out = (v2[-1] - v1[-1]) / V_APPROACH
    return float(e_out), float(np.sum(gap < 0.0) * dt)


def bed_deck(settle_steps: int, timed_steps: int) -> str:
    return f"""
atom_style granular
atom_modify map array
boundary p p f
newton off
communicate single vel yes
units si
region reg block 0 0.07 0 0.07 0 0.1 units box
create_box 1 reg
neighbor 0.0006 bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {YOUNG!r}
fix m2 all property/global poissonsRatio peratomtype {NU!r}
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.84
fix m4 all property/global coefficientFriction peratomtypepair 1 0.75
fix m5 all property/global coefficientRollingFriction peratomtypepair 1 0.6
pair_style gran model hertz tangential history rolling_friction cdt
pair_coeff * *
timestep 1.5e-5
fix gravi all gravity 9.81 vector 0.0 0.0 -1.0
fix zwall all wall/gran model hertz tangential history rolling_friction cdt primitive type 1 zplane 0.0
lattice sc 0.0035 origin 0.5 0.5 0.5
region ins block 0 0.07 0 0.07 0 0.0875 units box
create_atoms 1 region ins
set group all density {RHO!r} diameter 0.003
variable rvx atom normal(0.0,0.02,{SEEDS[0]})
variable rvy atom normal(0.0,0.02,{SEEDS[1]})
velocity all set v_rvx v_rvy 0.0 units box
fix integr all nve/sphere
run {settle_steps}
run {timed_steps}
write_dump all custom final.dump id radius x y z modify sort id
"""


def solid_fraction(z: np.ndarray, radius: float, area: float) -> float:
    """Solid fraction of the slab between 2 d above the floor and 2 d below the top surface."""
    top = np.quantile(z, 0.99)
    lo, hi = 4 * radius, top - 4 * radius
    inside = (z > lo) & (z < hi)
    return float(np.sum(inside) * (4 / 3) * math.pi * radius**3 / (area * (hi - lo)))


def liggghts_bed(settle_steps: int, timed_steps: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = run_liggghts(bed_deck(settle_steps, timed_steps), Path(tmp))
        loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)
        t, _, steps, atoms = loops[-1]
        dump = np.loadtxt(Path(tmp) / "final.dump", skiprows=9)
    return {
        "particle_steps_per_s": int(atoms) * int(steps) / float(t),
        "solid_fraction": solid_fraction(dump[:, 4], R, 0.07 * 0.07),
        "particles": int(atoms),
    }


def jaxregolith_bed(settle_steps: int, timed_steps: int) -> dict:
    """The same lattice and the same protocol in jaxregolith (float64; particles sorted by cell,
    as in ``dem_throughput.py``, which times float32 and float64 on this bed)."""
    spacing = 0.0035
    g = np.stack(np.meshgrid(np.arange(20), np.arange(20), np.arange(25), indexing="ij"), -1)
    pos = (g.reshape(-1, 3) + 0.5) * spacing
    rng = np.random.default_rng(0)
    vel = np.zeros_like(pos)
    vel[:, :2] = rng.normal(0.0, 0.02, (pos.shape[0], 2))
    solid = dem.Elastic(G_SHEAR, NU)
    inter = dem.Interaction(0.84, 0.75, 0.6, 0.0)
    params = dem.DEMParams(solid, RHO, inter, {"floor": dem.WallMaterial(solid, inter)},
                           (0.0, 0.0, -9.81)).astype(jnp.float64)
    parts = dem.make_particles(jnp.asarray(pos), R, vel=jnp.asarray(vel))
    box = dem.Box(lo=(0.0, 0.0, 0.0), hi=(0.07, 0.07, 0.1), periodic=(True, True, False))
    parts, _ = dem.sort_by_cell(parts, box, 2 * R * 1.1)  # memory locality, as dem_throughput
    cfg = dem.make_config(1.5e-5, box, parts.radius, params, rolling="cdt")
    walls = (dem.floor(0.0),)
    state = dem.init_state(parts, params, cfg, walls)
    res = dem.simulate(state, params, cfg, walls, settle_steps)
    state = res.state
    # compile the timed chunk's shape first (simulate runs chunks of 1000 steps; warming up
    # with a shorter run compiled another shape and put the 1000-step compile in the timing)
    dem.simulate(state, params, cfg, walls, min(timed_steps, 1000))
    t0 = time.perf_counter()
    res = dem.simulate(state, params, cfg, walls, timed_steps)
    jax.block_until_ready(res.state.particles.pos)
    wall = time.perf_counter() - t0
    if res.reallocations:
        print(f"  (jaxregolith's pair list was grown {res.reallocations} times during the timed "
              "run: its recompiles are in the time)")
    z = np.asarray(res.state.particles.pos)[:, 2]
    return {
        "particle_steps_per_s": pos.shape[0] * timed_steps / wall,
        "solid_fraction": solid_fraction(z, R, 0.07 * 0.07),
        "particles": int(pos.shape[0]),
        "reallocations_timed": int(res.reallocations),
        "pair_blocks": int(res.state.pairs.blocks),
        "shards": int(dem.pair_shards(cfg, res.state.pairs)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    ap.add_argument("--skip-bed", action="store_true", help="only the impact cases")
    ap.add_argument("--settle-steps", type=int, default=20_000)
    ap.add_argument("--timed-steps", type=int, default=5_000)
    ap.add_argument("--devices", type=int, default=None,
                    help="XLA host devices for jaxregolith's force loop (default: one per core)")
    args = ap.parse_args(argv)
    jaxregolith.cpu_devices(args.devices)  # before JAX's first computation
    if shutil.which("liggghts") is None:
        print("LIGGGHTS is not installed (apt-get install liggghts); nothing to compare against")
        return 2
    results: dict = {"impact": [], "bed": None}
    print(f"{'case':<18}{'jaxregolith':>14}{'LIGGGHTS':>14}{'theory':>14}{'rel. diff':>12}")
    for e in (0.3, 0.5, 0.84, 1.0):
        e_jr, t_jr, info = dval._impact(e)
        e_lg, t_lg = liggghts_impact(e, info["dt"], 2000)
        t_th = float(dem.hertz_contact_time(info["r_star"], info["m_star"], info["e_star"], V_APPROACH))
        row = {"e_in": e, "e_jaxregolith": e_jr, "e_liggghts": e_lg, "contact_time_jaxregolith_s": t_jr,
               "contact_time_liggghts_s": t_lg, "contact_time_hertz_e1_s": t_th}
        results["impact"].append(row)
        print(f"{'e_out, e=' + format(e, 'g'):<18}{e_jr:>14.5f}{e_lg:>14.5f}{e:>14.5f}"
              f"{abs(e_jr - e_lg) / e_lg:>12.2e}")
        print(f"{'t_c [us], e=' + format(e, 'g'):<18}{t_jr * 1e6:>14.2f}{t_lg * 1e6:>14.2f}"
              f"{(t_th * 1e6 if e == 1.0 else float('nan')):>14.2f}{abs(t_jr - t_lg) / t_lg:>12.2e}")
    if not args.skip_bed:
        lg = liggghts_bed(args.settle_steps, args.timed_steps)
        jr = jaxregolith_bed(args.settle_steps, args.timed_steps)
        results["bed"] = {"liggghts": lg, "jaxregolith": jr}
        print(f"{'bed p-steps/s':<18}{jr['particle_steps_per_s']:>14.3e}{lg['particle_steps_per_s']:>14.3e}")
        print(f"{'bed solid frac.':<18}{jr['solid_fraction']:>14.4f}{lg['solid_fraction']:>14.4f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
