"""The torque-curve CSV format: written by ``jaxregolith predict``/``dem excavate``, read by
``jaxregolith calibrate``.

Schema (version 1)::

    # jaxregolith torque curve, schema 1
    # source = model:paper            (model:<name>, dem, ground-test, synthetic, ...)
    # entry_angle_deg = 30            (required)
    # gravity_m_s2 = 9.8              (required)
    # angular_speed_deg_s = 10        (optional; default 10 deg/s, the paper's tests)
    # tool_width_m = 0.04             (optional; tool_length_m, tool_radius_m likewise;
    #                                  default: the paper's shovel, Table 1)
    # external_friction_angle_deg = 32  (optional soil-tool friction; default Table 1's 32 deg)
    # cohesion_Pa = 500               (optional: soil parameters the curve was made with, if known;
    # friction_angle_deg = 27.4        also density_kg_m3, adhesion_Pa, surcharge_kg_m2)
    # <any other key> = <text>         (kept as free-text metadata: model, notes, provenance, ...)
    rotation_deg,depth_m,torque_Nm[,torque_t1_Nm,torque_t2_Nm,...]
    -30.0,0.0,0.0
    ...

* Lines starting with ``#`` before the header are metadata (``key = value``, each key at most
  once); other ``#`` lines are comments. A ``key = value`` line *after* the header is an error
  (it would otherwise be silently ignored). Blank lines are ignored.
* Required columns: ``rotation_deg`` (the shovel's rotation angle theta, deg, in [-alpha, alpha],
  checked to 1e-6 deg) and ``torque_Nm``. Optional: ``depth_m`` and any other numeric column (kept in ``columns``).
* Every value must be a finite number; nothing is dropped silently. Errors name the file, the
  line and the column.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jaxregolith.errors import InputError

SCHEMA_LINE = "# jaxregolith torque curve, schema 1"
REQUIRED_COLUMNS = ("rotation_deg", "torque_Nm")
REQUIRED_METADATA = ("entry_angle_deg", "gravity_m_s2")
NUMERIC_METADATA = (
    "entry_angle_deg",
    "gravity_m_s2",
    "angular_speed_deg_s",
    "tool_width_m",
    "tool_length_m",
    "tool_radius_m",
    "external_friction_angle_deg",
    "cohesion_Pa",
    "friction_angle_deg",
    "density_kg_m3",
    "adhesion_Pa",
    "surcharge_kg_m2",
)

__all__ = [
    "TorqueCurveFile",
    "TorqueCurveFormatError",
    "write_torque_csv",
    "read_torque_csv",
    "SCHEMA_LINE",
]


class TorqueCurveFormatError(InputError):
    """A malformed torque-curve file; the message names the file, line and column.

    An :class:`~jaxregolith.errors.InputError` (so a ``ValueError``): the command line prints it
    as one line and exits with status 2."""


@dataclass
class TorqueCurveFile:
    """A torque curve as stored on disk (NumPy float64 arrays, degrees as in the file).

    Attributes:
      columns: column name -> values, including ``rotation_deg`` and ``torque_Nm``.
      metadata: numeric metadata (``entry_angle_deg``, ``gravity_m_s2``, ...) as floats.
      text: free-text metadata (``source``, ``model``, ...).
      path: the file it was read from, if any.
    """

    columns: dict[str, np.ndarray]
    metadata: dict[str, float]
    text: dict[str, str] = field(default_factory=dict)
    path: Path | None = None

    @property
    def rotation_deg(self) -> np.ndarray:
        return self.columns["rotation_deg"]

    @property
    def torque_Nm(self) -> np.ndarray:
        return self.columns["torque_Nm"]


def _fmt(value: float) -> str:
    return repr(float(value))


def write_torque_csv(
    path: str | Path | io.TextIOBase,
    columns: dict[str, np.ndarray],
    metadata: dict[str, float],
    text: dict[str, str] | None = None,
) -> None:
    """Write a torque curve in schema 1. ``columns`` must contain ``rotation_deg`` and
    ``torque_Nm``; ``metadata`` must contain ``entry_angle_deg`` and ``gravity_m_s2``."""
    for name in REQUIRED_COLUMNS:
        if name not in columns:
            raise InputError(f"a torque curve needs the column {name!r}")
    for key in REQUIRED_METADATA:
        if key not in metadata:
            raise InputError(f"a torque curve needs the metadata {key!r}")
    names = list(columns)
    arrays = [np.asarray(columns[n], dtype=np.float64).ravel() for n in names]
    n = arrays[0].size
    if any(a.size != n for a in arrays):
        raise InputError("all torque-curve columns must have the same length")
    lines = [SCHEMA_LINE]
    for key, value in (text or {}).items():
        lines.append(f"# {key} = {value}")
    for key, value in metadata.items():
        lines.append(f"# {key} = {_fmt(value)}")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for row in zip(*arrays):
        writer.writerow([_fmt(v) for v in row])
    content = "\n".join(lines) + "\n" + buf.getvalue()
    if isinstance(path, io.TextIOBase):
        path.write(content)
    else:
        Path(path).write_text(content)


def _utf16_bom(path: Path) -> bool:
    """True when the file starts with a UTF-16 byte-order mark."""
    with open(path, "rb") as fh:
        return fh.read(2) in (b"\xff\xfe", b"\xfe\xff")


def read_torque_csv(path: str | Path) -> TorqueCurveFile:
    """Read a schema-1 torque curve; raise :class:`TorqueCurveFormatError` naming file, line and
    column for anything malformed (missing column or metadata, non-numeric or non-finite value,
    ragged row, no data rows)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(
            f"torque-curve file {path} is a directory, not a file; give the CSV files in it "
            f"(e.g. {path / '*.csv'})"
        )
    if not path.exists():
        raise InputError(f"torque-curve file {path} does not exist")
    if not path.is_file():
        raise InputError(f"torque-curve file {path} is not a regular file")
    try:
        content = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        hint = " (it starts like UTF-16: save it as UTF-8)" if _utf16_bom(path) else ""
        raise TorqueCurveFormatError(
            f"{path}: not a text (UTF-8) file: byte {exc.start} cannot be decoded{hint}"
        ) from None
    except OSError as exc:
        raise InputError(f"torque-curve file {path}: cannot be read ({exc.strerror or exc})") from None
    if "\x00" in content:
        raise TorqueCurveFormatError(f"{path}: not a text file (it contains NUL bytes)")
    raw = content.splitlines()
    metadata: dict[str, float] = {}
    text: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(raw, start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if header is not None and "=" in body:
                raise TorqueCurveFormatError(
                    f"{path}:{lineno}: metadata line {stripped!r} after the header (line "
                    f"{header_line}); metadata must come before the header"
                )
            if header is None and "=" in body:
                key, value = (s.strip() for s in body.split("=", 1))
                if key in metadata or key in text:
                    raise TorqueCurveFormatError(
                        f"{path}:{lineno}: metadata {key!r} given twice"
                    )
                if key in NUMERIC_METADATA:
                    try:
                        number = float(value)
                    except ValueError:
                        raise TorqueCurveFormatError(
                            f"{path}:{lineno}: metadata {key!r}: {value!r} is not a number"
                        ) from None
                    if not math.isfinite(number):
                        raise TorqueCurveFormatError(
                            f"{path}:{lineno}: metadata {key!r}: {value!r} is not finite"
                        )
                    metadata[key] = number
                else:
                    text[key] = value
            continue
        cells = next(csv.reader([line]))
        if header is None:
            header = [c.strip() for c in cells]
            header_line = lineno
            if len(header) == 1 and (";" in line or "\t" in line):
                sep = "';'" if ";" in line else "a tab"
                raise TorqueCurveFormatError(
                    f"{path}:{lineno}: the header {stripped!r} is separated by {sep}; schema 1 "
                    "separates columns by commas (and uses '.' as the decimal point)"
                )
            for c, name in enumerate(header):
                if not name:
                    raise TorqueCurveFormatError(
                        f"{path}:{lineno}: column {c + 1} of the header has no name"
                    )
            continue
        rows.append((lineno, cells))
    if header is None:
        raise TorqueCurveFormatError(f"{path}: no header line (and no data): the file is empty")
    for name in REQUIRED_COLUMNS:
        if name not in header:
            raise TorqueCurveFormatError(
                f"{path}:{header_line}: missing column {name!r} (columns are {', '.join(header)}; "
                f"required: {', '.join(REQUIRED_COLUMNS)})"
            )
    if len(set(header)) != len(header):
        raise TorqueCurveFormatError(f"{path}:{header_line}: duplicate column names in the header")
    for key in REQUIRED_METADATA:
        if key not in metadata:
            raise TorqueCurveFormatError(
                f"{path}: missing metadata line '# {key} = <value>' (required: "
                f"{', '.join(REQUIRED_METADATA)})"
            )
    if not rows:
        raise TorqueCurveFormatError(f"{path}: no data rows after the header on line {header_line}")
    data = np.empty((len(rows), len(header)), dtype=np.float64)
    for r, (lineno, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise TorqueCurveFormatError(
                f"{path}:{lineno}: {len(cells)} values but the header has {len(header)} columns"
            )
        for c, cell in enumerate(cells):
            try:
                value = float(cell)
            except ValueError:
                raise TorqueCurveFormatError(
                    f"{path}:{lineno}: column {header[c]!r}: {cell.strip()!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise TorqueCurveFormatError(
                    f"{path}:{lineno}: column {header[c]!r}: {cell.strip()!r} is not a finite number"
                )
            data[r, c] = value
    columns = {name: data[:, c].copy() for c, name in enumerate(header)}
    _check_rotation(path, rows, columns["rotation_deg"], metadata["entry_angle_deg"])
    return TorqueCurveFile(columns=columns, metadata=metadata, text=text, path=path)


# How far beyond +-alpha a rotation angle may lie and still count as on the sweep: far above the
# round-off of writing and reading decimal degrees (~1e-13 deg), far below anything physical (at
# the surface it moves the tip by L sin(alpha) * 1e-6 deg ~ 2 nm).
ROTATION_TOLERANCE_DEG = 1e-6


def _check_rotation(path, rows, rotation_deg, alpha_deg) -> None:
    """The schema's promise that every rotation angle lies on the sweep [-alpha, alpha]."""
    bad = np.flatnonzero(np.abs(rotation_deg) > abs(alpha_deg) + ROTATION_TOLERANCE_DEG)
    if bad.size:
        i = int(bad[0])
        raise TorqueCurveFormatError(
            f"{path}:{rows[i][0]}: rotation_deg = {rotation_deg[i]:g} is outside the sweep "
            f"[-{abs(alpha_deg):g}, {abs(alpha_deg):g}] deg of entry_angle_deg = {alpha_deg:g} "
            f"(schema 1: theta in [-alpha, alpha]; {bad.size} of {rotation_deg.size} rows are "
            "outside): check entry_angle_deg and the rotation's zero (0 = the deepest point)"
        )
