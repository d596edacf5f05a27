"""`jaxregolith dem validate` wiring and JSON format."""

import json

import pytest

from jaxregolith.cli import build_parser, main


def test_dem_validate_json(tmp_path, capsys):
    path = tmp_path / "v.json"
    rc = main(["dem", "validate", "--case", "jkr_pull_off", "--json", str(path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "jkr_pull_off" in out and "pass" in out
    data = json.loads(path.read_text())
    (case,) = data["cases"]
    assert {"name", "measured", "reference", "rel_error", "tolerance", "passed"} <= set(case)
    assert case["name"] == "jkr_pull_off" and case["passed"] is True


def test_unknown_case_is_a_one_line_error(capsys):
    rc = main(["dem", "validate", "--case", "nope"])
    assert rc == 2
    assert "unknown validation case 'nope'" in capsys.readouterr().err


def test_dem_has_validate_subcommand():
    parser = build_parser()
    args = parser.parse_args(["dem", "validate"])
    assert args.func is not None and args.case is None


def test_dem_excavate_extension_hook(monkeypatch):
    import sys
    import types

    mod = types.ModuleType("jaxregolith.cli.dem_excavate")

    def register(dem_sub):
        p = dem_sub.add_parser("excavate")
        p.set_defaults(func=lambda args: 0)

    mod.register = register
    monkeypatch.setitem(sys.modules, "jaxregolith.cli.dem_excavate", mod)
    args = build_parser().parse_args(["dem", "excavate"])
    assert args.func(args) == 0
