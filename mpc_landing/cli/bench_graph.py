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

from mpc_landing.cli.orchestrate import COMPOSED, composed_command, node_command, sim_overrides

#: Configurations: name -> (composed?, executor).
CONFIGS = {
    "processes/single": (False, "single"),
    "processes/events": (False, "events"),
    "composed/single": (True, "single"),
    "composed/events": (True, "events"),
}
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


class _Probe:
    """This process's view of the graph: mode, setpoint receive times, diagnostics counts."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped
        from std_msgs.msg import String

        from mpc_landing.nodes.qos import diagnostics_qos, latched_qos, pipeline_qos

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_probe", context=self.ctx)
        self.mode, self.setpoint_times, self.diag = None, [], {}
        self.node.create_subscription(String, "guidance/mode", self._on_mode, latched_qos())
        self.node.create_subscription(Vector3Stamped, "mpc/thrust_setpoint",
                                      lambda _m: self.setpoint_times.append(time.monotonic()),
                                      pipeline_qos())
        from sensor_msgs.msg import TimeReference

        self.latency: list[tuple[float, float]] = []    # (compute, end-to-end) [s]
        self.node.create_subscription(TimeReference, "mpc/setpoint_origin", self._on_origin,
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
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.latency.append((stamp - ref, now - ref))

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


def _commands(composed: bool, executor: str | None, scenario: str) -> list[tuple[str, list]]:
    over = sim_overrides(scenario)
    plant = node_command("sim_plant", False, extra_params=over["sim_plant"]
                         + ["mode:=realtime", "publish_clock:=false"])
    cmds = [("sim_plant", plant)]
    if not composed:
        for node in FLIGHT:
            cmds.append((node, node_command(node, False, extra_params=over.get(node, ()),
                                            executor=executor)))
        return cmds
    # The scenario's camera reaches mocap_bridge alone, in a /** params-file block.
    cmds.append(("onboard", composed_command(list(FLIGHT), False, "", over,
                                             tempfile.mkdtemp(prefix="bench_graph_"),
                                             executor)))
    return cmds


def fly(name: str, composed: bool, executor: str | None, scenario: str = "default",
        time_limit_s: float = 60.0) -> dict:
    """One real-time mission; per-process figures (see the module docstring)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    procs = []
    probe = _Probe()
    try:
        t_start = time.monotonic()
        for label, cmd in _commands(composed, executor, scenario):
            p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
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
        "latency_ms": _latency_stats(probe.latency),
        "diagnostics": dict(probe.diag),
    }


def _latency_stats(pairs) -> dict:
    """p50/p99/max [ms] of (sample -> setpoint published, sample -> setpoint received)."""
    if not pairs:
        return {}
    a = np.array(pairs) * 1e3
    out = {}
    for i, name in enumerate(("published", "received")):
        out[name] = {"p50": round(float(np.percentile(a[:, i], 50)), 2),
                     "p99": round(float(np.percentile(a[:, i], 99)), 2),
                     "max": round(float(a[:, i].max()), 2)}
    return out


def ros_free_cpu(scenario: str = "default") -> dict:
    """CPU-seconds of the ROS-free mission runner for the same mission (this process)."""
    from mpc_landing.core.evaluation.mission import run_mission

    c0 = time.process_time()
    res, _ = run_mission(scenario, "mpc")
    cpu = time.process_time() - c0
    return {"cpu_s": round(cpu, 2), "sim_s": round(res.sim_time_s, 2),
            "cpu_s_per_sim_s": round(cpu / res.sim_time_s, 4)}


def run(configs=tuple(CONFIGS), scenario: str = "default", progress=None) -> dict:
    out = {"ros_free": ros_free_cpu(scenario), "runs": []}
    for name in configs:
        composed, executor = CONFIGS[name]
        out["runs"].append(fly(name, composed, executor, scenario))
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
    head = (f"{'config':<16} {'end':<8} {'onboard %core':>13} {'x ROS-free':>10} "
            f"{'sp rate':>8} {'jitter p99':>10} {'gap max':>8} {'1st sp':>7}")
    print(head)
    print("-" * len(head))
    for r in res["runs"]:
        print(f"{r['config']:<16} {str(r['end_mode']):<8} {r['onboard_cpu_percent']:>12.1f}% "
              f"{r['onboard_cpu_vs_ros_free']!s:>10} {r['setpoint_rate_hz']:>6.1f}Hz "
              f"{r['setpoint_jitter_p99_ms']:>8.2f}ms {r['setpoint_gap_max_ms']:>6.1f}ms "
              f"{r['first_setpoint_s']!s:>6}s")
        lat = r.get("latency_ms") or {}
        if lat:
            pub, rec = lat["published"], lat["received"]
            print(f"    latency mocap sample -> setpoint published p50/p99/max "
                  f"{pub['p50']:.1f}/{pub['p99']:.1f}/{pub['max']:.1f} ms, received "
                  f"{rec['p50']:.1f}/{rec['p99']:.1f}/{rec['max']:.1f} ms")
        for label, n in r["nodes"].items():
            print(f"    {label:<18} {n['cpu_percent']:>6.1f} % core   RSS {n['rss_mb']:>6.1f} MB "
                  f"(peak {n['peak_rss_mb']:.1f})")


def main(args) -> int:
    from tqdm import tqdm

    configs = args.config or tuple(CONFIGS)
    with tqdm(total=len(configs), desc="bench graph", unit="run") as bar:
        res = run(configs, progress=lambda _n: bar.update(1))
    print_table(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
