"""The px4_sitl profile: its pieces in CI; a flight against a real PX4 SITL (SIH) opt-in.

The flight (``test_px4_sitl_lands_on_the_pad``) runs only when ``PX4_SITL_BUILD`` points at a
PX4 SITL build (``scripts/build_px4_sitl.sh SRC BUILD``, docs/px4_sitl.md); it flies
``mpc-landing run --profile px4_sitl`` in real time (~1-2 min) and asserts a landing on the
pad judged against the stand-in's truth. Optional: ``PX4_SITL_SCENARIO`` (default
``default``, a 0.25 m/s line), ``PX4_SITL_SPEED`` [m/s] and ``PX4_SITL_STALE_TIMEOUT`` [s]
(the profile's freshness timeouts, default 0.3).
"""

import json
import os
import pathlib
import subprocess
import sys

import pytest

from mpc_landing.cli import orchestrate, px4_sitl
from mpc_landing.cli.params import NODES
from mpc_landing.core.flight.schema import walk

BUILD = os.environ.get("PX4_SITL_BUILD", "")


def test_profile_overrides_name_declared_parameters():
    """Every override the profile sets is a declared parameter of its node, with a value
    in range (a typo would make the node refuse to start, a wrong range too)."""
    over = px4_sitl.profile_overrides("default", 0.5)
    nodes = {n for n, _ in orchestrate.PROFILES["px4_sitl"]}
    assert set(over) <= nodes
    for node, items in over.items():
        declared = {e.name for e in walk(NODES[node])}
        for item in items:
            name, _, _ = item.partition(":=")
            assert name in declared, f"{node}: {name}"
    assert "autostart:=false" in over["guidance"]
    assert "mpc.hover_thrust:=0.49" in over["mpc_controller"]
    assert "platform_speed:=0.5" in over["sih_bridge"]
    assert "stale_timeout_s:=0.3" in over["px4_bridge"]
    assert "odometry.enabled:=false" in over["px4_bridge"]     # sih_bridge feeds EKF2
    assert "guidance.pose_timeout:=0.6" in over["guidance"]
    shipped = px4_sitl.profile_overrides("default", None, stale_timeout_s=None)
    assert not any(i.startswith("stale_timeout_s") for i in shipped["px4_bridge"])
    assert not any(i.startswith("platform_speed") for i in shipped["sih_bridge"])


def test_profile_overrides_refuse_a_bad_scenario_or_timeout():
    with pytest.raises(ValueError, match="no-such"):
        px4_sitl.profile_overrides("no-such", None)
    with pytest.raises(ValueError, match="stale timeout"):
        px4_sitl.profile_overrides("default", None, stale_timeout_s=3.0)


def test_px4_build_dir_says_what_is_missing(tmp_path, monkeypatch):
    monkeypatch.delenv("PX4_SITL_BUILD", raising=False)
    with pytest.raises(ValueError, match="PX4_SITL_BUILD"):
        px4_sitl.px4_build_dir(None)
    with pytest.raises(ValueError, match="bin/px4"):
        px4_sitl.px4_build_dir(str(tmp_path))
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "px4").write_text("")
    (tmp_path / "etc" / "init.d-posix").mkdir(parents=True)
    (tmp_path / "etc" / "init.d-posix" / "rcS").write_text("")
    monkeypatch.setenv("PX4_SITL_BUILD", str(tmp_path))
    assert px4_sitl.px4_build_dir(None) == tmp_path.resolve()


def test_px4_command_is_gps_less_sih_in_a_fresh_dir(tmp_path):
    cmd, env = px4_sitl.px4_command(tmp_path, "/tmp/w1")
    assert cmd == [str(tmp_path / "bin" / "px4"), "-d", "-w", "/tmp/w1", str(tmp_path / "etc")]
    assert env["PX4_SIM_MODEL"] == "sihsim_quadx" and env["PX4_SIMULATOR"] == "sihsim"
    assert env["PX4_PARAM_EKF2_EV_CTRL"] == "11" and env["PX4_PARAM_EKF2_GPS_CTRL"] == "0"
    assert env["PX4_PARAM_EKF2_HGT_REF"] == "3" and env["PX4_PARAM_SENS_EN_GPSSIM"] == "0"


def test_run_without_a_build_fails_with_exit_2(monkeypatch):
    monkeypatch.delenv("PX4_SITL_BUILD", raising=False)
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "run", "--profile", "px4_sitl"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    assert "PX4_SITL_BUILD" in out.stderr


@pytest.mark.skipif(not BUILD, reason="PX4_SITL_BUILD is not set: no PX4 SITL build to fly "
                    "against (scripts/build_px4_sitl.sh, docs/px4_sitl.md)")
def test_px4_sitl_lands_on_the_pad(tmp_path):
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    cmd = [str(exe), "run", "--profile", "px4_sitl", "--time-limit", "240",
           "--stale-timeout", os.environ.get("PX4_SITL_STALE_TIMEOUT", "0.3"),
           "--scenario", os.environ.get("PX4_SITL_SCENARIO", "default")]
    if os.environ.get("PX4_SITL_SPEED"):
        cmd += ["--platform-speed", os.environ["PX4_SITL_SPEED"]]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    log = out.stdout + out.stderr
    (tmp_path / "run.log").write_text(log)
    lines = [ln for ln in log.splitlines() if "px4_sitl result: " in ln]
    assert lines, log[-3000:]
    result = json.loads(lines[-1].split("px4_sitl result: ", 1)[1])
    assert out.returncode == 0, (result, log[-3000:])
    assert result["outcome"] == "LANDED" and result["surface"] == "pad"
    assert result["touchdown_error_m"] < 0.25          # inside the 0.5 m pad
    assert result["relative_speed_mps"] < 1.0
