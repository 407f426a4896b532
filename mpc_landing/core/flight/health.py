"""What a node's diagnostics level means, ROS-free (the nodes publish it on ``/diagnostics``).

The levels are those of diagnostic_msgs/DiagnosticStatus, as ``diagnostic_aggregator`` and
``rqt_robot_monitor`` read them:

- ``OK``: the node does its job and nothing was skipped since the last report;
- ``WARN``: it does its job, but since the last report inputs were skipped as stale,
  rejected, or a fallback was used (a counter in ``watched`` grew), or ``degraded`` holds;
- ``ERROR``: it cannot do its job (``failed``, e.g. no input at all while armed).

A counter that grew once gives one WARN report, not WARN for ever: ``Health`` remembers the
counts it last reported.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import IntEnum


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels (same numbers)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass
class Report:
    """One DiagnosticStatus, ROS-free: ``what`` becomes the name "<node>: <what>"."""

    what: str
    level: Level
    message: str
    values: dict = field(default_factory=dict)


class Health:
    """Level of one status from the counters that grew since the previous report."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def grown(self, counts: Mapping[str, int]) -> dict[str, int]:
        """The counters of ``counts`` that grew since the previous call, by how much;
        remembers ``counts`` for the next call."""
        out = {k: int(v) - self._last.get(k, 0) for k, v in counts.items()
               if int(v) > self._last.get(k, 0)}
        self._last.update({k: int(v) for k, v in counts.items()})
        return out

    def level(self, watched: Mapping[str, int], *, failed: bool = False,
              degraded: bool = False) -> tuple[Level, dict[str, int]]:
        """(level, grown counters): ERROR if ``failed``, else WARN if ``degraded`` or a
        counter of ``watched`` grew since the previous call, else OK."""
        grown = self.grown(watched)
        if failed:
            return Level.ERROR, grown
        return (Level.WARN if degraded or grown else Level.OK), grown


def prefixed(prefix: str, counts: Mapping[str, int]) -> dict[str, int]:
    """``counts`` with keys ``<prefix>.<key>``, sorted (diagnostic values)."""
    return {f"{prefix}.{k}": v for k, v in sorted(counts.items())}


def since_note(grown: Mapping[str, int]) -> str:
    """"; since last report: a +2, b +1" or "" (appended to a status message)."""
    if not grown:
        return ""
    return "; since last report: " + ", ".join(f"{k} +{v}" for k, v in sorted(grown.items()))


def pick(counts: Mapping[str, int], keys: Iterable[str]) -> dict[str, int]:
    """The entries of ``counts`` named by ``keys`` (missing ones count 0)."""
    return {k: counts.get(k, 0) for k in keys}
