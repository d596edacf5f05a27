"""Generate the shipped example torque curves, data/ground_tests/*.csv (SYNTHETIC).

The paper's measured ground-test curves (Jin et al. 2025, Section 3.3) are not published, so the
example data are made here from stated parameters and stated noise:

* soil: JLU-6 ``medium`` -- density 1350 kg/m^3 (Table 2), cohesion 500 Pa and internal friction
  angle 27.4 deg (Table 3), soil-tool friction 32 deg (Table 1);
* shovel: Table 1 (w = 0.04 m, l = 0.145 m, L = 0.205 m), 10 deg/s;
* entry angles 25, 30, 35 deg (the paper's ground tests), Earth gravity 9.8 m/s^2;
* model: the paper's torque (Eqs 4-6), failure angle 45 + phi/2, rake = entry angle;
* 200 samples evenly spaced over [-alpha, alpha] per curve;
* i.i.d. Gaussian noise, standard deviation 0.02 N m (1-3% of the 0.7-2.4 N m peaks), from
  ``numpy.random.default_rng(SEED)`` with SEED = 315, drawn curve after curve in the order above.

Run from the repository root:  PYTHONPATH=src python scripts/make_ground_tests.py
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxregolith import params  # noqa: E402
from jaxregolith.calibrate.synthetic import synthetic_curves  # noqa: E402
from jaxregolith.excavation import kinematics  # noqa: E402
from jaxregolith.io.torque_csv import write_torque_csv  # noqa: E402

SOIL_STATE = "medium"
ENTRY_ANGLES_DEG = (25.0, 30.0, 35.0)
GRAVITY = "earth"
N_POINTS = 200
NOISE_NM = 0.02
SEED = 315

OUT = Path(__file__).resolve().parents[1] / "data" / "ground_tests"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="write the synthetic ground-test curves")
    ap.add_argument("--out", type=Path, default=OUT,
                    help="folder to write to (default: data/ground_tests; another folder lets you "
                    "check that the shipped files are reproduced byte for byte)")
    out = ap.parse_args(argv).out
    out.mkdir(parents=True, exist_ok=True)
    soil = params.soil_preset(SOIL_STATE)
    tool = params.shovel_preset()
    curves = synthetic_curves(
        soil, ENTRY_ANGLES_DEG, noise_Nm=NOISE_NM, seed=SEED, n_points=N_POINTS, tool=tool
    )
    for alpha, c in zip(ENTRY_ANGLES_DEG, curves):
        depth = np.asarray(kinematics.depth(c.theta, c.entry_angle, float(tool.radius)))
        path = out / f"jlu6_medium_alpha{alpha:g}_earth.csv"
        write_torque_csv(
            path,
            {
                "rotation_deg": np.round(np.degrees(c.theta), 12),
                "depth_m": depth,
                "torque_Nm": c.torque,
            },
            {
                "entry_angle_deg": alpha,
                "gravity_m_s2": c.gravity,
                "angular_speed_deg_s": math.degrees(c.angular_speed),
                "tool_width_m": float(tool.width),
                "tool_length_m": float(tool.length),
                "tool_radius_m": float(tool.radius),
                "external_friction_angle_deg": round(math.degrees(float(soil.external_friction_angle)), 10),
                "cohesion_Pa": float(soil.cohesion),
                "friction_angle_deg": round(math.degrees(float(soil.friction_angle)), 10),
                "density_kg_m3": float(soil.density),
            },
            text={
                "source": "synthetic",
                "SYNTHETIC": "not a measurement: the paper's model plus Gaussian noise "
                "(scripts/make_ground_tests.py)",
                "soil": f"JLU-6 {SOIL_STATE} (Tables 2-3 of Jin et al. 2025)",
                "model": "paper (Eqs 4-6), failure_angle=paper (45+phi/2), rake_law=entry",
                "noise_std_Nm": repr(NOISE_NM),
                "noise_seed": f"{SEED} (numpy default_rng; curves drawn in order 25, 30, 35 deg)",
            },
        )
        print(f"wrote {path}: peak {c.torque.max():.3f} N m")


if __name__ == "__main__":
    main()
