"""``mpc-landing bench graph``: the onboard graph in real time, what it costs per node.

Flies the default mission (take-off, patrol, tracking, landing) with sim_plant in
``realtime`` mode on the wall clock (no ``/clock``: every node on system time, as on
hardware) against the onboard nodes started as separate processes or composed in one
process (``onboard``, with either executor), and reports per process and in total:

- CPU as % of one core over the flight (take-off to motors off; user + system time from
  ``/proc/<pid>/stat``, not wall time), and the CPU-seconds per simulated second beside those
  of the ROS-free mission runner flying the same mission in this process (the ratio says
  what the ROS plumbing costs over the computation);
- resident memory at the end (VmRSS) and its peak (VmHWM);
- time from process start to the first setpoint;
- the setpoints' rate and period jitter (p99 of |period - 20 ms|, receive times in this
  process), and the controller's and guidance's stale skips (from their diagnostics).

Figures depend on the machine and on what else runs on it: compare configurations within
one run. Nothing here is asserted by the tests.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import threading
import time

import numpy as np

from mpc_landing.cli.orchestrate import (
    COMPOSED,
    composed_command,
    node_command,
    sim_overrides,
    wait_for_nodes,
)
from mpc_landing.io.mavlink import free_udp_port

#: Configurations: name -> (composed?, executor, transport between the composed nodes,
#: link to the plant: "topics" (the setpoint topics) or "mavlink" (px4_bridge in the graph,
#: SET_ATTITUDE_TARGET over UDP to sim_plant's PX4-like peer)).
CONFIGS = {
    "processes/single": (False, "single", None, "topics"),
    "processes/events": (False, "events", None, "topics"),
    "composed/single": (True, "single", "intra", "topics"),
    "composed/events": (True, "events", "intra", "topics"),
    "composed/events/dds": (True, "events", "dds", "topics"),
    "processes/events/mavlink": (False, "events", None, "mavlink"),
    "composed/events/mavlink": (True, "events", "intra", "mavlink"),
}
#: What ``bench graph`` flies without --config.
DEFAULT_CONFIGS = ("processes/events", "composed/events", "composed/events/dds",
                   "processes/events/mavlink", "composed/events/mavlink")
FLIGHT = COMPOSED          # the onboard flight nodes, as `onboard` composes them
CLK_TCK = os.sysconf("SC_CLK_TCK")


def proc_cpu_s(pid: int) -> float:
    """User + system CPU time of a process [s] (``/proc/<pid>/stat`` fields 14 and 15)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def proc_memory_kb(pid: int) -> dict:
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                key, value = line.split(":")
                out[key] = int(value.split()[0])
    return out


def _sample_key(stamp) -> int:
    """A mocap sample's identity from a stamp, in 0.1 ms (the controller carries it through
    float seconds, which at 1.8e9 s keep about 0.2 us; samples are 10 ms apart)."""
    return round((stamp.sec * 1_000_000_000 + stamp.nanosec) / 100_000)


