"""Write a notebook from a list of ``(kind, source)`` cells: the notebook generators' one
writer (``kind`` is ``"markdown"`` or ``"code"``)."""

from __future__ import annotations

from pathlib import Path

import nbformat

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def write_notebook(cells, name: str) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    for kind, src in cells:
        cell = nbformat.v4.new_markdown_cell(src) if kind == "markdown" else nbformat.v4.new_code_cell(src)
        nb.cells.append(cell)
    out = NOTEBOOKS / name
    nbformat.write(nb, out)
    print(f"wrote {out}")
    return out
