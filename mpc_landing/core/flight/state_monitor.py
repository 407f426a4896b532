"""Onboard judgement of the UAV state: trusted, velocity only, or nothing (ROS-free).

Frames: positions [m; map], velocities [m/s; map], attitudes (w, x, y, z) FLU -> map, the
commanded thrust normalised 0..1 (hover = ``hover_thrust``). Time only from arguments.

:class:`StateMonitor` watches the ``uav/pose`` + ``uav/twist`` samples the controller
receives and predicts where the vehicle must be from what the controller commanded (a
per-axis Kalman predictor on position and velocity driven by the commanded acceleration:
collective thrust along the commanded body z, the roll/pitch reaching the vehicle through
a first-order lag after the command-path delay, the observer's vertical disturbance, a
linear drag). Each new sample is judged:

- stale: the newest sample is older than ``stale_timeout_s`` -> NONE;
- frozen: ``frozen_samples`` consecutive bit-identical poses while the vehicle is flying
  -> NONE at once. Flying: the previous sample moved faster than 0.1 m/s, or the vehicle
  has moved since the arming and the commanded thrust is at least
  ``airborne_thrust_ratio`` x hover; before it has moved (standing on the ground, where
  noise-free or quantised mocap repeats the pose exactly, whatever the thrust while it
  spools up) only once the commanded thrust above hover should have lifted it
  ``frozen_rise_m`` since the pose last changed (the commanded motion). Mocap noise never
  repeats a pose in flight;
- jumped: the position moved from the previous sample by more than ``step_gate_m`` beyond
  what the prediction moved it (a velocity step no vehicle makes in one period), confirmed
  by the next sample judged from the same last good sample (a jump stays; a one-sample
  outlier of a noisy mocap does not, and is dropped), and beyond the gate from the good
  sample before the last good one as well (if the last good sample was itself the outlier,
  both later samples step from it, but not from the one before) -> NONE, one sample later.
  The mocap bridge already drops single-sample ghosts (its ``max_speed``), so a step that
  reaches here is a real fault;
- diverged: without such a step, the position drifted further from the prediction than
  the innovation gate (``gate_sigmas`` standard deviations of the predicted innovation, at
  least ``gate_min_m``): the vehicle does not do what it is commanded -> VELOCITY_ONLY: the
  samples are right, but the controller's model of the vehicle is not; the failsafe descent
  flies on the measured velocity with low gains. The predictor follows the measurements
  (a tracking filter), so a smooth mismatch mostly shows as steps first (an acceleration
  error of 25 m/s^2, an impact, trips the step gate within 0.1 s, and the smooth samples
  off the prediction then give VELOCITY_ONLY); this rule is the net for what passes both,
  e.g. after a gap. A 1 m/s^2 push or a slow drift of the measurement is absorbed
  (docs/safety.md, limits).

From NONE the trust comes back only after ``recovery_samples`` consecutive fresh, changing
samples that agree with the prediction (whose uncertainty has grown over the gap), or —
if they agree with each other but not with the prediction (the position jumped and stays
offset, e.g. a re-calibrated rigid body) — as VELOCITY_ONLY: the velocity is usable, the
absolute position is not, for the rest of the flight (:meth:`reset` at the next landing).
"""

from __future__ import annotations

import bisect
import collections
import math
from dataclasses import dataclass

from mpc_landing.core.flight.predictor import Predictor, thrust_direction
from mpc_landing.core.flight.schema import param, validate
from mpc_landing.core.flight.step_noise import StepNoise
from mpc_landing.core.flight.types import StateTrust, Trust, VehicleState

#: History of commands kept for the predictor [s] (covers the longest gap it bridges).
HISTORY_S = 30.0

#: Bound on the controller's vertical disturbance estimate the predictor takes [m/s^2]: a
#: 10 % thrust error. An estimate beyond it is the estimator's failure, not the vehicle's.
DISTURBANCE_Z_MAX = 1.0


