"""`mpc-landing run`: the graph as separate processes, recorded, stopped at mission end."""

import pathlib
import subprocess
import sys

import pytest
import yaml

from mpc_landing.cli import orchestrate


def test_run_lands_records_and_stops_cleanly(tmp_path):
    bag = tmp_path / "run"
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "run", "--record", str(bag), "--time-limit", "150"],
                         capture_output=True, text=True, timeout=240)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-3000:]
    assert "[guidance]" in log and "LANDING -> LANDED" in log
    assert "mission ended: LANDED, motors off" in log
    for node in ("sim_plant", "mocap_bridge", "target_estimator", "guidance", "mpc_controller",
                 "recorder"):
        assert f"{node}=0" in log                # every node exited cleanly
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/guidance/mode"] >= 5 and counts["/mpc/attitude_setpoint"] > 300
    assert counts["/mpc/attitude_setpoint"] == counts["/mpc/thrust_setpoint"]


def test_sim_mavlink_profile_lands_through_px4_bridge():
    """The plant's PX4-like MAVLink peer and px4_bridge in the loop; about real time (the
    bridge streams on the steady clock), ~20 s wall for the default mission."""
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "run", "--profile", "sim_mavlink", "--time-limit", "200"],
                         capture_output=True, text=True, timeout=260)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-3000:]
    assert "MAVLink peer: mode OFFBOARD" in log and "MAVLink peer: armed" in log
    assert "LANDING -> LANDED" in log and "mission ended: LANDED, motors off" in log
    for node in ("sim_plant", "mocap_bridge", "target_estimator", "guidance", "mpc_controller",
                 "px4_bridge"):
        assert f"{node}=0" in log                # every node exited cleanly


def test_unfinished_profiles_refuse_to_start():
    with pytest.raises(ValueError, match="lands and disarms"):
        orchestrate.start("hardware")
    with pytest.raises(ValueError, match="not one of"):
        orchestrate.start("moon")


def test_node_command_is_the_ros2_run_command():
    cmd = orchestrate.node_command("guidance", True, "uav1")
    assert cmd[1:3] == ["-m", "mpc_landing.nodes.guidance"]
    assert "--params-file" in cmd and cmd[cmd.index("--params-file") + 1].endswith("guidance.yaml")
    assert "use_sim_time:=true" in cmd and "__ns:=uav1" in cmd
