"""Options shared by ``jaxregolith predict`` and ``jaxregolith sweep``: the model choices, and
turning command-line values (degrees, presets) into the library's pytrees (SI, radians)."""

from __future__ import annotations

import argparse
import contextlib
import math

import numpy as np

from jaxregolith import params
from jaxregolith.excavation import FAILURE_ANGLE_RULES, MODELS, RAKE_LAWS, ModelConfig

__all__ = [
    "add_model_options",
    "model_config",
    "enable_float64",
    "output_errors",
    "soil_from_values",
    "operation_from_values",
    "metadata_for",
    "degrees",
]


@contextlib.contextmanager
def output_errors(path):
    """Turn an ``OSError`` while writing ``path`` into a one-line user error."""
    from jaxregolith.cli import CLIError

    try:
        yield
    except OSError as exc:
        raise CLIError(f"cannot write {path}: {exc.strerror or exc}") from None


def enable_float64() -> None:
    """The CLI computes in float64 (files get full precision); the library itself follows the
    dtype of its inputs."""
    import jax

    jax.config.update("jax_enable_x64", True)


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--model``, ``--failure-angle``, ``--rake-law``, ``--points``, ``--angular-speed``."""
    grp = parser.add_argument_group("model")
    grp.add_argument(
        "--model",
        choices=MODELS,
        default="paper",
        help=(
            "torque model: 'paper' = the paper's simplified torque T = T1 + T2 (Eqs 4-6, as "
            "printed); 'swick-perumpral' = Eq 1's soil reaction times the lever arm "
            "(mechanical torque L F sin(beta + delta + theta)); 'mckyes', 'reece' = those wedge "
            "equations, same lever arm (default: %(default)s)"
        ),
    )
    grp.add_argument(
        "--failure-angle",
        choices=FAILURE_ANGLE_RULES,
        default="paper",
        help=(
            "failure-plane angle rho: 'paper' = 45 + phi/2 (Table 1), 'passive' = 45 - phi/2, "
            "'critical' = the angle that minimises the force (default: %(default)s)"
        ),
    )
    grp.add_argument(
        "--rake-law",
        choices=RAKE_LAWS,
        default="entry",
        help=(
            "rake (digging) angle along the sweep: 'entry' = constant, equal to the entry angle "
            "(Table 1's reading); 'geometric' = the plate's local inclination |theta|, smoothed "
            "with a 5 deg floor at the lowest point (default: %(default)s)"
        ),
    )
    grp.add_argument(
        "--points",
        type=int,
        default=201,
        metavar="N",
        help="number of rotation angles on the sweep [-alpha, alpha], >= 2 (default: %(default)s)",
    )
    grp.add_argument(
        "--angular-speed",
        type=float,
        default=10.0,
        metavar="DEG_S",
        help="shovel angular speed in deg/s; enters only the inertia term (default: 10, the "
        "paper's tests)",
    )


def model_config(args) -> ModelConfig:
    if not 2 <= args.points <= 1_000_000:
        raise ValueError(f"--points = {args.points} is outside the valid range [2, 1000000]")
    return ModelConfig(model=args.model, failure_angle=args.failure_angle, rake_law=args.rake_law)


def soil_from_values(
    preset: str,
    *,
    cohesion_Pa=None,
    friction_angle_deg=None,
    density_kg_m3=None,
    external_friction_angle_deg=None,
    adhesion_Pa=None,
    surcharge_kg_m2=None,
) -> params.Soil:
    """The preset's soil (float64), with every value that is not None overriding the preset's."""
    soil = params.soil_preset(preset)
    fields = {}
    if cohesion_Pa is not None:
        fields["cohesion"] = cohesion_Pa
    if friction_angle_deg is not None:
        fields["friction_angle"] = math.radians(friction_angle_deg)
    if density_kg_m3 is not None:
        fields["density"] = density_kg_m3
    if external_friction_angle_deg is not None:
        fields["external_friction_angle"] = math.radians(external_friction_angle_deg)
    if adhesion_Pa is not None:
        fields["adhesion"] = adhesion_Pa
    if surcharge_kg_m2 is not None:
        fields["surcharge"] = surcharge_kg_m2
    from dataclasses import replace

    return replace(soil, **fields).astype(None).validate()


def operation_from_values(entry_angle_deg, gravity_m_s2, angular_speed_deg_s) -> params.Operation:
    if not math.isfinite(angular_speed_deg_s) or angular_speed_deg_s < 0.0:
        raise ValueError(
            f"angular speed = {angular_speed_deg_s:g} deg/s is outside the valid range [0, 5729] deg/s"
        )
    op = params.Operation(
        entry_angle=math.radians(entry_angle_deg),
        angular_speed=math.radians(angular_speed_deg_s),
        gravity=gravity_m_s2,
    )
    return op.astype(None).validate()


def degrees(value_rad):
    """Radians -> degrees, rounded to 1e-12 deg so that e.g. 30 deg survives the round trip
    through radians as 30.0 (not 29.999999999999996) in the files."""
    return np.round(np.degrees(np.asarray(value_rad, dtype=np.float64)), 12)


def metadata_for(soil: params.Soil, tool: params.Tool, op: params.Operation) -> dict[str, float]:
    """The torque-CSV schema's numeric metadata for one parameter set (degrees, SI)."""
    return {
        "entry_angle_deg": float(degrees(op.entry_angle)),
        "gravity_m_s2": float(op.gravity),
        "angular_speed_deg_s": float(degrees(op.angular_speed)),
        "tool_width_m": float(tool.width),
        "tool_length_m": float(tool.length),
        "tool_radius_m": float(tool.radius),
        "external_friction_angle_deg": float(degrees(soil.external_friction_angle)),
        "cohesion_Pa": float(soil.cohesion),
        "friction_angle_deg": float(degrees(soil.friction_angle)),
        "density_kg_m3": float(soil.density),
        "adhesion_Pa": float(soil.adhesion),
        "surcharge_kg_m2": float(soil.surcharge),
    }
