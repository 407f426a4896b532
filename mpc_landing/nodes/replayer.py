"""replayer: republishes a bag with its original timing (``ros2 bag play`` stand-in).

Each stored message is published raw — the CDR bytes as recorded — when it falls due: the
message logged at L [ns] goes out at ``t0 + (L - bag start) / rate`` on the steady clock
(:class:`mpc_landing.io.bag.PlaybackClock`), t0 being the start (after ``delay_s``, or at
:meth:`Replayer.resume` with ``start_paused``). With ``clock``, ``/clock`` carries the bag's
log time: with each message, and every 1/``clock_rate_hz`` in between (never backwards within
a pass); the bag's own ``/clock`` is then not replayed. Publishers offer the recorded QoS
(:func:`mpc_landing.io.bag.playback_qos`), so latched topics are replayed transient local.
Scheduling uses steady time, not the node clock: this node is the source of sim time.
No frames are touched.
"""

from __future__ import annotations

import collections

from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from mpc_landing.io import bag
from mpc_landing.io.bag.node_params import ReplayerParams
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import pipeline_qos
from mpc_landing.nodes.recorder import message_class, qos_to_rclpy
from mpc_landing.nodes.runtime import init

CLOCK_TOPIC = "/clock"
#: Shortest timer wait [ns]: below it the next message is published in the same turn.
_MIN_WAIT_NS = 200_000

class Replayer(Node):
    """Bag messages -> raw publishers, on the bag's schedule scaled by ``rate``."""

    NODE_NAME = "replayer"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, _ = declare(self, ReplayerParams)
        if not self.params["bag"]:
            raise StartupError("parameter 'bag': no bag given")
        try:
            self.bag = bag.open_bag(self.params["bag"])
        except bag.BagError as exc:
            raise StartupError(f"parameter 'bag': {exc}") from None
        md = self.bag.metadata
        in_bag = {t.name: t for t in md.topics}
        wanted = [bag.absolute_name(n, self.get_namespace()) for n in self.params["topics"]]
        missing = [n for n in wanted if n not in in_bag]
        if missing:
            raise StartupError(f"parameter 'topics': {', '.join(missing)} not in the bag "
                               f"(it has {', '.join(sorted(in_bag))})")
        selected = wanted or list(in_bag)
        if self.params["clock"] and CLOCK_TOPIC in selected:
            selected.remove(CLOCK_TOPIC)    # /clock comes from the log times instead
        self.topics = tuple(selected)
        self._pubs = {}
        for name in self.topics:
            t = in_bag[name]
            try:
                cls = message_class(t.type)
            except ImportError as exc:
                raise StartupError(f"bag topic {name}: {exc}") from None
            self._pubs[name] = self.create_publisher(cls, name,
                                                     qos_to_rclpy(bag.playback_qos(
                                                         t.offered_qos_profiles)))
        self._pub_clock = (self.create_publisher(ClockMsg, CLOCK_TOPIC, pipeline_qos())
                           if self.params["clock"] else None)
        self.counts: collections.Counter = collections.Counter()
        self.done = False
        self.passes = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._playback: bag.PlaybackClock | None = None
        self._iter = None
        self._next: bag.BagMessage | None = None
        self._last_clock_ns = -1
        self._timer = self.create_timer(1.0, self._pump, clock=self._steady, autostart=False)
        self._clock_timer = None
        if self._pub_clock is not None:
            self._clock_timer = self.create_timer(1.0 / self.params["clock_rate_hz"],
                                                  self._tick_clock, clock=self._steady,
                                                  autostart=False)
        self.get_logger().info(
            f"bag {self.params['bag']}: {md.message_count} messages over "
            f"{md.duration_ns * 1e-9:.3f} s; replaying {len(self.topics)} topics at rate "
            f"{self.params['rate']}" + (" with /clock" if self._pub_clock else ""))
        if not self.params["start_paused"]:
            self.resume(self.params["delay_s"])

    def _now_s(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    # --- control ----------------------------------------------------------------------

    @property
    def playing(self) -> bool:
        """True between the start and the end of playback."""
        return self._playback is not None and not self.done

    def resume(self, delay_s: float = 0.0) -> None:
        """Start playback ``delay_s`` [s] from now (no-op once started)."""
        if self._playback is not None or self.done:
            return
        self._start_pass(self._now_s() + max(delay_s, 0.0))

    def _start_pass(self, start_wall_s: float) -> None:
        md = self.bag.metadata
        self._playback = bag.PlaybackClock(start_wall_s, md.starting_time_ns, self.params["rate"])
        self._iter = bag.iter_messages(self.bag, self.topics)
        self._last_clock_ns = -1
        self.passes += 1
        self._advance()
        self._arm(start_wall_s - self._now_s())
        if self._clock_timer is not None:
            self._clock_timer.reset()

    def _arm(self, wait_s: float) -> None:
        self._timer.timer_period_ns = max(int(wait_s * 1e9), _MIN_WAIT_NS)
        self._timer.reset()

    def _advance(self) -> None:
        try:
            self._next = next(self._iter, None)
        except bag.BagError as exc:
            self.get_logger().error(f"stopping playback: {exc}")
            self._next = None

    # --- the schedule ------------------------------------------------------------------

    def _pump(self) -> None:
        if not self.playing:
            self._timer.cancel()
            return
        horizon = self._now_s() + _MIN_WAIT_NS * 1e-9
        while self._next is not None and self._playback.due_s(self._next.log_time_ns) <= horizon:
            self._publish(self._next)
            self._advance()
        if self._next is None:
            self._end_of_pass()
            return
        self._arm(self._playback.due_s(self._next.log_time_ns) - self._now_s())

    def _publish(self, m: bag.BagMessage) -> None:
        if self._pub_clock is not None:
            self._publish_clock(m.log_time_ns)
        self._pubs[m.topic].publish(m.data)
        self.counts[m.topic] += 1

    def _publish_clock(self, t_ns: int) -> None:
        if t_ns <= self._last_clock_ns:
            return
        self._last_clock_ns = t_ns
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 10**9)
        self._pub_clock.publish(msg)
        self.counts[CLOCK_TOPIC] += 1

    def _tick_clock(self) -> None:
        if not self.playing:
            return
        t = self._playback.bag_time_ns(self._now_s())
        if self._next is not None:
            t = min(t, self._next.log_time_ns)     # the pending message sets the clock itself
        t = min(t, self.bag.metadata.end_time_ns)
        if t >= self.bag.metadata.starting_time_ns:
            self._publish_clock(t)

    def _end_of_pass(self) -> None:
        if self.params["loop"] and sum(self.counts.values()) > 0:
            self._start_pass(self._now_s())
            return
        self.done = True
        self._timer.cancel()
        if self._clock_timer is not None:
            self._clock_timer.cancel()
        self.get_logger().info(f"playback finished: {sum(self.counts.values())} messages "
                               f"({', '.join(f'{k} {v}' for k, v in sorted(self.counts.items()))})")


