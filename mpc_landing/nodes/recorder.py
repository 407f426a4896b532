"""recorder: records topics into a rosbag2-compatible MCAP bag (``ros2 bag record`` stand-in).

Subscribes raw (``raw=True``), so every message is stored as the CDR bytes it arrived in,
with log time = receive time on the node clock [ns] (sim time when ``use_sim_time``; messages
that arrive before sim time has started are held, up to ``queue_size``, and logged at the first
clock reading rather than at t = 0: a latched sample comes once and may match before /clock).
Each topic's first message is logged (``first message on /topic``).
``topics`` lists absolute or relative names, glob patterns matched against the graph every
``discovery_period_s`` (types discovered with ``get_topic_names_and_types``), or
``topic:pkg/msg/Type`` pairs subscribed at once. The subscription QoS follows the
publishers' offers as rosbag2 does; a topic in ``latched_topics`` with no publisher yet is
subscribed transient local. The bag folder, its ``<name>_0.mcap`` and ``metadata.yaml`` are
laid out by :mod:`mpc_landing.io.bag`; ``metadata.yaml`` is written when the node is destroyed
(Ctrl-C or ``destroy_node``). No frames are touched.

Nothing lost on Ctrl-C: :func:`runtime.run_node` (and ``mpc-landing record``) turn SIGINT into
a shutdown request, so :meth:`Recorder.close` runs while the context is still valid and
finishes the MCAP (summary, rosbag2 metadata record) and ``metadata.yaml``; close itself needs
no ROS call (the publishers' offered QoS are cached at every discovery), so even a topic that
never had a message is listed with its publishers' QoS. The open chunk is written out every
``flush_period_s``, so even a SIGKILL loses at most that much.

Writing is off the callback thread: a subscription callback only stamps the message and puts
it in a bounded queue (``queue_size``); one writer thread serialises every MCAP access
(messages, new topics, flushes), so a slow disk or a chunk being compressed never delays the
executor and the subscriptions' queues (``depth``, 1 s at 100 Hz by default) do not
overflow. Dropped messages are counted and reported at close (log, ``mpc-landing record``'s
summary, and the MCAP metadata record ``mpc_landing.recorder``): before the first /clock (sim
time; those held beyond ``queue_size``, or all held if it never comes), lost between the
publisher and the recorder (gaps in the publication sequence number of a topic with one
publisher: a full subscription queue, a lossy link), a full writer queue, failed writes, and
messages after close.
"""

from __future__ import annotations

import collections
import functools
import importlib
import sys
import threading
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from mpc_landing.io import bag
from mpc_landing.io.bag.node_params import RecorderParams
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled

# --- ROS <-> bag conversions (shared with the replayer) -----------------------------------


def message_class(type_name: str):
    """The message class of ``pkg/msg/Name``; ImportError naming the type when missing."""
    parts = type_name.split("/")
    if len(parts) != 3:
        raise ImportError(f"message type '{type_name}' is not pkg/msg/Name")
    pkg, ns, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    except (ImportError, AttributeError):
        raise ImportError(f"message type '{type_name}' is not installed "
                          f"(no {pkg}.{ns}.{name})") from None


def _ns(d: Duration) -> int:
    return min(int(d.nanoseconds), bag.INFINITE_NS)


