"""The shipped config is found under every install layout users have: a pip install into a
second prefix, and a colcon build's install tree (``ros2 run`` executables included)."""

from __future__ import annotations

import ast
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"
PROBE = ("from mpc_landing.core.flight.config import config_dir; "
         "from mpc_landing.core.sim.scenarios import load_scenario; "
         "print(config_dir()); print(load_scenario('default').name)")


def _nodes() -> dict:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError("NODES not found in setup.py")


def _source_copy(dst: pathlib.Path) -> pathlib.Path:
    """The package's sources without build products, so no build reads the checkout's state."""
    ignore = shutil.ignore_patterns(".git", ".venv", "out", "build", "install", "log",
                                    "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis")
    shutil.copytree(ROOT, dst, ignore=ignore)
    return dst


def _probe(site: pathlib.Path, cwd: pathlib.Path, extra_env: dict | None = None):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env["PYTHONPATH"] = str(site)
    env.update(extra_env or {})
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_pip_install_into_a_second_prefix_finds_its_own_share(tmp_path):
    src = _source_copy(tmp_path / "src")
    prefix = tmp_path / "prefix"
    # --ignore-installed: without it pip uninstalls this environment's copy first.
    out = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                          "--ignore-installed", "--disable-pip-version-check", "--prefix",
                          str(prefix), str(src)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    site = prefix / "lib" / PYVER / "site-packages"
    where, name = _probe(site, cwd=tmp_path)
    assert pathlib.Path(where) == prefix / "share" / "mpc_landing" / "config"
    assert name == "default"
    for node in _nodes():
        exe = prefix / "lib" / "mpc_landing" / node
        assert exe.is_file() and os.access(exe, os.X_OK), node


def test_colcon_build_install_tree_runs_and_finds_its_config(tmp_path):
    colcon = shutil.which("colcon") or str(pathlib.Path(sys.executable).with_name("colcon"))
    if not pathlib.Path(colcon).is_file():
        pytest.skip("colcon is not installed (pip install colcon-common-extensions)")
    ws = tmp_path / "ws"
    _source_copy(ws / "src" / "mpc_landing")
    out = subprocess.run([colcon, "build", "--base-paths", "src"], cwd=ws, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    install = ws / "install" / "mpc_landing"
    for node in _nodes():
        exe = install / "lib" / "mpc_landing" / node
        assert exe.is_file() and os.access(exe, os.X_OK), node
    site = install / "lib" / PYVER / "site-packages"
    where, name = _probe(site, cwd=tmp_path, extra_env={"AMENT_PREFIX_PATH": str(install)})
    assert pathlib.Path(where) == install / "share" / "mpc_landing" / "config"
    assert name == "default"
    # The colcon-installed command flies the shipped default mission from the install tree.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(install))
    run = subprocess.run([str(install / "lib" / "mpc_landing" / "mpc-landing"), "mission",
                          "--json", str(tmp_path / "m.json")], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "LANDED" in run.stdout
