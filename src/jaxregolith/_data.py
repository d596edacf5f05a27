"""Locate the data files shipped with jaxregolith.

In a wheel, ``data/tables`` and ``data/ground_tests`` are installed under ``jaxregolith/_data``
(what the package reads at run time); in an editable install or a source checkout the folder is
the repository's top-level ``data/``, which also holds the virtual tests and the READMEs.
"""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def data_dir() -> Path:
    """Return the folder holding the shipped data (``tables/``, ``ground_tests/``; in a checkout
    also ``virtual_tests/``)."""
    for candidate in (_PKG / "_data", _PKG.parents[1] / "data"):
        if (candidate / "tables" / "table1_model_parameters.csv").is_file():
            return candidate
    raise FileNotFoundError(
        "jaxregolith's data folder was not found (looked in "
        f"{_PKG / '_data'} and {_PKG.parents[1] / 'data'}); reinstall the package with "
        "`pip install -e .` from a source checkout"
    )


def data_path(*parts: str) -> Path:
    """Path of a shipped data file, e.g. ``data_path('tables', 'table1_model_parameters.csv')``."""
    path = data_dir().joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"shipped data file {path} does not exist")
    return path
