"""`mpc-landing run`: the graph as separate processes, recorded, stopped at mission end."""

import pathlib
import subprocess
import sys

import pytest
import yaml
from ros_helpers import free_udp_port

from mpc_landing.cli import orchestrate


def test_run_lands_records_and_stops_cleanly(tmp_path):
    bag = tmp_path / "run"
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    # The limits only stop a hang (~15 s quiet, ~10x that on a loaded machine).
    out = subprocess.run([str(exe), "run", "--record", str(bag), "--time-limit", "300"],
                         capture_output=True, text=True, timeout=600)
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
    bridge streams on the steady clock), ~20 s wall for the default mission. On free UDP
    ports, never PX4 SITL's 14540/14580: a SITL or a second run of this test on the machine
    would take them (measured: "cannot bind UDP 14580: Address already in use", exit 2)."""
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    listen, send = free_udp_port(), free_udp_port()
    out = subprocess.run([str(exe), "run", "--profile", "sim_mavlink", "--time-limit", "300",
                          "--mavlink-listen-port", str(listen), "--mavlink-send-port", str(send)],
                         capture_output=True, text=True, timeout=600)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-3000:]
    assert f"MAVLink peer on UDP {listen} -> {send}" in log
    assert f"MAVLink udpin:127.0.0.1:{send}" in log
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


def test_mavlink_ports_reach_the_plant_and_the_bridge():
    assert orchestrate.profile_params("sim") == {}
    default = orchestrate.profile_params("sim_mavlink")
    assert "mavlink_listen_port:=14580" in default["sim_plant"]
    assert "url:=udpin:127.0.0.1:14540" in default["px4_bridge"]
    chosen = orchestrate.profile_params("sim_mavlink", (40001, 40002))
    assert {"mavlink_listen_port:=40001", "mavlink_send_port:=40002"} <= set(chosen["sim_plant"])
    assert "url:=udpin:127.0.0.1:40002" in chosen["px4_bridge"]
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "run", "--profile", "sim_mavlink", "--mavlink-listen-port",
                          "40001", "--mavlink-send-port", "40001"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "must differ" in out.stderr


def test_node_command_is_the_ros2_run_command():
    cmd = orchestrate.node_command("guidance", True, "uav1")
    assert cmd[1:3] == ["-m", "mpc_landing.nodes.guidance"]
    assert "--params-file" in cmd and cmd[cmd.index("--params-file") + 1].endswith("guidance.yaml")
    assert "use_sim_time:=true" in cmd and "__ns:=uav1" in cmd
