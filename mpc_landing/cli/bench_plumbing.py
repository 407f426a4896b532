"""``mpc-landing bench plumbing``: what rclpy and the middleware cost per event on this machine.

The floor under ``bench graph``: however cheap the nodes' own work, every message taken from
the middleware, every message written to it and every timer tick costs the process CPU. This
measures each on its own (one process, the EventsExecutor, the pipeline QoS, a PoseStamped at
200 Hz to or from a peer process), as CPU per event from ``time.process_time`` over the
window less the idle spin of the same executor, and prices the composed flight graph with
them: 2 mocap bodies at 100 Hz in, 3 writes per 20 ms step out (attitude and thrust setpoint
to the plant, ``mpc/setpoint_origin`` to the bench probe), 2 timers at 50 Hz (target
estimator, guidance). A companion computer runs the same command to get its own floor.

The plain sleep/wake figure is the cost of a thread going idle and being woken (no ROS):
on a virtual machine it is an order of magnitude above bare metal, and every middleware
message wakes two threads (the middleware's receive thread, then the executor).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

RATE_HZ = 200.0
TOPIC = "bench_plumbing/pose"
BACK = "bench_plumbing/back"

#: The composed flight graph's events per second (docstring): received, written, timer ticks.
GRAPH_EVENTS = {"receive": 200.0, "publish": 150.0, "timer": 100.0}


def _node(name: str):
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(name, context=ctx)
    from mpc_landing.nodes.runtime import make_executor

    ex = make_executor("events", context=ctx)
    ex.add_node(node)
    return ctx, node, ex


def _spin_for(ex, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)


def _cpu_while(ex, seconds: float) -> float:
    c0 = time.process_time()
    _spin_for(ex, seconds)
    return time.process_time() - c0


def _sleep_wake(n: int = 1000, period_s: float = 0.002) -> float:
    c0 = time.process_time()
    for _ in range(n):
        time.sleep(period_s)
    return (time.process_time() - c0) / n


def peer(role: str, seconds: float) -> int:
    """The other process: ``pub`` publishes TOPIC at RATE_HZ for ``seconds``; ``sub`` takes
    BACK and counts."""
    from geometry_msgs.msg import PoseStamped

    from mpc_landing.nodes.qos import pipeline_qos

    ctx, node, ex = _node(f"bench_plumbing_{role}")
    if role == "pub":
        pub = node.create_publisher(PoseStamped, TOPIC, pipeline_qos())
        msg = PoseStamped()
        msg.header.frame_id = "map"
        node.create_timer(1.0 / RATE_HZ, lambda: pub.publish(msg))
    else:
        node.create_subscription(PoseStamped, BACK, lambda _m: None, pipeline_qos())
    _spin_for(ex, seconds)
    ex.shutdown()
    node.destroy_node()
    import rclpy

    rclpy.shutdown(context=ctx)
    return 0


def _start_peer(role: str, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mpc_landing.cli.bench_plumbing",
                             "--peer", role, str(seconds)], env=dict(os.environ))


def measure(window_s: float = 4.0) -> dict:
    """CPU per event [us] on this machine (see the module docstring)."""
    from geometry_msgs.msg import PoseStamped

    from mpc_landing.nodes.qos import pipeline_qos

    out: dict = {"window_s": window_s, "rate_hz": RATE_HZ}
    out["sleep_wake_us"] = _sleep_wake() * 1e6

    ctx, node, ex = _node("bench_plumbing")
    idle = _cpu_while(ex, window_s) / window_s            # CPU-s per s, idle spin
    out["idle_spin_pct"] = idle * 100.0

    # Timer ticks (an empty callback).
    ticks = [0]
    timer = node.create_timer(1.0 / RATE_HZ, lambda: ticks.__setitem__(0, ticks[0] + 1))
    cpu = _cpu_while(ex, window_s)
    timer.cancel()
    node.destroy_timer(timer)
    out["timer_tick_us"] = (cpu - idle * window_s) / max(ticks[0], 1) * 1e6
    out["timer_ticks"] = ticks[0]

    # Received from a peer process.
    got = [0]
    sub = node.create_subscription(PoseStamped, TOPIC, lambda _m: got.__setitem__(0, got[0] + 1),
                                   pipeline_qos())
    proc = _start_peer("pub", window_s + 4.0)
    t_wait = time.monotonic() + 3.0
    while got[0] == 0 and time.monotonic() < t_wait:
        ex.spin_once(timeout_sec=0.05)
    n0, c0 = got[0], time.process_time()
    _spin_for(ex, window_s)
    cpu, n = time.process_time() - c0, got[0] - n0
    proc.wait(timeout=30)
    node.destroy_subscription(sub)
    out["receive_us"] = (cpu - idle * window_s) / max(n, 1) * 1e6
    out["received"] = n

    # Written to a subscriber in a peer process (on a timer: less the timer's own cost).
    pub = node.create_publisher(PoseStamped, BACK, pipeline_qos())
    proc = _start_peer("sub", window_s + 4.0)
    t_wait = time.monotonic() + 3.0
    while pub.get_subscription_count() == 0 and time.monotonic() < t_wait:
        ex.spin_once(timeout_sec=0.05)
    msg = PoseStamped()
    msg.header.frame_id = "map"
    sent = [0]

    def send():
        pub.publish(msg)
        sent[0] += 1

    timer = node.create_timer(1.0 / RATE_HZ, send)
    c0 = time.process_time()
    _spin_for(ex, window_s)
    cpu = time.process_time() - c0
    timer.cancel()
    proc.wait(timeout=30)
    out["publish_us"] = ((cpu - idle * window_s) / max(sent[0], 1) - out["timer_tick_us"] * 1e-6
                         ) * 1e6
    out["published"] = sent[0]
    ex.shutdown()
    node.destroy_node()
    import rclpy

    rclpy.shutdown(context=ctx)

    floor = (GRAPH_EVENTS["receive"] * out["receive_us"] + GRAPH_EVENTS["publish"]
             * out["publish_us"] + GRAPH_EVENTS["timer"] * out["timer_tick_us"]) * 1e-6
    out["composed_graph_floor_pct"] = floor * 100.0 + out["idle_spin_pct"]
    return out


def print_table(res: dict) -> None:
    print(f"rclpy + Fast DDS per event on this machine (EventsExecutor, PoseStamped at "
          f"{res['rate_hz']:g} Hz, {res['window_s']:g} s windows, CPU less the idle spin):")
    print(f"  thread sleep/wake (no ROS)        {res['sleep_wake_us']:7.1f} us")
    print(f"  idle spin                         {res['idle_spin_pct']:7.2f} % of a core")
    print(f"  timer tick (empty callback)       {res['timer_tick_us']:7.1f} us  "
          f"({res['timer_ticks']} ticks)")
    print(f"  message received from a process   {res['receive_us']:7.1f} us  "
          f"({res['received']} messages)")
    print(f"  message written to a process      {res['publish_us']:7.1f} us  "
          f"({res['published']} messages)")
    ev = GRAPH_EVENTS
    print(f"floor of the composed flight graph ({ev['receive']:g} received + {ev['publish']:g} "
          f"written + {ev['timer']:g} timer ticks per second, idle spin): "
          f"{res['composed_graph_floor_pct']:.1f} % of a core before any computation")


def main(args) -> int:
    res = measure()
    print_table(res)
    if getattr(args, "json", None):
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--peer" and sys.argv[2] in ("pub", "sub"):
        raise SystemExit(peer(sys.argv[2], float(sys.argv[3])))
    print("usage: python -m mpc_landing.cli.bench_plumbing --peer pub|sub SECONDS "
          "(internal: use `mpc-landing bench plumbing`)", file=sys.stderr)
    raise SystemExit(2)
