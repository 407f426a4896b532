"""`mpc-landing run`: the graph as separate processes, recorded, stopped at mission end."""

import pathlib
import re
import subprocess
import sys

import pytest
import yaml
from ros_helpers import assert_clean_exits, default_sigint, free_udp_port

from mpc_landing.cli import orchestrate


def _start_logged(cmd):
    """``cmd`` started unbuffered, its output collected line by line by a reader thread:
    (process, the lines so far, the reader)."""
    import os
    import threading

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            preexec_fn=default_sigint)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")),
                              daemon=True)
    reader.start()
    return proc, lines, reader


def test_run_lands_records_and_stops_cleanly(tmp_path):
    """The whole graph under a namespace, recorded: every node got its params file (guidance
    flies z_track 2 m, not the dataclass default 1 m), lands, and every process exits 0."""
    bag = tmp_path / "run"
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    # The limits only stop a hang (~15 s quiet, ~10x that on a loaded machine).
    out = subprocess.run([str(exe), "run", "--namespace", "/veh1", "--record", str(bag),
                          "--time-limit", "300"], capture_output=True, text=True, timeout=600)
    log = out.stdout + out.stderr
    # On failure: every mode change, warning and error of the run, then the log's end (the
    # end alone hid how a take-off that timed out in CI had started).
    events = "\n".join(ln for ln in log.splitlines()
                       if "mode " in ln or "[WARN]" in ln or "[ERROR]" in ln)
    assert out.returncode == 0, events[-6000:] + "\n...\n" + log[-2000:]
    assert "guidance: z_track 2 m" in log
    assert "[guidance]" in log and "LANDING -> LANDED" in log
    assert "mission ended: LANDED, motors off" in log
    assert re.search(r"touchdown on the pad: error \d+\.\d cm, relative speed 0\.\d\d m/s "
                     r"\(sim truth\)", log)
    assert_clean_exits(log, ("sim_plant", "mocap_bridge", "target_estimator", "guidance",
                             "mpc_controller", "recorder"))
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    # guidance/mode is latched with depth 1: a recorder that subscribes after the first
    # switch gets the mode of that moment (seen in CI: 4 of the 5 switches).
    assert counts["/veh1/guidance/mode"] >= 4 and counts["/veh1/mpc/attitude_setpoint"] > 300
    # One stamp, two topics: a pair may be cut by the recorder's stop (682 / 681 seen once).
    assert abs(counts["/veh1/mpc/attitude_setpoint"] - counts["/veh1/mpc/thrust_setpoint"]) <= 1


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
    # The disarm rule: touchdown -> low thrust -> PX4's land detector -> a normal disarm.
    assert "MAVLink peer: land detector: landed" in log and "command disarm" in log
    assert "PX4 flew OFFBOARD, then disarmed (now OFFBOARD, landed state ON_GROUND)" in log
    assert "disarmed (forced)" not in log
    assert_clean_exits(log, ("sim_plant", "mocap_bridge", "target_estimator", "guidance",
                             "mpc_controller", "px4_bridge"))


def test_an_unknown_profile_refuses_to_start():
    with pytest.raises(ValueError, match="not one of"):
        orchestrate.start("moon")
    assert orchestrate.profile_params("hardware") == {"guidance": ("autostart:=false",)}
    assert [n for n, _ in orchestrate.PROFILES["hardware"]] == [
        "mocap_bridge", "target_estimator", "guidance", "mpc_controller", "px4_bridge"]
    assert not any(sim for _, sim in orchestrate.PROFILES["hardware"])   # system clock


