"""Motion-capture processing and the virtual downward camera (what ``mocap_bridge`` does).

Frames touched:

- the mocap system's own frame, which may be Y-up (Motive/OptiTrack default); with
  ``MocapConfig.y_up`` the samples are converted to ``map`` by :func:`frames.yup_to_zup`
  before anything else is checked or filtered;
- ``map`` (Z-up) for every output: positions [m; map], velocities [m/s; map],
  orientations (w, x, y, z) rotating body FLU into ``map``;
- body FLU of the UAV for the camera: the camera looks along body -z (down when level).

:class:`MocapProcessor` (one per rigid body) rejects bad samples with a counted reason
(among them a backlog stamped on receipt: :mod:`backlog`),
estimates the linear velocity by finite difference + second-order low-pass, and
decimates the input stream (100-240 Hz) to the 50 Hz pipeline rate on a grid of stamps.
:class:`CameraModel` decides whether the platform is visible from the UAV, so that
``platform/pose`` is only published while a real downward camera could see the pad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.backlog import BacklogGuard
from mpc_landing.core.flight.config import check_range
from mpc_landing.core.flight.filters import BUTTERWORTH_DAMPING, FilteredDifferentiator
from mpc_landing.core.flight.schema import param, validate
from mpc_landing.core.flight.types import PoseSample, TwistSample

#: Rejection reasons, the keys of :attr:`MocapProcessor.rejected`.
REJECT_NON_FINITE = "non_finite"          # NaN/inf in stamp, position or quaternion
REJECT_BAD_QUATERNION = "bad_quaternion"  # zero or non-unit quaternion beyond tolerance
REJECT_TIME_BACKWARDS = "time_backwards"  # stamp not after the last accepted one
REJECT_STALE = "stale"                    # older than max_age when it arrives
REJECT_FUTURE = "future_stamp"            # stamped later than the receiver's clock allows
REJECT_FROZEN = "frozen"                  # identical pose repeated in motion, or the
                                          # system's frame counter did not advance
REJECT_JUMP = "jump"                      # implied speed above max_speed
REJECT_BACKLOG = "backlog"                # bunched receipt stamps, or the first after a gap
REJECT_REASONS = (REJECT_NON_FINITE, REJECT_BAD_QUATERNION, REJECT_TIME_BACKWARDS,
                  REJECT_STALE, REJECT_FUTURE, REJECT_FROZEN, REJECT_JUMP, REJECT_BACKLOG)


@dataclass(frozen=True)
class MocapConfig:
    """Settings of one rigid body's processing (``mocap_bridge`` node, ``mocap.*``); each
    field declared with its unit, range and reason (:func:`schema.param`)."""

    output_rate_hz: float = param(50.0, "Hz", "pipeline rate (the 50 Hz of the paper's "
                                  "control loop)", "[1, 1000]")
    velocity_cutoff_hz: float = param(10.0, "Hz", "low-pass cutoff of the velocity "
                                      "differentiator, below output_rate_hz; 10 Hz keeps the "
                                      "lag ~20 ms while cutting sub-mm mocap noise amplified "
                                      "by the difference", "(0, 500]")
    velocity_damping: float = param(BUTTERWORTH_DAMPING, "-", "damping ratio of that low-pass "
                                    "(Butterworth: 1/sqrt(2))", "(0, 5]")
    max_speed: float = param(10.0, "m/s", "samples implying a speed above this are jumps "
                             "(marker swap, ghost); well above the AR.Drone 2.0's ~5 m/s",
                             "(0, 50]")
    max_age: float = param(0.1, "s", "a sample older than this when it arrives is stale",
                           "(0, 5]")
    future_tolerance: float = param(0.05, "s", "a stamp may lead the receiver's clock by this "
                                    "much (clock skew)", "[0, 1]")
    quat_norm_tolerance: float = param(0.05, "-", "| |q| - 1 | above this is rejected; within "
                                       "it q is normalised", "(0, 0.5]")
    frozen_count: int = param(20, "-", "this many consecutive bit-identical poses of a body "
                              "that was moving when they began mean tracking is lost (Motive "
                              "repeats the last pose); from then on the repeats are rejected; "
                              "0 disables the check. A body at rest may repeat its pose "
                              "(noise-free or quantised mocap): see frozen_min_speed",
                              "[0, 10000]")
    frozen_min_speed: float = param(0.05, "m/s", "identical repeats count as frozen only when "
                                    "the body's filtered speed was above this at the last "
                                    "change of pose (tracking lost in motion); a vehicle "
                                    "standing still is bit-identical sample to sample and is "
                                    "published. A frozen stream of a slow vehicle is the "
                                    "controller's state monitor's to catch (it knows the "
                                    "commanded motion). With a frame counter (push(frame=)) "
                                    "a frame that does not advance is frozen at once, at any "
                                    "speed", "[0, 10]")
    jump_reacquire_count: int = param(25, "-", "after this many consecutive jump rejections "
                                      "the body is taken to have really moved (re-labelled, "
                                      "or a long occlusion) and the track restarts",
                                      "[1, 10000]")
    velocity_max_dt: float = param(0.2, "s", "a gap longer than this restarts the velocity "
                                   "filter", "(0, 5]")
    y_up: bool = param(False, "", "the mocap frame is Y-up (Motive) and is converted to map "
                       "Z-up")

    def __post_init__(self) -> None:
        validate(self)
        # The differentiator runs at the input rate (>= 2x the output rate); a cutoff above
        # the output rate would only pass noise that the decimated output then aliases.
        check_range("velocity_cutoff_hz", self.velocity_cutoff_hz, 0.0, self.output_rate_hz,
                    lo_open=True)


@dataclass(frozen=True)
class PushResult:
    """What :meth:`MocapProcessor.push` did with one input sample.

    accepted: the sample passed every check; reason: rejection key ('' if accepted);
    detail: human-readable explanation naming the bad value; output: the 50 Hz output
    due at this sample (None when this sample is not on the output grid or rejected).
    """

    accepted: bool
    reason: str = ""
    detail: str = ""
    output: "MocapOutput | None" = None


@dataclass(frozen=True)
class MocapOutput:
    """One 50 Hz output: ``uav/pose`` + ``uav/twist`` (or ``platform/pose``).

    pose: position [m; map], orientation FLU -> map, stamp = the mocap sample's stamp [s];
    twist: linear velocity [m/s; map] from the filtered difference; angular is not
    estimated here and is zero [rad/s; FLU].
    """

    pose: PoseSample
    twist: TwistSample


class MocapProcessor:
    """Validate, filter and decimate one rigid body's mocap stream.

    Rate regulation runs on stamps, not on a timer, so it is deterministic in lockstep
    simulation: output ticks sit on the grid k / output_rate_hz, and the first accepted
    sample at or after a tick is output (the newest sample available at that tick, with
    the least added latency). With 100 Hz input every second sample is output; with 240 Hz
    input the outputs average exactly 50 Hz.
    """

    def __init__(self, cfg: MocapConfig | None = None, name: str = "body") -> None:
        self.cfg = cfg if cfg is not None else MocapConfig()
        self.name = name
        self._period = 1.0 / self.cfg.output_rate_hz
        # Started on a difference over half a cutoff period (50 ms at 10 Hz), not on the
        # first two samples' (noise and stamp jitter).
        self._diff = FilteredDifferentiator(self.cfg.velocity_cutoff_hz, self.cfg.velocity_damping,
                                            max_dt=self.cfg.velocity_max_dt,
                                            init_baseline_s=0.5 / self.cfg.velocity_cutoff_hz,
                                            hold_uneven=True)
        self.rejected: dict[str, int] = {r: 0 for r in REJECT_REASONS}
        self.accepted = 0
        self.outputs = 0
        self.last_reason = ""
        self._last: PoseSample | None = None
        self._last_pos = self._last_quat = None  # floats of self._last (position, orientation)
        self._vel = [0.0, 0.0, 0.0]              # filtered velocity [m/s; map]
        self._repeat = 0
        self._moving_at_change = False       # speed > frozen_min_speed at the last change
        self._last_frame: int | None = None
        self._jumps_in_row = 0
        self._next_tick: float | None = None
        #: The stream's timing: bunched receipt stamps (:mod:`backlog`).
        self.backlog = BacklogGuard()

    @property
    def rejected_total(self) -> int:
        """All rejections, every reason."""
        return sum(self.rejected.values())

    @property
    def last_accepted(self) -> PoseSample | None:
        """Newest accepted sample [m; map] or None."""
        return self._last

    def is_stale(self, t_now: float) -> bool:
        """True when nothing was accepted within ``max_age`` [s] before ``t_now``."""
        return self._last is None or t_now - self._last.t > self.cfg.max_age

    def reset(self) -> None:
        """Drop the track (velocity filter, repeat/jump counters); counters of rejections stay."""
        self._diff.reset()
        self._last = None
        self._last_pos = self._last_quat = None
        self._vel = [0.0, 0.0, 0.0]
        self._repeat = 0
        self._moving_at_change = False
        self._last_frame = None
        self._jumps_in_row = 0
        self._next_tick = None

    def _reject(self, reason: str, detail: str) -> PushResult:
        self.rejected[reason] += 1
        self.last_reason = reason
        return PushResult(False, reason, f"{self.name}: {detail}")

    def push(self, t: float, position, orientation, t_now: float | None = None,
             frame: int | None = None) -> PushResult:
        """Offer one mocap sample; returns whether it was accepted and any output due.

        Parameters
        ----------
        t
            Sample stamp [s] (the mocap system's capture time on the node clock).
        position
            (3,) [m; mocap frame] (map, or Y-up if ``cfg.y_up``).
        orientation
            (4,) (w, x, y, z) body -> mocap frame.
        t_now
            Receiver clock [s] for the stale/future checks; None skips them (replay of a
            bag whose stamps are not on the current clock).
        frame
            The mocap system's frame counter, when the source gives one (NatNet, Vicon,
            mocap4r2's frame_number): then a frame not after the last accepted one is
            frozen data at once, and identical poses of advancing frames are a body at rest.
        """
        # The checks run on Python floats: one call per mocap sample (100-240 Hz per body)
        # and numpy's per-call overhead on 3- and 4-vectors would dominate.
        try:
            t = float(t)
            px, py, pz = np.asarray(position, dtype=float).reshape(3).tolist()
            q = np.asarray(orientation, dtype=float).reshape(4)
        except (TypeError, ValueError) as exc:
            return self._reject(REJECT_NON_FINITE, f"malformed sample ({exc})")
        qw, qx, qy, qz = q.tolist()
        isfinite = math.isfinite
        if not (isfinite(t) and isfinite(px) and isfinite(py) and isfinite(pz) and isfinite(qw)
                and isfinite(qx) and isfinite(qy) and isfinite(qz)):
            return self._reject(REJECT_NON_FINITE,
                                f"non-finite sample t={t!r} p={[px, py, pz]} q={[qw, qx, qy, qz]}")
        # |q| exactly as np.linalg.norm computes it (the dot product), since it rescales q.
        q = q.ravel(order="K")
        n = math.sqrt(q.dot(q))
        if abs(n - 1.0) > self.cfg.quat_norm_tolerance:
            return self._reject(REJECT_BAD_QUATERNION,
                                f"quaternion norm {n:.4g} differs from 1 by more than "
                                f"{self.cfg.quat_norm_tolerance:g}")
        # Unit, w >= 0 (as frames.quat_normalize).
        if qw < 0.0:
            n = -n
        qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
        if self.cfg.y_up:
            p, q = frames.yup_to_zup(np.array([px, py, pz]), np.array([qw, qx, qy, qz]))
            px, py, pz = p.tolist()
            qw, qx, qy, qz = q.tolist()
        if t_now is not None:
            if t_now - t > self.cfg.max_age:
                return self._reject(REJECT_STALE, f"sample {t_now - t:.3f} s old > max_age "
                                                  f"{self.cfg.max_age:g} s")
            if t - t_now > self.cfg.future_tolerance:
                return self._reject(REJECT_FUTURE, f"stamp {t - t_now:.3f} s ahead of the clock")
        why = self.backlog.check(t)
        if why:
            return self._reject(REJECT_BACKLOG, why)
        last = self._last
        pos = (px, py, pz)
        quat = (qw, qx, qy, qz)
        if last is not None and t <= last.t:
            return self._reject(REJECT_TIME_BACKWARDS,
                                f"stamp {t!r} is not after the last accepted {last.t!r}")
        if frame is not None:
            if self._last_frame is not None and int(frame) <= self._last_frame:
                return self._reject(REJECT_FROZEN, f"frame counter {int(frame)} did not "
                                                   f"advance (last {self._last_frame})")
        elif last is not None and self.cfg.frozen_count > 0:
            if pos == self._last_pos and quat == self._last_quat:
                self._repeat += 1
                # Only a body that was moving when its pose stopped changing is frozen data:
                # at rest noise-free or quantised mocap repeats the pose exactly.
                if self._repeat >= self.cfg.frozen_count and self._moving_at_change:
                    return self._reject(REJECT_FROZEN, f"pose repeated {self._repeat} times "
                                                       f"after moving: tracking lost")
            else:
                self._repeat = 0
        if last is not None:
            lx, ly, lz = self._last_pos
            dx, dy, dz = px - lx, py - ly, pz - lz
            speed = math.sqrt(dx * dx + dy * dy + dz * dz) / (t - last.t)
            if speed > self.cfg.max_speed:
                self._jumps_in_row += 1
                if self._jumps_in_row < self.cfg.jump_reacquire_count:
                    return self._reject(REJECT_JUMP, f"implied speed {speed:.3g} m/s > max_speed "
                                                     f"{self.cfg.max_speed:g} m/s")
                # Consistently elsewhere for a while: the body really is there now.
                self.reset()
                last = None
            else:
                self._jumps_in_row = 0
        if self._repeat == 0:
            # The speed when the pose last changed (before this sample's difference).
            vx, vy, vz = self._vel
            self._moving_at_change = (vx * vx + vy * vy + vz * vz
                                      > self.cfg.frozen_min_speed ** 2)
        if frame is not None:
            self._last_frame = int(frame)
        self._vel = self._diff._update(t, pos)
        sample = PoseSample(t, np.array(pos), np.array(quat))
        self._last = sample
        self._last_pos, self._last_quat = pos, quat
        self.accepted += 1
        self.last_reason = ""
        return PushResult(True, output=self._due(sample))

    def _due(self, sample: PoseSample) -> MocapOutput | None:
        # Grid of output ticks k*period; a tiny tolerance so 100 Hz stamps that land on a
        # 50 Hz tick up to float rounding are not pushed to the next sample.
        eps = 1e-6 * self._period
        if self._next_tick is None:
            self._next_tick = math.ceil(sample.t / self._period - 1e-6) * self._period
        if sample.t + eps < self._next_tick:
            return None
        # After a gap, skip the missed ticks instead of bursting to catch up.
        k = math.floor((sample.t + eps) / self._period)
        self._next_tick = (k + 1) * self._period
        self.outputs += 1
        return MocapOutput(sample, TwistSample(sample.t, np.array(self._vel)))


# --- virtual downward camera -----------------------------------------------------------------

#: Cone axis conventions of :class:`CameraConfig.axis`.
AXIS_BODY = "body"    # along body -z: the cone tilts with the UAV, like a strapped camera
AXIS_WORLD = "world"  # along map -z: a gimballed camera that always looks straight down


@dataclass(frozen=True)
class CameraConfig:
    """The detection model of the downward camera (``mocap_bridge`` node, ``camera.*``).

    The pad counts as seen while the nearest point of its marker is inside the cone and
    within range; each field declared with its unit, range and meaning.
    """

    half_angle_deg: float = param(30.0, "deg", "half-angle of the field-of-view cone, "
                                  "measured from the cone axis", "(0, 90)")
    axis: str = param(AXIS_BODY, "", "'body' = cone axis along the UAV's body -z (tilts with "
                      "roll/pitch, a fixed camera); 'world' = along map -z (a gimballed camera)",
                      choices=(AXIS_BODY, AXIS_WORLD))
    max_range: float = param(3.0, "m", "farthest camera-to-pad distance at which the pad is "
                             "still recognised", "(0, 100]")
    min_range: float = param(0.0, "m", "closest distance, below max_range (the pad overfills "
                             "the image below it); 0 disables", "[0, 100]")
    camera_offset: tuple[float, ...] = param((0.0, 0.0, 0.0), "m; FLU", "camera position in "
                                             "the body frame", "[-2, 2]", sizes=3)
    dropout_probability: float = param(0.0, "-", "probability that a frame that should see the "
                                       "pad does not (blur, occlusion), drawn from the "
                                       "generator given to CameraModel", "[0, 1]")
    marker_radius_m: float = param(0.0, "m", "radius of the marker around the pad centre that "
                                   "must be partly in view, so a camera a few centimetres above "
                                   "a pad it overlaps still sees it; 0 = the centre itself must "
                                   "be inside the cone", "[0, 5]")

    def __post_init__(self) -> None:
        validate(self)
        check_range("min_range", self.min_range, 0.0, self.max_range, hi_open=True)


@dataclass(frozen=True)
class Detection:
    """Result of one camera frame.

    detected: the pad is visible; reason: '' if detected, else why not ('behind',
    'outside_cone', 'out_of_range', 'too_close', 'dropout'); angle: angle between the cone
    axis and the line of sight [rad]; distance: camera-to-pad distance [m].
    """

    detected: bool
    reason: str
    angle: float
    distance: float


class CameraModel:
    """Decide whether the platform is visible from the UAV's downward camera."""

    def __init__(self, cfg: CameraConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.cfg = cfg if cfg is not None else CameraConfig()
        if self.cfg.dropout_probability > 0.0 and rng is None:
            raise ValueError("CameraModel: dropout_probability > 0 needs a seeded "
                             "numpy Generator (rng)")
        self._rng = rng
        self._half = math.radians(self.cfg.half_angle_deg)
        self._cos_half = math.cos(self._half)
        self._offset = tuple(float(v) for v in self.cfg.camera_offset)  # [m; FLU]

    def detect(self, uav: PoseSample, pad_position) -> Detection:
        """Is the pad centre ``pad_position`` (3,) [m; map] inside the camera cone of ``uav``?

        The boundary is inclusive: a pad exactly at the half-angle or at max_range is seen.
        """
        # On Python floats (runs every 50 Hz tick): R = rotmat_from_quat(unit q), body -> map.
        w, x, y, z = np.asarray(uav.orientation, dtype=float).reshape(4).tolist()
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not math.isfinite(n) or n < 1e-9:
            raise ValueError(f"quaternion {[w, x, y, z]} is not finite or has zero norm")
        if w < 0.0:
            n = -n
        w, x, y, z = w / n, x / n, y / n, z / n
        r02 = 2 * (x * z + w * y)
        r12 = 2 * (y * z - w * x)
        r22 = 1 - 2 * (x * x + y * y)
        ux, uy, uz = np.asarray(uav.position, dtype=float).reshape(3).tolist()
        ox, oy, oz = self._offset
        if ox != 0.0 or oy != 0.0 or oz != 0.0:
            # Camera position: UAV position + R @ camera_offset [m; map].
            ux += (1 - 2 * (y * y + z * z)) * ox + 2 * (x * y - w * z) * oy + r02 * oz
            uy += 2 * (x * y + w * z) * ox + (1 - 2 * (x * x + z * z)) * oy + r12 * oz
            uz += 2 * (x * z - w * y) * ox + 2 * (y * z + w * x) * oy + r22 * oz
        gx, gy, gz = np.asarray(pad_position, dtype=float).reshape(3).tolist()
        lx, ly, lz = gx - ux, gy - uy, gz - uz   # line of sight [m; map]
        dist = math.sqrt(lx * lx + ly * ly + lz * lz)
        if dist < 1e-9:
            return Detection(False, "too_close", 0.0, dist)
        if self.cfg.axis == AXIS_BODY:
            c = -(r02 * lx + r12 * ly + r22 * lz) / dist   # axis = body -z in map
        else:
            c = -lz / dist                                 # axis = map -z
        angle = math.acos(max(-1.0, min(1.0, c)))
        if c <= 0.0:
            return Detection(False, "behind", angle, dist)
        # Compare cosines (with a 1e-12 slack) so that the boundary angle itself counts
        # as inside despite float rounding of acos.
        r_m = self.cfg.marker_radius_m
        if r_m > 0.0:
            # The marker subtends atan(r/d) around its centre: the cone may be that much
            # narrower and still hold part of it.
            if angle > self._half + math.atan2(r_m, dist) + 1e-12:
                return Detection(False, "outside_cone", angle, dist)
        elif c < self._cos_half - 1e-12:
            return Detection(False, "outside_cone", angle, dist)
        if dist > self.cfg.max_range:
            return Detection(False, "out_of_range", angle, dist)
        if dist < self.cfg.min_range:
            return Detection(False, "too_close", angle, dist)
        if self.cfg.dropout_probability > 0.0 and self._rng.random() < self.cfg.dropout_probability:
            return Detection(False, "dropout", angle, dist)
        return Detection(True, "", angle, dist)
