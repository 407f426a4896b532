"""Gatekeeping of incoming samples: what every node checks before using a message.

A sample is rejected (and counted under a reason) when it is non-finite, carries a zero
quaternion, goes back in time against the previous accepted sample of the same stream, or
is stamped in the future beyond a tolerance. Staleness is a separate question asked at use
time (:meth:`InputGuard.fresh`): a sample can be valid when it arrives and stale when the
controller wants it.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from mpc_landing.core.flight.types import PoseSample, TwistSample


def pose_problem(sample: PoseSample) -> str:
    """'' if the pose is usable, else the reason."""
    if not math.isfinite(sample.t):
        return "non_finite_stamp"
    if not (np.all(np.isfinite(sample.position)) and np.all(np.isfinite(sample.orientation))):
        return "non_finite"
    if float(np.dot(sample.orientation, sample.orientation)) < 1e-6:
        return "zero_quaternion"
    return ""


def twist_problem(sample: TwistSample) -> str:
    """'' if the twist is usable, else the reason."""
    if not math.isfinite(sample.t):
        return "non_finite_stamp"
    if not (np.all(np.isfinite(sample.linear)) and np.all(np.isfinite(sample.angular))):
        return "non_finite"
    return ""


class InputGuard:
    """Per-stream acceptance with reason counters.

    future_tolerance_s: how far ahead of the receiver's clock a stamp may be [s] (clock
    offset between machines); a stream's stamps must not decrease.
    """

    def __init__(self, future_tolerance_s: float = 0.05):
        self.future_tolerance_s = future_tolerance_s
        self.rejected: collections.Counter = collections.Counter()
        self.accepted: collections.Counter = collections.Counter()
        self._last_t: dict[str, float] = {}

    def accept(self, stream: str, sample, now: float) -> bool:
        """True if ``sample`` (PoseSample or TwistSample) may be used; counts rejections."""
        problem = pose_problem(sample) if isinstance(sample, PoseSample) else twist_problem(sample)
        if not problem:
            last = self._last_t.get(stream)
            if last is not None and sample.t < last:
                problem = "time_backwards"
            elif sample.t > now + self.future_tolerance_s:
                problem = "future_stamp"
        if problem:
            self.rejected[f"{stream}.{problem}"] += 1
            return False
        self._last_t[stream] = sample.t
        self.accepted[stream] += 1
        return True

    def reset_stream(self, stream: str) -> None:
        """Forget the last stamp of ``stream`` (e.g. after a sim restart)."""
        self._last_t.pop(stream, None)

    @staticmethod
    def fresh(sample_t: float | None, now: float, timeout_s: float) -> bool:
        """True if a sample stamped ``sample_t`` is at most ``timeout_s`` old at ``now``."""
        return sample_t is not None and now - sample_t <= timeout_s


#: The stamp-to-arrival latency a stream may have on top of the arrival timeout [s] unless a
#: node says otherwise. Measured: mocap sample -> setpoint received by another process
#: p99 30 ms (README, bench graph); a loaded 2-core companion (issue 8) delays hops by tens
#: of milliseconds more. 0.25 s is about 8 x the measured pipeline, far below the 1 s
#: after which PX4 itself gives up (COM_OF_LOSS_T).
MAX_LATENCY_S = 0.25

#: Weight of a new latency in the running estimate reported in diagnostics [-] (about the
#: last 20 samples, 0.4 s at 50 Hz).
LATENCY_GAIN = 0.05


class Freshness:
    """Staleness of one input stream judged at its *arrival* on the receiver's clock.

    Each hop asks whether its own input still comes, not how old the mocap sample behind it
    is (0.1 s from the mocap stamp at every hop, in real time, made every stage stale in
    turn): the newest sample must have *arrived* within ``timeout_s`` [s] (the
    stream's period times the missed periods tolerated, plus jitter: 0.1 s at 50 Hz tolerates
    four missed samples), and it must not have been older than ``max_latency_s`` [s] when it
    arrived (the pipeline latency measured upstream, with margin: a backlog after a stall,
    or a clock gone wrong, is stale although it just arrived):
    ``age = max(now - arrival, now - stamp - max_latency_s)``, fresh while
    ``age <= timeout_s``. The measured stamp-to-arrival latency is kept for diagnostics
    (``latency_s`` running mean, ``max_seen_latency_s``). With ``max_latency_s`` = 0 (sim
    time, where the lockstep plant waits for the pipeline) the rule is the stamp's:
    ``now - stamp <= timeout_s``.

    With ``stall_grace`` (the UAV state in the onboard nodes, asked at every tick), the
    node's own stall is not the input's fault: when the receiver has not asked for longer
    than half ``timeout_s`` (its process did not run: a busy CPU), the input gets
    ``timeout_s`` from the moment it runs again to arrive, ``age = min(age, now -
    resumed)``; an input lost before the stall is stale one timeout after it. Without it
    (px4_bridge's setpoints, which PX4 itself times out) the rule is strict.

    Time: ``stamp`` and ``now`` [s] on the node clock (sim time under ``use_sim_time``).
    """

    def __init__(self, timeout_s: float, max_latency_s: float = MAX_LATENCY_S,
                 stall_grace: bool = False):
        if not (timeout_s > 0.0 and max_latency_s >= 0.0):
            raise ValueError(f"Freshness: timeout_s {timeout_s} must be > 0 and max_latency_s "
                             f"{max_latency_s} >= 0")
        self.timeout_s = float(timeout_s)
        self.max_latency_s = float(max_latency_s)
        self.stamp: float | None = None        # newest sample's stamp [s]
        self.arrival: float | None = None      # ... and when it arrived [s]
        self.latency_s: float | None = None    # running stamp-to-arrival latency [s]
        self.max_seen_latency_s = 0.0          # largest single latency seen [s]
        self.stall_grace = bool(stall_grace)
        self._asked: float | None = None       # when the age was last asked for [s]
        self._resumed: float | None = None     # when the receiver ran again after a stall

    def arrived(self, stamp: float, now: float) -> None:
        """A sample stamped ``stamp`` [s] arrived at ``now`` [s]."""
        lat = float(now) - float(stamp)
        self.latency_s = lat if self.latency_s is None else \
            self.latency_s + LATENCY_GAIN * (lat - self.latency_s)
        self.max_seen_latency_s = max(self.max_seen_latency_s, lat)
        self.stamp, self.arrival = float(stamp), float(now)

    def age(self, now: float) -> float:
        """The effective age of the newest sample at ``now`` [s] (inf before the first)."""
        now = float(now)
        if (self.stall_grace and self._asked is not None
                and now - self._asked > 0.5 * self.timeout_s):
            self._resumed = now
        self._asked = now
        if self.arrival is None:
            return math.inf
        age = max(now - self.arrival, now - self.stamp - self.max_latency_s)
        if self._resumed is not None:
            age = min(age, now - self._resumed)
        return age

    def fresh(self, now: float) -> bool:
        """True if a sample arrived and its effective age is at most ``timeout_s``."""
        return self.age(now) <= self.timeout_s

    def reset(self) -> None:
        """Forget the stream (not the latency figures)."""
        self.stamp = self.arrival = None


class AutostartGate:
    """When an autostart may take off: the UAV state fresh at every tick for ``steady_s``
    [s] and the target estimator heard within ``heard_within_s`` [s].

    On the wall clock a graph still starting stalls (processes importing, a late node's
    discovery burst), so the state must first be steady; on sim time the lockstep plant
    waits for the pipeline and a wait would only shift the mission in sim time, so the
    caller passes ``steady_s`` 0 there. Times on the caller's clock [s].
    """

    def __init__(self, steady_s: float, heard_within_s: float):
        if not (steady_s >= 0.0 and heard_within_s > 0.0):
            raise ValueError(f"AutostartGate: steady_s {steady_s} must be >= 0 and "
                             f"heard_within_s {heard_within_s} > 0")
        self.steady_s = float(steady_s)
        self.heard_within_s = float(heard_within_s)
        self._steady_since: float | None = None

    def update(self, now: float, state_fresh: bool, estimator_heard: float | None,
               unheard: str = "") -> str:
        """'' when the take-off may start now, else what it waits for. ``unheard``: the
        outputs nobody listens to yet (e.g. the arm request before the vehicle side has
        matched it: discovery between processes can take seconds), '' when all are heard."""
        if not state_fresh:
            self._steady_since = None
            return "the UAV state is stale"
        if self._steady_since is None:
            self._steady_since = float(now)
        steady = float(now) - self._steady_since
        if steady < self.steady_s:
            return f"the UAV state steady for {steady:.2f} of {self.steady_s:g} s"
        if estimator_heard is None or float(now) - estimator_heard > self.heard_within_s:
            return "the target estimator (target/detected)"
        if unheard:
            return f"a subscriber of {unheard}"
        return ""
