"""In-process delivery between the composed flight nodes (what rclcpp's intra-process
communication does for a component container; rclpy has none).

In ``onboard`` (one process, one executor) every message between two of its nodes used to
cross the middleware: serialised, written to Fast DDS, woken in the listener thread, handed
to the executor, taken and deserialised, once per hop and per subscriber. Measured with
``mpc-landing bench graph``, that plumbing, not the computation, was the cost of the
composed graph, and the three hops mocap -> ``uav/*`` -> setpoint -> px4_bridge were most of
its latency.

With a bus (:func:`enable` on the context before the nodes are built, :meth:`Bus.seal` once
they all are; :func:`onboard.compose` does both), a topic that has a publisher *inside* the
process is delivered inside it:

- the publisher hands the message object to every in-process subscriber's callback, in the
  publishing callback (no copy, no executor round trip; the callbacks only read messages);
- the in-process subscriptions' middleware readers are destroyed at :meth:`Bus.seal`, so a
  message is never delivered twice;
- the middleware still carries the topic to subscribers outside the process (the recorder,
  ``ros2 topic echo``, a ground station): a volatile publisher writes to it while it has a
  matched subscriber, a latched (transient-local) one always, so late joiners get the last
  sample as before;
- a latched publisher's last message reaches the in-process subscribers at the seal, as
  transient-local durability would have delivered it.

Only pairs the middleware would have matched go in-process: the same message type and
compatible QoS (a best-effort publisher never feeds a reliable subscription, a volatile one
never a transient-local subscription); anything else stays on the middleware. A topic with an
in-process publisher is heard only from it: a second publisher of, say, ``uav/pose`` outside
the process is not delivered to the composed nodes (one vehicle, one publisher per topic).
Topics published outside the process (``mocap/*``,
``/clock``, ``px4/state`` from a separate bridge) stay on the middleware. Subscriptions
created after the seal stay on the middleware too, and the publisher writes to it for them.

Nodes take part by deriving from :class:`IntraNode` (instead of ``rclpy.node.Node``); with no
bus on their context (separate processes, tests) it changes nothing.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

#: The attribute of an rclpy Context that holds its bus (a context's nodes share one).
_ATTR = "_mpc_landing_intra_bus"


def enable(context) -> "Bus":
    """Give ``context`` a bus (idempotent); nodes built on it afterwards take part."""
    bus = getattr(context, _ATTR, None)
    if bus is None:
        bus = Bus()
        setattr(context, _ATTR, bus)
    return bus


def disable(context) -> None:
    """Forget the bus of ``context``: nodes built afterwards use the middleware only."""
    if getattr(context, _ATTR, None) is not None:
        setattr(context, _ATTR, None)


def bus_of(context) -> "Bus | None":
    return getattr(context, _ATTR, None)


def _compatible(pub_qos, sub_qos) -> bool:
    """Would the middleware match this publisher with this subscription (reliability and
    durability, the policies the flight graph uses)?"""
    if (pub_qos.reliability == ReliabilityPolicy.BEST_EFFORT
            and sub_qos.reliability == ReliabilityPolicy.RELIABLE):
        return False
    if (pub_qos.durability == DurabilityPolicy.VOLATILE
            and sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL):
        return False
    return True


class IntraPublisher:
    """A publisher that delivers to the in-process subscriptions of its topic directly and
    to the middleware for everyone else. Every other attribute is the rclpy publisher's."""

    __slots__ = ("_pub", "msg_type", "qos", "_targets", "_latched", "_last", "delivered",
                 "written")

    def __init__(self, pub, msg_type, qos):
        self._pub = pub
        self.msg_type = msg_type
        self.qos = qos
        self._targets: tuple = ()
        self._latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self._last = None
        #: Messages handed to in-process callbacks / written to the middleware.
        self.delivered = 0
        self.written = 0

    @property
    def topic_name(self) -> str:
        return self._pub.topic_name

    @property
    def handle(self):
        return self._pub.handle

    def __getattr__(self, name):
        return getattr(self._pub, name)

    def get_subscription_count(self) -> int:
        """Subscribers in the process (fed directly) and outside it (the middleware's)."""
        return len(self._targets) + self._pub.get_subscription_count()

    def publish(self, msg) -> None:
        if self._latched:
            self._last = msg
        for callback in self._targets:
            callback(msg)
            self.delivered += 1
        if self._latched or not self._targets or self._pub.get_subscription_count() > 0:
            self._pub.publish(msg)
            self.written += 1


