"""A table of bad inputs, run through the command line in-process (issue 17).

Every row must give: exit status 2, exactly one line on stderr (``jaxregolith <command>: error:
...``, naming what was wrong), no traceback, and no file left behind in the test's folder (no
output that looks complete, no partial file).

To add rows for another sub-command: write a list of ``(argv, needle)`` like ``PREDICT`` below
(``argv`` items may use the placeholders of :func:`inputs`: ``{d}`` the test folder, ``{good}``
a valid curve file, ...) and parametrize a test over it calling :func:`check_bad_input`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

from jaxregolith._data import data_dir
from jaxregolith.cli import main
from jaxregolith.scenes.scales import scale_materials

GOOD = data_dir() / "ground_tests" / "jlu6_medium_alpha30_earth.csv"


def snapshot(folder: Path) -> set[str]:
    """Every file and folder under ``folder`` (hidden ones included), relative."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def check_bad_input(argv: list[str], capsys, folder: Path, prefix: str | None = None) -> str:
    """Run ``jaxregolith argv`` in-process and assert the four properties of a rejected input;
    returns the one stderr line. ``prefix`` defaults to ``jaxregolith <argv[0]>: error:``."""
    before = snapshot(folder)
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors exit from inside parse_args
        rc = exc.code
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2, (rc, cap.err, cap.out[-500:])
    assert "Traceback" not in cap.err
    assert len(lines) == 1, cap.err
    assert lines[0].startswith(prefix or f"jaxregolith {argv[0]}: error:"), lines[0]
    left = snapshot(folder) - before
    assert not left, f"left behind: {sorted(left)}"
    return lines[0]


def _curve_text(entry=30.0, rotation_max=None, extra=""):
    """A valid schema-1 curve (the shipped 30 deg one), optionally edited."""
    text = GOOD.read_text()
    if entry != 30.0:
        text = text.replace("# entry_angle_deg = 30.0", f"# entry_angle_deg = {entry}")
    if rotation_max is not None:
        text = text.replace("\n30.0,", f"\n{rotation_max},")
    return text.replace("# gravity_m_s2", extra + "# gravity_m_s2") if extra else text


