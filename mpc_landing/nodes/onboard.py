"""onboard: the flight nodes composed in one process on one executor (recommended onboard).

``ros2 run mpc_landing onboard [--px4-bridge] [--executor events|single]
[--transport intra|dds] --ros-args ...``

The same node classes as the separate executables (mocap_bridge, target_estimator,
guidance, mpc_controller and, with ``--px4-bridge``, px4_bridge), each its own rclpy node
with its own name, parameters, topics and diagnostics; only the process and the executor are
shared, so one executor serves every timer and subscription, and (``--transport intra``, the
default) a message between two of them is handed over in the process, not through the
middleware (:mod:`intra`; subscribers outside the process still get every topic). ROS arguments after ``--ros-args`` are global to the process, as
for a component container: ``--params-file`` per node block (``mocap_bridge:``,
``guidance:``, ...; ``/**/node:`` blocks too), ``-r __ns:=/veh1`` for the whole vehicle,
``-r old:=new`` remappings, ``-p`` overrides (given to every node: use the node blocks of a
params file to aim at one node).

Executor: ``events`` (default) is rclpy's ``EventsExecutor`` (``rclpy.experimental``): the
middleware's events wake the callbacks directly, without rebuilding a wait set of every
entity each spin — measured here, the same lockstep mission in one executor took about half
the CPU of the ``SingleThreadedExecutor`` (``mpc-landing bench graph`` prints the
comparison). ``single`` is the ``SingleThreadedExecutor``, for comparison or if the
experimental executor misbehaves.

Separate processes stay the default of ``mpc-landing run`` for debugging (one log, one
crash, one restart per node); ``mpc-landing run --composed`` starts this instead.
"""

from __future__ import annotations

import argparse
import sys

from rclpy.utilities import get_default_context, remove_ros_args

from mpc_landing.nodes import intra
from mpc_landing.nodes.guidance import GuidanceNode
from mpc_landing.nodes.mocap_bridge import MocapBridge
from mpc_landing.nodes.mpc_controller import MpcController
from mpc_landing.nodes.runtime import EXECUTORS, make_executor, run_graph
from mpc_landing.nodes.target_estimator import TargetEstimatorNode
from mpc_landing.nodes.throttle import throttled

#: How messages between the composed nodes travel (``--transport``).
TRANSPORTS = ("intra", "dds")

#: The flight nodes, in start order (producers first).
FLIGHT_NODES = (MocapBridge, TargetEstimatorNode, GuidanceNode, MpcController)


def node_classes(px4_bridge: bool) -> tuple:
    """The node classes of the composed process."""
    if not px4_bridge:
        return FLIGHT_NODES
    from mpc_landing.nodes.px4_bridge import Px4Bridge

    return FLIGHT_NODES + (Px4Bridge,)


def compose(classes, context=None, parameter_overrides=(), per_node=None,
            transport: str = "intra") -> list:
    """Construct every node; on a start-up error, destroy the ones already built and re-raise
    (never a half-started flight graph). ``parameter_overrides`` go to every node (e.g.
    ``use_sim_time``), ``per_node`` maps a node name to overrides of its own parameters.
    ``transport``: ``intra`` delivers the topics published inside the process inside it
    (:mod:`intra`), ``dds`` sends every message through the middleware."""
    if transport not in TRANSPORTS:
        raise ValueError(f"compose: transport {transport!r} is not one of {TRANSPORTS}")
    ctx = context if context is not None else get_default_context()
    bus = intra.enable(ctx) if transport == "intra" else None
    nodes = []
    per_node = per_node or {}
    try:
        for cls in classes:
            own = list(parameter_overrides) + list(per_node.get(cls.NODE_NAME, ()))
            nodes.append(cls(context=context, parameter_overrides=own))
        if bus is not None:
            routes = bus.seal()
            nodes[0].get_logger().info(
                f"in-process delivery of {len(routes)} topics: {', '.join(sorted(routes))}")
        share_tick(nodes, chain=bus is not None)
    except BaseException:
        for n in nodes:
            n.destroy_node()
        intra.disable(ctx)
        raise
    return nodes


