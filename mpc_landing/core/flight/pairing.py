"""Setpoint pairing by stamp: a consumer never acts on half a setpoint (ROS-free).

Frames: none (opaque payloads). The controller sends the attitude and the thrust as two
messages with one stamp; each half waits, keyed by its stamp, until its partner with the
*same* stamp arrives. Halves that can no longer pair are discarded and counted. Used by
px4_bridge and sim_plant.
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