@pytest.fixture
def inputs(tmp_path):
    """Input files of every kind the table uses, in ``tmp_path`` (made before the snapshot)."""
    d = tmp_path
    (d / "good.csv").write_text(GOOD.read_text())
    (d / "copy.csv").write_text(GOOD.read_text())
    (d / "empty.csv").write_text("")
    (d / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (d / "nul.csv").write_bytes(b"rotation_deg,torque_Nm\x00\n0,1\n")
    (d / "utf16.csv").write_text(GOOD.read_text(), encoding="utf-16")
    (d / "semicolon.csv").write_text(
        GOOD.read_text().replace("rotation_deg,depth_m,torque_Nm", "rotation_deg;depth_m;torque_Nm")
    )
    (d / "rot45.csv").write_text(_curve_text(rotation_max=45.0))
    (d / "alpha80.csv").write_text(_curve_text(entry=80.0))
    dense = GOOD.read_text().replace("density_kg_m3 = 1350.0", "density_kg_m3 = 1430.0")
    (d / "dense.csv").write_text(dense)
    bare = "\n".join(ln for ln in GOOD.read_text().splitlines()
                     if not ln.startswith(("# friction_angle_deg", "# cohesion_Pa", "# density")))
    (d / "bare.csv").write_text(bare + "\n")
    (d / "folder").mkdir()
    bad = scale_materials("tiny").to_dict()
    bad["particle_particle"]["restitution"] = 1.5
    (d / "bad_materials.json").write_text(json.dumps(bad))
    return {"d": str(d), "good": str(d / "good.csv")}


def _fill(argv, paths):
    return [a.format(**paths) for a in argv]


PREDICT = [
    (["--soil", "wet"], "unknown soil preset 'wet'"),
    (["--entry-angle", "95"], "--entry-angle 95 is outside the valid range (0, 90) deg"),
    (["--entry-angle", "0"], "--entry-angle 0 is outside the valid range"),
    (["--entry-angle", "-30"], "--entry-angle -30 is outside the valid range"),
    (["--entry-angle", "89"], "--entry-angle 89 deg cuts 201 mm deep"),
    (["--entry-angle", "75"], "deeper than the shovel's plate"),
    (["--entry-angle", "nan"], "--entry-angle nan is outside"),
    (["--entry-angle", "inf"], "--entry-angle inf is outside"),
    (["--entry-angle", "thirty"], "invalid float value: 'thirty'"),
    (["--density", "-1300"], "--density -1300 is outside the valid range (0, 20000] kg/m^3"),
    (["--density", "nan"], "--density nan is outside"),
    (["--density", "-1e3"], "attached with '=': --density=-1,1000"),
    (["--density=-1e3"], "--density -1000 is outside"),
    (["--friction-angle", "75"], "--friction-angle 75 is outside the valid range [0, 60] deg"),
    (["--cohesion", "-1"], "--cohesion -1 is outside the valid range [0, 1e+06] Pa"),
    (["--cohesion", "inf"], "--cohesion inf is outside"),
    (["--adhesion", "-5"], "--adhesion -5 is outside"),
    (["--surcharge", "-5"], "--surcharge -5 is outside"),
    (["--gravity", "mars"], "gravity 'mars' is neither a preset"),
    (["--gravity", "-3"], "--gravity -3 is outside the valid range [0, 100] m/s^2"),
    (["--gravity", "inf"], "--gravity inf is outside"),
    (["--angular-speed", "-5"], "--angular-speed -5 is outside"),
    (["--points", "1"], "--points 1 is outside the valid range [2, 1000000]"),
    (["--points", "many"], "invalid int value: 'many'"),
    (["--friction-angle", "55", "--external-friction-angle", "55"],
     "reduce --entry-angle, --friction-angle or --external-friction-angle"),
    (["--model", "coulomb"], "invalid choice: 'coulomb'"),
    (["--rake-law", "wavy"], "invalid choice: 'wavy'"),
    (["--csv", "/nonexistent-dir/x.csv"], "--csv /nonexistent-dir/x.csv: the folder /nonexistent-dir does not exist"),
    (["--csv", "{d}/folder"], "is a directory"),
    (["--json", "{d}/folder"], "--json {d}/folder: is a directory"),
    (["--json", "/proc/self/x.json"], "cannot write there"),
    (["--plot", "{d}/fit.xyz"], "unknown file format '.xyz'"),
    (["--plot", "{d}/fit.xyz", "--json", "{d}/out.json", "--csv", "{d}/out.csv"], "unknown file format"),
    (["--csv", "{d}/a.csv", "--json", "{d}/a.csv"], "name the same file"),
    (["--csv"], "expected one argument"),
]

SWEEP = [
    (["--entry-angle", "20:40"], "range '20:40' must be start:stop:step"),
    (["--entry-angle", "40:20:5"], "needs stop >= start"),
    (["--entry-angle", "20:40:0"], "needs a step > 0"),
    (["--entry-angle", "0:90:1e-6"], "at most"),
    (["--entry-angle", "20:80:10"], "--entry-angle 80 deg cuts"),
    (["--entry-angle", "95"], "--entry-angle 95 is outside the valid range (0, 90) deg"),
    (["--entry-angle", "nan"], "is not a finite number"),
    (["--cohesion", "1,,2"], "empty value"),
    (["--cohesion", "inf"], "is not a finite number"),
    (["--cohesion", "-1,5"], "attached with '=': --cohesion=-1,1000"),
    (["--density", "heavy"], "'heavy' is not a number"),
    (["--density", "-1,1000"], "attached with '=': --density=-1,1000"),
    (["--density=-1,1000"], "--density -1 is outside the valid range (0, 20000] kg/m^3"),
    (["--friction-angle", "10:70:10"], "--friction-angle 70 is outside the valid range [0, 60] deg"),
    (["--friction-angle", "55", "--external-friction-angle", "55"], "reduce --entry-angle"),
    (["--soil", "loose,wet"], "unknown soil preset 'wet'"),
    (["--gravity", "earth,mars"], "'mars' is neither a preset"),
    (["--gravity", "-1"], "--gravity -1 is outside the valid range [0, 100] m/s^2"),
    (["--angular-speed", "-1"], "--angular-speed -1 is outside"),
    (["--points", "1"], "--points 1 is outside"),
    (["--model", "coulomb"], "invalid choice: 'coulomb'"),
]

CALIBRATE = [
    (["--fit", "cohesion,colour"], "unknown parameter 'colour'"),
    (["--fit", ""], "no parameter to fit"),
    (["--fit", "cohesion,cohesion"], "parameter listed twice"),
    (["--solver", "magic"], "unknown solver 'magic'"),
    (["--model", "nope"], "unknown model 'nope'"),
    (["--failure-angle", "nope"], "unknown failure-angle rule 'nope'"),
    (["--rake-law", "nope"], "unknown rake law 'nope'"),
    (["--fixed", "density"], "is not NAME=VALUE"),
    (["--fixed", "density=abc"], "'abc' is not a number"),
    (["--fixed", "colour=3", "--fit", "cohesion"], "unknown fixed parameter 'colour'"),
    (["--fit", "cohesion,friction_angle", "--fixed", "density=-5"],
     "--fixed density=-5 is outside the valid range (0, 20000] kg/m^3"),
    (["--fit", "cohesion,friction_angle", "--fixed", "density=nan"], "--fixed density=nan is outside"),
    (["--fit", "cohesion,friction_angle", "--fixed", "density=inf"], "--fixed density=inf is outside"),
    (["--fit", "cohesion,density", "--fixed", "friction_angle=50"],
     "--fixed friction_angle=50 is outside the valid range [0, "),
    (["--fit", "cohesion", "--fixed", "cohesion=500"], "cohesion is both fitted (--fit) and fixed"),
    (["--fixed", "cohesion=1,cohesion=2"], "--fixed gives cohesion twice"),
    (["--soil", "wet"], "invalid choice: 'wet'"),
    (["--starts", "0"], "--starts 0 is outside the valid range [1, inf)"),
    (["--starts", "-1"], "--starts -1 is outside"),
    (["--starts", "two"], "invalid int value: 'two'"),
    (["--predict-gravity", "mars"], "gravity 'mars' is neither a preset"),
    (["--predict-gravity", "-3"], "--predict-gravity -3 is outside the valid range [0, 100] m/s^2"),
    (["--predict-entry-angle", "95"], "--predict-entry-angle 95 is outside the valid range (0, 90) deg"),
    (["--predict-entry-angle", "nan"], "--predict-entry-angle nan is outside"),
    (["--predict-entry-angle", "89"], "--predict-entry-angle 89 deg cuts 201 mm deep"),
    (["{d}/missing.csv"], "{d}/missing.csv does not exist"),
    (["{d}/folder"], "{d}/folder is a directory"),
    (["{d}/empty.csv"], "the file is empty"),
    (["{d}/binary.csv"], "not a text (UTF-8) file"),
    (["{d}/nul.csv"], "contains NUL bytes"),
    (["{d}/utf16.csv"], "save it as UTF-8"),
    (["{d}/semicolon.csv"], "separated by ';'"),
    (["{d}/rot45.csv"], "rotation_deg = 45 is outside the sweep [-30, 30] deg"),
    (["{d}/alpha80.csv"], "entry_angle_deg = 80 deg cuts 169 mm deep"),
    (["{good}", "{good}"], "is the same file as"),
    (["{good}", "{d}/copy.csv"], "is a copy (same content) of"),
    (["{good}", "{d}/dense.csv", "--fit", "cohesion,friction_angle"],
     "the curve files disagree on density (density_kg_m3: good.csv 1350 kg/m^3, dense.csv 1430"),
    (["{d}/bare.csv", "--fit", "cohesion"], "friction_angle is not fitted and nothing gives its value"),
    (["--json", "{d}/folder"], "--json {d}/folder: is a directory"),
    (["--json", "/nonexistent/x.json"], "--json /nonexistent/x.json: the folder /nonexistent does not exist"),
    (["--json", "/proc/self/x.json"], "cannot write there"),
    (["--plot", "{d}/fit.xyz", "--json", "{d}/fit.json"], "--plot {d}/fit.xyz: unknown file format"),
    (["--plot", "{d}/folder"], "is a directory"),
    (["--json", "{d}/fig.png", "--plot", "{d}/fig.png"], "name the same file"),
    (["{good}", "--json", "{good}"], "is one of the input files"),
]


@pytest.mark.parametrize("argv, needle", PREDICT, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_predict_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["predict", *_fill(argv, inputs)], capsys, Path(inputs["d"]))
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", SWEEP, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_sweep_rejects(argv, needle, inputs, capsys):
    argv = ["sweep", "--csv", str(Path(inputs["d"]) / "s.csv"), *_fill(argv, inputs)]
    line = check_bad_input(argv, capsys, Path(inputs["d"]))
    assert needle.format(**inputs) in line


def test_sweep_without_csv(inputs, capsys):
    line = check_bad_input(["sweep"], capsys, Path(inputs["d"]))
    assert "the following arguments are required: --csv" in line


def test_sweep_csv_is_a_directory(inputs, capsys):
    line = check_bad_input(["sweep", "--csv", str(Path(inputs["d"]) / "folder")], capsys, Path(inputs["d"]))
    assert "is a directory" in line


@pytest.mark.parametrize("argv, needle", CALIBRATE, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_calibrate_rejects(argv, needle, inputs, capsys):
    # Rows without a curve file run on the shipped example curves (the default).
    line = check_bad_input(["calibrate", *_fill(argv, inputs)], capsys, Path(inputs["d"]))
    assert needle.format(**inputs) in line


def test_a_failed_write_leaves_no_partial_file(inputs, capsys, monkeypatch):
    """An error while writing (here: the figure) removes the JSON already written to its
    temporary name: no output that looks complete is left."""
    import jaxregolith.calibrate.plots as plots

    def broken(path, *a, **k):
        Path(path).write_text("half a figure")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "save_fit_figure", broken)
    d = Path(inputs["d"])
    argv = ["calibrate", str(GOOD), "--fit", "cohesion,density", "--json", str(d / "fit.json"),
            "--plot", str(d / "fit.png")]
    line = check_bad_input(argv, capsys, d)
    assert "cannot write" in line and "No space left on device" in line


def test_one_subprocess_run_exits_2_with_one_line(tmp_path):
    """The same contract through a real process (exit status, stderr), once."""
    env = dict(os.environ, JAXREGOLITH_CPU_DEVICES="1")
    code = "import sys; from jaxregolith.cli import main; sys.exit(main())"
    p = subprocess.run([sys.executable, "-c", code, "predict", "--entry-angle", "95"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "jaxregolith predict: error: --entry-angle 95 is outside the valid range (0, 90) deg"]
    assert list(tmp_path.iterdir()) == []


# ---- the DEM's sub-commands (each row is rejected before any pour or compile) ---------------

_EXC = ["--entry-angle", "25", "--bulk-density", "1524", "--scale", "tiny"]

DEM_EXCAVATE = [
    ([*_EXC, "--replicates", "0", "--out", "{d}/o"], "--replicates 0: must be >= 1"),
    ([*_EXC, "--replicates", "2", "--jobs", "0", "--out", "{d}/o"], "--jobs 0: must be >= 1"),
    ([*_EXC, "--jobs", "2", "--scheduler", "tcp://h:8786", "--out", "{d}/o"],
     "--jobs and --scheduler contradict"),
    ([*_EXC, "--scheduler", "nowhere", "--out", "{d}/o"], "give the scheduler's address"),
    (["--entry-angle", "70", "--bulk-density", "1524", "--out", "{d}/o"],
     "--entry-angle 70 is outside the valid range [1, 45] deg"),
    (["--entry-angle", "0.5", "--bulk-density", "1524", "--out", "{d}/o"], "--entry-angle 0.5"),
    (["--entry-angle", "-25", "--bulk-density", "1524", "--out", "{d}/o"], "--entry-angle -25"),
    (["--entry-angle", "nan", "--bulk-density", "1524", "--out", "{d}/o"], "--entry-angle nan"),
    (["--entry-angle", "inf", "--bulk-density", "1524", "--out", "{d}/o"], "--entry-angle inf"),
    (["--entry-angle", "twenty", "--bulk-density", "1524", "--out", "{d}/o"],
     "invalid float value: 'twenty'"),
    (["--entry-angle", "25", "--bulk-density", "90", "--out", "{d}/o"],
     "--bulk-density 90 is outside the valid range [500, 3000] kg/m^3"),
    (["--entry-angle", "25", "--bulk-density=-1524", "--out", "{d}/o"], "--bulk-density -1524"),
    (["--entry-angle", "25", "--bulk-density", "nan", "--out", "{d}/o"], "--bulk-density nan"),
    (["--entry-angle", "25", "--bulk-density", "1524"], "the following arguments are required: --out"),
    ([*_EXC, "--gravity", "mars", "--out", "{d}/o"], "gravity 'mars' is neither a preset"),
    ([*_EXC, "--gravity", "0", "--out", "{d}/o"],
     "--gravity 0 is outside the valid range (0, 100] m/s^2 (a bed needs gravity"),
    ([*_EXC, "--gravity=-9.8", "--out", "{d}/o"], "--gravity -9.8 is outside the valid range"),
    ([*_EXC, "--gravity", "inf", "--out", "{d}/o"], "--gravity inf is outside"),
    ([*_EXC, "--scale", "huge", "--out", "{d}/o"], "argument --scale: invalid choice: 'huge'"),
    ([*_EXC, "--method", "vibrate", "--out", "{d}/o"], "argument --method: invalid choice"),
    ([*_EXC, "--cull-margin=-1", "--out", "{d}/o"], "--cull-margin -1: must be a number of diameters"),
    ([*_EXC, "--cull-margin", "nan", "--out", "{d}/o"], "--cull-margin nan"),
    ([*_EXC, "--cull-margin", "3", "--no-cull", "--out", "{d}/o"],
     "--cull-margin and --no-cull contradict each other"),
    ([*_EXC, "--checkpoint-every", "0", "--out", "{d}/o"], "--checkpoint-every 0: must be >= 1"),
    ([*_EXC, "--seed", "one", "--out", "{d}/o"], "argument --seed: invalid int value"),
    ([*_EXC, "--out", "{good}"], "exists and is not a directory"),
    ([*_EXC, "--out", "{good}/sub"], "is a file, so the folder cannot be made there"),
    ([*_EXC, "--out", "/proc/self/jaxregolith_out"], "cannot"),
    ([*_EXC, "--out", "{d}/o", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    ([*_EXC, "--materials", "{d}/none.toml", "--out", "{d}/o"], "materials file {d}/none.toml does not exist"),
    ([*_EXC, "--materials", "{d}/folder", "--out", "{d}/o"], "is a directory, not a file"),
    ([*_EXC, "--materials", "{good}", "--out", "{d}/o"], "is not valid TOML"),
    ([*_EXC, "--materials", "{d}/binary.csv", "--out", "{d}/o"], "is not UTF-8 text"),
    ([*_EXC, "--materials", "{d}/bad_materials.json", "--out", "{d}/o"],
     "particle_particle.restitution = 1.5 is outside the valid range (0, 1]"),
    ([*_EXC, "--surface-energy=-0.1", "--out", "{d}/o"], "--surface-energy -0.1 is outside"),
    ([*_EXC, "--static-friction", "nan", "--out", "{d}/o"], "--static-friction nan: must be a finite"),
    ([*_EXC, "--rolling-friction", "20", "--out", "{d}/o"], "--rolling-friction 20 is outside the valid range [0, 10]"),
    ([*_EXC, "--write-scene", "{d}/s.yaml"], "--write-scene {d}/s.yaml: unknown file format '.yaml'"),
    ([*_EXC, "--write-scene", "{d}/folder"], "--write-scene {d}/folder: is a directory"),
    ([*_EXC, "--write-scene", "{d}/s.toml", "--out", "{d}/o"],
     "--write-scene writes the scene without running it, so --out has no use"),
    ([*_EXC, "--entry-angle", "70", "--write-scene", "{d}/s.toml"], "--entry-angle 70 is outside"),
    ([*_EXC, "--materials", "{d}/materials.toml", "--write-scene", "{d}/materials.toml"],
     "--write-scene {d}/materials.toml is one of the input files"),
]

DEM_MATERIALS = [
    (["--scale", "huge", "--out", "{d}/m.toml"], "argument --scale: invalid choice"),
    (["--preset", "edem", "--out", "{d}/m.toml"], "argument --preset: invalid choice"),
    (["--out", "{d}/m.yaml"], "unknown file format '.yaml'"),
    (["--out", "{d}/folder"], "is a directory; give a file name"),
    (["--out", "/nonexistent/m.toml"], "the folder /nonexistent does not exist"),
    ([], "the following arguments are required: --out"),
]

DEM_SHEAR = [
    (["--out", "{d}/s"], "one of the arguments --bulk-density --state is required"),
    (["--state", "soggy", "--out", "{d}/s"], "argument --state: invalid choice: 'soggy'"),
    (["--bulk-density", "1350", "--state", "loose", "--out", "{d}/s"], "not allowed with argument"),
    (["--bulk-density", "90", "--out", "{d}/s"], "--bulk-density 90 is outside the valid range [500, 3000]"),
    (["--bulk-density", "nan", "--out", "{d}/s"], "--bulk-density nan is outside"),
    (["--state", "loose", "--normal-stress=-100,500", "--out", "{d}/s"], "--normal-stress -100 is outside"),
    (["--state", "loose", "--normal-stress", "100,inf", "--out", "{d}/s"], "--normal-stress inf is outside"),
    (["--state", "loose", "--normal-stress", "500", "--out", "{d}/s"], "give at least two different"),
    (["--state", "loose", "--normal-stress", "5e2,abc", "--out", "{d}/s"], "must be a comma-separated list"),
    (["--state", "loose", "--normal-stress", "100,200", "--lab-range", "--out", "{d}/s"], "not allowed with argument"),
    (["--state", "loose", "--box-width", "6", "--out", "{d}/s"], "--box-width 6 is outside the valid range [10, 100]"),
    (["--state", "loose", "--inertial-number", "0", "--out", "{d}/s"], "--inertial-number 0 is outside"),
    (["--state", "loose", "--travel", "0.5", "--out", "{d}/s"], "--travel 0.5 is outside"),
    (["--state", "loose", "--replicates", "0", "--out", "{d}/s"], "--replicates 0: must be >= 1"),
    (["--state", "loose", "--out", "{good}"], "exists and is not a directory"),
    (["--state", "loose", "--surface-energy=-1", "--out", "{d}/s"], "--surface-energy -1 is outside"),
    (["--state", "loose"], "the following arguments are required: --out (or --write-scene FILE"),
    (["--state", "loose", "--box-width", "6", "--write-scene", "{d}/s.toml"], "--box-width 6 is outside"),
]

DEM_REPOSE = [
    (["--out", "{d}/r", "--cylinder-diameter", "3"], "--cylinder-diameter 3 is outside the valid range [6, 100]"),
    (["--out", "{d}/r", "--fill", "nan"], "--fill nan is outside"),
    (["--out", "{d}/r", "--lift-speed", "0"], "--lift-speed 0 is outside"),
    (["--out", "{d}/r", "--scale", "big"], "argument --scale: invalid choice"),
    (["--out", "{good}"], "exists and is not a directory"),
    (["--out", "{d}/r", "--rolling-friction=-1"], "--rolling-friction -1 is outside"),
    (["--write-scene", "{d}/r.json"], "--write-scene {d}/r.json: unknown file format '.json'"),
]

DEM_PENETRATE = [
    (["--state", "medium", "--out", "{d}/p", "--speed", "0"], "--speed 0 is outside"),
    (["--bulk-density", "1350", "--out", "{d}/p", "--cone-angle", "200"], "--cone-angle 200 is outside"),
    (["--state", "medium", "--out", "{d}/p", "--cone-diameter", "nan"], "--cone-diameter nan is outside"),
    (["--state", "medium", "--out", "{d}/p", "--shaft-diameter", "0.03"], "--shaft-diameter 0.03 is outside"),
    (["--state", "medium", "--out", "{d}/p", "--max-depth=-0.1"], "--max-depth -0.1 is outside"),
    (["--state", "medium", "--out", "{d}/p", "--cell-width", "1"], "--cell-width 1 is outside"),
    (["--bulk-density", "90", "--out", "{d}/p"], "--bulk-density 90 is outside"),
    (["--state", "solid", "--out", "{d}/p"], "argument --state: invalid choice"),
    (["--state", "medium", "--out", "{d}/p", "--gravity", "mars"], "gravity 'mars'"),
    (["--state", "medium", "--out", "{d}/p", "--replicates", "0"], "--replicates 0: must be >= 1"),
    (["--state", "medium", "--out", "{good}"], "exists and is not a directory"),
    (["--out", "{d}/p"], "one of the arguments --bulk-density --state is required"),
    (["--state", "medium", "--write-scene", "{d}/p.toml", "--out", "{d}/p"], "--out has no use"),
]

DEM_STUDY = [
    (["--digging-angles", "100", "--out", "{d}/s"], "--digging-angles: 100 deg is outside [2, 90]"),
    (["--digging-angles", "50,abc", "--out", "{d}/s"], "must be a comma-separated list of numbers"),
    (["--digging-angles", ",", "--out", "{d}/s"], "--digging-angles is empty"),
    (["--digging-angles", "50,nan", "--out", "{d}/s"], "nan is not a finite number"),
    (["--bulk-densities", "1524,90", "--out", "{d}/s"], "--bulk-densities 90 is outside"),
    (["--gravity", "earth", "--gravity", "pluto", "--out", "{d}/s"], "gravity 'pluto'"),
    (["--jobs", "0", "--out", "{d}/s"], "--jobs 0: must be >= 1"),
    (["--replicates", "0", "--out", "{d}/s"], "--replicates 0: must be >= 1"),
    (["--scale", "huge", "--out", "{d}/s"], "invalid choice: 'huge'"),
    (["--cull-margin=-2", "--out", "{d}/s"], "--cull-margin -2"),
    (["--out", "{good}"], "exists and is not a directory"),
]

def _exc(top="", bed="", motion="entry_angle_deg = 25", rest=""):
    """An excavation scene file (valid with the defaults), edited."""
    return (f'kind = "excavation"\nscale = "tiny"\n{top}\n[bed]\nbulk_density_kg_m3 = 1524\n'
            f"{bed}\n[motion]\n{motion}\n{rest}\n")


def _bad_inline_materials():
    m = scale_materials("tiny").to_dict()
    m["particle_particle"]["restitution"] = 1.5
    return _exc() + "\n" + tomli_w.dumps({"materials": m})


_SHEAR = 'kind = "shear"\nscale = "tiny"\n'
_PEN, _REP = 'kind = "penetration"\n', 'kind = "repose"\n'

#: ``dem run {d}/scene.toml --out {d}/o`` with this file: (its text, needle).
DEM_RUN_FILES = [
    (_exc(bed="bulk_density = 1524"),
     "scene.toml: unknown key bed.bulk_density (did you mean bed.bulk_density_kg_m3?)"),
    (_exc(top="entry_angle_deg = 25", motion=""),
     "unknown key entry_angle_deg (it belongs in [motion]: motion.entry_angle_deg)"),
    (_exc(rest='[output]\nmaterials = "m.toml"'),
     "unknown key output.materials (materials is a top-level key"),
    (_exc().replace("= 1524", '= "dense"'),
     "bed.bulk_density_kg_m3 = 'dense' is not allowed; give a number in kg/m^3"),
    (_exc(bed="seed = 1.5"), "bed.seed = 1.5 is not allowed; give an integer"),
    (_exc(motion="").replace("[motion]", ""), "missing key motion.entry_angle_deg (a number in deg)"),
    (_exc().replace('kind = "excavation"', ""), "missing key kind"),
    (_exc().replace('"excavation"', '"excavate"'),
     "kind = 'excavate' is not allowed; give one of \"excavation\""),
    (_exc(top="schema = 2"), "schema = 2 is not allowed; give the schema this jaxregolith reads, 1"),
    (_exc(motion="entry_angle_deg = 70"),
     "motion.entry_angle_deg = 70 is outside the valid range [1, 45] deg"),
    (_exc().replace("= 1524", "= 90"),
     "bed.bulk_density_kg_m3 = 90 is outside the valid range [500, 3000] kg/m^3"),
    (_exc(top="gravity_m_s2 = 0"), "gravity_m_s2 = 0 is outside the valid range (0, 100] m/s^2"),
    (_exc(top='gravity = "mars"'), "gravity = 'mars' is not allowed; give \"earth\" or \"moon\""),
    (_exc(top='gravity = "moon"\ngravity_m_s2 = 1.6'), "gravity and gravity_m_s2 both given"),
    (_exc(rest="[culling]\nmargin_d = -1"), "culling.margin_d = -1 is outside the valid range [0, inf]"),
    (_exc(top="dt_fraction = 0.9"), "dt_fraction = 0.9 is outside the valid range (0, 0.4]"),
    (_exc(motion="entry_angle_deg = 25\nangular_speed_deg_s = 0"),
     "motion.angular_speed_deg_s = 0 is outside the valid range (0, 5729.58] deg/s"),
    (_exc(rest="[output]\ncheckpoint_every_samples = 0"),
     "output.checkpoint_every_samples = 0 is outside the valid range [1, inf]"),
    (_exc(rest="[tool]\nwidth_m = 0.05"),
     "tool.width_m = 0.05 m cannot be chosen: only the paper's shovel is supported"),
    (_exc(rest='[tool]\ntype = "bucket"'), "tool.type = 'bucket' is not allowed; give one of \"paper_shovel\""),
    (_exc(bed="length_m = 0.5"), "bed.length_m = 0.5 m cannot be chosen: the bed's size"),
    ('kind = "excavation"\nbed = 3\n', "bed = 3 is not allowed; give a table of keys"),
    (_exc(top='materials = "none.toml"'),
     "materials = 'none.toml': materials file {d}/none.toml does not exist"),
    (_bad_inline_materials(),
     "scene.toml [materials]: particle_particle.restitution = 1.5 is outside the valid range (0, 1]"),
    (_SHEAR + 'state = "loose"\nnormal_stresses_Pa = [500]\n', "give at least two different normal stresses"),
    (_SHEAR + 'state = "loose"\nnormal_stresses_Pa = "100,300"\n',
     "normal_stresses_Pa = '100,300' is not allowed; give a list of numbers in Pa"),
    (_SHEAR + 'state = "loose"\nbox_width_d = 6\n', "box_width_d = 6 is outside the valid range [10, 100]"),
    (_SHEAR + 'state = "loose"\nbulk_density_kg_m3 = 1300\n', "bulk_density_kg_m3 and state both given"),
    (_SHEAR, "missing key bulk_density_kg_m3"),
    (_SHEAR + 'state = "loose"\nreplicates = 0\n', "replicates = 0 must be an integer >= 1"),
    (_PEN + 'state = "medium"\nspeed_m_s = 0\n', "speed_m_s = 0 is outside the valid range (0, 1] m/s"),
    (_PEN + "bulk_density_kg_m3 = 1350\ncone_angle_deg = 200\n",
     "cone_angle_deg = 200 is outside the valid range [10, 120]"),
    (_REP + "cylinder_diameter_d = 3\n", "cylinder_diameter_d = 3 is outside the valid range [6, 100]"),
    (_REP + "replicates = 2\n", "unknown key replicates"),
]

#: ``dem run`` with these arguments ({d}/valid.toml: a valid scene; {d}/materials.toml: a valid
#: materials file; both written by the ``scenes`` fixture).
DEM_RUN = [
    (["{d}/none.toml", "--out", "{d}/o"], "scene file {d}/none.toml does not exist"),
    (["{d}/folder", "--out", "{d}/o"], "scene file {d}/folder is a directory"),
    (["{good}", "--out", "{d}/o"], "is not valid TOML"),
    (["{d}/binary.csv", "--out", "{d}/o"], "is not UTF-8 text"),
    (["{d}/valid.toml", "--out", "{good}"], "--out {good}: exists and is not a directory"),
    (["{d}/valid.toml", "--out", "{good}/sub"], "is a file, so the folder cannot be made there"),
    (["{d}/valid.toml"], "the following arguments are required: --out"),
]

#: ``dem export-liggghts`` with these arguments (the ``scenes`` fixture's files).
DEM_EXPORT = [
    (["{d}/none.toml", "{d}/o"], "scene file {d}/none.toml does not exist"),
    (["{d}/shear.toml", "{d}/o"], "export-liggghts exports an excavation scene"),
    (["{d}/valid.toml", "{good}"], "DIR {good}: exists and is not a directory"),
    (["{d}/valid.toml", "{d}/o", "--bed-cache", "{d}/nowhere"], "--bed-cache {d}/nowhere: no such folder"),
    (["{d}/valid.toml"], "the following arguments are required: DIR"),
]


@pytest.fixture
def scenes(inputs):
    """``inputs`` with a valid scene ({d}/valid.toml) and materials file ({d}/materials.toml)."""
    d = Path(inputs["d"])
    (d / "valid.toml").write_text(_exc())
    (d / "shear.toml").write_text(_SHEAR + 'state = "loose"\n')
    (d / "materials.toml").write_text(tomli_w.dumps(scale_materials("tiny").to_dict()))
    return inputs


DEM_VALIDATE = [
    (["--case", "nope"], "unknown validation case 'nope'"),
    (["--json", "{d}/folder"], "is a directory; give a file name"),
    (["--json", "/nonexistent/x.json"], "the folder /nonexistent does not exist"),
    (["--json", "{good}/x.json"], "is not a directory"),
]

_ids = lambda v: " ".join(v) if isinstance(v, list) else None  # noqa: E731


@pytest.mark.parametrize("argv, needle", DEM_EXCAVATE, ids=_ids)
def test_dem_excavate_rejects(argv, needle, scenes, capsys):
    line = check_bad_input(["dem", "excavate", *_fill(argv, scenes)], capsys, Path(scenes["d"]),
                           prefix="jaxregolith dem excavate: error:")
    assert needle.format(**scenes) in line


@pytest.mark.parametrize("argv, needle", DEM_MATERIALS, ids=_ids)
def test_dem_materials_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "materials", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem materials: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_SHEAR, ids=_ids)
def test_dem_shear_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "shear", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem shear: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_PENETRATE, ids=_ids)
def test_dem_penetrate_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "penetrate", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem penetrate: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_REPOSE, ids=_ids)
def test_dem_repose_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "repose", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem repose: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_STUDY, ids=_ids)
def test_dem_study_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "study", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem study: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_RUN, ids=_ids)
def test_dem_run_rejects(argv, needle, scenes, capsys):
    line = check_bad_input(["dem", "run", *_fill(argv, scenes)], capsys, Path(scenes["d"]),
                           prefix="jaxregolith dem run: error:")
    assert needle.format(**scenes) in line