class _Probe:
    """This process's view of the graph: mode, setpoint receive times, diagnostics counts."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        from mpc_landing.nodes.qos import diagnostics_qos, latched_qos, pipeline_qos

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_probe", context=self.ctx)
        self.mode, self.setpoint_times, self.diag = None, [], {}
        self.node.create_subscription(String, "guidance/mode", self._on_mode, latched_qos())
        # Setpoint times from mpc/setpoint_origin (one per setpoint computed from a UAV
        # state, published right after it): a reader of mpc/thrust_setpoint here would make
        # the controller write every setpoint to one more subscriber than in flight.
        from sensor_msgs.msg import TimeReference

        self.latency: list[tuple[float, float]] = []    # (compute, end-to-end) [s]
        self.node.create_subscription(TimeReference, "mpc/setpoint_origin", self._on_origin,
                                      pipeline_qos())
        # setpoint stamp [ns] -> mocap sample stamp [s] / SET_ATTITUDE_TARGET sent [s]
        self.origin_of: dict[int, float] = {}
        self.sent_at: dict[int, float] = {}
        self.node.create_subscription(TimeReference, "px4_bridge/setpoint_sent", self._on_sent,
                                      pipeline_qos())
        # UAV mocap sample (_sample_key) -> when the plant published it [s]; setpoint stamp
        # [ns] -> (its mocap sample's _sample_key, setpoint stamp [s]).
        self.mocap_sent: dict[int, float] = {}
        self.setpoint_of: dict[int, tuple[int, float]] = {}
        self.node.create_subscription(TimeReference, "sim/mocap_sent", self._on_mocap_sent,
                                      pipeline_qos())
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      diagnostics_qos())
        from rclpy.executors import SingleThreadedExecutor

        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.mode_times: dict[str, float] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop:
            self.ex.spin_once(timeout_sec=0.05)

    def _on_origin(self, msg) -> None:
        """Latency of a setpoint from the mocap sample it used: to its publication (its
        stamp) and to its arrival here; stamps on the system clock (realtime, no /clock)."""
        ref = msg.time_ref.sec + 1e-9 * msg.time_ref.nanosec
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.setpoint_times.append(time.monotonic())
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.latency.append((stamp - ref, now - ref))
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.origin_of[key] = ref
        self.setpoint_of[key] = (_sample_key(msg.time_ref), stamp)

    def _on_mocap_sent(self, msg) -> None:
        if msg.source == "uav":
            self.mocap_sent[_sample_key(msg.header.stamp)] = (msg.time_ref.sec
                                                              + 1e-9 * msg.time_ref.nanosec)

    def from_sent(self) -> tuple[list[float], list[float]]:
        """From when the plant published the mocap sample [s]: to the setpoint's stamp (the
        controller's step), and to its SET_ATTITUDE_TARGET (MAVLink); per setpoint."""
        published, wire = [], []
        for key, (mocap_ns, stamp) in self.setpoint_of.items():
            sent = self.mocap_sent.get(mocap_ns)
            if sent is None:
                continue
            published.append(stamp - sent)
            if key in self.sent_at:
                wire.append(self.sent_at[key] - sent)
        return published, wire

    def _on_sent(self, msg) -> None:
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.sent_at[key] = msg.time_ref.sec + 1e-9 * msg.time_ref.nanosec

    def wire_latency(self) -> list[float]:
        """Mocap sample stamp -> its setpoint's SET_ATTITUDE_TARGET sent [s], per setpoint."""
        return [self.sent_at[k] - self.origin_of[k] for k in self.sent_at
                if k in self.origin_of]

    def _on_mode(self, msg) -> None:
        self.mode = msg.data
        self.mode_times.setdefault(msg.data, time.monotonic())

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if not st.name.startswith(("mpc_controller:", "guidance:")):
                continue
            for kv in st.values:
                if kv.key.startswith("count."):
                    self.diag[f"{st.name}:{kv.key}"] = kv.value

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.ex.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.ctx)


def _commands(composed: bool, executor: str | None, scenario: str,
              transport: str | None = None, link: str = "topics") -> list[tuple[str, list]]:
    over = sim_overrides(scenario)
    nodes = list(FLIGHT)
    plant_params = over["sim_plant"] + ["mode:=realtime", "publish_clock:=false"]
    if link == "mavlink":
        listen, send = free_udp_port(), free_udp_port()
        plant_params += ["link:=mavlink", f"mavlink_listen_port:={listen}",
                         f"mavlink_send_port:={send}"]
        # In real time each setpoint leaves in its own callback (send_on_setpoint, the
        # shipped default), as on hardware.
        over = dict(over, px4_bridge=[f"url:=udpin:127.0.0.1:{send}", "target_system:=1",
                                      "target_component:=1"])
        nodes.append("px4_bridge")
    plant = node_command("sim_plant", False, extra_params=plant_params)
    # The plant (the vehicle and the clock) starts last, as on hardware the onboard nodes
    # are up before the vehicle flies: its discovery of the others then happens before
    # anything flies (started first, it stalled for 0.32-0.35 s about 3 s in, when the
    # last node process joined, in about half the separate-process runs: mid-take-off).
    cmds = []
    if not composed:
        for node in nodes:
            cmds.append((node, node_command(node, False, extra_params=over.get(node, ()),
                                            executor=executor)))
    else:
        # The scenario's camera reaches mocap_bridge alone, in a /** params-file block.
        cmds.append(("onboard", composed_command(nodes, False, "", over,
                                                 tempfile.mkdtemp(prefix="bench_graph_"),
                                                 executor, transport)))
    cmds.append(("sim_plant", plant))
    return cmds


