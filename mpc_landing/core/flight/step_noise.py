"""How far a mocap sample's step scatters about the predicted move, learnt in flight (ROS-free).

Frames: step residuals [m; map], velocities [m/s; map]; time only from arguments.

The state monitor judges each position sample by its step: the move since the previous
sample minus the move its predictor made over the same interval. Without a fault that
residual scatters for three reasons:

- the measurement noise of the two samples: ``2 sigma_p^2`` per axis, in every direction;
- the error of their stamps: a sample stamped ``delta`` late (a driver that stamps on
  receipt, on a busy companion) sits ``v delta`` behind along the velocity, so
  ``2 sigma_t^2 |v|^2`` along the track only;
- the predictor's model error over the interval, small over one period.

:class:`StepNoise` learns the first two from the steps the monitor accepted: an
exponentially weighted mean over about :data:`WINDOW` samples (a running mean
with the prior as :data:`PRIOR_SAMPLES` samples until then) of the cross-track scatter
(the noise) and of the along-track excess over it at speed (the stamps), each sample's
contribution clipped at :data:`CLIP` standard deviations so that one outlier cannot widen
it, and only once :data:`LAG` later steps were accepted too, so that a fault's first steps
do not. A step is then tested with the chi-square of its along- and cross-track parts
(3 degrees of freedom); a jump is a step beyond :data:`SIGMAS` standard deviations.
The monitor keeps its fixed per-period gate as the floor: a quiet mocap's
learnt gate stays under it.
"""

from __future__ import annotations

import collections
import math

#: Samples the learnt scatter averages over (2 s at 50 Hz).
WINDOW = 100.0

#: The prior is worth this many samples: the first steps learn fast from it.
PRIOR_SAMPLES = 10.0

#: A step is learnt from only once this many later samples were accepted too: the first
#: steps of a fault that grows (an impact, a drifting calibration) are still pending when
#: it is caught, and are dropped (:meth:`StepNoise.forget_pending`).
LAG = 5

#: A learning sample's contribution is clipped at this many standard deviations.
CLIP = 3.0

#: The gate [standard deviations]: chi-square 25 on 3 degrees of freedom, once in about
#: 6.5e4 Gaussian samples; a jump needs two samples in a row beyond it (the monitor's
#: confirmation), once in about 4e9 (a 60 s flight at 50 Hz has 3000 samples).
SIGMAS = 5.0

#: Below this speed [m/s] the along-track direction is not defined well enough to learn
#: the stamps' error from it.
MIN_SPEED = 0.3

#: The largest stamp error [s] the gate allows for: a stamp further off than this is a
#: stall, which the stale rule catches.
STAMP_SD_MAX = 0.1


class StepNoise:
    """The learnt per-axis step scatter. position_noise_m: the prior of the measurement
    noise [m] (learnt from there, up or down)."""

    def __init__(self, position_noise_m: float):
        self.noise_var = 2.0 * float(position_noise_m) ** 2   # 2 sigma_p^2 [m^2]
        self.stamp_var = 0.0               # 2 sigma_t^2 [s^2]
        self._n = PRIOR_SAMPLES            # the samples behind noise_var (to WINDOW)
        self._pending: collections.deque = collections.deque()

    @property
    def position_sd(self) -> float:
        """The learnt measurement noise sigma_p [m]."""
        return math.sqrt(self.noise_var / 2.0)

    @property
    def stamp_sd(self) -> float:
        """The learnt stamp error sigma_t [s]."""
        return math.sqrt(self.stamp_var / 2.0)

    def _split(self, r, v) -> tuple[float, float, float]:
        """(along-track part squared, cross-track part squared [m^2], |v| [m/s])."""
        r2 = sum(float(x) ** 2 for x in r)
        speed = math.sqrt(sum(float(x) ** 2 for x in v))
        if speed < 1e-6:
            return 0.0, r2, 0.0
        ra = sum(float(r[i]) * float(v[i]) for i in range(3)) / speed
        return ra * ra, max(r2 - ra * ra, 0.0), speed

    def _variances(self, speed: float, scale: float) -> tuple[float, float]:
        cross = max(scale * self.noise_var, 1e-12)
        return cross, cross + scale * self.stamp_var * speed * speed

    def gate(self, r, v, scale: float = 1.0) -> float:
        """The gate [m] in the direction of the residual ``r`` (3,) [m] for a vehicle at
        ``v`` (3,) [m/s]: the step length at which its
        chi-square reaches ``SIGMAS^2``. ``scale``: the residual's variance in units of
        a step's (3 for a deviation from the line through two earlier samples)."""
        a2, c2, speed = self._split(r, v)
        cross, along = self._variances(speed, scale)
        r2 = a2 + c2
        if r2 <= 0.0:
            return SIGMAS * math.sqrt(cross)
        return SIGMAS * math.sqrt(r2 / (a2 / along + c2 / cross))

    def accept(self, r, v) -> None:
        """An accepted step's residual ``r`` (3,) [m] at velocity ``v`` (3,) [m/s]: learnt
        from once :data:`LAG` later steps were accepted too."""
        self._pending.append((tuple(float(x) for x in r), tuple(float(x) for x in v)))
        if len(self._pending) > LAG:
            self._learn(*self._pending.popleft())

    def forget_pending(self) -> None:
        """Drop the steps not learnt from yet (the state was lost: they may be a fault's)."""
        self._pending.clear()

    def _learn(self, r, v) -> None:
        a2, c2, speed = self._split(r, v)
        self._n = min(self._n + 1.0, WINDOW)
        k = 1.0 / self._n
        clip2 = CLIP * CLIP
        if speed < MIN_SPEED:
            sample = (a2 + c2) / 3.0
            self.noise_var += k * (min(sample, clip2 * self.noise_var) - self.noise_var)
        else:
            sample = c2 / 2.0
            self.noise_var += k * (min(sample, clip2 * self.noise_var) - self.noise_var)
            along = self.noise_var + self.stamp_var * speed * speed
            excess = max(min(a2, clip2 * along) - self.noise_var, 0.0) / (speed * speed)
            self.stamp_var += k * (excess - self.stamp_var)
            self.stamp_var = min(self.stamp_var, 2.0 * STAMP_SD_MAX ** 2)