@pytest.mark.parametrize("argv, needle", DEM_EXPORT, ids=_ids)
def test_dem_export_liggghts_rejects(argv, needle, scenes, capsys):
    line = check_bad_input(["dem", "export-liggghts", *_fill(argv, scenes)], capsys,
                           Path(scenes["d"]), prefix="jaxregolith dem export-liggghts: error:")
    assert needle.format(**scenes) in line


@pytest.mark.parametrize("text, needle", DEM_RUN_FILES, ids=[n for _, n in DEM_RUN_FILES])
def test_dem_run_rejects_the_file(text, needle, inputs, capsys):
    """Unknown keys, wrong types, missing keys, out-of-range values: the file and the key."""
    d = Path(inputs["d"])
    (d / "scene.toml").write_text(text)
    line = check_bad_input(["dem", "run", str(d / "scene.toml"), "--out", str(d / "o")], capsys, d,
                           prefix=f"jaxregolith dem run: error: {d / 'scene.toml'}")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("argv, needle", DEM_VALIDATE, ids=_ids)
def test_dem_validate_rejects(argv, needle, inputs, capsys):
    line = check_bad_input(["dem", "validate", *_fill(argv, inputs)], capsys, Path(inputs["d"]),
                           prefix="jaxregolith dem validate: error:")
    assert needle.format(**inputs) in line


