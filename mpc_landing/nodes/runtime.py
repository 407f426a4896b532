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
"""

from __future__ import annotations

import signal
import sys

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


def run_node(node_cls, args=None) -> int:
    """The Jazzy main for any of the package's nodes; returns the process exit code:
    0 after a shutdown request (SIGINT/SIGTERM) or the context ending, 2 on bad parameters
    or a refused command line, 130 when repeated signals cut the cleanup short."""
    name = getattr(node_cls, "NODE_NAME", node_cls.__name__)
    stop = ShutdownRequest().install()
    node = None
    try:
        if not init(name, args):
            return 2
        try:
            if not stop.requested:           # not asked to stop while rclpy started
                node = node_cls()
                executor = SingleThreadedExecutor(context=node.context)
                executor.add_node(node)
                stop.spin(executor)
        except StartupError as exc:
            # Bad parameters: refuse to start, naming the parameter.
            _fatal(name, str(exc))
            return 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            try:
                if node is not None:
                    node.destroy_node()
            finally:
                rclpy.try_shutdown()
    except KeyboardInterrupt:
        return 130                           # forced: cleanup cut short by repeated signals
    finally:
        stop.restore()
    return 0