def test_hardware_refuses_to_fly_without_mocap_and_autopilot():
    """Nothing publishes mocap and no PX4 answers: the gate names both and the run exits 2
    without ever requesting a take-off; every node is stopped cleanly."""
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    port = free_udp_port()
    out = subprocess.run([str(exe), "run", "--profile", "hardware", "--takeoff",
                          "--preflight-timeout", "8", "--px4-url", f"udpin:127.0.0.1:{port}",
                          "--namespace", "/nogate"],
                         capture_output=True, text=True, timeout=300)
    log = out.stdout + out.stderr
    assert out.returncode == 2, log[-3000:]
    assert "pre-flight gate not passed within 8 s" in log
    assert "no UAV pose" in log and "no PX4 heartbeat" in log
    assert "guidance/start" not in log.split("pre-flight gate not passed")[0].split(
        "[orchestrator]")[-1]
    assert "take-off requested" not in log
    assert_clean_exits(log, ("mocap_bridge", "target_estimator", "guidance", "mpc_controller",
                             "px4_bridge"))


def test_mavlink_ports_reach_the_plant_and_the_bridge():
    assert orchestrate.profile_params("sim") == {}
    default = orchestrate.profile_params("sim_mavlink")
    assert "mavlink_listen_port:=14580" in default["sim_plant"]
    assert "url:=udpin:127.0.0.1:14540" in default["px4_bridge"]
    assert "send_on_setpoint:=false" in default["px4_bridge"]   # the plant steps per setpoint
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


