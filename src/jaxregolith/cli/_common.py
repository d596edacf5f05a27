"""What the sub-commands share: the user-error class, output paths checked before the work
starts and written all-or-nothing, the model options of ``predict`` and ``sweep``, and turning
command-line values (degrees, presets) into the library's pytrees (SI, radians)."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
from dataclasses import replace
from pathlib import Path
from typing import Mapping

import numpy as np

from jaxregolith import params
from jaxregolith.excavation import FAILURE_ANGLE_RULES, MODELS, RAKE_LAWS, ModelConfig
from jaxregolith.errors import InputError

__all__ = [
    "CLIError",
    "add_model_options",
    "model_config",
    "OneLineParser",
    "option_names",
    "check_distinct",
    "output_errors",
    "check_output_file",
    "check_output_dir",
    "plot_formats",
    "staged_outputs",
    "soil_from_values",
    "operation_from_values",
    "metadata_for",
    "degrees",
]


class CLIError(InputError):
    """An error in the user's command line; printed as ``jaxregolith ...: error: <message>``."""


@contextlib.contextmanager
def output_errors(path):
    """Turn an ``OSError`` while writing ``path`` into a one-line user error."""
    try:
        yield
    except OSError as exc:
        raise CLIError(f"cannot write {path}: {exc.strerror or exc}") from None


def _existing_ancestor(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_file(path, option: str, *, formats=None) -> Path:
    """Check, before any work starts, that ``path`` (given with ``option``) can be written as a
    file: not a directory, its folder exists and is writable, and (``formats``: allowed
    suffixes without the dot) its suffix names a format we can write. Raises
    :class:`CLIError` naming the option and what to do."""
    p = Path(path)
    if p.is_dir():
        raise CLIError(f"{option} {path}: is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise CLIError(f"{option} {path}: the folder {parent} {what}; create it first or "
                       "give another path")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise CLIError(f"{option} {path}: cannot write there (permission denied)")
    if formats is not None:
        suffix = p.suffix.lower().lstrip(".")
        if suffix not in formats:
            raise CLIError(f"{option} {path}: unknown file format {p.suffix or '(none)'!r}; "
                           f"use one of {', '.join('.' + s for s in sorted(formats))}")
    return p


def check_output_dir(path, option: str = "--out") -> Path:
    """Check, before any work starts, that ``path`` can be (or already is) an output folder:
    not an existing file, and its nearest existing ancestor is a writable folder. Nothing is
    created here (a command that then rejects its input leaves nothing behind)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CLIError(f"{option} {path}: exists and is not a directory; give a new or an "
                       "existing directory")
    anc = _existing_ancestor(p)
    if not anc.is_dir():
        raise CLIError(f"{option} {path}: {anc} is a file, so the folder cannot be made there")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise CLIError(f"{option} {path}: cannot write in {anc} (permission denied)")
    return p


def plot_formats() -> frozenset[str]:
    """File suffixes matplotlib can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return frozenset(FigureCanvasBase.get_supported_filetypes())


class _Staged:
    def __init__(self):
        self.moves: list[tuple[Path, Path]] = []

    def path(self, final) -> Path:
        """A temporary name beside ``final`` (same suffix, so writers infer the format) that is
        renamed to ``final`` when the block succeeds."""
        final = Path(final)
        tmp = final.with_name(f".{final.stem}.partial-{os.getpid()}{final.suffix}")
        self.moves.append((tmp, final))
        return tmp


@contextlib.contextmanager
def staged_outputs():
    """All-or-nothing output files: write each to ``staged.path(final)``; when the block ends
    without an exception every file is renamed into place, otherwise every one is removed, so a
    failed command leaves no output that looks complete."""
    staged = _Staged()
    try:
        yield staged
    except BaseException:
        for tmp, _ in staged.moves:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, final in staged.moves:
        if tmp.exists():
            os.replace(tmp, final)


class OneLineParser(argparse.ArgumentParser):
    """argparse reporting a command-line error (unknown option, invalid choice, missing value)
    as one line ``<prog>: error: <message>`` with exit status 2, like every other user error,
    instead of its usage block. Sub-command parsers are of the same class (``add_subparsers``
    makes its parsers of the parent's class). A value that starts with '-'
    (``--density -1,1000``) is taken by argparse for an option; the message then says how to
    pass it."""

    def error(self, message: str):
        m = re.match(r"argument (\S+?)(?:/\S+)?: expected one argument$", message)
        if m:
            message += (
                f" (a value that starts with '-' must be attached with '=': {m.group(1)}=-1,1000)"
            )
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


@contextlib.contextmanager
def option_names(options: Mapping[str, str]):
    """Re-raise a library :class:`InputError` about one out-of-range parameter naming the option
    the user typed. ``options`` maps the library's parameter name (``entry_angle``, ``density``,
    ...) to a format string with ``{value}``, e.g. ``"--entry-angle {value:g}"`` or
    ``"--fixed density={value:g}"``; errors about other parameters pass unchanged."""
    try:
        yield
    except InputError as exc:
        name = getattr(exc, "parameter", None)
        if name not in options or not hasattr(exc, "valid_range"):
            raise
        typed = options[name].format(value=exc.value)
        hint = f" ({exc.hint})" if getattr(exc, "hint", None) else ""
        raise CLIError(f"{typed} is outside the valid range {exc.valid_range}{hint}") from None


def check_distinct(paths: Mapping[str, str | None], inputs=()) -> None:
    """Refuse two outputs at one path, or an output that would overwrite an input file.
    ``paths`` maps each output option to its path (None when not given)."""
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = Path(path).absolute().resolve()
        if key in seen:
            raise CLIError(f"{seen[key]} and {option} name the same file {path}; give two names")
        for src in inputs:
            if Path(src).exists() and key == Path(src).absolute().resolve():
                raise CLIError(f"{option} {path} is one of the input files; it would be "
                               "overwritten: give another name")
        seen[key] = option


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
        raise CLIError(f"--points {args.points} is outside the valid range [2, 1000000]")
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
    return replace(soil, **fields).astype(None).validate()


# Library parameter -> the option of ``predict``/``sweep`` that sets it (for option_names).
SOIL_OPERATION_OPTIONS = {
    "entry_angle": "--entry-angle {value:g}",
    "cohesion": "--cohesion {value:g}",
    "friction_angle": "--friction-angle {value:g}",
    "density": "--density {value:g}",
    "external_friction_angle": "--external-friction-angle {value:g}",
    "adhesion": "--adhesion {value:g}",
    "surcharge": "--surcharge {value:g}",
    "gravity": "--gravity {value:g}",
}
# ... and what check_inputs' messages about combinations call them.
SOIL_OPERATION_NAMES = {
    "entry_angle": "--entry-angle",
    "friction_angle": "--friction-angle",
    "external_friction_angle": "--external-friction-angle",
}


def operation_from_values(entry_angle_deg, gravity_m_s2, angular_speed_deg_s) -> params.Operation:
    if not math.isfinite(angular_speed_deg_s) or angular_speed_deg_s < 0.0:
        raise CLIError(
            f"--angular-speed {angular_speed_deg_s:g} is outside the valid range [0, 5729] deg/s"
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
