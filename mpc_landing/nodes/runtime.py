"""The Jazzy ``main`` shared by every node of the package: start-up checks, Ctrl-C.

Before rclpy parses the command line, :func:`check_ros_args` reads every ``--params-file``
the way the nodes will (``core/flight/params_file.py``): a missing, unreadable, unparsable
or empty file, a block without ``ros__parameters`` or a block naming no node of this
package (a misspelt ``guidanc:``) is one line naming the file and the block, exit code 2,
instead of an rcl traceback or a file silently applying to nobody. Unknown keys and bad
values inside a block that does apply are the node's to refuse (``nodes/params.py``).

rclpy's own signal handler shuts the context down the instant SIGINT arrives, while a timer
callback may be publishing or ``destroy_node`` may still need the graph: the callback then
raises RCLError ("context is invalid") instead of KeyboardInterrupt and the node exits 1,
and the recorder's bag is lost. Here SIGINT and SIGTERM only *request* a shutdown
(:class:`ShutdownRequest`): the spin loop sees the request within ``SPIN_STEP_S``, the node
is destroyed (the recorder closes its bag) while the context is still valid, and only then
is rclpy shut down, so the process exits 0 whenever the signal comes after :func:`run_node`
was entered: during construction, spinning, or destruction. SIGINT is never ignored: the
first ends the process after a clean shutdown, further ones while it cleans up are counted,
and the ``FORCE_AFTER``-th raises KeyboardInterrupt (cleanup cut short). A signal during
interpreter start-up, before ``run_node`` runs, is Python's default KeyboardInterrupt
(nothing is open yet).

Teardown is bounded. Fast DDS can deadlock while a participant is destroyed (timer
unregistration against discovery, eProsima/Fast-DDS#6502 and #6193). Seen here once in CI:
target_estimator outlived SIGINT and SIGTERM until the SIGKILL, where it hung unrecorded;
the stacks below now record it. A blocked C call
runs no Python signal handler, so once the spin loop has ended a :class:`TeardownWatchdog`
gives destruction and ``rclpy`` shutdown ``TEARDOWN_LIMIT_S``: past it the process prints
one line naming the stage that hung and every thread's stack, and exits
``EXIT_TEARDOWN_HUNG`` (3) on its own instead of waiting for a SIGKILL; a C-level
:mod:`faulthandler` timer a little later is the backstop when the hung call holds the
interpreter lock (exit 1, stacks printed). SIGUSR1 prints every thread's stack at any
moment (the orchestrator sends it to a node that outlives the SIGINT grace, before SIGTERM),
so a hang anywhere shows where it is.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.params_file import PACKAGE_NODES, read_params_file
from mpc_landing.nodes.params import StartupError

#: ``--ros-args`` flags that take a value (rcl's arguments.c).
_WITH_VALUE = ("-r", "--remap", "-p", "--param", "--params-file", "-e", "--enclave",
               "--log-level", "--log-config-file", "--log-file-name")


def ros_args(argv) -> tuple[list[str], list[str]]:
    """``(params files, -p overrides)`` given in the ``--ros-args`` sections of ``argv``."""
    files, params = [], []
    inside = False
    tokens = iter(argv)
    for tok in tokens:
        if tok == "--ros-args":
            inside = True
        elif tok == "--":
            inside = False
        elif inside and tok in _WITH_VALUE:
            value = next(tokens, None)
            if value is None:
                break
            if tok == "--params-file":
                files.append(value)
            elif tok in ("-p", "--param"):
                params.append(value)
    return files, params


def check_ros_args(argv) -> None:
    """StartupError naming the file (or override) for what :mod:`runtime` refuses up front."""
    files, params = ros_args(argv)
    for path in files:
        try:
            read_params_file(path)
        except ConfigError as exc:
            raise StartupError(f"params file {exc}") from None
    for item in params:
        name, sep, _ = item.partition(":=")
        if not sep:
            raise StartupError(f"-p {item}: expected name:=value")
        if ":" in name:   # node:name:=value sets one node's parameter
            node = name.split(":", 1)[0].strip("/").split("/")[-1]
            if node not in PACKAGE_NODES and node not in ("*", "**"):
                raise StartupError(f"-p {item}: '{node}' is no node of this package "
                                   f"({', '.join(PACKAGE_NODES)})")


def _fatal(name: str, text: str) -> None:
    rclpy.logging.get_logger(name).fatal(text)


def init(name: str, args=None) -> bool:
    """``rclpy.init(args)`` after :func:`check_ros_args`; False (reported) if either refuses."""
    try:
        check_ros_args(sys.argv if args is None else args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except StartupError as exc:
        _fatal(name, str(exc))
        return False
    except _rclpy.RCLError as exc:
        # What rcl refuses beyond the checks above: its message, first line only.
        _fatal(name, f"command line refused by rcl: {str(exc).splitlines()[0]}")
        return False
    return True


#: Longest wait inside the executor before the shutdown request is looked at [s; wall].
SPIN_STEP_S = 0.1
#: The signal that forces the exit (KeyboardInterrupt) while cleaning up [-].
FORCE_AFTER = 3
_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Longest a node's destruction plus rclpy's shutdown may take once spinning ended [s; wall]:
#: below the orchestrator's SIGTERM grace (5 s), far above a normal teardown (< 0.2 s).
TEARDOWN_LIMIT_S = 4.0
#: The exit code of a process whose teardown hung past ``TEARDOWN_LIMIT_S`` [-].
EXIT_TEARDOWN_HUNG = 3
#: Extra time before the C-level backstop ends a process the watchdog thread could not [s].
_BACKSTOP_EXTRA_S = 2.0


class ShutdownRequest:
    """SIGINT/SIGTERM as a flag the spin loop polls (installed by :meth:`install`, the
    previous handlers put back by :meth:`restore`). ``requested`` is True after the first
    signal; the ``FORCE_AFTER``-th raises KeyboardInterrupt."""

    def __init__(self, force_after: int = FORCE_AFTER):
        self.count = 0
        self.signals: list[int] = []
        self.force_after = int(force_after)
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.count > 0

    def install(self) -> "ShutdownRequest":
        for sig in _SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, _frame) -> None:
        self.count += 1
        self.signals.append(int(signum))
        if self.count >= self.force_after:
            raise KeyboardInterrupt(f"signal {signum} received {self.count} times")

    def spin(self, executor, deadline=None, now=None) -> None:
        """Spin ``executor`` until a shutdown request, the context ending, or ``deadline``
        (compared with ``now()``, both optional)."""
        while not self.requested and executor.context.ok():
            if deadline is not None and now() >= deadline:
                return
            executor.spin_once(timeout_sec=SPIN_STEP_S)


class TeardownWatchdog:
    """Ends the process if teardown hangs: ``stage(name)`` names what runs now, ``done()``
    disarms. Started by ``start()``; a daemon thread plus a faulthandler backstop."""

    def __init__(self, node_name: str, limit_s: float = TEARDOWN_LIMIT_S, stream=None):
        self.node_name = node_name
        self.limit_s = float(limit_s)
        self.stage_name = "teardown"
        self._done = threading.Event()
        self._stream = sys.stderr if stream is None else stream
        self._thread: threading.Thread | None = None
        self._backstop = False

    def start(self) -> "TeardownWatchdog":
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._watch, name="teardown-watchdog",
                                        daemon=True)
        self._thread.start()
        try:
            faulthandler.dump_traceback_later(self.limit_s + _BACKSTOP_EXTRA_S, exit=True,
                                              file=self._stream)
            self._backstop = True
        except (ValueError, OSError, AttributeError):   # no usable stderr (a test's capture)
            self._backstop = False
        return self

    def stage(self, name: str) -> None:
        self.stage_name = name

    def done(self) -> None:
        self._done.set()
        if self._backstop:
            faulthandler.cancel_dump_traceback_later()
            self._backstop = False

    def _watch(self) -> None:
        if self._done.wait(self.limit_s):
            return
        try:
            self._stream.write(f"[{self.node_name}] teardown hung: {self.stage_name} did not "
                               f"return within {self.limit_s:g} s; exiting "
                               f"{EXIT_TEARDOWN_HUNG}. Stacks:\n")
            self._stream.flush()
            faulthandler.dump_traceback(file=self._stream, all_threads=True)
            self._stream.flush()
        finally:
            os._exit(EXIT_TEARDOWN_HUNG)


#: The signal that prints every thread's stack to stderr (C-level: works while blocked).
DUMP_SIGNAL = signal.SIGUSR1


def dump_stacks_on_signal() -> bool:
    """Print every thread's stack on ``DUMP_SIGNAL``; False if this process cannot."""
    try:
        faulthandler.register(DUMP_SIGNAL, file=sys.stderr, all_threads=True)
        return True
    except (ValueError, OSError, AttributeError, RuntimeError):
        return False