# --- namespaces keep their parameters -------------------------------------------------------


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _free_udp_port():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def test_nodes_under_a_namespace_get_every_value_of_their_shipped_params_file():
    """The graph's nodes started as `mpc-landing run --namespace /veh1` starts them: each
    reports (its get_parameters service) every value of its shipped params file, e.g.
    guidance z_track 2.0 rather than the dataclass default 1.0; SIGINT stops each with 0."""
    import signal

    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    from ros_helpers import private_context

    from mpc_landing.core.flight.config import config_dir, load_yaml

    ns = "/veh1"
    extra = {"px4_bridge": [f"url:=udpin:127.0.0.1:{_free_udp_port()}"]}
    names = ["guidance", "mpc_controller", "target_estimator", "mocap_bridge", "sim_plant",
             "px4_bridge"]
    procs = {n: subprocess.Popen(orchestrate.node_command(n, False, ns, extra.get(n, ())),
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for n in names}
    try:
        with private_context() as ctx:
            node = rclpy.create_node("param_probe", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            for n in names:
                (key, body), = load_yaml(config_dir() / f"{n}.yaml").items()
                want = {k: v for k, v in _flatten(body["ros__parameters"]).items()
                        if not (n == "px4_bridge" and k == "url")}
                cli = node.create_client(GetParameters, f"{ns}/{n}/get_parameters")
                assert cli.wait_for_service(timeout_sec=60.0), f"{ns}/{n} did not start"
                fut = cli.call_async(GetParameters.Request(names=list(want)))
                ex.spin_until_future_complete(fut, timeout_sec=30.0)
                values = fut.result().values
                assert len(values) == len(want), (n, len(values), len(want))
                got = dict(zip(want, (parameter_value_to_python(v) for v in values)))
                got = {k: list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
                       for k, v in got.items()}
                # rcl cannot type an empty YAML list: the node holds it as "not set" (None),
                # which its declaration reads as the empty default.
                got = {k: [] if v is None and want[k] == [] else v for k, v in got.items()}
                wrong = {k: (got[k], v) for k, v in want.items()
                         if (got[k] != v if not isinstance(v, float) else abs(got[k] - v) > 1e-12)}
                assert not wrong, f"{ns}/{n}: (got, file) {wrong}"
                if n == "guidance":
                    assert got["guidance.z_track"] == 2.0
            ex.shutdown()
            node.destroy_node()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {n: p.wait(timeout=30) for n, p in procs.items()}
    assert codes == {n: 0 for n in names}, {n: procs[n].stdout.read()[-800:] for n in names}


def test_a_params_file_that_misses_the_namespaced_node_is_refused(tmp_path):
    plain = tmp_path / "guidance.yaml"
    plain.write_text("guidance:\n  ros__parameters:\n    guidance:\n      z_track: 2.0\n")
    orchestrate.check_params_file(plain, "guidance", "")          # root namespace: applies
    with pytest.raises(ValueError, match=r"no key applies to node 'guidance' in namespace "
                                         r"'/veh1'.*'/\*\*/guidance'"):
        orchestrate.check_params_file(plain, "guidance", "/veh1")
    for key in ("/**/guidance", "/**", "/veh1/guidance"):
        f = tmp_path / "ok.yaml"
        f.write_text(f"{key}:\n  ros__parameters: {{}}\n")
        orchestrate.check_params_file(f, "guidance", "veh1")
    f.write_text("/veh2/guidance:\n  ros__parameters: {}\n")
    with pytest.raises(ValueError, match="veh1"):
        orchestrate.check_params_file(f, "guidance", "/veh1")
    for node in ("guidance", "mpc_controller", "px4_bridge", "sim_plant", "mocap_bridge",
                 "target_estimator"):
        assert "--params-file" in orchestrate.node_command(node, True, "/veh1")


# --- mission end ------------------------------------------------------------------------------


def _px4(**kw):
    from mpc_landing.core.flight.offboard import Px4Status

    base = dict(known=True, armed=True, mode="OFFBOARD", landed_state="IN_AIR",
                authority="companion", phase="offboard_armed")
    return Px4Status(**(base | kw))


@pytest.mark.parametrize("mode,armed,px4,want", [
    ("LANDED", False, None, (0, "LANDED, motors off", False)),
    ("ABORT", False, _px4(armed=False, authority="none"), (1, "ABORT, motors off", False)),
    ("TRACKING", True, None, None),
    ("TRACKING", True, _px4(), None),
    ("LANDING", True, _px4(mode="AUTO.LAND", authority="px4", left_offboard=True),
     (1, "PX4 left OFFBOARD for AUTO.LAND", True)),
    ("PATROL", True, _px4(mode="POSCTL", authority="px4", left_offboard=True),
     (1, "PX4 left OFFBOARD for POSCTL", True)),
    # the bridge's level stream is reported, not an end: fresh setpoints may take over again
    ("TRACKING", True, _px4(failsafe="stale_level", phase="failsafe_level"), None),
    ("TRACKING", True, _px4(failsafe="stale_handover"), (1, "handed over to PX4", True)),
    ("TRACKING", True, _px4(failsafe="kill", armed=False), (1, "motor kill", True)),
    # guidance already confirmed the touchdown: the bridge's disarm sequence is no failsafe
    ("LANDED", False, _px4(phase="waiting_for_px4_landed"), (0, "LANDED", False)),
])
def test_mission_end_rules(mode, armed, px4, want):
    end = orchestrate.mission_end(mode, armed, px4)
    if want is None:
        assert end is None
    else:
        code, why, handed = end
        assert code == want[0] and want[1] in why and handed == want[2]


def test_composed_command_gives_each_override_to_its_own_node(tmp_path):
    cmd = orchestrate.composed_command(
        list(orchestrate.COMPOSED), True, "/veh1",
        {"mocap_bridge": ["camera.half_angle_deg:=35.0"], "guidance": [], "sim_plant": ["x:=1"]},
        str(tmp_path))
    assert cmd[:3] == [sys.executable, "-m", "mpc_landing.nodes.onboard"]
    assert "--px4-bridge" not in cmd and cmd[-2:] == ["-r", "__ns:=/veh1"]
    files = [cmd[i + 1] for i, tok in enumerate(cmd) if tok == "--params-file"]
    assert [pathlib.Path(f).stem for f in files[:4]] == list(orchestrate.COMPOSED)
    data = yaml.safe_load(pathlib.Path(files[4]).read_text())
    # only the composed nodes' non-empty overrides, nested, under /** keys
    assert data == {"/**/mocap_bridge": {"ros__parameters": {"camera": {"half_angle_deg": 35.0}}}}
    with pytest.raises(ValueError, match="name:=value"):
        orchestrate.overrides_file({"guidance": ["z_track"]}, str(tmp_path))


def test_run_composed_lands_with_one_onboard_process():
    """`mpc-landing run --composed`: sim_plant and one `onboard` process (the four flight
    nodes); the scenario's camera reaches mocap_bridge only; both exit 0."""
    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "run", "--composed", "--time-limit", "300"],
                         capture_output=True, text=True, timeout=600)   # hang guard only
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-3000:]
    assert "camera cone 35 deg" in log and "LANDING -> LANDED" in log
    assert_clean_exits(log, ("sim_plant", "onboard"))


