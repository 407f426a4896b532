"""Private rclpy contexts, a /clock the test owns, and bounded spinning for node tests.

Node tests never measure wall time (docs/testing.md). The nodes under test run on
``use_sim_time`` and :class:`SimClock` moves their time: each step feeds the inputs stamped
at the new time, publishes ``/clock`` and runs every callback that follows before it returns
(the nodes' timers due at the new time, their outputs reaching the test's subscriptions).
Publishers and subscriptions in one context meet in one DDS participant, which delivers in
the publishing call, so a step is a deterministic unit of work at any machine speed.
Loops are bounded by sim time or by a condition; the wall-clock bound left in
:func:`spin_until` and :func:`settle` only stops a hung test (``HANG_S``), it is never what a
test asserts.
"""

from __future__ import annotations

import contextlib
import re
import signal
import time
import warnings

import rclpy
from rclpy.clock import ClockType
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from mpc_landing.io.mavlink import free_udp_port  # noqa: F401  (re-exported for the tests)

#: Wall-clock hang guard [s]: far beyond what any wait takes on a loaded machine.
HANG_S = 120.0

SIM_TIME = [Parameter("use_sim_time", value=True)]


def default_sigint() -> None:
    """``preexec_fn`` for a child the test sends SIGINT to: SIGINT back to its default
    action (Python then installs KeyboardInterrupt). A suite started in the background by a
    shell without job control inherits SIGINT ignored, which Python keeps: a Ctrl-C test's
    run flew on (docs/testing.md)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def private_context(args=None):
    """An initialised rclpy Context of its own, shut down afterwards."""
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)



@contextlib.contextmanager
def spinning(ctx, *nodes):
    """A SingleThreadedExecutor on ``ctx`` with ``nodes`` added; afterwards it is shut down
    and the nodes destroyed (a recorder's destroy_node closes its bag)."""
    ex = SingleThreadedExecutor(context=ctx)
    for node in nodes:
        ex.add_node(node)
    try:
        yield ex
    finally:
        ex.shutdown()
        for node in nodes:
            node.destroy_node()


def spin_ready(executor: SingleThreadedExecutor, until=None, limit: int = 1_000_000) -> int:
    """Run every callback that is ready now, and the ones they make ready, until a fresh
    wait without timeout finds nothing or ``until()`` holds; returns how many ran. Never
    sleeps. (A graph that answers itself, as a lockstep plant with a controller, runs until
    ``until``.)"""
    ran = timeouts = 0
    while ran < limit:
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            # The first one may only end the batch of an earlier wait; the second comes
            # from a fresh wait that found nothing.
            timeouts += 1
            if timeouts == 2:
                return ran
            continue
        timeouts = 0
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        ran += 1
        if until is not None and until():
            return ran
    raise AssertionError(f"spin_ready: still busy after {limit} callbacks")


def spin_until(executor: SingleThreadedExecutor, condition, timeout_s: float = HANG_S,
               step_s: float = 0.01, between=None) -> bool:
    """Spin once at a time until ``condition()``; ``between()`` runs each turn. For events
    that take no sim time (discovery, a service answer, UDP); ``timeout_s`` [s, wall] is a
    hang guard only."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if between is not None:
            between()
        executor.spin_once(timeout_sec=step_s)
        if condition():
            return True
    return condition()


def settle(executor: SingleThreadedExecutor, condition, what: str) -> None:
    """Spin until ``condition()``; AssertionError naming ``what`` after ``HANG_S`` of wall
    time (a hang, not a slow machine)."""
    if not spin_until(executor, condition, HANG_S, step_s=0.001):
        raise AssertionError(f"hung for {HANG_S:.0f} s waiting for {what}")


def take_over_timer(node, callback):
    """Cancel ``node``'s timer that calls ``callback`` (a bound method of the node, e.g. a
    steady-clock tick): the test calls it itself, at the times it chooses. Returns it."""
    timer = next(t for t in node.timers if t.callback == callback)
    timer.cancel()
    return callback


def ros_timers_idle(node) -> bool:
    """No timer of ``node`` on the node clock (ROS/sim time) is due: every one due at the
    current sim time has fired."""
    return not any(t.is_ready() for t in node.timers
                   if t.clock.clock_type == ClockType.ROS_TIME)


class DrivenWall:
    """The plant's wall clock in the test's hands.

    SimPlant reads the steady clock only through ``_wall()`` (the lockstep watchdog, the
    MAVLink peer and its AUTO.LAND, the real-time factor) and polls the watchdog from a
    steady-clock ``_on_tick`` timer. Both are taken over: ``t`` [s] is the wall time the
    plant sees, and ``tick()`` is that poll, run when the test says.
    """

    def __init__(self, node, t0: float = 1000.0):
        self.t = t0
        node._wall = lambda: self.t
        node._wall0 = node._last_step_wall = t0
        node.pacer.start(t0)
        self.tick = take_over_timer(node, node._on_tick)


class SimClock:
    """The test's ``/clock``: the ``nodes`` (all on ``use_sim_time``) see exactly its time.

    ``helper`` publishes it; ``t_ns`` is the current sim time [ns]. The constructor waits
    until every node subscribes ``/clock`` and sets the start time ``start_s`` [s].
    """

    def __init__(self, executor: SingleThreadedExecutor, helper, nodes, start_s: float = 100.0):
        self.ex, self.nodes = executor, list(nodes)
        self.pub = helper.create_publisher(Clock, "/clock", 10)
        settle(executor, lambda: self.pub.get_subscription_count() >= len(self.nodes),
               f"{len(self.nodes)} /clock subscriptions")
        self.t_ns = int(round(start_s * 1e9))
        self.steps = 0
        self._set(self.t_ns)

    @property
    def t(self) -> float:
        """Current sim time [s]."""
        return self.t_ns * 1e-9

    def _set(self, t_ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.pub.publish(msg)
        self.settle()

    def settle(self) -> None:
        """Run what is ready until every node's clock reads ``t_ns`` and none of their sim
        timers is due."""
        while True:
            spin_ready(self.ex)
            if all(n.get_clock().now().nanoseconds == self.t_ns and ros_timers_idle(n)
                   for n in self.nodes):
                return
            settle(self.ex, lambda: all(n.get_clock().now().nanoseconds == self.t_ns
                                        for n in self.nodes), f"sim time {self.t:.3f} s")

    def step(self, dt_s: float, before=None) -> None:
        """Advance by ``dt_s`` [s]: ``before(t)`` publishes the inputs stamped at the new time
        ``t`` [s], then /clock, then everything that follows runs."""
        self.t_ns += int(round(dt_s * 1e9))
        self.steps += 1
        if before is not None:
            before(self.t)
        self._set(self.t_ns)

    def run(self, sim_s: float, dt_s: float, before=None, until=None) -> bool:
        """Step by ``dt_s`` for at most ``sim_s`` [s] of sim time, or until ``until()``;
        whether ``until`` held (True when there is none)."""
        end_ns = self.t_ns + int(round(sim_s * 1e9))
        while self.t_ns < end_ns:
            if until is not None and until():
                return True
            self.step(dt_s, before)
        return until() if until is not None else True


def assert_clean_exits(log: str, nodes, summary: str | None = None) -> None:
    """Every node in the orchestrator's "exit codes:" line exited 0. The tolerated
    exceptions are the two ends of a hung teardown (the mission was over and the node's DDS
    teardown hung, a known Fast DDS deadlock; ``runtime.TeardownWatchdog``): 3 with the
    watchdog's "teardown hung:" line, and 1 with faulthandler's backstop line ("Timeout
    (0:00:06)!", the hang held the interpreter lock so the watchdog thread could not run)
    and no Python traceback. Each is a warning naming it, never a pass in silence. Any other
    code fails, with the node's last lines."""
    line = summary if summary is not None else [ln for ln in log.splitlines()
                                                if "exit codes:" in ln][-1]
    codes = dict(re.findall(r"(\w+)=(-?\d+)", line.split("exit codes:", 1)[1]))
    for node in nodes:
        assert node in codes, f"{node} missing from {line!r}"
        if codes[node] == "3" and f"[{node}] teardown hung:" in log:
            hung = [ln for ln in log.splitlines() if f"[{node}] teardown hung:" in ln][0]
            warnings.warn(f"{hung} (known Fast DDS teardown deadlock; stacks in the log)")
            continue
        own = [ln for ln in log.splitlines() if ln.startswith(f"[{node}]")]
        backstop = [ln for ln in own if re.fullmatch(rf"\[{node}\] Timeout \(\d+:\d\d:\d\d\)!",
                                                     ln.strip())]
        if (codes[node] == "1" and backstop
                and not any(ln.startswith(f"[{node}] Traceback") for ln in own)):
            warnings.warn(f"{node}: teardown ended by the faulthandler backstop ({backstop[0]}; "
                          f"known Fast DDS teardown deadlock holding the interpreter lock; "
                          f"stacks in the log)")
            continue
        assert codes[node] == "0", (f"{node} exited {codes[node]}: {line}\n{node}'s last "
                                    f"lines:\n" + "\n".join(own[-60:]))
