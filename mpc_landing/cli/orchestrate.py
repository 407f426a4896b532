"""``mpc-landing run``: start the node graph as separate processes (launch is unavailable).

Each node runs as its own process, ``python -m mpc_landing.nodes.<node> --ros-args
--params-file <share>/config/<node>.yaml [-p use_sim_time:=true] [-r __ns:=<ns>]``, exactly
what ``ros2 run mpc_landing <node> --ros-args ...`` would start. Their output is prefixed with
the node name; the orchestrator watches them and shuts the whole graph down — SIGINT to every
node, SIGTERM after a grace period, SIGKILL last — on Ctrl-C, on mission end (``guidance/mode``
reaches LANDED or ABORT with motors off, read by a small monitor node in this process), on a
time limit, or as soon as any node dies.

Profiles (DESIGN §6): ``sim`` — sim_plant in lockstep with all nodes on sim time.
``sim_mavlink`` — sim_plant in lockstep with ``link:=mavlink`` (its PX4-like MAVLink peer on
UDP 14580 -> 14540; the plant is the clock source, not on sim time) and px4_bridge
(``udpin:127.0.0.1:14540``, target = the peer) between the controller and the plant, every
other node on sim time; it runs at about real time (the bridge streams on the steady clock).
``hardware`` needs a shutdown that lands and disarms before stopping the nodes; it is not
built yet, so asking for it fails with a message saying so rather than starting half a graph.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time

from mpc_landing.core.flight.config import config_dir

#: Profile -> nodes in start order, and whether they run on sim time.
PROFILES = {
    "sim": (("sim_plant", False), ("mocap_bridge", True), ("target_estimator", True),
            ("guidance", True), ("mpc_controller", True)),
    "sim_mavlink": (("sim_plant", False), ("mocap_bridge", True), ("target_estimator", True),
                    ("guidance", True), ("mpc_controller", True), ("px4_bridge", True)),
}
PLANNED_PROFILES = ("hardware",)
#: sim_mavlink: the MAVLink ports of the plant's PX4-like peer (PX4 SITL instance 0).
MAVLINK_LISTEN_PORT = 14580
MAVLINK_SEND_PORT = 14540
#: Parameters a profile sets on its nodes (before the caller's overrides).
PROFILE_PARAMS = {
    "sim_mavlink": {
        "sim_plant": ("link:=mavlink", f"mavlink_listen_port:={MAVLINK_LISTEN_PORT}",
                      f"mavlink_send_port:={MAVLINK_SEND_PORT}"),
        "px4_bridge": (f"url:=udpin:127.0.0.1:{MAVLINK_SEND_PORT}", "target_system:=1",
                       "target_component:=1"),
    },
}
END_MODES = ("LANDED", "ABORT", "FAILSAFE_HOLD", "FAILSAFE_DESCEND")


@dataclasses.dataclass
class NodeProcess:
    """One started node: name, the Popen handle and the command it runs."""

    name: str
    proc: subprocess.Popen
    cmd: list


def node_command(node: str, sim_time: bool, namespace: str = "", extra_params=()) -> list:
    """The command line that runs ``node`` with its shipped params file (if it has one)."""
    cmd = [sys.executable, "-m", f"mpc_landing.nodes.{node}", "--ros-args"]
    params = config_dir() / f"{node}.yaml"
    if params.exists():
        cmd += ["--params-file", str(params)]
    if sim_time:
        cmd += ["-p", "use_sim_time:=true"]
    for p in extra_params:
        cmd += ["-p", p]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    return cmd


def _pump(name: str, stream, out) -> None:
    """Copy a child's output line by line with a ``[name]`` prefix."""
    for line in iter(stream.readline, ""):
        out.write(f"[{name}] {line}")
        out.flush()
    stream.close()


