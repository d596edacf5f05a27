"""The persistent compilation cache the command line and its Dask workers turn on
(jaxregolith._xla.enable_compile_cache)."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax

from jaxregolith._xla import compile_cache_dir, enable_compile_cache


def test_cache_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXREGOLITH_COMPILE_CACHE", str(tmp_path / "mine"))
    assert compile_cache_dir() == tmp_path / "mine"
    for off in ("0", "off", "None"):
        monkeypatch.setenv("JAXREGOLITH_COMPILE_CACHE", off)
        assert compile_cache_dir() is None
    monkeypatch.delenv("JAXREGOLITH_COMPILE_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache_dir() == tmp_path / "xdg" / "jaxregolith" / "xla"


def test_a_cache_jax_already_has_is_kept(monkeypatch, tmp_path):
    # the test session runs with JAX_COMPILATION_CACHE_DIR (tests/conftest.py)
    before = jax.config.jax_compilation_cache_dir
    min_s = jax.config.jax_persistent_cache_min_compile_time_secs
    assert before
    monkeypatch.setenv("JAXREGOLITH_COMPILE_CACHE", str(tmp_path / "other"))
    assert enable_compile_cache() == Path(before)
    assert jax.config.jax_compilation_cache_dir == before
    assert jax.config.jax_persistent_cache_min_compile_time_secs == min_s
    assert not (tmp_path / "other").exists()


_SCRIPT = textwrap.dedent("""
    import sys
    import jax, jax.numpy as jnp
    from jaxregolith._xla import enable_compile_cache
    from jaxregolith.scenes.tasks import _with_parents_config
    mode = sys.argv[1]
    if mode == "cli":
        used = enable_compile_cache(min_compile_s=0.0)
    else:  # a Dask worker given the parent's folder
        used = _with_parents_config(lambda: jax.config.jax_compilation_cache_dir, True,
                                    sys.argv[2], ())
    print("USED", used)
    print("X", float(jax.jit(lambda x: jnp.sin(x) * 3.0)(jnp.float32(0.5))))
""")


def _run(env_cache, *args):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["JAXREGOLITH_COMPILE_CACHE"] = env_cache
    return subprocess.run([sys.executable, "-c", _SCRIPT, *args], env=env, capture_output=True,
                          text=True, timeout=120)


def test_cli_cache_writes_programs_and_an_unwritable_folder_is_reported(tmp_path):
    folder = tmp_path / "xla"
    out = _run(str(folder), "cli")
    assert out.returncode == 0, out.stderr
    assert f"USED {folder}" in out.stdout
    assert any(p.name.startswith("jit_") for p in folder.iterdir())
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = _run(str(blocker / "xla"), "cli")
    assert out.returncode == 0, out.stderr
    assert "USED None" in out.stdout and "X 1.43" in out.stdout
    assert "compile cache off: cannot create" in out.stderr and "JAXREGOLITH_COMPILE_CACHE" in out.stderr


def test_dask_worker_takes_the_parents_folder(tmp_path):
    out = _run("0", "worker", str(tmp_path / "w"))
    assert out.returncode == 0, out.stderr
    assert f"USED {tmp_path / 'w'}" in out.stdout