class _Sub:
    __slots__ = ("node", "msg_type", "topic", "callback", "qos", "dds")

    def __init__(self, node, msg_type, topic, callback, qos, dds):
        self.node, self.msg_type, self.topic = node, msg_type, topic
        self.callback, self.qos, self.dds = callback, qos, dds


class Bus:
    """The in-process routes of one context's nodes (see the module docstring)."""

    def __init__(self):
        self._pubs: dict[str, list[IntraPublisher]] = {}
        self._subs: dict[str, list[_Sub]] = {}
        self.sealed = False
        #: topic -> number of in-process subscriptions fed directly (after the seal).
        self.routes: dict[str, int] = {}

    def add_publisher(self, pub: IntraPublisher) -> None:
        self._pubs.setdefault(pub.topic_name, []).append(pub)

    def add_subscription(self, sub: _Sub) -> None:
        if not self.sealed:
            self._subs.setdefault(sub.topic, []).append(sub)

    def seal(self) -> dict[str, int]:
        """Route every in-process pair the middleware would have matched; returns
        ``routes``. Idempotent."""
        if self.sealed:
            return self.routes
        self.sealed = True
        for topic, subs in self._subs.items():
            pubs = self._pubs.get(topic, [])
            if not pubs:
                continue
            for sub in subs:
                feeders = [p for p in pubs
                           if p.msg_type is sub.msg_type and _compatible(p.qos, sub.qos)]
                if len(feeders) != len(pubs):
                    continue        # a pair the middleware would not match: leave it there
                sub.node.destroy_subscription(sub.dds)
                sub.dds = None
                for p in feeders:
                    p._targets = p._targets + (sub.callback,)
                self.routes[topic] = self.routes.get(topic, 0) + 1
        # Transient-local durability: what a latched publisher already said reaches the
        # subscriptions that now hear it in-process.
        for topic in self.routes:
            for p in self._pubs[topic]:
                if p._last is not None:
                    for callback in p._targets:
                        callback(p._last)
        return self.routes

    def counts(self) -> dict[str, tuple[int, int]]:
        """topic -> (messages delivered in-process, messages written to the middleware)."""
        return {topic: (sum(p.delivered for p in pubs), sum(p.written for p in pubs))
                for topic, pubs in self._pubs.items()}


class IntraNode(Node):
    """``rclpy.node.Node`` whose publishers and subscriptions join the context's bus when it
    has one (:func:`enable`); otherwise exactly ``Node``."""

    def now_s(self) -> float:
        """The node clock [s] (sim time when ``use_sim_time``), as ``get_clock().now()``
        without building an ``rclpy.time.Time`` per call (0.6 instead of 2.2 us here, ``scripts/bench_micro.py``; the
        flight nodes read it several times per sample)."""
        return self.get_clock().handle.get_now().nanoseconds * 1e-9

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        bus = bus_of(self.context)
        if bus is None:
            return pub
        wrapped = IntraPublisher(pub, msg_type, pub.qos_profile)
        bus.add_publisher(wrapped)
        return wrapped

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        sub = super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        bus = bus_of(self.context)
        if bus is not None and not kwargs.get("raw", False):
            bus.add_subscription(_Sub(self, msg_type, sub.topic_name, callback,
                                      sub.qos_profile, sub))
        return sub

    def destroy_publisher(self, publisher) -> bool:
        if isinstance(publisher, IntraPublisher):
            publisher._targets = ()
            publisher = publisher._pub
        return super().destroy_publisher(publisher)