def fly(name: str, composed: bool, executor: str | None, scenario: str = "default",
        time_limit_s: float = 60.0, transport: str | None = None,
        link: str = "topics", logs: str | None = None) -> dict:
    """One real-time mission; per-process figures (see the module docstring). ``logs``: a
    folder for the output of each process (``<logs>/<process>.log``)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    procs, files = [], []
    probe = _Probe()
    try:
        t_start = time.monotonic()
        for label, cmd in _commands(composed, executor, scenario, transport, link):
            if label == "sim_plant":
                wait_for_nodes(probe.node, [n for n in FLIGHT + ("px4_bridge",)
                                            if link == "mavlink" or n != "px4_bridge"], 60.0)
            out = subprocess.DEVNULL
            if logs:
                os.makedirs(logs, exist_ok=True)
                out = open(os.path.join(logs, f"{label}.log"), "w")
                files.append(out)
            p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                 env=env, start_new_session=True)
            procs.append((label, p))
        cpu0 = wall0 = first_setpoint = None
        deadline = t_start + time_limit_s
        while time.monotonic() < deadline:
            time.sleep(0.01)
            if any(p.poll() is not None for _, p in procs):
                break
            if first_setpoint is None and probe.setpoint_times:
                first_setpoint = probe.setpoint_times[0] - t_start
                wall0 = time.monotonic()
                cpu0 = {label: proc_cpu_s(p.pid) for label, p in procs}
            if probe.mode in ("LANDED", "ABORT"):
                break
        wall1 = time.monotonic()
        cpu1 = {label: proc_cpu_s(p.pid) for label, p in procs if p.poll() is None}
        mem = {label: proc_memory_kb(p.pid) for label, p in procs if p.poll() is None}
        end_mode = probe.mode
    finally:
        for _, p in procs:
            if p.poll() is None:
                p.send_signal(2)
        for _, p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        probe.close()
        for f in files:
            f.close()
    flight_s = (wall1 - wall0) if wall0 is not None else float("nan")
    per = {}
    for label, _ in procs:
        if cpu0 is None or label not in cpu1:
            continue
        d = cpu1[label] - cpu0[label]
        per[label] = {"cpu_percent": round(100.0 * d / flight_s, 1), "cpu_s": round(d, 2),
                      "rss_mb": round(mem[label].get("VmRSS", 0) / 1024, 1),
                      "peak_rss_mb": round(mem[label].get("VmHWM", 0) / 1024, 1)}
    onboard = [k for k in per if k != "sim_plant"]
    t = np.array(probe.setpoint_times)
    t = t[t >= (wall0 or 0.0)]
    periods = np.diff(t) if len(t) > 2 else np.array([np.nan])
    return {
        "config": name, "end_mode": end_mode, "flight_wall_s": round(flight_s, 2),
        "first_setpoint_s": None if first_setpoint is None else round(first_setpoint, 2),
        "nodes": per,
        "onboard_cpu_percent": round(sum(per[k]["cpu_percent"] for k in onboard), 1),
        "onboard_cpu_s": round(sum(per[k]["cpu_s"] for k in onboard), 2),
        "setpoint_rate_hz": round(len(t) / flight_s, 1) if len(t) else 0.0,
        "setpoint_jitter_p99_ms": round(float(np.nanpercentile(np.abs(periods - 0.02), 99))
                                        * 1e3, 2),
        "setpoint_gap_max_ms": round(float(np.nanmax(periods)) * 1e3, 1),
        "latency_ms": _latency_stats(probe.latency, probe.wire_latency(), *probe.from_sent()),
        "diagnostics": dict(probe.diag),
    }


def _stats_ms(values) -> dict:
    a = np.asarray(values, dtype=float) * 1e3
    return {"p50": round(float(np.percentile(a, 50)), 2),
            "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2), "n": int(a.size)}


def _latency_stats(pairs, wire=(), sent_published=(), sent_wire=()) -> dict:
    """p50/p99/max [ms]: from the sample's stamp to the setpoint published (its stamp), to
    the setpoint received here, and (MAVLink) to its SET_ATTITUDE_TARGET sent; and from
    when the plant published the sample (``sent_*``: the onboard graph alone, without the
    plant's pacing phase) to the setpoint's step and to the SET_ATTITUDE_TARGET."""
    if not pairs:
        return {}
    a = np.array(pairs)
    out = {"published": _stats_ms(a[:, 0]), "received": _stats_ms(a[:, 1])}
    for name, values in (("wire", wire), ("sent_to_published", sent_published),
                         ("sent_to_wire", sent_wire)):
        if len(values):
            out[name] = _stats_ms(values)
    return out


def ros_free_cpu(scenario: str = "default") -> dict:
    """CPU-seconds of the ROS-free mission runner for the same mission (this process)."""
    from mpc_landing.core.evaluation.mission import run_mission

    c0 = time.process_time()
    res, _ = run_mission(scenario, "mpc")
    cpu = time.process_time() - c0
    return {"cpu_s": round(cpu, 2), "sim_s": round(res.sim_time_s, 2),
            "cpu_s_per_sim_s": round(cpu / res.sim_time_s, 4)}


def run(configs=DEFAULT_CONFIGS, scenario: str = "default", progress=None,
        logs: str | None = None) -> dict:
    out = {"ros_free": ros_free_cpu(scenario), "runs": []}
    for i, name in enumerate(configs):
        composed, executor, transport, link = CONFIGS[name]
        where = (os.path.join(logs, f"{i + 1:02d}_{name.replace('/', '_')}") if logs
                 else None)
        out["runs"].append(fly(name, composed, executor, scenario, transport=transport,
                               link=link, logs=where))
        if progress:
            progress(name)
    base = out["ros_free"]["cpu_s_per_sim_s"]
    for r in out["runs"]:
        r["onboard_cpu_vs_ros_free"] = (round(r["onboard_cpu_s"] / r["flight_wall_s"] / base, 2)
                                        if r["flight_wall_s"] == r["flight_wall_s"] else None)
    return out


def print_table(res: dict) -> None:
    rf = res["ros_free"]
    print(f"ROS-free runner, same mission: {rf['cpu_s']} CPU-s for {rf['sim_s']} sim s "
          f"({100 * rf['cpu_s_per_sim_s']:.1f} % of a core at real time)")
    head = (f"{'config':<19} {'end':<8} {'onboard %core':>13} {'x ROS-free':>10} "
            f"{'sp rate':>8} {'jitter p99':>10} {'gap max':>8} {'1st sp':>7}")
    print(head)
    print("-" * len(head))
    for r in res["runs"]:
        print(f"{r['config']:<19} {str(r['end_mode']):<8} {r['onboard_cpu_percent']:>12.1f}% "
              f"{r['onboard_cpu_vs_ros_free']!s:>10} {r['setpoint_rate_hz']:>6.1f}Hz "
              f"{r['setpoint_jitter_p99_ms']:>8.2f}ms {r['setpoint_gap_max_ms']:>6.1f}ms "
              f"{r['first_setpoint_s']!s:>6}s")
        lat = r.get("latency_ms") or {}
        if lat:
            pub, rec = lat["published"], lat["received"]
            print(f"    latency mocap sample -> setpoint published p50/p99/max "
                  f"{pub['p50']:.1f}/{pub['p99']:.1f}/{pub['max']:.1f} ms, received "
                  f"{rec['p50']:.1f}/{rec['p99']:.1f}/{rec['max']:.1f} ms")
            if "wire" in lat:
                w = lat["wire"]
                print(f"    latency mocap sample -> SET_ATTITUDE_TARGET sent p50/p99/max "
                      f"{w['p50']:.2f}/{w['p99']:.2f}/{w['max']:.2f} ms ({w['n']} setpoints)")
            for key, what in (("sent_to_published", "setpoint step"),
                              ("sent_to_wire", "SET_ATTITUDE_TARGET sent")):
                if key in lat:
                    w = lat[key]
                    print(f"    onboard: mocap published -> {what} p50/p99/max "
                          f"{w['p50']:.2f}/{w['p99']:.2f}/{w['max']:.2f} ms ({w['n']})")
        for label, n in r["nodes"].items():
            print(f"    {label:<18} {n['cpu_percent']:>6.1f} % core   RSS {n['rss_mb']:>6.1f} MB "
                  f"(peak {n['peak_rss_mb']:.1f})")


def main(args) -> int:
    from tqdm import tqdm

    configs = args.config or DEFAULT_CONFIGS
    wrong = [c for c in configs if c not in CONFIGS]
    if wrong:
        print(f"mpc-landing bench graph: error: --config {', '.join(wrong)} is not a graph "
              f"configuration (one of {', '.join(CONFIGS)})")
        return 2
    with tqdm(total=len(configs), desc="bench graph", unit="run") as bar:
        res = run(configs, progress=lambda _n: bar.update(1), logs=args.logs)
    print_table(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    if getattr(args, "plot", None):
        from mpc_landing.cli.plots import plot_budget

        plot_budget(res, args.plot)
        print(f"wrote {args.plot}")
    return 0


#: ``bench lockstep`` configurations: name -> (executor, transport between the flight nodes).
LOCKSTEP_CONFIGS = {
    "events/intra": ("events", "intra"),
    "events/dds": ("events", "dds"),
    "single/intra": ("single", "intra"),
}


def fly_lockstep(executor: str = "events", transport: str = "intra",
                 scenario: str = "default", sim_limit_s: float = 60.0) -> dict:
    """The default mission with sim_plant (lockstep) and the flight nodes in this process on
    one executor, as the integration test flies it: sim seconds per wall second and CPU.
    The flight nodes are composed as ``onboard`` composes them; sim_plant stays on the
    middleware (its lockstep answers through the executor, never inside a publish)."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from mpc_landing.core.evaluation.mission import camera_params, guidance_params
    from mpc_landing.core.flight.config import config_dir
    from mpc_landing.core.sim.scenarios import load_scenario
    from mpc_landing.nodes import intra, onboard
    from mpc_landing.nodes.qos import latched_qos
    from mpc_landing.nodes.sim_plant import SimPlant

    args = ["--ros-args"]
    for n in ("sim_plant", "mocap_bridge", "target_estimator", "guidance", "mpc_controller"):
        args += ["--params-file", str(config_dir() / f"{n}.yaml")]
    sc = load_scenario(scenario)
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx)
    try:
        plant = SimPlant(context=ctx, parameter_overrides=[
            Parameter("scenario", value=scenario), Parameter("mode", value="lockstep")])
        per_node = {"mocap_bridge": [Parameter(k, value=v) for k, v in camera_params(sc).items()],
                    "guidance": [Parameter(k, value=v) for k, v in guidance_params(sc).items()]}
        nodes = onboard.compose(onboard.FLIGHT_NODES, context=ctx,
                                parameter_overrides=[Parameter("use_sim_time", value=True)],
                                per_node=per_node, transport=transport)
        probe = rclpy.create_node("bench_lockstep_probe", context=ctx)
        modes = []
        probe.create_subscription(String, "guidance/mode", lambda m: modes.append(m.data),
                                  latched_qos())
        ex = onboard.make_executor(executor, context=ctx)
        for n in [plant, *nodes, probe]:
            ex.add_node(n)
        t_takeoff = cpu_takeoff = sim_takeoff = None
        wall0, cpu0 = time.perf_counter(), time.process_time()
        try:
            while plant.sim_time_ns * 1e-9 < sim_limit_s and not (
                    modes and modes[-1] in ("LANDED", "ABORT", "FAILSAFE_HOLD")):
                ex.spin_once(timeout_sec=0.05)
                if t_takeoff is None and modes and modes[-1] == "TAKEOFF":
                    t_takeoff, cpu_takeoff = time.perf_counter(), time.process_time()
                    sim_takeoff = plant.sim_time_ns * 1e-9
            wall1, cpu1 = time.perf_counter(), time.process_time()
            sim_end = plant.sim_time_ns * 1e-9
        finally:
            ex.shutdown()
            for n in [plant, *nodes, probe]:
                n.destroy_node()
            intra.disable(ctx)
    finally:
        rclpy.try_shutdown(context=ctx)
    if t_takeoff is None:
        t_takeoff, cpu_takeoff, sim_takeoff = wall0, cpu0, 0.0
    sim_s, wall_s = sim_end - sim_takeoff, wall1 - t_takeoff
    return {"config": f"{executor}/{transport}", "end_mode": modes[-1] if modes else None,
            "sim_s": round(sim_s, 2), "wall_s": round(wall_s, 2),
            "realtime_factor": round(sim_s / wall_s, 2) if wall_s > 0 else None,
            "cpu_s": round(cpu1 - cpu_takeoff, 2),
            "cpu_s_per_sim_s": round((cpu1 - cpu_takeoff) / sim_s, 4) if sim_s > 0 else None}