def test_touchdown_summary_from_the_event_or_the_poses():
    event = {"index": 1, "surface": "pad", "horizontal_offset": [0.03, 0.04],
             "relative_speed": 0.161}
    assert orchestrate.touchdown_summary(event, None) == (
        "touchdown on the pad: error 5.0 cm, relative speed 0.16 m/s (sim truth)")
    # Without the plant: UAV at 0.5 m/s in x and -0.3 in z, the pad at 0.3 m/s in x.
    uav = [(t * 0.02, 0.5 * t * 0.02, 0.0, 1.0 - 0.3 * t * 0.02) for t in range(20)]
    pad = [(t * 0.02, 0.1 + 0.3 * t * 0.02, 0.0, 0.2) for t in range(20)]
    line = orchestrate.touchdown_summary(None, (uav, pad))
    # At the last sample: x 0.19 vs 0.214 (2.4 cm); relative velocity (0.2, 0, -0.3).
    assert line == ("touchdown (poses at LANDED): error 2.4 cm, relative speed 0.36 m/s "
                    "(mocap, not truth)")
    assert orchestrate.touchdown_summary(None, None) is None
    assert orchestrate.touchdown_summary(None, (uav[:1], pad)) is None


def test_hardware_profile_gates_takes_off_and_lands_before_stopping_on_ctrl_c():
    """The hardware profile against a stand-in vehicle: sim_plant in real time speaking
    MAVLink as PX4 does (its PX4-like peer) and publishing mocap, started on its own as a
    lab's vehicle would be. The gate passes, --takeoff arms and climbs; Ctrl-C in the air
    asks guidance/land and the nodes stop only after PX4 disarmed on the ground (however it
    came down: the landing in place, or, on a machine too busy for real time, the failsafe
    chain; the orchestrator waits for the disarm either way)."""
    import signal
    import threading
    import time

    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    listen, send = free_udp_port(), free_udp_port()
    over = orchestrate.sim_overrides("default")["sim_plant"]
    plant_cmd = orchestrate.node_command(
        "sim_plant", False, "/hwtest", list(over) + [
            "mode:=realtime", "publish_clock:=false", "link:=mavlink",
            f"mavlink_listen_port:={listen}", f"mavlink_send_port:={send}"])
    plant = subprocess.Popen(plant_cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True)
    plant_log: list[str] = []
    threading.Thread(target=lambda: plant_log.extend(iter(plant.stdout.readline, "")),
                     daemon=True).start()
    run, lines, reader = _start_logged([str(exe), "run", "--profile", "hardware", "--takeoff",
                                        "--px4-url", f"udpin:127.0.0.1:{send}", "--namespace",
                                        "/hwtest", "--preflight-timeout", "60",
                                        "--time-limit", "400"])
    try:
        # No deadline of our own: the run ends itself (--preflight-timeout, --time-limit),
        # and its exit is caught below.
        # Interrupt while the vehicle climbs (PX4 armed in OFFBOARD, guidance in TAKEOFF):
        # early, so that no failsafe of a machine too busy for real time ended it first.
        while not any("[px4_bridge]" in ln and "command arm" in ln for ln in lines):
            if run.poll() is not None and "pre-flight gate not passed" in "".join(lines) \
                    and "mocap sample rejected (stale)" in "".join(lines):
                # The gate did its job: the stand-in, a real-time simulator, fell behind the
                # wall clock on this busy machine, so its mocap was stale and nothing flew.
                pytest.skip("the real-time stand-in vehicle could not keep up with the wall "
                            "clock here (stale mocap: the gate refused, as it must)")
            assert run.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.05)
        time.sleep(1.5)                              # PX4 (the peer) armed, climbing
        run.send_signal(signal.SIGINT)
        run.wait(timeout=300)
        reader.join(timeout=10)
    finally:
        if run.poll() is None:
            run.kill()
        plant.send_signal(signal.SIGINT)
        plant.wait(timeout=60)
    log = "".join(lines)
    assert "pre-flight: mocap and the autopilot link are healthy" in log, log[-3000:]
    assert "guidance/start: take-off requested" in log
    # Landing in place from the mission mode, or (a real-time stall on a busy machine) the
    # failsafe hold guidance was already in, which lands in place as well.
    assert ("Ctrl-C while armed: guidance/land: landing in place from " in log
            or "Ctrl-C while armed: guidance/land: already FAILSAFE_" in log), log[-3000:]
    if "landing in place from" in log:
        assert "land requested by guidance/land" in log
    assert "landed and disarmed: stopping the nodes" in log, log[-3000:]
    assert run.returncode == 130
    assert_clean_exits(log, ("mocap_bridge", "target_estimator", "guidance", "mpc_controller",
                             "px4_bridge"))
    # The disarm came from PX4 (the peer) after its land detector, not forced.
    assert "disarmed (forced)" not in "".join(plant_log)


