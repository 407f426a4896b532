"""``mpc-landing run``: start the node graph as separate processes (launch is unavailable).

Each node runs as its own process, ``python -m mpc_landing.nodes.<node> --ros-args
--params-file <share>/config/<node>.yaml [-p use_sim_time:=true] [-r __ns:=<ns>]``, exactly
what ``ros2 run mpc_landing <node> --ros-args ...`` would start. The shipped params files key
their node as ``/**/<node>`` (any namespace); a params file whose keys would not reach the
node under ``--namespace`` (a plain ``<node>:`` key matches the root namespace only, and
ros2 drops it silently) is refused before anything starts (:func:`check_params_file`).
Their output is prefixed with the node name; the orchestrator watches them and shuts the
whole graph down — SIGINT to every node, SIGTERM after a grace period, SIGKILL last — on
Ctrl-C, on mission end, on a time limit, or as soon as any node dies.

Mission end (:func:`mission_end`, read by a small monitor node in this process):
``guidance/mode`` reaches LANDED or ABORT with motors off; or, while guidance still flies,
``px4/state`` (px4_bridge) says PX4 left OFFBOARD (its failsafe, an RC takeover: the
companion's authority has ended) or the bridge's failsafe reached its last stage (stale
setpoints handed over to PX4's failsafe, a kill); its level failsafe stream is reported.
Then the autopilot flies: the graph keeps running until PX4 reports disarmed (at most
``AUTOPILOT_WAIT_S``), so the outcome is seen, and the run exits 1 saying why. The same
when a node other than px4_bridge or sim_plant dies while PX4 is armed. After a
LANDED with PX4 still armed (sim_mavlink: the bridge's low thrust, PX4's land detector,
then its disarm) it waits for that disarm the same way.

Profiles (docs/design.md, "Starting it"): ``sim`` — sim_plant in lockstep with all nodes on sim time.
``sim_mavlink`` — sim_plant in lockstep with ``link:=mavlink`` (its PX4-like MAVLink peer on
UDP 14580 -> 14540 by default, PX4 SITL's ports; ``mavlink_ports`` picks others, e.g. to run
beside a PX4 SITL or a second graph; the plant is the clock source, not on sim time) and
px4_bridge (``udpin:127.0.0.1:<send port>``, target = the peer) between the controller and the
plant, every other node on sim time; it runs at about real time (the bridge streams on the
steady clock).
``px4_sitl`` — a real PX4 SITL with SIH, the SIH stand-in (``sih_bridge``: mocap, pad,
ODOMETRY to EKF2) and the onboard nodes in real time (:mod:`mpc_landing.cli.px4_sitl`,
docs/px4_sitl.md).
``hardware`` — the onboard nodes only, on the system clock, against the vehicle's PX4 and
mocap (:mod:`mpc_landing.cli.hardware`): a pre-flight gate, take-off on request, and a
Ctrl-C that lands and waits for PX4's disarm before anything is stopped.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import signal
import subprocess
import sys
import threading
import time

from mpc_landing.core.flight.config import config_dir, load_yaml
from mpc_landing.core.flight.offboard import Px4Status

#: ``nodes.runtime.DUMP_SIGNAL`` (not imported: this module must not pull rclpy in): a node
#: prints every thread's stack on it.
DUMP_SIGNAL = signal.SIGUSR1

#: Profile -> nodes in start order, and whether they run on sim time.
PROFILES = {
    "sim": (("sim_plant", False), ("mocap_bridge", True), ("target_estimator", True),
            ("guidance", True), ("mpc_controller", True)),
    "sim_mavlink": (("sim_plant", False), ("mocap_bridge", True), ("target_estimator", True),
                    ("guidance", True), ("mpc_controller", True), ("px4_bridge", True)),
    # PX4 SITL (SIH) itself is started by cli/px4_sitl.py before these; all on the wall clock.
    "px4_sitl": (("sih_bridge", False), ("mocap_bridge", False), ("target_estimator", False),
                 ("guidance", False), ("mpc_controller", False), ("px4_bridge", False)),
}
# The vehicle's own PX4 and mocap: the onboard nodes only, on the system clock
# (cli/hardware.py: pre-flight gate, take-off on request, land before stopping).
PROFILES["hardware"] = (("mocap_bridge", False), ("target_estimator", False),
                        ("guidance", False), ("mpc_controller", False), ("px4_bridge", False))
PLANNED_PROFILES: tuple[str, ...] = ()
#: sim_mavlink: the default MAVLink ports of the plant's PX4-like peer (PX4 SITL instance 0).
MAVLINK_LISTEN_PORT = 14580
MAVLINK_SEND_PORT = 14540


def profile_params(profile: str, mavlink_ports: tuple[int, int] | None = None) -> dict:
    """Parameters a profile sets on its nodes (before the caller's overrides): node ->
    ("name:=value", ...). ``mavlink_ports``: (listen, send) UDP ports of the plant's peer
    in sim_mavlink (default PX4 SITL's 14580, 14540); px4_bridge listens on ``send``."""
    if profile == "hardware":
        return {"guidance": ("autostart:=false",)}   # take-off only after the gate
    if profile != "sim_mavlink":
        return {}
    listen, send = mavlink_ports or (MAVLINK_LISTEN_PORT, MAVLINK_SEND_PORT)
    return {"sim_plant": ("link:=mavlink", f"mavlink_listen_port:={listen}",
                          f"mavlink_send_port:={send}"),
            # The lockstep plant steps on every SET_ATTITUDE_TARGET: sent in each setpoint's
            # callback the loop would race ahead of the real time this profile keeps (the
            # bridge's stream on the steady clock paces it, as before the event path).
            "px4_bridge": (f"url:=udpin:127.0.0.1:{send}", "target_system:=1",
                           "target_component:=1", "send_on_setpoint:=false")}
END_MODES = ("LANDED", "ABORT", "FAILSAFE_HOLD", "FAILSAFE_DESCEND")
#: After a mission end handed to the autopilot: wait this long for PX4 to disarm [s; wall].
AUTOPILOT_WAIT_S = 60.0


@dataclasses.dataclass
class NodeProcess:
    """One started node: name, the Popen handle and the command it runs. ``dumps_stacks``:
    the process prints its threads' stacks on ``runtime.DUMP_SIGNAL`` (every node of the
    package does; a foreign program such as PX4 must not get that signal)."""

    name: str
    proc: subprocess.Popen
    cmd: list
    dumps_stacks: bool = True


def _key_matches(key: str, node: str, namespace: str) -> bool:
    """Whether a params-file key reaches ``node`` in ``namespace`` (rcl's rules: ``/**``,
    ``/**/<node>``, ``<node>`` = ``/<node>`` in the root namespace, or the full name)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    full = f"{ns}/{node}"
    key = key if key.startswith("/") else "/" + key
    return key in ("/**", f"/**/{node}", full)


def check_params_file(path, node: str, namespace: str = "") -> None:
    """ValueError naming the file when none of its top-level keys reaches ``node`` under
    ``namespace``: ros2 would silently start the node on its defaults."""
    keys = list(load_yaml(path))
    if not any(_key_matches(str(k), node, namespace) for k in keys):
        where = f"namespace '{namespace}'" if namespace.strip("/") else "the root namespace"
        raise ValueError(f"{path}: no key applies to node '{node}' in {where} (keys "
                         f"{keys}); key it '/**/{node}' so it applies under any namespace")


def node_command(node: str, sim_time: bool, namespace: str = "", extra_params=(),
                 executor: str | None = None) -> list:
    """The command line that runs ``node`` with its shipped params file (if it has one);
    ValueError if that file would not reach the node under ``namespace``. ``executor``:
    ``events`` | ``single`` (None: the node's default, events)."""
    cmd = [sys.executable, "-m", f"mpc_landing.nodes.{node}"]
    if executor is not None:
        cmd += ["--executor", executor]
    cmd.append("--ros-args")
    params = config_dir() / f"{node}.yaml"
    if params.exists():
        check_params_file(params, node, namespace)
        cmd += ["--params-file", str(params)]
    if sim_time:
        cmd += ["-p", "use_sim_time:=true"]
    for p in extra_params:
        cmd += ["-p", p]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    return cmd


#: The flight nodes ``onboard`` composes (node_classes of ``mpc_landing.nodes.onboard``).
COMPOSED = ("mocap_bridge", "target_estimator", "guidance", "mpc_controller")
TIMINGS = ("lockstep", "realtime")


def overrides_file(per_node: dict[str, list[str]], directory: str) -> str:
    """A params file with one ``/**/<node>`` block per node of ``per_node`` ("name:=value"
    overrides, dotted names nested), so each override reaches only its own node of a
    composed process (a global ``-p`` would be refused by the nodes that lack it)."""
    import yaml

    data = {}
    for node, items in per_node.items():
        block: dict = {}
        for item in items:
            name, sep, value = item.partition(":=")
            if not sep:
                raise ValueError(f"override {item!r}: expected name:=value")
            *path, leaf = name.split(".")
            d = block
            for part in path:
                d = d.setdefault(part, {})
            d[leaf] = yaml.safe_load(value)
        data[f"/**/{node}"] = {"ros__parameters": block}
    path = os.path.join(directory, "composed_overrides.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(data, f, sort_keys=False)
    return path


def composed_command(nodes: list[str], sim_time: bool, namespace: str,
                     per_node: dict[str, list[str]], directory: str,
                     executor: str | None = None, transport: str | None = None) -> list:
    """``onboard`` running ``nodes`` (COMPOSED, plus px4_bridge) with their shipped params
    files and their overrides, as ``ros2 run mpc_landing onboard`` would; ``executor``
    ``events`` | ``single``, ``transport`` ``intra`` | ``dds`` (None: onboard's default)."""
    cmd = [sys.executable, "-m", "mpc_landing.nodes.onboard"]
    if "px4_bridge" in nodes:
        cmd.append("--px4-bridge")
    if executor is not None:
        cmd += ["--executor", executor]
    if transport is not None:
        cmd += ["--transport", transport]
    cmd.append("--ros-args")
    for node in nodes:
        params = config_dir() / f"{node}.yaml"
        check_params_file(params, node, namespace)
        cmd += ["--params-file", str(params)]
    wanted = {n: v for n, v in per_node.items() if v and n in nodes}
    if wanted:
        cmd += ["--params-file", overrides_file(wanted, directory)]
    if sim_time:
        cmd += ["-p", "use_sim_time:=true"]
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
          overrides: dict | None = None,
          mavlink_ports: tuple[int, int] | None = None, composed: bool = False,
          timing: str = "lockstep", executor: str | None = None,
          wait_for_nodes=None) -> list[NodeProcess]:
    """Start every node of ``profile``; ``overrides`` maps node -> ["name:=value", ...];
    ``mavlink_ports`` see :func:`profile_params`. ``composed``: the flight nodes in one
    ``onboard`` process; ``timing`` ``realtime``: sim_plant steps on the wall clock without
    ``/clock`` and every node runs on the system clock, as on hardware; then, with
    ``wait_for_nodes(names)`` (blocks until those nodes are in the graph), sim_plant starts
    once the others are up: started with them, it stalled for 0.32-0.35 s about 3 s in
    (discovery of the late node processes) in about half the separate-process runs of
    ``mpc-landing bench graph``, mid-take-off; started after them, 3 of 3 landed."""
    if timing not in TIMINGS:
        raise ValueError(f"timing '{timing}' is not one of {', '.join(TIMINGS)}")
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
    cmds = []
    fixed = profile_params(profile, mavlink_ports)
    if timing == "realtime":
        nodes = [(n, False) for n, _ in nodes]
    per_node = {}
    for node, _ in nodes:
        extra = list(fixed.get(node, ()))
        extra += list((overrides or {}).get(node, ()))
        if node == "recorder":
            extra.append(f"out:={record}")
        if node == "sim_plant" and timing == "realtime":
            extra += ["mode:=realtime", "publish_clock:=false"]
        per_node[node] = extra
    inside = [n for n, _ in nodes if n in COMPOSED + ("px4_bridge",)] if composed else []
    for node, sim_time in nodes:          # every command first: a bad file starts nothing
        if node in inside:
            if node == inside[0]:
                import tempfile

                cmds.append(("onboard", composed_command(
                    inside, sim_time, namespace, per_node, tempfile.mkdtemp(prefix="run_"),
                    executor)))
            continue
        # The recorder and the plant keep their own executor (their DEFAULT_EXECUTOR):
        # --executor is the onboard nodes' choice.
        cmds.append((node, node_command(node, sim_time, namespace, per_node[node],
                                        None if node in ("recorder", "sim_plant")
                                        else executor)))
    if timing == "realtime" and wait_for_nodes is not None:
        # The plant (the vehicle, the clock) last: see the docstring.
        cmds = ([c for c in cmds if c[0] != "sim_plant"]
                + [c for c in cmds if c[0] == "sim_plant"])
    try:
        for node, cmd in cmds:
            if node == "sim_plant" and timing == "realtime" and wait_for_nodes is not None:
                wait_for_nodes([n for n, _ in nodes if n not in ("sim_plant", "recorder")])
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, env=env, start_new_session=True)
            started.append(NodeProcess(node, proc, cmd))
            threading.Thread(target=_pump, args=(node, proc.stdout, sys.stdout),
                             daemon=True).start()
    except KeyboardInterrupt:
        stop(started)            # the children run in their own sessions: never orphan one
        raise
    return started


def stop(nodes: list[NodeProcess], grace_s: float = 5.0) -> dict[str, int]:
    """SIGINT all (reverse start order), then SIGTERM, then SIGKILL; returns exit codes.
    Ctrl-C while waiting skips to the next signal at once (never leaves a node behind)."""
    for n in reversed(nodes):
        if n.proc.poll() is None:
            n.proc.send_signal(signal.SIGINT)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        deadline = time.monotonic() + grace_s
        for n in nodes:
            while n.proc.poll() is None:
                try:
                    n.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    print(f"{n.name} still running {grace_s:g} s after "
                          f"{'SIGINT' if sig == signal.SIGTERM else 'SIGTERM'}: sending "
                          f"{signal.Signals(sig).name}", flush=True)
                    if sig == signal.SIGTERM and n.dumps_stacks:
                        n.proc.send_signal(DUMP_SIGNAL)   # where it hangs, into its log
                        time.sleep(0.2)
                    n.proc.send_signal(sig)
                    break
                except KeyboardInterrupt:
                    deadline = 0.0           # asked again: escalate now
    for n in nodes:
        while True:
            try:
                n.proc.wait()
                break
            except KeyboardInterrupt:
                n.proc.kill()
    return {n.name: n.proc.returncode for n in nodes}


class _ModeMonitor:
    """A small rclpy node in the orchestrator: the latest guidance/mode and guidance/arm."""

    def __init__(self, namespace: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import Bool, String

        from mpc_landing.nodes.qos import latched_qos

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        # Ctrl-C stays Python's KeyboardInterrupt here: run() stops the graph on it.
        rclpy.init(context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("orchestrator", namespace=namespace or None, context=self.ctx)
        self.mode = None
        self.armed = None
        self.px4: Px4Status | None = None
        #: Every PX4 mode reported while armed, in order, each once per stretch.
        self.px4_armed_modes: list[str] = []
        self.errors = 0
        self.node.create_subscription(String, "guidance/mode", self._on_mode, latched_qos())
        self.node.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.node.create_subscription(String, "px4/state", self._on_px4, latched_qos())
        # The touchdown: the plant's event (simulation), else the poses when LANDED came.
        from geometry_msgs.msg import PoseStamped

        from mpc_landing.nodes.qos import pipeline_qos

        self.touchdown: dict | None = None
        self.landed_poses: tuple | None = None       # (uav, pad) histories at LANDED
        self._takeoff: tuple[float, float] | None = None   # (wall, uav/pose stamp) [s]
        self._poses = {"uav": collections.deque(maxlen=50), "pad": collections.deque(maxlen=50)}
        self.node.create_subscription(String, "sim/touchdown", self._on_touchdown,
                                      latched_qos())
        self.node.create_subscription(PoseStamped, "uav/pose",
                                      lambda m: self._on_pose("uav", m), pipeline_qos())
        self.node.create_subscription(PoseStamped, "platform/pose",
                                      lambda m: self._on_pose("pad", m), pipeline_qos())
        from std_srvs.srv import Trigger

        self._trigger = Trigger
        self.clients = {name: self.node.create_client(Trigger, name)
                        for name in ("guidance/start", "guidance/land")}
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def _on_mode(self, msg) -> None:
        self.mode = msg.data
        if msg.data == "LANDED" and self.landed_poses is None:
            self.landed_poses = (list(self._poses["uav"]), list(self._poses["pad"]))

    def _on_touchdown(self, msg) -> None:
        import json

        try:
            event = json.loads(msg.data)
        except ValueError as exc:
            print(f"[orchestrator] sim/touchdown not understood: {exc}", flush=True)
            return
        if self.touchdown is None or event.get("index", 0) < self.touchdown.get("index", 0):
            self.touchdown = event

    def _on_pose(self, which: str, msg) -> None:
        p, st = msg.pose.position, msg.header.stamp
        self._poses[which].append((st.sec + st.nanosec * 1e-9, p.x, p.y, p.z))
        if which == "uav" and self._takeoff is None and self.mode == "TAKEOFF":
            self._takeoff = (time.monotonic(), self._poses["uav"][-1][0])

    def call(self, name: str, timeout_s: float = 5.0) -> tuple[bool, str]:
        """Call a std_srvs/Trigger service of the graph; (success, message)."""
        client = self.clients[name]
        end = time.monotonic() + timeout_s
        while not client.service_is_ready() and time.monotonic() < end:
            self.spin_once(0.05)
        if not client.service_is_ready():
            return False, f"{name}: no such service within {timeout_s:g} s"
        future = client.call_async(self._trigger.Request())
        while not future.done() and time.monotonic() < end:
            self.spin_once(0.05)
        if not future.done():
            return False, f"{name}: no answer within {timeout_s:g} s"
        res = future.result()
        return bool(res.success), res.message

    def gate_inputs(self):
        """What the hardware profile's pre-flight gate looks at (cli/hardware.py)."""
        from mpc_landing.cli.hardware import GateInputs

        return GateInputs(tuple(p[0] for p in self._poses["uav"]),
                          tuple(p[0] for p in self._poses["pad"]),
                          self.node.get_clock().now().nanoseconds * 1e-9, self.px4, self.mode)

    def wait_for_nodes(self, names, timeout_s: float = 60.0) -> bool:
        """:func:`wait_for_nodes` with this monitor's node, spinning it meanwhile."""
        return wait_for_nodes(self.node, names, timeout_s, self.spin_once)

    def pace_line(self) -> str | None:
        """How fast the graph flew from take-off on: the UAV pose stamps' time (sim time in
        lockstep) over the wall time, or None before a take-off."""
        if self._takeoff is None or not self._poses["uav"]:
            return None
        wall = time.monotonic() - self._takeoff[0]
        flown = self._poses["uav"][-1][0] - self._takeoff[1]
        if wall <= 0.0 or flown <= 0.0:
            return None
        return (f"take-off to end: {flown:.1f} s of flight in {wall:.1f} s of wall time "
                f"({flown / wall:.1f}x real time)")

    def touchdown_line(self) -> str | None:
        """The touchdown error and relative speed, or None when there was none."""
        return touchdown_summary(self.touchdown, self.landed_poses)

    def _on_arm(self, msg) -> None:
        self.armed = msg.data

    def _on_px4(self, msg) -> None:
        try:
            self.px4 = Px4Status.from_json(msg.data)
            modes = self.px4_armed_modes
            if self.px4.known and self.px4.armed and (not modes or modes[-1] != self.px4.mode):
                modes.append(self.px4.mode)
        except (TypeError, ValueError) as exc:
            print(f"[orchestrator] px4/state not understood: {exc}", flush=True)

    def spin_once(self, timeout_s: float) -> None:
        """One executor turn; an error in taking a message is reported, never ends the run
        (the monitor only watches; the nodes and their exit codes decide)."""
        from rclpy.executors import ExternalShutdownException

        try:
            self.ex.spin_once(timeout_sec=timeout_s)
        except ExternalShutdownException:
            raise
        except Exception as exc:             # RCLError on take, a bad message: not fatal
            self.errors += 1
            if self.errors <= 3:
                print(f"[orchestrator] monitor: {type(exc).__name__}: {exc}", flush=True)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.ctx)


def sim_overrides(scenario: str, seed: int | None = None) -> dict:
    """Per-node parameter overrides that make a simulated graph fly ``scenario``: the plant
    loads it, and the mocap_bridge's camera takes its detection model (as the ROS-free
    runner does, :func:`mission.camera_params`), the guidance its arena and camera
    (:func:`mission.guidance_params`)."""
    from mpc_landing.core.evaluation.mission import camera_params, guidance_params
    from mpc_landing.core.sim.scenarios import load_scenario

    sc = load_scenario(scenario)          # fails here, naming the key, if the file is bad
    plant = [f"scenario:={scenario}"] + ([f"seed:={seed}"] if seed is not None else [])
    return {"sim_plant": plant,
            "mocap_bridge": [f"{k}:={v}" for k, v in camera_params(sc).items()],
            "guidance": [f"{k}:={v}" for k, v in guidance_params(sc).items()]}


def mission_end(mode: str | None, armed: bool | None,
                px4: Px4Status | None) -> tuple[int, str, bool] | None:
    """Whether the mission has ended: ``(exit code, why, handed_to_autopilot)`` or None.

    LANDED / ABORT with guidance's motors off ends it (0 for LANDED). While guidance still
    flies (arm true), PX4 leaving OFFBOARD or the px4_bridge failsafe's last stage (it
    stopped streaming, PX4's own failsafe decides) ends the companion's mission: the
    autopilot has authority (``handed_to_autopilot``). The bridge's level failsafe stream
    (``stale_level``) is reported, not an end: fresh setpoints within ``failsafe_stream_s``
    take over again."""
    if mode in END_MODES and armed is False:
        return (0 if mode == "LANDED" else 1), f"mission ended: {mode}, motors off", False
    if px4 is None:
        return None
    if px4.failsafe == "kill":
        return 1, "mission ended: motor kill (px4_bridge/kill)", True
    if armed:
        if px4.left_offboard:
            return (1, f"mission ended: PX4 left OFFBOARD for {px4.mode}, the autopilot has "
                       "authority", True)
        if px4.failsafe == "stale_handover":
            return (1, "mission ended: px4_bridge failsafe, setpoints stale: handed over to "
                       "PX4's offboard-loss failsafe", True)
    return None


def run(profile: str = "sim", namespace: str = "", time_limit_s: float = 300.0,
        record: str | None = None, overrides: dict | None = None,
        mavlink_ports: tuple[int, int] | None = None, composed: bool = False,
        timing: str = "lockstep", executor: str | None = None, takeoff: bool = False,
        preflight_timeout_s: float = 30.0) -> int:
    """Run the graph until mission end, a node's death, Ctrl-C or ``time_limit_s`` of wall
    time. Returns 0 when the mission ended in LANDED, 130 on Ctrl-C, 1 otherwise; the
    ``hardware`` profile 2 when its pre-flight gate did not pass (nothing was armed)."""
    from rclpy.executors import ExternalShutdownException

    monitor = _ModeMonitor(namespace) if timing == "realtime" and "sim_plant" in [
        n for n, _ in PROFILES.get(profile, ())] else None
    try:
        nodes = start(profile, namespace, record, overrides, mavlink_ports, composed, timing,
                      executor, monitor.wait_for_nodes if monitor is not None else None)
    except BaseException:
        if monitor is not None:
            monitor.close()
        raise
    outcome, why = 1, "time limit"
    reported_failsafe = ""
    try:
        monitor = monitor if monitor is not None else _ModeMonitor(namespace)
        deadline = time.monotonic() + time_limit_s
        if profile == "hardware":
            ok, why = _hardware_start(monitor, nodes, preflight_timeout_s, takeoff)
            if not ok:
                outcome = 2
                raise _Refused()
        while time.monotonic() < deadline:
            monitor.spin_once(0.1)
            dead = [n for n in nodes if n.proc.poll() is not None]
            if dead:
                why = f"node {dead[0].name} exited with code {dead[0].proc.returncode}"
                print(f"[orchestrator] {why}", flush=True)
                if (monitor.px4 is not None and monitor.px4.armed
                        and not {n.name for n in dead} & {"px4_bridge", "sim_plant"}):
                    # The bridge and PX4 still run: see how the vehicle comes down.
                    why += _wait_for_autopilot(monitor, nodes, deadline, dead)
                break
            fs = monitor.px4.failsafe if monitor.px4 is not None else ""
            if fs != reported_failsafe:
                reported_failsafe = fs
                if fs:
                    print(f"[orchestrator] px4_bridge failsafe: {fs}", flush=True)
            end = mission_end(monitor.mode, monitor.armed, monitor.px4)
            if end is not None:
                outcome, why, handed = end
                print(f"[orchestrator] {why}", flush=True)
                if handed or (monitor.px4 is not None and monitor.px4.armed):
                    # PX4 still armed: the bridge's landed disarm, or PX4's own failsafe.
                    why += _wait_for_autopilot(monitor, nodes, deadline)
                time.sleep(0.5)          # let the recorder take the last messages
                break
    except _Refused:
        pass
    except (KeyboardInterrupt, ExternalShutdownException):
        outcome, why = 130, "interrupted"
        if profile == "hardware" and monitor is not None:
            why += _land_before_stopping(monitor, nodes)
    finally:
        try:
            if monitor is not None:
                monitor.spin_once(0.0)           # a touchdown event still queued
                line = monitor.touchdown_line()
                if line:
                    print(f"[orchestrator] {line}", flush=True)
                pace = monitor.pace_line()
                if pace:
                    print(f"[orchestrator] {pace}", flush=True)
                monitor.close()
        except KeyboardInterrupt:
            pass
        codes = stop(nodes)
    print(f"[orchestrator] {why}; exit codes: "
          + ", ".join(f"{k}={v}" for k, v in codes.items()), flush=True)
    return outcome


def wait_for_nodes(node, names, timeout_s: float, pause=time.sleep) -> bool:
    """Until every node of ``names`` is in the graph ``node`` sees, at most ``timeout_s``
    [s; wall], calling ``pause(0.05)`` between looks (a spin, or a sleep when the node is
    spun elsewhere); whether they all came. A missing one is printed: the caller goes on,
    a node that never comes is reported by its exit."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if set(names) <= set(node.get_node_names()):
            return True
        pause(0.05)
    print(f"[orchestrator] not every node is up after {timeout_s:g} s: "
          f"{sorted(set(names) - set(node.get_node_names()))}", flush=True)
    return False


def touchdown_summary(event: dict | None, landed_poses: tuple | None) -> str | None:
    """``touchdown on the pad: error 3.5 cm, relative speed 0.16 m/s (sim truth)`` from the
    plant's first touchdown event; without one (SITL, hardware) from the last poses of the
    UAV and the platform when guidance switched to LANDED (finite differences over the last
    ~0.2 s: mocap-grade). None when neither is known."""
    if event is not None:
        off = event.get("horizontal_offset", [float("nan")] * 2)
        return (f"touchdown on the {event.get('surface', '?')}: error "
                f"{100 * math.hypot(off[0], off[1]):.1f} cm, relative speed "
                f"{float(event.get('relative_speed', float('nan'))):.2f} m/s (sim truth)")
    if not landed_poses or len(landed_poses[0]) < 2 or len(landed_poses[1]) < 2:
        return None
    uav, pad = landed_poses

    def velocity(hist):
        t1 = hist[-1][0]
        old = next((h for h in reversed(hist) if t1 - h[0] >= 0.2), hist[0])
        dt = t1 - old[0]
        return [(a - b) / dt for a, b in zip(hist[-1][1:], old[1:])] if dt > 0 else None

    vu, vp = velocity(uav), velocity(pad)
    err = math.hypot(uav[-1][1] - pad[-1][1], uav[-1][2] - pad[-1][2])
    speed = ("n/a" if vu is None or vp is None else
             f"{math.dist(vu, vp):.2f} m/s")
    return (f"touchdown (poses at LANDED): error {100 * err:.1f} cm, relative speed {speed} "
            f"(mocap, not truth)")


class _Refused(Exception):
    """The hardware profile's pre-flight gate did not pass."""


def _hardware_start(monitor: "_ModeMonitor", nodes, timeout_s: float,
                    takeoff: bool) -> tuple[bool, str]:
    """The pre-flight gate (cli/hardware.py), then the take-off request if asked for."""
    from mpc_landing.cli import hardware

    gate = hardware.Gate()
    end = time.monotonic() + timeout_s
    reported: list[str] = []
    while time.monotonic() < end:
        monitor.spin_once(0.1)
        dead = [n for n in nodes if n.proc.poll() is not None]
        if dead:
            return False, f"node {dead[0].name} exited with code {dead[0].proc.returncode}"
        if gate.update(monitor.gate_inputs(), time.monotonic()):
            break
        if gate.problems != reported and gate.problems != ["not checked yet"]:
            reported = list(gate.problems)
            print("[orchestrator] pre-flight: waiting for: " + "; ".join(reported), flush=True)
    else:
        print("[orchestrator] pre-flight gate not passed within "
              f"{timeout_s:g} s: " + "; ".join(gate.problems), flush=True)
        return False, "refused to fly: " + "; ".join(gate.problems)
    print("[orchestrator] pre-flight: mocap and the autopilot link are healthy, PX4 on the "
          "ground and disarmed, guidance IDLE", flush=True)
    if not takeoff:
        print("[orchestrator] ready: call guidance/start to take off (or pass --takeoff); "
              "Ctrl-C lands first, then stops", flush=True)
        return True, ""
    ok, msg = monitor.call("guidance/start")
    print(f"[orchestrator] guidance/start: {msg}", flush=True)
    return ok, ("" if ok else f"take-off request failed: {msg}")


def _land_before_stopping(monitor: "_ModeMonitor", nodes) -> str:
    """Ctrl-C in the hardware profile: while PX4 is armed, guidance/land, then wait for PX4's
    disarm before anything is stopped. A second Ctrl-C stops at once (the bridge's level
    failsafe stream, then PX4's own offboard-loss failsafe, lands)."""
    from mpc_landing.cli.hardware import LAND_WAIT_S

    try:
        if monitor.px4 is None or not monitor.px4.armed:
            return "; PX4 not armed: stopping"
        ok, msg = monitor.call("guidance/land")
        print(f"[orchestrator] Ctrl-C while armed: guidance/land: {msg}; waiting for PX4 to "
              f"disarm (Ctrl-C again stops at once)", flush=True)
        end = time.monotonic() + LAND_WAIT_S
        while time.monotonic() < end:
            monitor.spin_once(0.1)
            if monitor.px4 is not None and monitor.px4.known and not monitor.px4.armed:
                print("[orchestrator] landed and disarmed: stopping the nodes", flush=True)
                return "; landed and disarmed before stopping"
            if any(n.proc.poll() is not None for n in nodes):
                return "; a node exited while landing"
        return f"; PX4 still armed after {LAND_WAIT_S:g} s of landing"
    except KeyboardInterrupt:
        print("[orchestrator] second Ctrl-C: stopping now; PX4's failsafe lands", flush=True)
        return "; stopped while landing (second Ctrl-C)"


def _wait_for_autopilot(monitor: _ModeMonitor, nodes, deadline: float, dead=()) -> str:
    """Keep the graph up while PX4 flies on its own, until it reports disarmed; says how it
    ended. ``dead``: nodes already gone (not waited for)."""
    until = min(deadline, time.monotonic() + AUTOPILOT_WAIT_S)
    gone = {n.name for n in dead}
    since = len(monitor.px4_armed_modes) - 1
    while time.monotonic() < until:
        monitor.spin_once(0.1)
        if any(n.proc.poll() is not None for n in nodes if n.name not in gone):
            return "; a node exited while the autopilot flew"
        if monitor.px4 is not None and monitor.px4.known and not monitor.px4.armed:
            # What PX4 flew on its own before it disarmed (its AUTO.LAND), not only the mode
            # it reports once disarmed.
            flown = " -> ".join(monitor.px4_armed_modes[max(since, 0):]) or monitor.px4.mode
            return (f"; PX4 flew {flown}, then disarmed (now {monitor.px4.mode}, landed state "
                    f"{monitor.px4.landed_state})")
    px4 = monitor.px4
    return (f"; PX4 still armed in {px4.mode if px4 else 'UNKNOWN'} after "
            f"{AUTOPILOT_WAIT_S:g} s")


def _interrupt_on_terminate() -> None:
    """SIGTERM and SIGHUP (``kill``, ``timeout``, a closed terminal, a service manager) stop
    the graph as Ctrl-C does: the nodes run in their own sessions, so an orchestrator that
    died of the signal's default action would leave them running (seen: ``timeout`` left a
    PX4 SITL and every node flying after the orchestrator had gone). In the hardware
    profile that includes landing before stopping."""
    def handler(signum, _frame):
        print(f"[orchestrator] {signal.Signals(signum).name}: stopping as on Ctrl-C",
              flush=True)
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, handler)


def cli_main(args) -> int:
    """``mpc-landing run``: the simulated profiles get the scenario's overrides."""
    _interrupt_on_terminate()
    if args.profile == "px4_sitl":
        from mpc_landing.cli import px4_sitl

        try:
            return px4_sitl.run(args)
        except ValueError as exc:    # no PX4 build, a bad scenario
            print(f"mpc-landing run: error: {exc}", file=sys.stderr)
            return 2
    overrides = sim_overrides(args.scenario, args.seed) if args.profile in ("sim", "sim_mavlink") else {}
    if getattr(args, "vehicle", None):
        from mpc_landing.cli.robustness import run_overrides
        overrides = run_overrides(args.vehicle, overrides, args.profile, args.scenario, args.seed)
    if args.profile == "hardware" and getattr(args, "px4_url", None):
        overrides = dict(overrides)
        overrides["px4_bridge"] = list(overrides.get("px4_bridge", ())) + [f"url:={args.px4_url}"]
    ports = (args.mavlink_listen_port, args.mavlink_send_port)
    if ports[0] == ports[1]:
        print(f"mpc-landing run: error: --mavlink-listen-port and --mavlink-send-port must "
              f"differ (both {ports[0]})", file=sys.stderr)
        return 2
    try:
        return run(args.profile, args.namespace, args.time_limit, args.record, overrides,
                   ports, args.composed, args.timing, getattr(args, "executor", None),
                   getattr(args, "takeoff", False), getattr(args, "preflight_timeout", 30.0))
    except KeyboardInterrupt:        # while the nodes were being started (they are stopped)
        print("[orchestrator] interrupted while starting the graph", flush=True)
        return 130
    except ValueError as exc:        # an unavailable profile, a params file that misses a node
        print(f"mpc-landing run: error: {exc}", file=sys.stderr)
        return 2

