"""The house's one-way rule, checked on every module's imports (so it cannot silently erode).

    cli  ->  scenes / calibrate / sweep / io / plot  ->  excavation / dem  ->  params

* nothing in ``dem/``, ``excavation/`` or ``params.py`` imports ``scenes``, ``calibrate``,
  ``sweep``, ``io``, ``plot`` or ``cli`` (the engines know nothing of workflows, files, plots or
  the command line);
* nothing outside ``cli/`` imports ``cli``;
* ``dem`` and ``excavation`` do not import each other (two engines side by side);
* ``scenes`` does not import ``calibrate`` (the DEM calibrator, ``calibrate/dem_torque.py``,
  runs scenes: it sits above them).
Imports are read with ``ast`` from the source files (module level and function level alike), so
a function-local import counts too.
"""

import ast
import pathlib


ROOT = pathlib.Path(__file__).resolve().parents[1] / "src" / "jaxregolith"
ENGINES = {"dem", "excavation", "params"}
ABOVE = {"scenes", "calibrate", "sweep", "io", "plot", "cli"}


def _layer(path: pathlib.Path) -> str:
    return path.relative_to(ROOT).parts[0].removesuffix(".py")


def _imports(path: pathlib.Path):
    """(line, 'jaxregolith.x.y') for every import of a jaxregolith module in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ".".join(("jaxregolith",) + path.relative_to(ROOT).parent.parts)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against this module's package
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod == "jaxregolith":  # from jaxregolith import dem, params: each name counts
                for a in node.names:
                    yield node.lineno, f"jaxregolith.{a.name}"
            else:
                yield node.lineno, mod


def violations():
    bad = []
    for f in sorted(ROOT.rglob("*.py")):
        src = _layer(f)
        for line, mod in _imports(f):
            parts = mod.split(".")
            if parts[0] != "jaxregolith" or len(parts) < 2:
                continue
            tgt = parts[1]
            where = f"{f.relative_to(ROOT)}:{line} imports {mod}"
            if src in ENGINES and tgt in ABOVE:
                bad.append(where + " (an engine must not depend on what is built on it)")
            if src != "cli" and tgt == "cli":
                bad.append(where + " (only the command line may import cli)")
            if {src, tgt} == {"dem", "excavation"}:
                bad.append(where + " (the two engines are independent)")
            if src == "scenes" and tgt == "calibrate":
                bad.append(where + " (the DEM calibrator is built on scenes, not below them)")
    return bad


def test_imports_point_one_way():
    assert violations() == []


def test_the_checker_sees_an_upward_import(tmp_path, monkeypatch):
    """The rule is enforced, not vacuous: a planted upward import is reported."""
    fake = tmp_path / "jaxregolith"
    (fake / "dem").mkdir(parents=True)
    (fake / "scenes").mkdir()
    (fake / "dem" / "x.py").write_text("def f():\n    from jaxregolith.scenes import shovel\n")
    (fake / "scenes" / "y.py").write_text("from ..cli import main\nfrom jaxregolith import dem\n"
                                          "from jaxregolith.calibrate import dem_torque\n")
    monkeypatch.setitem(globals(), "ROOT", fake)
    found = violations()
    assert any("dem/x.py:2 imports jaxregolith.scenes" in v for v in found), found
    assert any("scenes/y.py:1 imports jaxregolith.cli" in v for v in found), found
    assert any("scenes/y.py:3 imports jaxregolith.calibrate" in v for v in found)
    assert len(found) == 3, found