def lockstep_main(args) -> int:
    from tqdm import tqdm

    configs = args.config or tuple(LOCKSTEP_CONFIGS)
    wrong = [c for c in configs if c not in LOCKSTEP_CONFIGS]
    if wrong:
        print(f"mpc-landing bench lockstep: error: --config {', '.join(wrong)} is not a "
              f"lockstep configuration (one of {', '.join(LOCKSTEP_CONFIGS)})")
        return 2
    runs = []
    with tqdm(total=len(configs), desc="bench lockstep", unit="run") as bar:
        for name in configs:
            runs.append(fly_lockstep(*LOCKSTEP_CONFIGS[name]))
            bar.update(1)
    print("Lockstep graph in one process, one executor (sim_plant + the four flight nodes), "
          "take-off -> end of the mission:")
    print(f"  {'config':<14} {'end':<8} {'sim s':>7} {'wall s':>7} {'x real time':>11} "
          f"{'CPU-s/sim-s':>11}")
    for r in runs:
        print(f"  {r['config']:<14} {str(r['end_mode']):<8} {r['sim_s']:>7.2f} {r['wall_s']:>7.2f} "
              f"{r['realtime_factor']!s:>11} {r['cpu_s_per_sim_s']!s:>11}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": runs}, f, indent=2)
    return 0
