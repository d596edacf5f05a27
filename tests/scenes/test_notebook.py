"""notebooks/02_dem_vs_model.ipynb, 03_virtual_lab.ipynb and 05_own_tool.ipynb run top to bottom in
quick mode."""

import os
from pathlib import Path

import pytest

# the engine's programs at LLVM level 3 (tests/conftest.py): this module's scenes run long enough
# that running, not compiling, is most of its time
pytestmark = pytest.mark.engine_opt_level(3)

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"


def _run_quick(name, monkeypatch) -> str:
    """Execute a notebook in quick mode (JAXREGOLITH_QUICK=1) in its folder; its printed text."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("JAXREGOLITH_QUICK", "1")
    src = str(NOTEBOOKS.parent / "src")
    monkeypatch.setenv("PYTHONPATH", src + os.pathsep + os.environ.get("PYTHONPATH", ""))
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))


def test_notebook_runs_in_quick_mode(monkeypatch):
    out = _run_quick("02_dem_vs_model.ipynb", monkeypatch)
    assert "quick mode" in out
    assert "lunar" in out or "virtual test curves" in out


def test_virtual_lab_notebook_runs_in_quick_mode(monkeypatch):
    """notebooks/03_virtual_lab.ipynb reads the shipped lab results: the envelopes beside
    Table 3 and the penetration beside Table 4 are printed."""
    out = _run_quick("03_virtual_lab.ipynb", monkeypatch)
    assert "quick mode" in out and "medium" in out
    assert "Table 3 (c, phi)" in out and "Table 4 medium" in out
    assert "angle of repose" in out


def test_own_tool_notebook_runs_in_quick_mode(monkeypatch):
    """notebooks/05_own_tool.ipynb loads an STL written in millimetres, digs the shipped tiny
    bed with it and with the analytic shovel, and prints both torques."""
    out = _run_quick("05_own_tool.ipynb", monkeypatch)
    assert "quick mode" in out and "triangles" in out
    assert "analytic" in out and "mesh" in out
