"""Which mocap samples carry no usable time: a backlog stamped on receipt (ROS-free).

Times [s] are the samples' stamps. Drivers such as vrpn_mocap and mocap4r2 stamp a sample
when the companion receives it. After the companion stalled (a busy CPU), the samples
sent meanwhile are read off the socket one after the other: a fraction of a millisecond
apart, each stamped "now", although they were taken over the whole stall. Their stamps
are not their times, and the first of them carries the oldest pose with the newest
stamp: a position a whole stall behind, which reads as a jump, and a difference over a
tenth of a millisecond, which reads as a velocity of tens of metres per second.

:class:`BacklogGuard` learns the source's sample period from the spacing of its stamps
(the median of the first :data:`INIT_INTERVALS` intervals, then an exponentially weighted
mean of the ordinary ones) and refuses:

- a sample stamped less than a quarter period after the one before it (it came in a
  bunch: its time is unknown), and
- the first sample after a gap of more than :data:`GAP_PERIODS` periods (it may be the
  head of a backlog: only the next sample can tell, and it is the cheaper one to use).

With stamps taken at the source a backlog keeps its times and is never bunched; only the
first sample after a long gap (a stall, a lost track) is refused, a period of latency.
"""

from __future__ import annotations

import statistics

#: Intervals whose median gives the first period estimate.
INIT_INTERVALS = 5

#: A gap longer than this many periods ends in a refused sample.
GAP_PERIODS = 3.0

#: A sample this fraction of a period after the previous one came in a bunch.
BUNCH_FRACTION = 0.25

#: Weight of each ordinary interval in the period's running mean.
PERIOD_GAIN = 0.05

#: This many refused gaps in a row mean the period estimate is wrong: learnt again.
RELEARN_GAPS = 5


class BacklogGuard:
    """The period estimate and the two refusals of the module docstring."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        #: The learnt sample period [s] (None until :data:`INIT_INTERVALS` intervals).
        self.period: float | None = None
        self._prev: float | None = None
        self._intervals: list[float] = []
        self._gaps_in_row = 0

    def check(self, t: float) -> str:
        """'' when the sample stamped ``t`` [s] may be used, else why not (a sentence).
        A stamp not after the previous one is left to the caller's own check."""
        prev = self._prev
        if prev is not None and t <= prev:
            return ""
        self._prev = t
        if prev is None:
            return ""
        dt = t - prev
        if self.period is None:
            self._intervals.append(dt)
            if len(self._intervals) >= INIT_INTERVALS:
                self.period = statistics.median(self._intervals)
            return ""
        p = self.period
        if dt < BUNCH_FRACTION * p:
            self._gaps_in_row = 0
            return (f"stamped {dt * 1e3:.2f} ms after the sample before it (source period "
                    f"{p * 1e3:.1f} ms): a backlog stamped on receipt, its time unknown")
        if dt > GAP_PERIODS * p:
            self._gaps_in_row += 1
            if self._gaps_in_row >= RELEARN_GAPS:
                self.period, self._intervals, self._gaps_in_row = None, [], 0
            return (f"first sample after a {dt:.3f} s gap (source period {p * 1e3:.1f} ms): "
                    f"it may head a backlog")
        self._gaps_in_row = 0
        self.period = p + PERIOD_GAIN * (dt - p)
        return ""