def test_sigterm_stops_the_whole_graph_as_ctrl_c_does():
    """``kill`` / ``timeout`` on the orchestrator: its nodes run in their own sessions, so
    it must stop them itself (a SIGTERM that killed only the orchestrator left a PX4 SITL and
    every node running). Every node exits cleanly and none is left behind."""
    import signal
    import time

    exe = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"
    run, lines, reader = _start_logged([str(exe), "run", "--namespace", "/termtest",
                                        "--time-limit", "300"])
    try:
        # No deadline of our own: the run ends itself (--preflight-timeout, --time-limit),
        # and its exit is caught below.
        while not any("IDLE -> TAKEOFF" in ln for ln in lines):
            assert run.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.05)
        run.send_signal(signal.SIGTERM)
        run.wait(timeout=120)
        reader.join(timeout=10)
    finally:
        if run.poll() is None:
            run.kill()
    log = "".join(lines)
    assert "[orchestrator] SIGTERM: stopping as on Ctrl-C" in log, log[-3000:]
    assert run.returncode == 130, log[-3000:]
    assert_clean_exits(log, ("sim_plant", "mocap_bridge", "target_estimator", "guidance",
                             "mpc_controller"))
    left = []
    for proc in pathlib.Path("/proc").glob("[0-9]*"):
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "/termtest" in cmd and "mpc_landing" in cmd:
            left.append(cmd)
    assert not left, left


def test_realtime_starts_the_plant_once_the_onboard_nodes_are_up(monkeypatch):
    """Real time: sim_plant starts last, after the others are in the graph (started with
    them, it stalled 0.33 s mid-take-off in about half the separate-process runs)."""
    import io

    from mpc_landing.cli import orchestrate

    events = []

    class FakeProc:
        def __init__(self, cmd, **_kw):
            self.cmd, self.stdout, self.returncode = cmd, io.StringIO(""), 0
            events.append(("start", next(a for a in cmd if "mpc_landing.nodes." in a)
                           .rsplit(".", 1)[1]))

        def poll(self):
            return 0

    monkeypatch.setattr(orchestrate.subprocess, "Popen", FakeProc)
    nodes = orchestrate.start("sim", timing="realtime",
                              wait_for_nodes=lambda names: events.append(("wait", names)))
    assert events == [("start", "mocap_bridge"), ("start", "target_estimator"),
                      ("start", "guidance"), ("start", "mpc_controller"),
                      ("wait", ["mocap_bridge", "target_estimator", "guidance",
                                "mpc_controller"]),
                      ("start", "sim_plant")]
    assert [n.name for n in nodes][-1] == "sim_plant"
    events.clear()
    orchestrate.start("sim", wait_for_nodes=lambda names: events.append(("wait", names)))
    assert events[0] == ("start", "sim_plant") and all(e[0] == "start" for e in events)
