"""Private rclpy contexts and bounded spinning for node tests (the rclpy tests' idiom)."""

from __future__ import annotations

import contextlib
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor


@contextlib.contextmanager
def private_context(args=None):
    """An initialised rclpy Context of its own, shut down afterwards."""
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor: SingleThreadedExecutor, condition, timeout_s: float, step_s: float = 0.01,
               between=None) -> bool:
    """Spin once at a time until ``condition()`` or the deadline; ``between()`` runs each turn."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if between is not None:
            between()
        executor.spin_once(timeout_sec=step_s)
        if condition():
            return True
    return condition()