def start(profile: str, namespace: str = "", record: str | None = None,
          overrides: dict | None = None) -> list[NodeProcess]:
    """Start every node of ``profile``; ``overrides`` maps node -> ["name:=value", ...]."""
    if profile in PLANNED_PROFILES:
        why = "needs a shutdown that lands and disarms first"
        raise ValueError(f"profile '{profile}' is not available yet: it {why}; "
                         f"available: {', '.join(PROFILES)}")
    if profile not in PROFILES:
        raise ValueError(f"profile '{profile}' is not one of {', '.join(PROFILES)}")
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("PYTHONUNBUFFERED", "1")
    started = []
    nodes = list(PROFILES[profile])
    if record:
        nodes.append(("recorder", True))
    for node, sim_time in nodes:
        extra = list(PROFILE_PARAMS.get(profile, {}).get(node, ()))
        extra += list((overrides or {}).get(node, ()))
        if node == "recorder":
            extra.append(f"out:={record}")
        cmd = node_command(node, sim_time, namespace, extra)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env=env, start_new_session=True)
        threading.Thread(target=_pump, args=(node, proc.stdout, sys.stdout), daemon=True).start()
        started.append(NodeProcess(node, proc, cmd))
    return started


def stop(nodes: list[NodeProcess], grace_s: float = 5.0) -> dict[str, int]:
    """SIGINT all (reverse start order), then SIGTERM, then SIGKILL; returns exit codes."""
    for n in reversed(nodes):
        if n.proc.poll() is None:
            n.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for n in nodes:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                n.proc.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                n.proc.send_signal(sig)
        deadline = time.monotonic() + grace_s
    for n in nodes:
        n.proc.wait()
    return {n.name: n.proc.returncode for n in nodes}


class _ModeMonitor:
    """A small rclpy node in the orchestrator: the latest guidance/mode and guidance/arm."""

    def __init__(self, namespace: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Bool, String

        from mpc_landing.nodes.qos import latched_qos

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("orchestrator", namespace=namespace or None, context=self.ctx)
        self.mode = None
        self.armed = None
        self.node.create_subscription(String, "guidance/mode", self._on_mode, latched_qos())
        self.node.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def _on_mode(self, msg) -> None:
        self.mode = msg.data

    def _on_arm(self, msg) -> None:
        self.armed = msg.data

    def spin_once(self, timeout_s: float) -> None:
        self.ex.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.ctx)


def sim_overrides(scenario: str, seed: int | None = None) -> dict:
    """Per-node parameter overrides that make a simulated graph fly ``scenario``: the plant
    loads it, and the mocap_bridge's camera takes its detection model (as the ROS-free
    runner does, :func:`mission.camera_params`)."""
    from mpc_landing.core.evaluation.mission import camera_params
    from mpc_landing.core.sim.scenarios import load_scenario

    sc = load_scenario(scenario)          # fails here, naming the key, if the file is bad
    plant = [f"scenario:={scenario}"] + ([f"seed:={seed}"] if seed is not None else [])
    return {"sim_plant": plant,
            "mocap_bridge": [f"{k}:={v}" for k, v in camera_params(sc).items()]}


def run(profile: str = "sim", namespace: str = "", time_limit_s: float = 300.0,
        record: str | None = None, overrides: dict | None = None) -> int:
    """Run the graph until mission end, a node's death, Ctrl-C or ``time_limit_s`` of wall
    time. Returns 0 when the mission ended in LANDED, 1 otherwise."""
    nodes = start(profile, namespace, record, overrides)
    monitor = _ModeMonitor(namespace)
    outcome, why = 1, "time limit"
    try:
        deadline = time.monotonic() + time_limit_s
        while time.monotonic() < deadline:
            monitor.spin_once(0.1)
            dead = [n for n in nodes if n.proc.poll() is not None]
            if dead:
                why = f"node {dead[0].name} exited with code {dead[0].proc.returncode}"
                break
            if monitor.mode in END_MODES and monitor.armed is False:
                outcome = 0 if monitor.mode == "LANDED" else 1
                why = f"mission ended: {monitor.mode}, motors off"
                time.sleep(0.5)          # let the recorder take the last messages
                break
    except KeyboardInterrupt:
        why = "interrupted"
    finally:
        monitor.close()
        codes = stop(nodes)
    print(f"[orchestrator] {why}; exit codes: "
          + ", ".join(f"{k}={v}" for k, v in codes.items()), flush=True)
    return outcome


def cli_main(args) -> int:
    """``mpc-landing run``: the simulated profiles get the scenario's overrides."""
    overrides = sim_overrides(args.scenario, args.seed) if args.profile in ("sim", "sim_mavlink") else {}
    return run(args.profile, args.namespace, args.time_limit, args.record, overrides)