@pytest.mark.parametrize("value", ["abc", "0", "-2", "1.5", " "])
def test_a_bad_device_count_is_one_line(value, inputs, capsys, monkeypatch):
    """JAXREGOLITH_CPU_DEVICES is read by every command before its work (issue 17, item 9)."""
    monkeypatch.setenv("JAXREGOLITH_CPU_DEVICES", value)
    for argv in (["predict"], ["dem", "validate", "--case", "jkr_pull_off"]):
        line = check_bad_input(argv, capsys, Path(inputs["d"]),
                               prefix=f"jaxregolith {' '.join(argv[:2 if argv[0] == 'dem' else 1])}: error:")
        assert f"JAXREGOLITH_CPU_DEVICES = {value!r} must be an integer >= 1" in line


TOP = [
    (["frobnicate"], "jaxregolith: error: argument COMMAND: invalid choice: 'frobnicate'"),
    (["dem", "frobnicate"], "jaxregolith dem: error: argument DEM_COMMAND: invalid choice"),
    (["predict", "--nonsense"], "jaxregolith predict: error: unrecognized arguments: --nonsense"),
]


@pytest.mark.parametrize("argv, needle", TOP, ids=_ids)
def test_unknown_commands_and_options(argv, needle, inputs, capsys):
    line = check_bad_input(argv, capsys, Path(inputs["d"]), prefix=needle.split(":")[0] + ":")
    assert needle in line


def test_the_table_is_big_enough():
    rows = (PREDICT, SWEEP, CALIBRATE, DEM_EXCAVATE, DEM_STUDY, DEM_VALIDATE, DEM_MATERIALS,
            DEM_SHEAR, DEM_REPOSE, TOP)
    assert sum(len(r) for r in rows) + 5 + 3 >= 79
