"""Every code block of the README runs as written (issue 17, item 13).

* ``python`` blocks: each is executed in a fresh interpreter (no test configuration: the user's
  defaults), in an empty folder, and must exit 0.
* ``jaxregolith`` commands, in the ``bash`` blocks and in the command table: executed in-process
  in an empty folder that links the repository's ``data/`` (so relative paths resolve as in a
  checkout). The analytic ones run to the end and their output files must exist. The DEM runs
  take minutes (``dem excavate``, ``dem study``, ``dem validate``): their option handling and
  every input check run for real, and the case runner is replaced by a recorder only at the
  point where the simulation would start.
* The install lines (``pip install``) and the test command are what CI itself runs.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from jaxregolith.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _python_blocks():
    return re.findall(r"```python\n(.*?)```", README, re.S)


def _commands():
    """Every ``jaxregolith ...`` command line of the README (continuations joined)."""
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            line = line.split("#")[0].strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("jaxregolith"):
                    cmds.append(part)
    for cell in re.findall(r"^\| `(jaxregolith [^`]*)` \|", README, re.M):
        if "..." not in cell and "[" not in cell:  # a usage pattern, not a command
            cmds.append(cell)
    return cmds


def test_the_readme_has_what_this_file_runs():
    assert len(_python_blocks()) >= 2
    cmds = _commands()
    assert "jaxregolith calibrate" in cmds  # the main job of the first command
    assert any(c.startswith("jaxregolith dem excavate") for c in cmds)
    assert len(README.encode()) <= 12_000  # a user guide, not a journal (docs/ holds those)


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_python_block_runs(index, tmp_path):
    code = _python_blocks()[index]
    env = dict(os.environ, JAXREGOLITH_CPU_DEVICES="1",
               PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]


class _Recorder:
    """Stands in for a DEM case runner: records the call, writes nothing."""

    def __init__(self):
        self.calls = []

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        if kwargs.get("jobs") is not None or len(args) == 4:  # run_study(out, angles, ...)
            return []
        return {"peak_torque_Nm": 1.0, "sampled_mass_kg": 0.05, "particles": 1,
                "simulated_particles": 1, "steps": 1, "wall_s": 0.0,
                "peak_drive_torque_Nm": 1.0, "peak_force_N": 1.0, "triangles": 1}


@pytest.mark.parametrize("command", _commands())
def test_command_runs(command, tmp_path, monkeypatch, capsys):
    import jaxregolith.cli.dem as dem_cli
    import jaxregolith.cli.dem_excavate as exc_cli

    (tmp_path / "data").symlink_to(ROOT / "data")
    (tmp_path / "scenes").symlink_to(ROOT / "scenes")  # the shipped scene files, for dem run
    monkeypatch.chdir(tmp_path)
    argv = shlex.split(command)[1:]
    globbed = []
    for a in argv:  # the shell's globbing
        globbed.extend(sorted(str(p) for p in Path().glob(a)) if "*" in a else [a])
    recorder = _Recorder()
    # every DEM command that runs a scene runs it through scene_run.run_scene (dem run's path)
    import jaxregolith.scenes.scene_run as scene_run

    monkeypatch.setattr(scene_run, "run_one", recorder)
    monkeypatch.setattr(exc_cli, "run_study", recorder)
    monkeypatch.setattr(scene_run, "run_shear", recorder)
    monkeypatch.setattr(scene_run, "run_repose", recorder)
    monkeypatch.setattr(scene_run, "run_penetration", recorder)
    monkeypatch.setattr(scene_run, "run_tool_scene", recorder)
    import jaxregolith.cli.dem_export as export_cli

    monkeypatch.setattr(export_cli, "export_excavation", lambda *a, **k: recorder(*a, **k) and {
        "warnings": [], "atoms": 1, "bed_particles": 1, "tiles_xy": [1, 1], "relax_steps": 0,
        "approach_steps": 0, "steps_per_sample": 1, "samples": 1})
    monkeypatch.setattr(scene_run, "write_penetration_outputs", lambda *a, **k: {
        "depths_m": [0.0], "resistance_kPa": [0.0], "particles": 0, "steps": 0, "wall_s": 0.0})
    monkeypatch.setattr(scene_run, "write_shear_outputs", lambda *a, **k: {
        "cohesion_Pa": 0.0, "cohesion_se_Pa": 0.0, "friction_angle_deg": 0.0,
        "friction_angle_se_deg": 0.0, "r2": 1.0, "residual_cohesion_Pa": 0.0,
        "residual_friction_angle_deg": 0.0, "particles": 0, "steps": 0, "wall_s": 0.0})
    monkeypatch.setattr(scene_run, "write_repose_outputs", lambda *a, **k: {
        "angle_of_repose_deg": 0.0, "stood": False, "heap_height_m": 0.0, "heap_radius_m": 0.0,
        "particles": 0, "steps": 0, "wall_s": 0.0})
    import jaxregolith.calibrate.dem_torque_files as calibrate_files

    monkeypatch.setattr(calibrate_files, "calibrate_to_curve", lambda **k: recorder(**k) and {
        "fitted": {"surface_energy": 1.0}, "std_errors": None, "stop_reason": "recorded",
        "target": {"peak_torque_Nm": 1.0},
        "achieved": {"peak_torque_Nm": 1.0, "peak_torque_Nm_std": 0.0, "rms_gap_Nm": 0.0}})
    import jaxregolith.calibrate.dem_shear_files as shear_files

    monkeypatch.setattr(shear_files, "calibrate_to_envelope", lambda **k: recorder(**k) and {
        "fitted": {"surface_energy": 1.0}, "std_errors": None, "stop_reason": "recorded",
        "achieved": {"cohesion_Pa": 1.0, "cohesion_se_Pa": 0.0, "friction_angle_deg": 1.0,
                     "friction_angle_se_deg": 0.0}})
    from jaxregolith.dem.validate import Case

    def recorded_case(name):
        recorder(name)
        return Case(name, 1.0, 1.0, 0.0, 0.1, True)

    monkeypatch.setattr(dem_cli, "_runners", lambda: {
        name: (lambda name=name: recorded_case(name)) for name in dem_cli.CASE_NAMES})
    rc = main(globbed)
    out = capsys.readouterr()
    assert rc == 0, out.err
    if argv[:2] == ["dem", "materials"]:  # fast: runs for real
        assert (tmp_path / argv[-1]).stat().st_size > 0
    elif argv[0] == "dem":  # every check passed and the runs would have started
        n = len(dem_cli.CASE_NAMES) if argv[1] == "validate" else 1
        assert len(recorder.calls) == n
    for opt in ("--csv", "--json", "--plot"):
        if opt in argv:
            assert (tmp_path / argv[argv.index(opt) + 1]).stat().st_size > 0
