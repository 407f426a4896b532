"""Lockstep pacing for a plant that runs on its own sim time (ROS-free).

- :class:`LockstepPacer`: sim time as an integer number of steps (nanoseconds, so stamps
  compare exactly and never drift), and the decision when to take the next step: as soon
  as a complete setpoint stamped at (or after) the current sim time has been applied, or
  when a wall-time watchdog expires without one (before arming nobody sends setpoints).

Times: stamps and sim time in integer nanoseconds of sim time; the watchdog's wall time is
passed in by the caller (seconds of any monotonic clock), never read here.
"""

from __future__ import annotations

import collections


class LockstepPacer:
    """When a lockstep plant takes its next step.

    step_ns: sim time per step [ns] (> 0); watchdog_s: wall time [s] after which the plant
    steps without a setpoint (> 0).

    The plant sits at ``t_ns = k * step_ns``. :meth:`setpoint` reports a complete, applied
    setpoint's stamp; :meth:`due` says whether to step now and why ("setpoint" or
    "watchdog"), :meth:`stepped` records the step. ``steps`` counts the steps
    taken by reason (a real-time caller steps for its own reason, e.g. "timer").
    """

    def __init__(self, step_ns: int, watchdog_s: float) -> None:
        if int(step_ns) <= 0:
            raise ValueError(f"step_ns: expected > 0, got {step_ns}")
        if not watchdog_s > 0.0:
            raise ValueError(f"watchdog_s: expected > 0, got {watchdog_s}")
        self.step_ns = int(step_ns)
        self.watchdog_s = float(watchdog_s)
        self.k = 0
        self.steps: collections.Counter = collections.Counter()
        self._ready = False
        self._since: float | None = None

    @property
    def t_ns(self) -> int:
        """Current sim time [ns]."""
        return self.k * self.step_ns

    def start(self, wall_s: float) -> None:
        """The watchdog starts counting at ``wall_s`` [s]."""
        self._since = wall_s

    def setpoint(self, stamp_ns: int) -> None:
        """A complete setpoint stamped ``stamp_ns`` was applied; current or newer -> ready."""
        if stamp_ns >= self.t_ns:
            self._ready = True

    def due(self, wall_s: float) -> str | None:
        """"setpoint", "watchdog" or None (keep waiting) at wall time ``wall_s`` [s]."""
        if self._ready:
            return "setpoint"
        if self._since is None:
            self._since = wall_s
        if wall_s - self._since >= self.watchdog_s:
            return "watchdog"
        return None

    def stepped(self, reason: str, wall_s: float) -> int:
        """Record one step taken for ``reason`` at ``wall_s``; return the new ``t_ns``."""
        self.steps[reason] += 1
        self.k += 1
        self._ready = False
        self._since = wall_s
        return self.t_ns