#: The executors a node process can spin on (``--executor``; ``events`` the default).
EXECUTORS = ("events", "single")


def make_executor(kind: str, context=None):
    """``events``: rclpy's ``EventsExecutor`` (``rclpy.experimental``; the middleware's
    events wake the callbacks, no wait set rebuilt per spin: about half the CPU of the
    ``SingleThreadedExecutor`` here, ``mpc-landing bench graph`` compares them); ``single``:
    the ``SingleThreadedExecutor``, for comparison or should the experimental one misbehave."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor: {kind!r} is not one of {', '.join(EXECUTORS)}")


def executor_option(argv, default: str = "events") -> str:
    """The ``--executor KIND`` of a node's own (non-ROS) arguments, ``default`` when absent;
    StartupError naming any other argument (nothing is silently ignored)."""
    own, inside = [], False
    for tok in list(argv)[1:]:       # not rclpy's remove_ros_args: it parses the params
        if tok == "--ros-args":      # files (a traceback for a bad one; check_ros_args
            inside = True            # names it in one line)
        elif tok == "--" and inside:
            inside = False
        elif not inside:
            own.append(tok)
    kind = default
    rest = iter(own)
    for tok in rest:
        if tok == "--executor" or tok.startswith("--executor="):
            kind = tok.split("=", 1)[1] if "=" in tok else next(rest, "")
            if kind not in EXECUTORS:
                raise StartupError(f"--executor {kind!r}: expected one of {', '.join(EXECUTORS)}")
        else:
            raise StartupError(f"unknown argument {tok!r} (node arguments: --executor "
                               f"{'|'.join(EXECUTORS)}; ROS arguments go after --ros-args)")
    return kind


def run_node(node_cls, args=None) -> int:
    """The Jazzy main for any of the package's nodes; returns the process exit code:
    0 after a shutdown request (SIGINT/SIGTERM) or the context ending, 2 on bad parameters
    or a refused command line, 130 when repeated signals cut the cleanup short, 3
    (``EXIT_TEARDOWN_HUNG``) when the teardown hung. ``--executor events|single`` before
    ``--ros-args`` picks the executor (:func:`make_executor`); a node class may set
    ``DEFAULT_EXECUTOR`` (sim_plant and the recorder do) and ``EVENTS_EXECUTOR_REFUSED``
    (the recorder: rclpy 7.1's EventsExecutor fails on raw subscriptions, "SystemError: null
    argument to internal routine")."""
    name = getattr(node_cls, "NODE_NAME", node_cls.__name__)
    argv = sys.argv if args is None else list(args)
    try:
        kind = executor_option(argv, getattr(node_cls, "DEFAULT_EXECUTOR", "events"))
        if kind == "events" and getattr(node_cls, "EVENTS_EXECUTOR_REFUSED", False):
            raise StartupError(f"--executor events: {name} cannot run on it (see "
                               f"EVENTS_EXECUTOR_REFUSED); use --executor single")
    except StartupError as exc:
        _fatal(name, str(exc))
        return 2
    return run_graph(name, lambda: [node_cls()],
                     lambda context: make_executor(kind, context), argv,
                     teardown_limit_s=getattr(node_cls, "TEARDOWN_LIMIT_S", TEARDOWN_LIMIT_S))


def settle_garbage_collector() -> float:
    """Collect the start-up's garbage once and freeze what survives (``gc.freeze``: never
    scanned again), so the collector's passes in the loop scan only what the loop allocates.
    A node process holds some 60 000 objects after its imports; a full collection of them
    took 48 ms on an idle machine, and the first one otherwise comes at an arbitrary moment
    of the flight. Returns the collection's duration [s]."""
    t0 = time.perf_counter()
    gc.collect()
    gc.freeze()
    return time.perf_counter() - t0


def run_graph(name: str, build, make_executor, args=None,
              teardown_limit_s: float = TEARDOWN_LIMIT_S) -> int:
    """:func:`run_node` for one or several nodes on one executor (the composed process):
    ``build()`` returns the nodes (constructed after ``rclpy.init``; it destroys what it
    built if it raises), ``make_executor(context)`` the executor. Same exit codes. A node
    class may set ``TEARDOWN_LIMIT_S`` (the recorder does: closing a long bag takes time)."""
    stop = ShutdownRequest().install()
    dumping = dump_stacks_on_signal()
    nodes: list = []
    executor = None
    watchdog = TeardownWatchdog(name, teardown_limit_s)
    try:
        if not init(name, args):
            return 2
        try:
            if not stop.requested:           # not asked to stop while rclpy started
                nodes = list(build())
                executor = make_executor(nodes[0].context)
                for n in nodes:
                    executor.add_node(n)
                settle_garbage_collector()
                stop.spin(executor)
        except StartupError as exc:
            # Bad parameters: refuse to start, naming the parameter.
            _fatal(name, str(exc))
            return 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            watchdog.start()
            try:
                if executor is not None:
                    watchdog.stage("executor shutdown")
                    executor.shutdown()
                for n in nodes:
                    watchdog.stage(f"destroy_node({n.get_name()})")
                    n.destroy_node()
            finally:
                watchdog.stage("rclpy shutdown")
                rclpy.try_shutdown()
                watchdog.done()
    except KeyboardInterrupt:
        return 130                           # forced: cleanup cut short by repeated signals
    finally:
        watchdog.done()
        if dumping:
            faulthandler.unregister(DUMP_SIGNAL)
        stop.restore()
    return 0
