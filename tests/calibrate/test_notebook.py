"""notebooks/01_calibrate_analytic.ipynb runs top to bottom in quick mode (JAXREGOLITH_QUICK=1)."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[2]


def test_calibration_notebook_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXREGOLITH_QUICK", "1")
    monkeypatch.setenv("JAXREGOLITH_SRC", str(ROOT / "src"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(ROOT / "notebooks" / "01_calibrate_analytic.ipynb", as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    text = "\n".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )
    assert "NOT IDENTIFIABLE" in text and "predicted lunar peak" in text
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
