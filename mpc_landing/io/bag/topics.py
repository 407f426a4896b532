"""Topic selection and QoS for recording and playback, and the playback clock.

Topic specs are names, globs or ``name:pkg/msg/Type``; QoS follows rosbag2's rules (record
with the publishers' offered QoS, play back with what the publishers offered).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Iterable, Sequence

from mpc_landing.io.bag.definitions import TYPE_NAME
from mpc_landing.io.bag.metadata import QosProfile

_GLOB = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class TopicSpec:
    """One entry of the recorder's ``topics``: an absolute name or glob pattern (``*`` also
    crosses ``/``), and the type ``pkg/msg/Name`` when given as ``topic:type``."""

    pattern: str
    type: str | None = None

    @property
    def is_pattern(self) -> bool:
        """True for a glob pattern (matched against the discovered topics)."""
        return bool(_GLOB.search(self.pattern))

    def matches(self, name: str) -> bool:
        """True if the absolute topic ``name`` is selected."""
        import fnmatch

        return fnmatch.fnmatchcase(name, self.pattern) if self.is_pattern else name == self.pattern


def absolute_name(name: str, namespace: str = "/") -> str:
    """``name`` made absolute in ``namespace`` (``uav/pose`` in ``/`` -> ``/uav/pose``)."""
    if name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name


def parse_topic_specs(entries: Iterable[str], namespace: str = "/") -> tuple[TopicSpec, ...]:
    """``["uav/pose", "mpc/*", "/clock:rosgraph_msgs/msg/Clock"]`` -> specs with absolute
    names; ValueError naming the entry when it is empty or its type is malformed."""
    out = []
    for entry in entries:
        text = entry.strip()
        name, _, type_name = text.partition(":")
        name, type_name = name.strip(), type_name.strip() or None
        if not name:
            raise ValueError(f"topic entry '{entry}' has no topic name")
        if type_name is not None:
            if not TYPE_NAME.match(type_name) or type_name.count("/") != 2:
                raise ValueError(f"topic entry '{entry}': type '{type_name}' is not pkg/msg/Name")
            if _GLOB.search(name):
                raise ValueError(f"topic entry '{entry}': a pattern cannot carry a type")
        out.append(TopicSpec(absolute_name(name, namespace), type_name))
    return tuple(out)


def recording_qos(offered: Sequence[QosProfile], latched: bool = False,
                  depth: int = 100) -> QosProfile:
    """The subscription QoS that receives from every offering publisher (rosbag2's
    ``adapt_request_to_offers``): reliable only if all offer reliable, transient-local only if
    all offer it. With no publisher known yet: reliable, and transient-local if ``latched``."""
    if offered:
        reliable = all(p.reliability == "reliable" for p in offered)
        transient = all(p.durability == "transient_local" for p in offered)
    else:
        reliable, transient = True, latched
    return QosProfile(history="keep_last", depth=depth,
                      reliability="reliable" if reliable else "best_effort",
                      durability="transient_local" if transient else "volatile")


def qos_incompatible(requested: QosProfile, offers: Sequence[QosProfile]) -> bool:
    """True if some offer cannot match the requested profile (DDS request/offer rules: a
    reliable request needs a reliable offer, a transient-local one a transient-local offer)."""
    return any((requested.reliability == "reliable" and o.reliability == "best_effort")
               or (requested.durability == "transient_local" and o.durability == "volatile")
               for o in offers)


def playback_qos(offered: Sequence[QosProfile]) -> QosProfile:
    """The publisher QoS for replaying a topic (rosbag2's ``adapt_offer_to_recorded_offers``):
    the recorded offer when all publishers agreed on the policies that matter for matching,
    keep-last with the recorded depth (10 when the graph reported none, 1 for a latched
    topic so that a late subscriber gets the current value only); else reliable, volatile,
    keep last 10."""
    if not offered:
        return QosProfile(depth=10)
    ref = offered[0]
    same = all((p.reliability, p.durability, p.deadline_ns, p.liveliness,
                p.liveliness_lease_duration_ns) ==
               (ref.reliability, ref.durability, ref.deadline_ns, ref.liveliness,
                ref.liveliness_lease_duration_ns) for p in offered)
    if not same:
        return QosProfile(depth=10)
    depth = ref.depth if ref.history == "keep_last" and ref.depth > 0 else (
        1 if ref.durability == "transient_local" else 10)
    return replace(ref, history="keep_last", depth=depth)


@dataclass(frozen=True)
class PlaybackClock:
    """Maps bag log time to wall (steady) time for replay at ``rate``.

    start_wall_s: steady time [s] at which the bag's ``start_log_ns`` is replayed; rate:
    playback speed factor (2.0 = twice as fast). Message at log time L is due at
    ``start_wall_s + (L - start_log_ns) * 1e-9 / rate``.
    """

    start_wall_s: float
    start_log_ns: int
    rate: float = 1.0

    def __post_init__(self):
        if not self.rate > 0.0:
            raise ValueError(f"playback rate {self.rate} is not > 0")

    def due_s(self, log_ns: int) -> float:
        """Steady time [s] at which a message logged at ``log_ns`` is published."""
        return self.start_wall_s + (log_ns - self.start_log_ns) * 1e-9 / self.rate

    def bag_time_ns(self, wall_s: float) -> int:
        """The bag (log) time [ns] being replayed at steady time ``wall_s``."""
        return self.start_log_ns + int(round((wall_s - self.start_wall_s) * self.rate * 1e9))