def share_tick(nodes, chain: bool = True) -> bool:
    """One tick for target_estimator and guidance when both are composed at the same rate on
    the same clock: the estimator, then guidance, so guidance plans with the estimate of this
    tick (two timers fired in either order, up to a period apart). With mpc_controller
    composed too (``trigger: state``, the same rate), the tick runs right after the
    controller's state step, once its setpoint is out: mocap sample -> controller ->
    estimator -> guidance, all in one callback, so the next sample never waits behind a
    guidance tick and the controller's reference is always one step old (the ROS-free runner
    ticks guidance before the controller; measured, putting the tick before the step here
    added 1.7 ms to the setpoint latency, p50 1.5 -> 3.2 ms). The tick's timer is cancelled
    while states step and restarted by the controller's watchdog (before arming, and when
    the states stop, guidance ticks on it). Fewer wake-ups either way (``mpc-landing bench
    plumbing``: a timer tick costs 124-133 us of CPU here, a received message 335-376).
    True if shared."""
    est = next((n for n in nodes if isinstance(n, TargetEstimatorNode)), None)
    guid = next((n for n in nodes if isinstance(n, GuidanceNode)), None)
    ctl = next((n for n in nodes if isinstance(n, MpcController)), None)
    if est is None or guid is None:
        return False
    rate = guid.params["rate_hz"]

    def in_step(node) -> bool:
        """Same rate and same clock (sim time or not) as guidance."""
        return (node.params["rate_hz"] == rate and node.get_parameter("use_sim_time").value
                == guid.get_parameter("use_sim_time").value)

    if not in_step(est):
        guid.get_logger().info("target_estimator and guidance keep their own timers (rates "
                               "or clocks differ)")
        return False
    est.destroy_timer(est.tick_timer)
    guid.destroy_timer(guid.tick_timer)

    def tick() -> None:
        try:
            est._on_timer()
        except Exception as exc:  # noqa: BLE001 - the guidance tick must still run
            est.counts["callback_error"] += 1
            throttled(est).error(f"estimator tick failed: {type(exc).__name__}: {exc}", 1.0)
        guid._on_timer()

    timer = guid.create_timer(1.0 / rate, tick)
    est.tick_timer = guid.tick_timer = timer
    # Chained only with in-process delivery: every node has this sample's state when the
    # controller steps (it subscribed last); through the middleware guidance's copy may
    # still be on its way.
    chained = chain and ctl is not None and ctl._event_trigger and in_step(ctl)
    if chained:
        def on_state() -> None:
            if not timer.is_canceled():
                timer.cancel()
            guid.counts["ticks_on_state"] += 1
            tick()

        ctl.after_state_step = on_state
        ctl.on_state_watchdog = timer.reset
    guid.get_logger().info(
        f"one {rate:g} Hz tick: target_estimator, then guidance"
        + (", after each mpc_controller state step (on the timer while no state steps)"
           if chained else ""))
    return True


def parse_args(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="onboard", description=__doc__.split("\n")[0])
    p.add_argument("--px4-bridge", action="store_true",
                   help="compose px4_bridge too (hardware and PX4 SITL; not the sim profile)")
    p.add_argument("--executor", choices=EXECUTORS, default="events")
    p.add_argument("--transport", choices=TRANSPORTS, default="intra",
                   help="intra (default): topics published in this process are delivered in "
                        "it, the middleware carries them to everyone outside; dds: every "
                        "message through the middleware (as separate processes)")
    return p.parse_args(argv)


def main(args=None) -> int:
    """Exit codes as for every node (:func:`runtime.run_graph`): 0 after SIGINT/SIGTERM at
    any moment, 2 on bad parameters or arguments, 130 forced, 3 teardown hung."""
    argv = sys.argv if args is None else list(args)
    own = remove_ros_args(args=argv)
    try:
        opts = parse_args(own[1:] if args is None else own)   # sys.argv[0] is the program
    except SystemExit as exc:                 # argparse printed the reason
        return int(exc.code or 0)
    classes = node_classes(opts.px4_bridge)
    return run_graph("onboard", lambda: compose(classes, transport=opts.transport),
                     lambda context: make_executor(opts.executor, context), argv)


if __name__ == "__main__":
    sys.exit(main())