def spin_until_done(node: Replayer, executor, timeout_s: float | None = None) -> None:
    """Spin ``executor`` until the replayer has finished (or ``timeout_s`` [s; wall])."""
    import time

    import rclpy

    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while rclpy.ok(context=node.context) and not node.done and (
            deadline is None or time.monotonic() < deadline):
        executor.spin_once(timeout_sec=0.1)


def _run(overrides=None, args=None) -> tuple[int, Replayer | None]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    if not init(Replayer.NODE_NAME, args):
        return 2, None
    node = None
    try:
        node = Replayer(parameter_overrides=overrides or [])
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        spin_until_done(node, ex)
    except StartupError as exc:
        rclpy.logging.get_logger(Replayer.NODE_NAME).fatal(str(exc))
        return 2, None
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0, node


def run_cli(args) -> int:
    """``mpc-landing replay BAG``: play the bag once (or ``--loop`` until Ctrl-C)."""
    import sys

    from rclpy.parameter import Parameter

    overrides = [Parameter("bag", value=str(args.bag)), Parameter("rate", value=float(args.rate)),
                 Parameter("clock", value=bool(args.clock)),
                 Parameter("loop", value=bool(args.loop)),
                 Parameter("delay_s", value=float(args.delay))]
    if args.topic:
        overrides.append(Parameter("topics", value=list(args.topic)))
    try:
        bag.open_bag(args.bag)      # a bad bag is one line on stderr, before ROS starts
    except bag.BagError as exc:
        print(f"mpc-landing replay: error: {exc}", file=sys.stderr)
        return 2
    code, node = _run(overrides)
    if node is not None:
        print(f"replayed {sum(node.counts.values())} messages: "
              + ", ".join(f"{k} {v}" for k, v in sorted(node.counts.items())))
    return code


def main(args=None) -> int:
    """``ros2 run mpc_landing replayer --ros-args -p bag:=DIR``; exits at the end of the bag."""
    return _run(args=args)[0]


if __name__ == "__main__":
    raise SystemExit(main())