@dataclass(frozen=True)
class FailsafeSettings:
    """The controller's onboard failsafe (``mpc.failsafe.*``); every field declared with
    its unit and range (:func:`schema.param`). Every value SI."""

    enabled: bool = param(True, "", "run the state monitor and the failsafe actions; false = the "
                                    "old behaviour (no setpoint from stale inputs, none of the "
                                    "checks below)")
    stale_timeout_s: float = param(0.1, "s", "the UAV state older than this is stale [the nodes' "
                                             "stale_timeout_s: in the lockstep graph across "
                                             "processes the newest pose is up to 0.06 s old at a "
                                             "controller tick; a frozen stream is caught at its "
                                             "first repeat, independently]", "[0.005, 5]")
    frozen_samples: int = param(2, "-", "this many consecutive bit-identical poses in flight mean "
                                        "a frozen stream [2: one exact repeat; mocap noise never "
                                        "repeats a pose in flight]", "[2, 1000]")
    airborne_thrust_ratio: float = param(0.8, "-", "commanded thrust / hover thrust at or above "
                                                   "which a vehicle that has flown since the "
                                                   "arming is flying, so that a repeated pose is "
                                                   "frozen data [pressed onto the pad or the "
                                                   "floor after touchdown the controller "
                                                   "commands less]", "(0, 2]")
    frozen_rise_m: float = param(0.005, "m", "before the vehicle has moved since the arming "
                                             "(standing on the ground: noise-free or quantised "
                                             "mocap repeats its pose exactly) repeated poses "
                                             "are frozen data only once the commanded thrust "
                                             "above hover should have lifted it this far since "
                                             "the pose last changed [5 mm: 0.1 s at 1.1 x "
                                             "hover; mocap quantisation is 0.1 mm]",
                                 "(0, 1]")
    accel_noise: float = param(3.0, "m/s^2", "standard deviation of the error of the commanded "
                                             "acceleration (lag, thrust scale, drag, wind) in the "
                                             "predictor [measured on the eval missions, see "
                                             "docs/safety.md]", "(0, 50]")
    position_noise_m: float = param(0.003, "m", "standard deviation of the position measurement "
                                                "[mocap 1.5 mm plus the pipeline's rounding, with "
                                                "margin]", "(0, 1]")
    gate_sigmas: float = param(8.0, "-", "innovation gate in standard deviations of the predicted "
                                         "innovation", "[1, 100]")
    gate_min_m: float = param(0.03, "m", "the gate never below this", "[0, 10]")
    step_gate_m: float = param(0.02, "m", "a sample-to-sample move this much beyond the predicted "
                                          "one is a jump, per 20 ms of sample interval [2 cm in 20 "
                                          "ms: a 1 m/s velocity step; noise and model error give < "
                                          "3 mm]", "[0.001, 10]")
    recovery_samples: int = param(10, "-", "consecutive consistent samples before the trust comes "
                                           "back", "[1, 10000]")
    input_delay_s: float = param(0.08, "s", "command path delay (link + attitude-loop dead time) "
                                            "of the predictor [as mpc.input_delay_s]", "[0, 1]")
    tau_attitude_s: float = param(0.165, "s", "roll/pitch lag of the vehicle in the predictor [as "
                                              "mpc.tau_attitude_s]", "[0.005, 5]")
    drag_per_s: float = param(0.37, "1/s", "horizontal linear drag of the vehicle in the "
                                           "predictor and the blind descent [AR.Drone 2.0 frame "
                                           "in the sim: 0.2 N s/m / 0.538 kg = 0.37; identify on "
                                           "the vehicle]", "[0, 10]")
    descent_speed: float = param(0.4, "m/s", "the failsafe descent rate [PX4 Land without "
                                             "position: MPC_LAND_SPEED 0.7; gentler here]", "[0.05, 3]")
    brake_accel: float = param(2.0, "m/s^2", "the blind descent brakes the last trusted "
                                             "horizontal velocity with at most this deceleration "
                                             "[~12 deg of tilt]", "[0.1, 10]")
    brake_time_s: float = param(0.7, "s", "time constant of that braking ", "[0.05, 10]")
    blind_handover_s: float = param(2.0, "s", "after this long without a trusted state the "
                                              "controller stops its setpoints, so that PX4's own "
                                              "offboard-loss failsafe (Land, with its IMU and "
                                              "baro for the vertical speed and its own land "
                                              "detector) takes the vehicle down [choice: the "
                                              "blind descent only bridges the time PX4 needs "
                                              "(COM_OF_LOSS_T 1 s) with a level, braked attitude; "
                                              "open loop on a model it cannot land by itself: a 1 "
                                              "% thrust error is 0.1 m/s^2]", "[0.1, 600]")
    reference_hold_s: float = param(2.0, "s", "with the guidance silent (no fresh reference) but "
                                              "the state trusted, hold the position this long "
                                              "before descending in place", "[0, 600]")
    descent_lead_m: float = param(0.3, "m", "how far the failsafe height command runs ahead of "
                                            "the vehicle [as guidance.descent_lead]", "[0.01, 5]")
    land_thrust_ratio: float = param(0.6, "-", "the controller's own land detection (descending "
                                               "in place without the guidance): commanded thrust "
                                               "at or below this x hover counts as low", "[0.05, 1]")
    land_time_s: float = param(1.0, "s", "low thrust and vertical standstill held this long "
                                         "before ground idle", "[0, 60]")
    land_speed_max: float = param(0.1, "m/s", "vertical 'standstill' below this speed", "[0.001, 5]")
    idle_thrust: float = param(0.05, "0..1", "thrust after the controller's own confirmed landing "
                                             "[PX4's land detector wants <= MPC_MANTHR_MIN + 0.01 "
                                             "= 0.09]", "[0, 0.2]")

    def __post_init__(self):
        validate(self)


