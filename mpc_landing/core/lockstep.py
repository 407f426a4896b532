"""Setpoint pairing and lockstep pacing for a plant that runs on its own sim time (ROS-free).

Two small pieces the sim plant's node needs and that do no physics:

- :class:`SetpointPairer`: the controller sends the attitude and the thrust as two
  messages with one stamp (DESIGN §2). A consumer must never act on half a setpoint, so
  each half waits, keyed by its stamp, until its partner with the *same* stamp arrives.
  Halves that can no longer pair are discarded and counted.
- :class:`LockstepPacer`: sim time as an integer number of steps (nanoseconds, so stamps
  compare exactly and never drift), and the decision when to take the next step: as soon
  as a complete setpoint stamped at (or after) the current sim time has been applied, or
  when a wall-time watchdog expires without one (before arming nobody sends setpoints).

Times: stamps and sim time in integer nanoseconds of sim time; the watchdog's wall time is
passed in by the caller (seconds of any monotonic clock), never read here.
"""

from __future__ import annotations

import collections
from typing import Any

KINDS = ("attitude", "thrust")


class SetpointPairer:
    """Pairs setpoint halves by equal stamp.

    max_pending: halves of one kind held at most; beyond it the oldest is discarded (a
    flood of unpaired halves cannot grow memory).

    Counters: ``paired`` complete pairs returned; ``discarded[kind]`` halves dropped without
    ever pairing (older than a newer complete pair, older than :meth:`expire`'s limit,
    replaced by a same-stamp duplicate, or pushed out by ``max_pending``).
    """

    def __init__(self, max_pending: int = 8) -> None:
        if max_pending < 1:
            raise ValueError(f"max_pending: expected >= 1, got {max_pending}")
        self.max_pending = max_pending
        self._pending: dict[str, dict[int, Any]] = {k: {} for k in KINDS}
        self._last_paired: int | None = None
        self.paired = 0
        self.discarded: collections.Counter = collections.Counter()

    def offer(self, kind: str, stamp_ns: int, half: Any) -> tuple[int, Any, Any] | None:
        """Add one half; return ``(stamp_ns, attitude_half, thrust_half)`` once both are in.

        A half stamped at or before the last complete pair is discarded at once: a pair it
        could still form would be older than a setpoint already handed on.
        """
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
        if self._last_paired is not None and stamp_ns <= self._last_paired:
            self.discarded[kind] += 1
            return None
        other = "thrust" if kind == "attitude" else "attitude"
        partner = self._pending[other].pop(stamp_ns, None)
        if partner is None:
            mine = self._pending[kind]
            if stamp_ns in mine:
                self.discarded[kind] += 1          # same-stamp duplicate: keep the newest
            mine[stamp_ns] = half
            while len(mine) > self.max_pending:
                del mine[min(mine)]
                self.discarded[kind] += 1
            return None
        self._last_paired = stamp_ns
        self.paired += 1
        # Every older half has lost its chance: its pair would be superseded by this one.
        self.expire(stamp_ns)
        att, thr = (half, partner) if kind == "attitude" else (partner, half)
        return stamp_ns, att, thr

    def expire(self, before_ns: int) -> int:
        """Discard every pending half stamped before ``before_ns``; return how many."""
        n = 0
        for kind in KINDS:
            pend = self._pending[kind]
            old = [s for s in pend if s < before_ns]
            for s in old:
                del pend[s]
            if old:
                self.discarded[kind] += len(old)
                n += len(old)
        return n

    def pending(self, kind: str) -> int:
        """Halves of ``kind`` waiting for their partner."""
        return len(self._pending[kind])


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
