"""The Jazzy ``main`` shared by every node of the package, and its Ctrl-C handling.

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

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from mpc_landing.nodes.params import StartupError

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
    0 after a shutdown request (SIGINT/SIGTERM) or the context ending, 2 on bad parameters."""
    stop = ShutdownRequest().install()
    node = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            if not stop.requested:           # not asked to stop while rclpy started
                node = node_cls()
                executor = SingleThreadedExecutor(context=node.context)
                executor.add_node(node)
                stop.spin(executor)
        except StartupError as exc:
            # Bad parameters: refuse to start, naming the parameter (DESIGN §8).
            rclpy.logging.get_logger(getattr(node_cls, "NODE_NAME", node_cls.__name__)).fatal(
                str(exc))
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