#: The pipeline period the step gate is written for [s] (uav/pose at 50 Hz).
STEP_PERIOD_S = 0.02


class StateMonitor:
    """The state judgement of the module docstring; one per controller.

    cfg: :class:`FailsafeSettings`; hover_thrust: normalised hover thrust [0..1];
    gravity [m/s^2].
    """

    def __init__(self, cfg: FailsafeSettings, hover_thrust: float, gravity: float = 9.81):
        self.cfg = cfg
        self.hover = float(hover_thrust)
        self.gravity = float(gravity)
        self._r = cfg.position_noise_m ** 2
        self.counts: dict[str, int] = {"stale": 0, "frozen": 0, "jump": 0, "diverged": 0,
                                       "recovered": 0, "position_lost": 0}
        #: Largest normalised innovation [sigmas] and step [m] seen while trusted (tuning).
        self.max_innovation_sigmas = 0.0
        self.max_step_m = 0.0
        #: Single samples beyond the step gate that the next sample did not confirm.
        self.unconfirmed_steps = 0
        #: The mocap's step scatter, learnt over the flights (kept by :meth:`reset`).
        self.noise = StepNoise(cfg.position_noise_m)
        self.reset()

    # --- state -----------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything (after a landing, or a new flight)."""
        self.level = Trust.TRUSTED
        self.reason = ""
        self.since = 0.0
        self.position_lost = False
        self.predictor: Predictor | None = None
        self._recent: collections.deque = collections.deque(maxlen=1000)
        self._recovery = 0
        self._last_t: float | None = None
        self._last_t_any: float | None = None
        self._last_pose: tuple | None = None
        self._prev_pos: tuple | None = None
        self._prev_t: float | None = None
        # (predicted position at the last good sample, the predictor, that sample's time)
        self._suspect: tuple | None = None
        # (the good sample before the last good one, the predicted move from it to the last
        # good one, the predictor, the last good sample's time)
        self._prev2: tuple | None = None
        self._same = 0
        self._has_moved = False           # moved since the reset (arming): has flown
        self._first_z: float | None = None
        self._rise_v = 0.0                # commanded rise since the pose last changed [m/s]
        self._rise = 0.0                  # ... and its distance [m]
        self._cmd_t: list[float] = []
        self._cmd: list[tuple] = []       # (thrust acceleration (3,), vertical disturbance)
        self._thrust_ratio = 0.0
        self._t = 0.0
        self._lost_t: float | None = None
        #: The newest sample [VehicleState] seen, and the one before it.
        self.last_sample: VehicleState | None = None
        self._prev_sample: VehicleState | None = None

    @property
    def verdict(self) -> StateTrust:
        return StateTrust(self._t, self.level, self.reason, self.since)

    # --- inputs ----------------------------------------------------------------------

    def command(self, t: float, q, thrust: float, disturbance_z: float = 0.0) -> None:
        """Record the setpoint issued at ``t`` [s]: attitude ``q`` (w, x, y, z) FLU -> map,
        normalised ``thrust``, the controller's vertical disturbance estimate [m/s^2]."""
        ratio = float(thrust) / self.hover
        bx, by, bz = thrust_direction(q)
        g = ratio * self.gravity
        if self._cmd_t and t <= self._cmd_t[-1]:
            self._cmd_t.pop()
            self._cmd.pop()
        self._cmd_t.append(float(t))
        dz = min(max(float(disturbance_z), -DISTURBANCE_Z_MAX), DISTURBANCE_Z_MAX)
        self._cmd.append(((g * bx, g * by, g * bz), dz))
        self._thrust_ratio = ratio
        if self._cmd_t[0] < t - HISTORY_S and len(self._cmd_t) > 64:
            cut = bisect.bisect_left(self._cmd_t, t - HISTORY_S)
            del self._cmd_t[:cut]
            del self._cmd[:cut]

    def accel(self, t: float):
        """(thrust acceleration (3,) [m/s^2; map], vertical disturbance) acting at ``t``:
        the newest command issued ``input_delay_s`` before, hover before any command."""
        i = bisect.bisect_right(self._cmd_t, t - self.cfg.input_delay_s + 1e-9) - 1
        if i < 0:
            return ((0.0, 0.0, self.gravity), 0.0) if not self._cmd else self._cmd[0]
        return self._cmd[i]

    @property
    def airborne(self) -> bool:
        """The vehicle flies, so that a repeated pose is frozen data: the previous sample's
        velocity (the mocap bridge's, from distinct poses) is above 0.1 m/s; or it has moved
        since the arming and the commanded thrust is at least ``airborne_thrust_ratio`` x
        hover; or, not moved yet (on the ground), the commanded thrust above hover should
        have lifted it ``frozen_rise_m`` since the pose last changed. Not the predictor's
        position: on the ground it predicts the fall the ground prevents."""
        s = self._prev_sample
        if s is not None and math.sqrt(sum(float(x) ** 2 for x in s.velocity)) > 0.1:
            return True
        if self._has_moved:
            return self._thrust_ratio >= self.cfg.airborne_thrust_ratio
        return self._rise > self.cfg.frozen_rise_m

    def assess(self, t_now: float, state: VehicleState | None,
               age_s: float | None = None) -> StateTrust:
        """The verdict at ``t_now`` [s] given the newest sample ``state`` (None: none yet).
        A sample is judged once, when its stamp is newer than the previous one. ``age_s``
        [s]: the sample's age for the stale rule as the caller judges it (by arrival, a
        node's :class:`input_guards.Freshness`); None: ``t_now - state.t``."""
        self._t = float(t_now)
        cfg = self.cfg
        if state is None:
            if self.predictor is not None:
                self._lose(t_now, "no UAV state")
            else:
                self._set(t_now, Trust.NONE, "no UAV state yet")
            return self.verdict
        if self._last_t is None or state.t > self._last_t:
            self._ingest(state)
        age = t_now - float(state.t) if age_s is None else float(age_s)
        if age > cfg.stale_timeout_s:
            if self.level is not Trust.NONE:
                self.counts["stale"] += 1
            self._lose(t_now, f"stale: newest sample {age:.2f} s old "
                              f"(limit {cfg.stale_timeout_s:g} s)")
        return self.verdict

    def tilt_acceleration(self, t: float) -> tuple[float, float]:
        """The horizontal thrust acceleration the vehicle has (the commands through the
        lag) at the newest sample [m/s^2; map]; zeros before the first."""
        pr = self.predictor
        return (0.0, 0.0) if pr is None else (pr.a_h[0], pr.a_h[1])

    # --- the judgement ---------------------------------------------------------------

    def _set(self, t: float, level: Trust, reason: str) -> None:
        if level is not self.level:
            self.since = t
        self.level = level
        self.reason = reason

    def _lose(self, t: float, reason: str) -> None:
        if self.level is not Trust.NONE:
            self._set(t, Trust.NONE, reason)
            self._lost_t = t
            self._recent.clear()
            self.noise.forget_pending()

    def _measurement_var(self, v) -> float:
        """A sample's position variance [m^2] per axis for a vehicle at ``v`` [m/s]: the
        configured noise or the learnt one if larger, and the learnt stamp error times the
        speed, on every axis (it is along the track only: a conservative bound)."""
        nz = self.noise
        speed2 = sum(float(x) ** 2 for x in v)
        return max(self._r, nz.position_sd ** 2) + nz.stamp_sd ** 2 * speed2

    def _advance(self, pr: Predictor, t: float) -> None:
        cfg = self.cfg
        pr.advance(t, self.accel, cfg.accel_noise, cfg.tau_attitude_s, cfg.drag_per_s)

    def predicted(self, t: float) -> Predictor | None:
        """A copy of the predictor propagated to ``t`` [s] (None before the first sample)."""
        if self.predictor is None:
            return None
        pr = self.predictor.copy()
        self._advance(pr, t)
        return pr

    def _ingest(self, s: VehicleState) -> None:
        cfg = self.cfg
        pos = tuple(float(x) for x in s.position)
        pose = pos + tuple(float(x) for x in s.orientation)
        if not all(math.isfinite(x) for x in pose):
            return
        self._last_t = float(s.t)
        self._prev_sample = self.last_sample
        self.last_sample = s
        same = pose == self._last_pose
        prev_t_any = self._last_t_any
        self._last_t_any = float(s.t)
        self._last_pose = pose
        self._same = self._same + 1 if same else 1
        if self._first_z is None:
            self._first_z = pos[2]
        if (not self._has_moved and (abs(pos[2] - self._first_z) > 0.05
                                     or math.sqrt(sum(float(x) ** 2 for x in s.velocity)) > 0.1)):
            self._has_moved = True
        if not same or prev_t_any is None:
            self._rise_v = self._rise = 0.0
        else:
            # The rise the commanded thrust above hover should have made since the pose
            # last changed (vertical thrust acceleration minus gravity, lifting only; not
            # the observer's disturbance, which may wind up on the ground).
            dt = float(s.t) - prev_t_any
            (_, _, fz), _ = self.accel(float(s.t))
            a = max(fz - self.gravity, 0.0)
            self._rise += self._rise_v * dt + 0.5 * a * dt * dt
            self._rise_v += a * dt
        pr = self.predictor
        if pr is None:
            self.predictor = Predictor(s.t, pos, s.velocity)
            self._prev_pos, self._prev_t = pos, float(s.t)
            self._set(s.t, Trust.TRUSTED, "")
            return
        before = list(pr.p)
        self._advance(pr, s.t)
        prev, prev_t = self._prev_pos, self._prev_t
        self._prev_pos, self._prev_t = pos, float(s.t)
        if self._same >= cfg.frozen_samples and self.airborne:
            if self.level is not Trust.NONE:
                self.counts["frozen"] += 1
            self._lose(s.t, f"frozen: {self._same} bit-identical poses while flying")
            self._recent.clear()
            return
        r_meas = self._measurement_var(pr.v)
        d, sd = pr.innovation(pos, r_meas)
        gate = max(cfg.gate_min_m, cfg.gate_sigmas * sd)
        if self.level is not Trust.NONE:
            # Step: the move since the previous sample against the predicted move.
            step, rvec = 0.0, None
            if self._suspect is not None and (self._suspect[1] is not pr
                                              or self._suspect[2] != prev_t):
                # The predictor or the reference sample changed since (a re-start on the
                # ground, a recovery): what the suspect was judged against is gone (seen in
                # CI: a suspect kept from before lift-off read as a 1.7 m jump).
                self._suspect = None
            if self._suspect is not None:
                # The sample before this one stepped beyond the gate: judged again from the
                # last good sample over both intervals (prev is that sample).
                before = self._suspect[0]
            if prev is not None:
                rvec = [pos[i] - prev[i] - (pr.p[i] - before[i]) for i in range(3)]
                step = math.sqrt(sum(x * x for x in rvec))
            # The gate is per pipeline period: a sample interval n periods long (a sample
            # skipped on a loaded machine, the lockstep graph across processes) gets n times
            # the gate, since the prediction error grows with the interval.
            # A confirmation spans two intervals, but neither the offset of a jump that stays
            # nor the noise of two samples grows with the second one: one period less (a
            # gap before the unconfirmed sample still widens the gate, as it must: the
            # prediction error grows with it; seen in CI when the lockstep graph stalled).
            periods = 1.0 if prev_t is None else max(1.0, (float(s.t) - prev_t) / STEP_PERIOD_S
                                                      - (0.0 if self._suspect is None else 1.0))
            # ... at least the learnt scatter's gate (the mocap's noise, its stamps' error
            # x speed: step_noise), so that a noisier, slower or receipt-stamped mocap does
            # not read as jumps.
            step_gate = cfg.step_gate_m * periods
            if rvec is not None:
                step_gate = max(step_gate, self.noise.gate(rvec, pr.v))
            self.max_step_m = max(self.max_step_m, step) if step <= step_gate \
                else self.max_step_m
            if step > step_gate and self._suspect is None and prev is not None:
                # One sample beyond the gate: a jump stays, mocap noise (a 3 mm camera
                # gives 2 cm sample-to-sample outliers a few times a flight) does not. The
                # next sample decides, against the last good one; this one is not used.
                self._suspect = (before, pr, prev_t)
                self._prev_pos, self._prev_t = prev, prev_t
                return
            was_suspect, self._suspect = self._suspect is not None, None
            if was_suspect and step <= step_gate:
                self.unconfirmed_steps += 1     # an outlier: dropped
            moved = [pr.p[i] - before[i] for i in range(3)]
            p2 = self._prev2
            if (was_suspect and step > step_gate and p2 is not None and p2[2] is pr
                    and p2[3] == prev_t):
                # Both samples stepped from the last good one: judged once more from the
                # good one before it. A jump stays beyond the gate from that one too; if
                # both sit where it predicts them, the last good sample was the outlier
                # (top-of-range noise). Seen in eval: a 2.9 mm mocap gave false 2.1-2.9 cm
                # "jumps" seven times in one flight, each a failsafe.
                step2 = math.sqrt(sum((pos[i] - p2[0][i] - moved[i] - p2[1][i]) ** 2
                                      for i in range(3)))
                if step2 <= step_gate:
                    self.unconfirmed_steps += 1
                    step = 0.0
            self._prev2 = (prev, moved, pr, float(s.t)) if prev is not None else None
            if step > step_gate:
                self.counts["jump"] += 1
                nz = self.noise
                self._lose(s.t, f"jump: the position stepped {step:.3f} m beyond the predicted "
                                f"move in one sample (gate {step_gate:.3g} m; mocap noise "
                                f"{nz.position_sd * 1e3:.1f} mm, stamps "
                                f"{nz.stamp_sd * 1e3:.0f} ms)")
                self._recent.clear()
                self._recent.append((float(s.t), pos))
                return
            if rvec is not None and not was_suspect:
                self.noise.accept(rvec, pr.v)
            if d <= gate:
                self.max_innovation_sigmas = max(self.max_innovation_sigmas, d / sd)
                pr.update(pos, r_meas)
                return
            # Moving consistently, but away from what was commanded.
            self.counts["diverged"] += 1
            self.position_lost = True
            self.predictor = Predictor(s.t, pos, pr.v, pr.a_h, pos_var=self._r, vel_var=pr.vv)
            self._set(s.t, Trust.VELOCITY_ONLY,
                      f"diverged: the vehicle is {d:.2f} m from where its commands put it "
                      f"(gate {gate:.3f} m): it does not follow them; velocity only")
            return
        # NONE: recovering. The new samples must first be smooth among themselves (each
        # within step_gate_m of the straight line through the two before it: no model
        # involved, the model may be what failed); then the newest is compared with the
        # prediction carried over the gap: on it -> TRUSTED, off it -> VELOCITY_ONLY.
        gap = s.t - (self._lost_t if self._lost_t is not None else s.t)
        hist = self._recent
        if len(hist) >= 2:
            (t0, p0), (t1, p1) = hist[-2], hist[-1]
            k = (s.t - t1) / (t1 - t0) if t1 > t0 else 0.0
            dvec = [pos[i] - p1[i] - k * (p1[i] - p0[i]) for i in range(3)]
            line_v = [(p1[i] - p0[i]) / (t1 - t0) if t1 > t0 else 0.0 for i in range(3)]
            dev = math.sqrt(sum(x * x for x in dvec))
            # The deviation from the line through two samples scatters as three samples'
            # noise and stamp errors: three steps' variance.
            if dev > max(cfg.step_gate_m, self.noise.gate(dvec, line_v, scale=3.0)):
                hist.clear()
        hist.append((float(s.t), pos))
        if len(hist) < cfg.recovery_samples:
            return
        (t0, p0), (t1, p1) = hist[-2], hist[-1]
        vel = [(p1[i] - p0[i]) / (t1 - t0) for i in range(3)]
        self.counts["recovered"] += 1
        if d <= gate and not self.position_lost:
            self.predictor = Predictor(s.t, pos, vel, pr.a_h, pos_var=self._r, vel_var=pr.vv)
            self._set(s.t, Trust.TRUSTED, f"consistent again after {gap:.2f} s "
                                          f"({cfg.recovery_samples} smooth samples, on the "
                                          f"prediction)")
            return
        if not self.position_lost:
            self.counts["position_lost"] += 1
        self.position_lost = True
        self.predictor = Predictor(s.t, pos, vel, pr.a_h, pos_var=self._r, vel_var=pr.vv)
        why = (f"position {d:.2f} m from the prediction after {gap:.2f} s (gate {gate:.2f} m): "
               f"it jumped and stays there" if d > gate else "position lost earlier")
        self._set(s.t, Trust.VELOCITY_ONLY, f"{why}; {cfg.recovery_samples} smooth samples: "
                                            f"velocity only")