def qos_from_rclpy(q: QoSProfile) -> bag.QosProfile:
    """An rclpy profile (e.g. a publisher's, from the graph) in the bag's form."""
    return bag.QosProfile(
        history=HistoryPolicy(q.history).short_key, depth=int(q.depth),
        reliability=ReliabilityPolicy(q.reliability).short_key,
        durability=DurabilityPolicy(q.durability).short_key,
        deadline_ns=_ns(q.deadline), lifespan_ns=_ns(q.lifespan),
        liveliness=LivelinessPolicy(q.liveliness).short_key,
        liveliness_lease_duration_ns=_ns(q.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


def qos_to_rclpy(p: bag.QosProfile) -> QoSProfile:
    """The bag's profile as an rclpy profile; infinite or unset durations left at default."""
    q = QoSProfile(history=HistoryPolicy.get_from_short_key(p.history),
                   depth=max(int(p.depth), 1),
                   reliability=ReliabilityPolicy.get_from_short_key(p.reliability),
                   durability=DurabilityPolicy.get_from_short_key(p.durability),
                   liveliness=LivelinessPolicy.get_from_short_key(p.liveliness),
                   avoid_ros_namespace_conventions=p.avoid_ros_namespace_conventions)
    for attr, ns in (("deadline", p.deadline_ns), ("lifespan", p.lifespan_ns),
                     ("liveliness_lease_duration", p.liveliness_lease_duration_ns)):
        if 0 < ns < bag.INFINITE_NS:
            setattr(q, attr, Duration(nanoseconds=ns))
    return q


class Recorder(Node):
    """Raw subscriptions -> :class:`mpc_landing.io.bag.BagWriter`."""

    NODE_NAME = "recorder"
    #: Closing a long bag (summary, metadata.yaml) may take seconds on a slow disk [s].
    TEARDOWN_LIMIT_S = 30.0
    #: rclpy 7.1's EventsExecutor cannot take raw (serialized) messages: SystemError.
    DEFAULT_EXECUTOR = "single"
    EVENTS_EXECUTOR_REFUSED = True

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, _ = declare(self, RecorderParams)
        ns = self.get_namespace()
        try:
            self.specs = bag.parse_topic_specs(self.params["topics"], ns)
        except ValueError as exc:
            raise StartupError(f"parameter 'topics': {exc}") from None
        if not self.specs:
            raise StartupError("parameter 'topics': nothing to record")
        self.latched = {bag.absolute_name(n, ns) for n in self.params["latched_topics"]}
        out = self.params["out"] or bag.default_bag_name()
        try:
            self.writer = bag.BagWriter(out, compression=self.params["compression"],
                                        library="mpc_landing recorder")
        except bag.BagError as exc:
            raise StartupError(str(exc)) from None
        self.counts: collections.Counter = collections.Counter()
        self._subs: dict[str, tuple[str, object, bag.QosProfile]] = {}  # topic: type, sub, qos
        self._skipped: dict[str, str] = {}                                # topic: why not
        self._type_hash: dict[str, str] = {}
        self._offered: dict[str, list[bag.QosProfile]] = {}   # topic: publishers' QoS (cache)
        self._seq: dict[str, int] = {}                          # topic: last publication seq
        self._closed_metadata: bag.BagMetadata | None = None
        # The writer thread's queue: ("msg", topic, data, log_ns, pub_ns, seq, offers) or
        # ("flush",); guarded by _cv. offers: the publishers' QoS when the topic is new.
        self._queue: collections.deque = collections.deque()
        self._cv = threading.Condition()
        self._stopping = False
        self._writer_thread = threading.Thread(target=self._write_loop, daemon=True,
                                               name="recorder-writer")
        self._writer_thread.start()
        self._announced: set[str] = set()       # topics whose first message went to the queue
        self._before_clock: list[tuple[str, bytes, dict]] = []  # (topic, data, info) held
        self._discover()
        # Steady time: with use_sim_time, discovery must run before the first /clock.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.params["discovery_period_s"], self._discover, clock=steady)
        if self.params["flush_period_s"] > 0.0:
            self.create_timer(self.params["flush_period_s"], self._flush, clock=steady)
        self.get_logger().info(f"recording to {self.writer.folder}: "
                               f"{', '.join(s.pattern for s in self.specs)}")

    # --- discovery ---------------------------------------------------------------------

    def _discover(self) -> None:
        self._release_held()
        graph = dict(self.get_topic_names_and_types())
        for spec in self.specs:
            if spec.type is not None:
                wanted = {spec.pattern: spec.type}
            else:
                wanted = {n: t[0] for n, t in graph.items() if spec.matches(n) and t}
                for n in wanted:
                    if len(graph[n]) > 1 and n not in self._subs:
                        self.get_logger().warn(f"{n} has several types {graph[n]}; "
                                               f"recording {graph[n][0]}")
            for name, type_name in wanted.items():
                if name not in self._subs and name not in self._skipped:
                    self._subscribe(name, type_name)
        for name, (type_name, sub, qos) in list(self._subs.items()):
            offers = self._offers(name)
            if bag.qos_incompatible(qos, offers):
                # Subscribed before its publishers were known ('topic:type'), and they offer
                # less than asked (best effort, volatile): subscribe again to match them.
                self.destroy_subscription(sub)
                del self._subs[name]
                self._subscribe(name, type_name)

    def _offers(self, name: str) -> list[bag.QosProfile]:
        """The publishers' offered QoS from the graph, cached for :meth:`close`; the cached
        ones if the graph cannot be asked (context going down)."""
        try:
            infos = self.get_publishers_info_by_topic(name)
        except Exception:       # RCLError / InvalidHandle while shutting down
            return self._offered.get(name, [])
        for e in infos:
            if e.topic_type_hash.version > 0:
                self._type_hash[name] = str(e.topic_type_hash)
        offers = [qos_from_rclpy(e.qos_profile) for e in infos]
        if offers or name not in self._offered:
            before = self._offered.get(name)
            self._offered[name] = offers
            if name in self._subs and (before is None or len(before) != len(offers)):
                # The publishers' QoS may be known a discovery period after the topic's
                # name: say when they are (what the bag will list for the topic).
                self.get_logger().info(
                    f"{name}: {len(offers)} publisher(s) offering "
                    f"{', '.join(sorted({q.durability for q in offers}))}")
        return offers

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            cls = message_class(type_name)
            bag.message_definition(type_name)
        except (ImportError, bag.BagError) as exc:
            self._skipped[name] = str(exc)
            self.get_logger().error(f"not recording {name}: {exc}")
            return
        qos = bag.recording_qos(self._offers(name), name in self.latched, self.params["depth"])
        sub = self.create_subscription(cls, name, functools.partial(self._on_message, name),
                                       qos_to_rclpy(qos), raw=True)
        self._subs[name] = (type_name, sub, qos)
        self.get_logger().info(f"subscribed {name} [{type_name}] {qos.reliability}, "
                               f"{qos.durability}; {len(self._offered.get(name, []))} "
                               f"publisher(s) known")

    # --- messages ------------------------------------------------------------------------

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        """The callback: stamp and enqueue; the writer thread does the I/O."""
        if self._stopping or self.writer.closed:
            self.counts["dropped_after_close"] += 1
            return
        self._count_gap(topic, info.get("publication_sequence_number"))
        now_ns = self.get_clock().now().nanoseconds
        if now_ns <= 0:
            # use_sim_time before the first /clock: a t = 0 log time would corrupt the span,
            # and dropping would lose a latched message for good (a transient-local sample
            # comes once, and may match before /clock does). Held, and logged at the first
            # clock reading; beyond the queue's size, dropped and counted.
            if len(self._before_clock) >= self.params["queue_size"]:
                self.counts["dropped_before_clock"] += 1
                throttled(self).warn("sim time not started: dropping messages", 5.0)
            else:
                self._before_clock.append((topic, data, info))
            return
        self._release_held(now_ns)
        self._enqueue(topic, data, info, now_ns)

    def _release_held(self, now_ns: int | None = None) -> None:
        """Queue the messages held before sim time started, logged at ``now_ns`` (the clock's
        first reading; also from the discovery timer and at close, so a quiet topic's held
        latched sample is not left waiting for another message)."""
        if not self._before_clock:
            return
        if now_ns is None:
            now_ns = self.get_clock().now().nanoseconds
        if now_ns <= 0:
            return
        held, self._before_clock = self._before_clock, []
        for args in held:
            self._enqueue(*args, now_ns)

    def _enqueue(self, topic: str, data: bytes, info: dict, now_ns: int) -> None:
        offers = None
        if topic not in self._announced:
            offers = self._offers(topic)        # a graph query: here, not in the thread
            self._announced.add(topic)
        # As rosbag2: publish time = the publisher's source timestamp when rmw gives one.
        item = ("msg", topic, data, now_ns, info.get("source_timestamp") or now_ns,
                info.get("publication_sequence_number") or 0, offers)
        with self._cv:
            if len(self._queue) >= self.params["queue_size"]:
                self.counts["dropped_queue_full"] += 1
                throttled(self).error("writer queue full: dropping messages", 1.0)
                if offers is not None:
                    self._announced.discard(topic)
                return
            self._queue.append(item)
            self._cv.notify()
        if offers is not None:
            self.get_logger().info(f"first message on {topic}")

    def _write_loop(self) -> None:
        """The writer thread: every MCAP access while recording, in queue order."""
        while True:
            with self._cv:
                while not self._queue and not self._stopping:
                    self._cv.wait()
                if not self._queue:              # stopping and drained
                    return
                item = self._queue.popleft()
            if item[0] == "flush":
                self._flush_now()
            else:
                self._write(*item[1:])

    def _write(self, topic, data, log_ns, pub_ns, seq, offers) -> None:
        try:
            if not self.writer.has_topic(topic):
                self.writer.add_topic(topic, self._subs[topic][0],
                                      offers if offers is not None else
                                      self._offered.get(topic, []),
                                      self._type_hash.get(topic, ""))
            self.writer.write(topic, data, log_ns, pub_ns, seq)
            self.counts["recorded"] += 1
        except (bag.BagError, OSError, ValueError, KeyError) as exc:
            self.counts["write_failed"] += 1
            throttled(self).error(f"{topic}: not recorded: {exc}", 1.0)

    def _stop_writer(self) -> None:
        """Let the thread write out what is queued, then end it."""
        with self._cv:
            self._stopping = True
            self._cv.notify()
        self._writer_thread.join()

    def _count_gap(self, topic: str, seq) -> None:
        """Messages lost before the recorder took them: a jump in the publication sequence
        number, counted only while the topic has one publisher (the number is per writer)."""
        if not seq:
            return
        last = self._seq.get(topic)
        self._seq[topic] = int(seq)
        if last is not None and int(seq) > last + 1 and len(self._offered.get(topic, ())) == 1:
            self.counts["dropped_in_transport"] += int(seq) - last - 1

    def _flush(self) -> None:
        """The flush timer: the writer thread flushes, after what is queued before it."""
        with self._cv:
            if not self._stopping:
                self._queue.append(("flush",))
                self._cv.notify()

    def _flush_now(self) -> None:
        try:
            self.writer.flush()
        except (bag.BagError, OSError) as exc:
            self.counts["flush_failed"] += 1
            throttled(self).error(f"bag flush: {exc}", 5.0)

    @property
    def dropped(self) -> dict[str, int]:
        """Dropped messages by reason (zeros included)."""
        return {k: int(self.counts[k]) for k in ("dropped_before_clock", "dropped_in_transport",
                                                 "dropped_queue_full", "write_failed",
                                                 "dropped_after_close")}

    # --- shutdown ------------------------------------------------------------------------

    @property
    def subscribed(self) -> dict[str, str]:
        """``{topic: type}`` of every topic being recorded."""
        return {n: t for n, (t, _, _) in self._subs.items()}

    def close(self) -> bag.BagMetadata | None:
        """Finish the bag (MCAP summary, metadata.yaml); idempotent, needs no ROS call. Topics
        subscribed but silent are listed with count 0 and their publishers' QoS, as rosbag2
        does; dropped messages are logged and stored in the MCAP metadata record
        ``mpc_landing.recorder``."""
        if self._closed_metadata is not None:
            return self._closed_metadata
        self._release_held()                    # the node clock reads after a shutdown too
        if self._before_clock:                  # sim time never started: nothing to log at
            self.counts["dropped_before_clock"] += len(self._before_clock)
            self._before_clock = []
        self._stop_writer()                     # everything queued is in the MCAP now
        try:
            alive = self.context.ok()
        except Exception:
            alive = False
        # After the context is gone the node logger's /rosout publisher is gone with it.
        logger = self.get_logger() if alive else rclpy.logging.get_logger(
            f"mpc_landing.{self.NODE_NAME}")
        for name, (type_name, _, _) in self._subs.items():
            try:
                offers = self._offers(name) if alive else self._offered.get(name, [])
                if not self.writer.has_topic(name):
                    self.writer.add_topic(name, type_name, offers, self._type_hash.get(name, ""))
                elif offers:
                    self.writer.update_qos(name, offers)
            except bag.BagError as exc:
                logger.error(f"{name}: {exc}")
        t0 = time.monotonic()
        dropped = self.dropped
        md = self.writer.close(extra_metadata={"mpc_landing.recorder": {
            f"dropped.{k}": str(v) for k, v in dropped.items()}})
        self._closed_metadata = md
        total = sum(dropped.values())
        logger.info(
            f"wrote {self.writer.folder}: {md.message_count} messages on {len(md.topics)} "
            f"topics over {md.duration_ns * 1e-9:.3f} s (closed in "
            f"{(time.monotonic() - t0) * 1e3:.0f} ms); dropped {total}"
            + (" (" + ", ".join(f"{k} {v}" for k, v in dropped.items() if v) + ")" if total else ""))
        return md

    def destroy_node(self):
        try:
            self.close()
        finally:
            super().destroy_node()


def run_cli(args) -> int:
    """``mpc-landing record``: record until Ctrl-C (SIGINT/SIGTERM) or ``--duration`` [s; wall
    time]; the bag is closed valid either way (:class:`runtime.ShutdownRequest`)."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from mpc_landing.nodes.runtime import ShutdownRequest

    overrides = [Parameter("out", value=args.out)]
    if args.topic:
        overrides.append(Parameter("topics", value=list(args.topic)))
    if args.use_sim_time:
        overrides.append(Parameter("use_sim_time", value=True))
    stop = ShutdownRequest().install()
    node = None
    try:
        rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
        try:
            if not stop.requested:
                node = Recorder(parameter_overrides=overrides)
                ex = SingleThreadedExecutor(context=node.context)
                ex.add_node(node)
                deadline = None if args.duration is None else time.monotonic() + args.duration
                stop.spin(ex, deadline, time.monotonic)
        except StartupError as exc:
            print(f"mpc-landing record: error: {exc}", file=sys.stderr)
            return 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            try:
                if node is not None:
                    md = node.close()
                    node.destroy_node()
                    dropped = node.dropped
                    print(f"{node.writer.folder}: {md.message_count} messages, "
                          + ", ".join(f"{t.name} {t.message_count}" for t in md.topics)
                          + f"; dropped {sum(dropped.values())}"
                          + "".join(f", {k} {v}" for k, v in dropped.items() if v), flush=True)
            finally:
                rclpy.try_shutdown()
    except KeyboardInterrupt:
        return 130
    finally:
        stop.restore()
    return 0


def main(args=None) -> int:
    return run_node(Recorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
