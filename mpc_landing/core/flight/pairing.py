"""Pairing by stamp: a consumer never acts on part of a message set (ROS-free).

Frames: none (opaque payloads). A producer sends one datum as N messages with one stamp
(the controller's attitude + thrust, the estimator's target pose + twist + accel); each part
waits, keyed by its stamp, until every other part with the *same* stamp has arrived. Parts
that can no longer complete are discarded and counted. :class:`StampPairer` does it for any
named parts; :class:`SetpointPairer` is its attitude + thrust case (px4_bridge, sim_plant);
the guidance node reassembles the target estimate with it.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence
from typing import Any

KINDS = ("attitude", "thrust")


class StampPairer:
    """Joins the parts named ``parts`` by equal stamp [ns].

    max_pending: parts of one name held at most; beyond it the oldest is discarded (a flood
    of incomplete sets cannot grow memory).

    Counters: ``paired`` complete sets returned; ``discarded[part]`` parts dropped without
    ever completing (older than a newer complete set, older than :meth:`expire`'s limit,
    replaced by a same-stamp duplicate, or pushed out by ``max_pending``).
    """

    def __init__(self, parts: Sequence[str], max_pending: int = 8) -> None:
        parts = tuple(parts)
        if len(parts) < 2 or len(set(parts)) != len(parts):
            raise ValueError(f"parts: expected >= 2 distinct names, got {parts}")
        if max_pending < 1:
            raise ValueError(f"max_pending: expected >= 1, got {max_pending}")
        self.parts = parts
        self.max_pending = max_pending
        self._pending: dict[str, dict[int, Any]] = {k: {} for k in parts}
        self._last_paired: int | None = None
        self.paired = 0
        self.discarded: collections.Counter = collections.Counter()

    def offer(self, part: str, stamp_ns: int, payload: Any) -> tuple | None:
        """Add one part; return ``(stamp_ns, payload_1, ..., payload_N)`` (in the order of
        ``parts``) once every part of that stamp is in.

        A part stamped at or before the last complete set is discarded at once: a set it
        could still form would be older than one already handed on.
        """
        if part not in self._pending:
            raise ValueError(f"part: expected one of {self.parts}, got {part!r}")
        if self._last_paired is not None and stamp_ns <= self._last_paired:
            self.discarded[part] += 1
            return None
        mine = self._pending[part]
        if stamp_ns in mine:
            self.discarded[part] += 1              # same-stamp duplicate: keep the newest
        mine[stamp_ns] = payload
        if not all(stamp_ns in self._pending[k] for k in self.parts):
            while len(mine) > self.max_pending:
                del mine[min(mine)]
                self.discarded[part] += 1
            return None
        out = tuple(self._pending[k].pop(stamp_ns) for k in self.parts)
        self._last_paired = stamp_ns
        self.paired += 1
        # Every older part has lost its chance: its set would be superseded by this one.
        self.expire(stamp_ns)
        return (stamp_ns, *out)

    def expire(self, before_ns: int) -> int:
        """Discard every pending part stamped before ``before_ns``; return how many."""
        n = 0
        for part in self.parts:
            pend = self._pending[part]
            old = [s for s in pend if s < before_ns]
            for s in old:
                del pend[s]
            if old:
                self.discarded[part] += len(old)
                n += len(old)
        return n

    def pending(self, part: str) -> int:
        """Parts named ``part`` waiting for the others."""
        return len(self._pending[part])


class SetpointPairer(StampPairer):
    """Attitude + thrust halves of a setpoint: ``offer`` returns ``(stamp_ns, attitude,
    thrust)``."""

    def __init__(self, max_pending: int = 8) -> None:
        super().__init__(KINDS, max_pending)
