"""Throttled logging for the callbacks that run at the control rate.

rclpy's ``logger.warn(..., throttle_duration_sec=P)`` identifies its call site with
``inspect`` on *every* call, also the ones its filter then suppresses: measured on this
machine, 160-183 us per suppressed call, 0.34-0.36 us here (``scripts/bench_micro.py``). A
node warning once per 20 ms step while it holds a failsafe spent 0.8-0.9 % of a core on
messages it did not print. :func:`throttled` keeps the same behaviour (the first message of a call
site is logged, then at most one per period, on the steady clock) for the cost of one frame
lookup and one dict access.
"""

from __future__ import annotations

import sys
import time

_ATTR = "_mpc_landing_throttled_log"


class ThrottledLogger:
    """Logs one message per call site and period [s] (``period_s``, steady clock)."""

    __slots__ = ("_logger", "_last", "_clock")

    def __init__(self, logger, clock=time.monotonic):
        self._logger = logger
        self._clock = clock
        self._last: dict = {}

    def _ready(self, period_s: float) -> bool:
        caller = sys._getframe(2)
        key = (caller.f_code, caller.f_lasti)
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < period_s:
            return False
        self._last[key] = now
        return True

    # Each severity calls the logger from its own line: rclpy keys a logger's state by the
    # calling line and refuses a second severity from one line ("Logger severity cannot be
    # changed between calls"), so one shared emitting line would break on the second kind.
    def info(self, message: str, period_s: float) -> bool:
        if self._ready(period_s):
            self._logger.info(message)
            return True
        return False

    def warn(self, message: str, period_s: float) -> bool:
        if self._ready(period_s):
            self._logger.warning(message)
            return True
        return False

    def error(self, message: str, period_s: float) -> bool:
        if self._ready(period_s):
            self._logger.error(message)
            return True
        return False


def throttled(node) -> ThrottledLogger:
    """The node's :class:`ThrottledLogger` (made on first use)."""
    log = node.__dict__.get(_ATTR)
    if log is None:
        log = node.__dict__[_ATTR] = ThrottledLogger(node.get_logger())
    return log
