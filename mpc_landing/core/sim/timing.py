"""The companion computer's timing: how mocap samples reach the onboard code, and when that
code does not run at all (ROS-free).

Frames: times [s] of sim time. A scenario's ``timing:`` block (:class:`TimingConfig`,
docs/scenarios.md) and the timing faults of :mod:`mpc_landing.core.evaluation.fault_injection`
both act through :class:`Delivery`, the companion's receive queue between the simulated
cameras and the mocap bridge:

- each sample arrives ``mocap_delay_s`` plus a uniform ``[0, mocap_jitter_s]`` after it was
  taken, never before the sample ahead of it (one socket, first in first out);
- stamped at the source (a driver that carries the camera's time: NatNet, camera-time
  drivers) the sample keeps its time; stamped on receipt (vrpn_mocap, mocap4r2) it carries
  its arrival time, so the stamps take the delivery's jitter;
- in a stall (a busy CPU: ``stall_rate_hz`` stalls of ``stall_s`` each, at random times, or a
  fault's window) no onboard code runs and nothing is received; what was sent meanwhile
  arrives at the stall's end in one backlog, spaced 0.1 ms apart.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.config import ConfigError, check_range
from mpc_landing.core.flight.types import PoseSample

STAMPS = ("source", "receipt")

#: Arrivals this close after a tick [s] are received at it (the simulator's clock sums
#: float periods: a sample taken "at" the tick can carry a stamp 1e-12 s after it).
TICK_TOLERANCE_S = 1e-6

#: Spacing of the samples of a backlog as they are read off the socket [s].
BACKLOG_SPACING_S = 1e-4


@dataclass(frozen=True)
class TimingConfig:
    """The companion's timing (see the module docstring): mocap_stamp "source" or "receipt";
    mocap_delay_s, mocap_jitter_s [s]; stall_rate_hz [1/s], stall_s [s]."""

    mocap_stamp: str = "source"
    mocap_delay_s: float = 0.0
    mocap_jitter_s: float = 0.0
    stall_rate_hz: float = 0.0
    stall_s: float = 0.0

    def __post_init__(self) -> None:
        if self.mocap_stamp not in STAMPS:
            raise ConfigError(f"mocap_stamp: expected one of {', '.join(STAMPS)}, got "
                              f"{self.mocap_stamp!r}")
        check_range("mocap_delay_s", self.mocap_delay_s, 0.0, 1.0)
        check_range("mocap_jitter_s", self.mocap_jitter_s, 0.0, 1.0)
        check_range("stall_rate_hz", self.stall_rate_hz, 0.0, 10.0)
        check_range("stall_s", self.stall_s, 0.0, 5.0)
        if self.stall_rate_hz > 0.0 and self.stall_s <= 0.0:
            raise ConfigError(f"stall_s: stalls at {self.stall_rate_hz:g} Hz need a length > 0")


def stall_windows(cfg: TimingConfig, t_end: float, rng: np.random.Generator
                  ) -> list[tuple[float, float]]:
    """The random stalls of ``cfg`` up to ``t_end`` [s]: (start, end) pairs, in order, a
    Poisson process of rate ``stall_rate_hz`` over the time the companion runs."""
    out: list[tuple[float, float]] = []
    if cfg.stall_rate_hz <= 0.0:
        return out
    t = 0.0
    while True:
        t += float(rng.exponential(1.0 / cfg.stall_rate_hz))
        if t >= t_end:
            return out
        out.append((t, t + cfg.stall_s))
        t += cfg.stall_s


class Delivery:
    """The receive queue of one run. cfg: :class:`TimingConfig`; windows: the stalls
    [(start, end) s]; rng: the jitter's random stream."""

    def __init__(self, cfg: TimingConfig, windows=(), rng: np.random.Generator | None = None):
        self.cfg = cfg
        self._starts = [float(a) for a, _ in windows]
        self._ends = [float(b) for _, b in windows]
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._queue: list[tuple[float, str, PoseSample]] = []
        self._last: dict[str, float] = {}      # newest arrival per body [s]
        self._stamp: dict[str, float] = {}     # newest receipt stamp per body [s]
        #: Samples delivered in a backlog (after a stall), for the report.
        self.backlogged = 0

    def stall_end(self, t: float) -> float | None:
        """The end of the stall ``t`` [s] is in (None: the companion runs)."""
        i = bisect.bisect_right(self._starts, t) - 1
        if i >= 0 and t < self._ends[i]:
            return self._ends[i]
        return None

    def stalled(self, t: float, extra=()) -> bool:
        """The onboard code does not run at ``t`` [s] (a random stall, or one of ``extra``:
        a fault's (start, end) windows)."""
        return self.stall_end(t) is not None or any(a <= t < b for a, b in extra)

    def push(self, body: str, pose: PoseSample, jitter_s: float = 0.0,
             hold_until: float | None = None) -> None:
        """A sample taken at ``pose.t`` [s] for ``body``; ``jitter_s``: a fault's extra
        jitter [s]; ``hold_until``: a fault's stall end [s] (None: none)."""
        cfg = self.cfg
        jitter = cfg.mocap_jitter_s + float(jitter_s)
        arrival = float(pose.t) + cfg.mocap_delay_s
        if jitter > 0.0:
            arrival += float(self._rng.uniform(0.0, jitter))
        end = self.stall_end(arrival)
        if hold_until is not None and arrival < hold_until:
            end = max(end or 0.0, hold_until)
        if end is not None:
            arrival = end
            self.backlogged += 1
        arrival = max(arrival, self._last.get(body, -math.inf))
        self._last[body] = arrival
        self._queue.append((arrival, body, pose))

    def pop(self, t: float, receipt: bool = False) -> list[tuple[str, PoseSample]]:
        """(body, sample) of every sample arrived by ``t`` [s], in arrival order; stamped
        with the arrival time when the driver stamps on receipt (``mocap_stamp`` or
        ``receipt``, a fault's)."""
        ready = [q for q in self._queue if q[0] <= t + TICK_TOLERANCE_S]
        if not ready:
            return []
        self._queue = [q for q in self._queue if q[0] > t + TICK_TOLERANCE_S]
        ready.sort(key=lambda q: q[0])
        stamp_receipt = receipt or self.cfg.mocap_stamp == "receipt"
        out = []
        for arrival, body, pose in ready:
            if stamp_receipt:
                # Read off the socket one after the other: a backlog's stamps BACKLOG_SPACING_S
                # apart.
                stamp = max(arrival, self._stamp.get(body, -math.inf) + BACKLOG_SPACING_S)
                self._stamp[body] = stamp
                pose = PoseSample(stamp, pose.position, pose.orientation)
            out.append((body, pose))
        return out
