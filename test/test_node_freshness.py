"""Real-time freshness in the nodes (issue 8): guidance and mpc_controller on the system
clock (no sim time) judge their inputs by arrival. The test drives the nodes' time itself:
``_now`` (the only clock the node code reads) is replaced by the test's ``t``, and the input
callbacks and the 50 Hz tick are called directly at chosen times, so nothing depends on the
machine's speed. Inputs stamped 0.15 s before their arrival (a loaded pipeline; the old rule,
0.1 s from the stamp, skipped every tick) are used; a stall of more than stale_timeout_s in
the arrivals is stale; a sample older than max_latency_s when it arrives is stale."""

import numpy as np
from rclpy.parameter import Parameter
from ros_helpers import private_context

from mpc_landing.core.flight.types import PoseSample, TwistSample
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.guidance import GuidanceNode
from mpc_landing.nodes.mpc_controller import MpcController

LATENCY = 0.15
DT = 0.02
Q = np.array([1.0, 0.0, 0.0, 0.0])


class Clock:
    def __init__(self, t0=1000.0):
        self.t = t0

    def __call__(self):
        return self.t


def _feed_state(node, clock, t_stamp, z=1.0):
    pose = conv.pose_to_msg(PoseSample(t_stamp, np.array([0.0, 0.0, z]), Q), "map")
    twist = conv.twist_to_msg(TwistSample(t_stamp, np.zeros(3), np.zeros(3)), "map")
    node._on_pose(pose)
    node._on_twist(twist)


def test_guidance_publishes_from_late_but_arriving_inputs_and_stops_on_a_stall():
    with private_context() as ctx:
        node = GuidanceNode(context=ctx)
        clock = Clock()
        node._now = clock
        try:
            for k in range(50):                            # 1 s: every sample 0.15 s late
                clock.t = 1000.0 + k * DT
                _feed_state(node, clock, clock.t - LATENCY, z=0.0)
                clock.t += 0.01                            # the timer's phase
                node._tick()
            assert node.counts["skipped_stale"] == 0, node.counts
            assert node.counts["published"] == 50
            assert abs(node.pose_fresh.latency_s - LATENCY) < 1e-6
            # The input stalls (the node keeps ticking): no arrival for 0.11 s -> stale, no
            # reference, the failsafe. (A stall of the node's own is excused: its state
            # gets a timeout from when it runs again; test_freshness.py.)
            for _ in range(5):
                clock.t += DT
                node._tick()
            assert node.counts["skipped_stale"] == 1 and node.counts["published"] == 54
            # A backlog sample 0.4 s late (> max_latency_s 0.25) is stale on arrival.
            _feed_state(node, clock, clock.t - 0.4, z=0.0)
            node._tick()
            assert node.counts["skipped_stale"] == 2
        finally:
            node.destroy_node()


def test_mpc_controller_trusts_a_late_but_arriving_state_and_reference():
    with private_context() as ctx:
        # trigger timer: the test calls _tick itself (the state-triggered steps are
        # test_node_mpc_controller's).
        node = MpcController(context=ctx, parameter_overrides=[
            Parameter("trigger", value="timer")])
        clock = Clock()
        node._now = clock
        node._armed = True
        try:
            actions = []
            for k in range(50):
                clock.t = 1000.0 + k * DT
                stamp = clock.t - LATENCY
                _feed_state(node, clock, stamp)
                ref_pose, ref_twist, _ = conv.reference_to_msgs(
                    _reference(stamp), "map", 0.0)
                node._on_ref_pose(ref_pose)
                node._on_ref_twist(ref_twist)
                clock.t += 0.01
                node._tick()
                actions.append(node.safe.action.value)
            assert set(actions) == {"NOMINAL"}, actions
            assert node.safe.monitor.verdict.trusted
            assert node.counts["published"] == 50
            # The state stops arriving (the node keeps ticking): stale after 0.1 s since its
            # arrival -> the failsafe.
            for _ in range(5):
                clock.t += DT
                node._tick()
            assert not node.safe.monitor.verdict.trusted
            assert "stale" in node.safe.monitor.verdict.reason
        finally:
            node.destroy_node()


def _reference(t):
    from mpc_landing.core.flight.types import Reference
    return Reference(t, np.array([0.0, 0.0, 1.0]), np.zeros(3))
