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
