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


def test_dem_lists_its_sub_commands(capsys):
    """``jaxregolith dem --help`` lists every DEM sub-command, each with a help line."""
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["dem", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("validate", "excavate", "study"):
        assert name in out
    for name in ("excavate", "study"):
        args = build_parser().parse_args(["dem", name, "--out", "x"] + (
            ["--entry-angle", "25", "--bulk-density", "1524"] if name == "excavate" else []))
        assert args.func.__module__ == "jaxregolith.cli.dem_excavate"
