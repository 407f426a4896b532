"""In-process delivery between composed nodes (mpc_landing.nodes.intra): each message once,
in the publishing call, the middleware still serving subscribers outside, latched state at
the seal, pairs the middleware would not match left on it."""

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import private_context, spin_until
from std_msgs.msg import Int32, String

from mpc_landing.nodes import intra, onboard
from mpc_landing.nodes.intra import IntraNode, IntraPublisher
from mpc_landing.nodes.qos import latched_qos, pipeline_qos


class Talker(IntraNode):
    def __init__(self, context):
        super().__init__("talker", context=context)
        self.pub = self.create_publisher(Int32, "numbers", pipeline_qos())
        self.pub_state = self.create_publisher(String, "state", latched_qos())
        self.pub_state.publish(String(data="ready"))        # before anyone listens


class Listener(IntraNode):
    def __init__(self, context, name="listener", qos=None):
        super().__init__(name, context=context)
        self.got, self.state = [], []
        self.create_subscription(Int32, "numbers", lambda m: self.got.append(m.data),
                                 qos or pipeline_qos())
        self.create_subscription(String, "state", lambda m: self.state.append(m.data),
                                 latched_qos())


def _msg(i):
    return Int32(data=i)


def test_composed_pair_is_delivered_once_in_the_publishing_call():
    with private_context() as ctx:
        bus = intra.enable(ctx)
        talker, listener = Talker(ctx), Listener(ctx)
        outside = rclpy.create_node("outside", context=ctx)      # a plain node: middleware
        seen_outside = []
        outside.create_subscription(Int32, "numbers", lambda m: seen_outside.append(m.data),
                                    pipeline_qos())
        routes = bus.seal()
        assert routes == {"/numbers": 1, "/state": 1}
        assert isinstance(talker.pub, IntraPublisher)
        # The latched state said before the seal arrives at the seal (transient local).
        assert listener.state == ["ready"]
        ex = SingleThreadedExecutor(context=ctx)
        for n in (talker, listener, outside):
            ex.add_node(n)
        try:
            # The outside subscriber is matched over the middleware before the count below.
            assert spin_until(ex, lambda: talker.pub._pub.get_subscription_count() == 1)
            for i in range(5):
                talker.pub.publish(_msg(i))
                assert listener.got == list(range(i + 1))    # in the call, no spin needed
            assert spin_until(ex, lambda: len(seen_outside) == 5)
            ex.spin_once(timeout_sec=0.05)
            assert listener.got == [0, 1, 2, 3, 4]            # never twice
            assert seen_outside == [0, 1, 2, 3, 4]
            assert talker.pub.delivered == 5 and talker.pub.written == 5
            # Both listeners count: the one in the process and the one outside.
            assert talker.pub.get_subscription_count() == 2
        finally:
            ex.shutdown()
            for n in (talker, listener, outside):
                n.destroy_node()


def test_volatile_topic_without_outside_subscriber_skips_the_middleware():
    with private_context() as ctx:
        bus = intra.enable(ctx)
        talker, listener = Talker(ctx), Listener(ctx)
        bus.seal()
        for i in range(3):
            talker.pub.publish(_msg(i))
        talker.pub_state.publish(String(data="flying"))
        assert listener.got == [0, 1, 2] and listener.state == ["ready", "flying"]
        assert talker.pub.written == 0                          # nobody outside listens
        # A latched topic is always written, so a late joiner outside gets the last state.
        assert talker.pub_state.written == 2
        assert bus.counts()["/numbers"] == (3, 0)
        late = rclpy.create_node("late", context=ctx)
        got = []
        late.create_subscription(String, "state", lambda m: got.append(m.data), latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(late)
        try:
            assert spin_until(ex, lambda: got)
            assert got == ["flying"]
        finally:
            ex.shutdown()
            for n in (talker, listener, late):
                n.destroy_node()


def test_pair_the_middleware_would_not_match_stays_on_it():
    # A best-effort publisher never feeds a reliable subscription over DDS: not in-process
    # either (the composed graph must behave as the separate processes do).
    reliable = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)

    class BestEffortTalker(IntraNode):
        def __init__(self, context):
            super().__init__("be_talker", context=context)
            self.pub = self.create_publisher(Int32, "numbers", best_effort)

    with private_context() as ctx:
        bus = intra.enable(ctx)
        talker, listener = BestEffortTalker(ctx), Listener(ctx, qos=reliable)
        assert "/numbers" not in bus.seal()
        talker.pub.publish(_msg(7))
        assert listener.got == []
        assert talker.pub.written == 1                          # to the middleware, as ever
        talker.destroy_node()
        listener.destroy_node()


def test_without_a_bus_nodes_are_plain_rclpy_nodes():
    with private_context() as ctx:
        talker = Talker(ctx)
        try:
            assert intra.bus_of(ctx) is None
            assert not isinstance(talker.pub, IntraPublisher)
        finally:
            talker.destroy_node()


def test_compose_refuses_an_unknown_transport():
    with pytest.raises(ValueError, match="transport 'shm' is not one of"):
        onboard.compose(onboard.FLIGHT_NODES, transport="shm")


def test_subscription_after_the_seal_is_served_by_the_middleware():
    with private_context() as ctx:
        bus = intra.enable(ctx)
        talker = Talker(ctx)
        bus.seal()
        late = Listener(ctx, name="late_listener")           # an IntraNode, after the seal
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(late)
        try:
            assert spin_until(ex, lambda: talker.pub._pub.get_subscription_count() == 1)
            talker.pub.publish(_msg(3))
            assert spin_until(ex, lambda: late.got == [3])
            assert talker.pub.written == 1
        finally:
            ex.shutdown()
            talker.destroy_node()
            late.destroy_node()
