"""Motion capture into PX4's EKF2 as external vision: ODOMETRY fields and TIMESYNC replies.

Frames touched: the UAV pose comes in as ``uav/pose`` (position [m; map], attitude
(w, x, y, z) FLU -> map) and ``uav/twist`` (linear velocity [m/s; map]); it leaves as
MAVLink ODOMETRY with ``frame_id`` MAV_FRAME_LOCAL_NED (position [m; NED], attitude FRD ->
NED) and ``child_frame_id`` MAV_FRAME_BODY_FRD (velocity [m/s; FRD]). Every conversion goes
through :mod:`mpc_landing.core.flight.frames`. NED/FRD names carry ``_ned``/``_frd``.

What PX4 does with it (PX4-Autopilot main of 2026-03, UM-iRaL/PX4-Autopilot-2026 at
02e73e3b, ``src/modules/mavlink/mavlink_receiver.cpp``, ``handle_message_odometry``): the
position is taken as NED for LOCAL_NED; the quaternion is copied as is (body -> local
frame: it must be FRD -> NED, PX4 does not convert it for ENU/FLU frames); the velocity's
frame is ``child_frame_id`` (BODY_FRD: in the body axes); the variances are the diagonal
of the 6x6 upper-triangle ``pose_covariance`` (indices 0, 6, 11 position; 15, 18, 20 roll,
pitch, yaw) and ``velocity_covariance`` (0, 6, 11); a NaN variance makes EKF2 use its own
EKF2_EVP_NOISE / EKF2_EVA_NOISE / EKF2_EVV_NOISE. ``estimator_type`` must be VISION (or
VIO): EKF2 does not read the MOCAP topic (``src/modules/ekf2/EKF2.hpp``). ``time_usec``
is mapped to PX4's clock by ``MavlinkTimesync::sync_stamp`` once TIMESYNC has converged,
else the arrival time is used (``src/modules/mavlink/mavlink_timesync.cpp``: PX4 sends
TIMESYNC with ``tc1`` = 0 and ``ts1`` = its time [ns]; the companion answers ``tc1`` = its
own time [ns], ``ts1`` echoed; PX4 uses only round trips under 10 ms,
``src/lib/timesync/Timesync.hpp`` MAX_RTT_SAMPLE: answer on receipt, not on a slow tick).

:class:`VisionForwarder` decides which pose goes out (each new pose once, at most at
``rate_hz``); :func:`odometry_fields` builds the message fields; :func:`timesync_reply`
the answer to PX4's TIMESYNC. Explicit time everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20.common import (
    MAV_ESTIMATOR_TYPE_VISION,
    MAV_FRAME_BODY_FRD,
    MAV_FRAME_LOCAL_NED,
)

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.schema import param, validate

#: Indices of the diagonal in MAVLink's 21-element upper-triangle 6x6 covariance (row-major):
#: x, y, z, roll, pitch, yaw (pose) or vx, vy, vz, rates (velocity).
COV_DIAGONAL = (0, 6, 11, 15, 18, 20)
#: ODOMETRY.quality of a tracked mocap sample (0..100; -1 = failed).
QUALITY_TRACKED = 100


@dataclass(frozen=True)
class OdometrySettings:
    """``px4_bridge`` ``odometry.*``: forwarding ``uav/pose`` + ``uav/twist`` to PX4 as
    ODOMETRY (external vision for EKF2); every field declared with unit and range."""

    enabled: bool = param(True, "", "forward uav/pose (+ uav/twist) to PX4 as ODOMETRY so "
                          "EKF2 fuses the mocap (EKF2_EV_CTRL); false: PX4 has its own "
                          "position source")
    rate_hz: float = param(50.0, "Hz", "at most this many ODOMETRY per second, each new pose "
                           "once (uav/pose comes at 50 Hz; EKF2 wants >= 30 Hz)", "[30, 250]")
    position_std_m: float = param(0.005, "m", "standard deviation of the mocap position in "
                                  "pose_covariance (EKF2 takes max(this, EKF2_EVP_NOISE))",
                                  "(0, 10]")
    attitude_std_rad: float = param(0.02, "rad", "standard deviation of the mocap roll, "
                                    "pitch and yaw in pose_covariance (EKF2_EVA_NOISE is the "
                                    "floor)", "(0, 3]")
    velocity_std_mps: float = param(0.05, "m/s", "standard deviation of the uav/twist "
                                    "velocity in velocity_covariance (EKF2_EVV_NOISE is the "
                                    "floor)", "(0, 10]")
    use_px4_noise: bool = param(False, "", "send NaN as the first covariance element, so "
                                "EKF2 uses its own EKF2_EVP_NOISE / EKF2_EVA_NOISE / "
                                "EKF2_EVV_NOISE instead of the values above")
    send_velocity: bool = param(True, "", "send uav/twist's velocity (in body FRD) when it "
                                "has the pose's stamp; else the velocity is NaN (unknown); "
                                "EKF2 fuses it only with EKF2_EV_CTRL bit 2 (15)")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class OdometryFields:
    """The fields of one MAVLink ODOMETRY (pymavlink ``odometry_send`` order)."""

    time_usec: int
    frame_id: int
    child_frame_id: int
    x: float
    y: float
    z: float
    q: tuple[float, float, float, float]
    vx: float
    vy: float
    vz: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    pose_covariance: tuple[float, ...]
    velocity_covariance: tuple[float, ...]
    reset_counter: int
    estimator_type: int
    quality: int

    def send_args(self) -> tuple:
        """Positional arguments of pymavlink's ``odometry_send``."""
        return (self.time_usec, self.frame_id, self.child_frame_id, self.x, self.y, self.z,
                list(self.q), self.vx, self.vy, self.vz, self.rollspeed, self.pitchspeed,
                self.yawspeed, list(self.pose_covariance), list(self.velocity_covariance),
                self.reset_counter, self.estimator_type, self.quality)


def covariance(stds: tuple[float, ...], use_px4_noise: bool) -> tuple[float, ...]:
    """A 21-element upper-triangle covariance with ``stds`` squared on the diagonal (the
    first ``len(stds)`` diagonal entries; the rest NaN = unknown); NaN first element when
    ``use_px4_noise`` (EKF2 then uses its parameters)."""
    cov = [0.0] * 21
    for i, idx in enumerate(COV_DIAGONAL):
        cov[idx] = float(stds[i]) ** 2 if i < len(stds) else math.nan
    if use_px4_noise:
        cov[0] = math.nan
    return tuple(cov)


def odometry_fields(t: float, p_map, q_map_flu, v_map, cfg: OdometrySettings,
                    reset_counter: int = 0) -> OdometryFields:
    """ODOMETRY of a mocap pose stamped ``t`` [s, the companion's clock].

    p_map: (3,) [m; map]; q_map_flu: (4,) (w, x, y, z) FLU -> map; v_map: (3,) [m/s; map]
    or None (velocity unknown: NaN). Position -> NED by permutation and sign, attitude ->
    FRD -> NED, velocity -> body FRD (``R_ned_frd^T v_ned``). ValueError naming a
    non-finite input.
    """
    p = np.asarray(p_map, dtype=float).reshape(3)
    if not (math.isfinite(float(t)) and np.all(np.isfinite(p))):
        raise ValueError(f"odometry: non-finite stamp or position (t={t}, p={p.tolist()})")
    q_ned_frd = frames.quat_map_flu_to_ned_frd(frames.quat_normalize(q_map_flu))
    p_ned = frames.enu_to_ned(p)
    if v_map is None:
        v_frd = np.full(3, math.nan)
    else:
        v = np.asarray(v_map, dtype=float).reshape(3)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"odometry: non-finite velocity {v.tolist()}")
        v_frd = frames.rotmat_from_quat(q_ned_frd).T @ frames.enu_to_ned(v)
    a = cfg.attitude_std_rad
    pose_cov = covariance((cfg.position_std_m,) * 3 + (a, a, a), cfg.use_px4_noise)
    vel_cov = (covariance((cfg.velocity_std_mps,) * 3, cfg.use_px4_noise) if v_map is not None
               else (math.nan,) + (0.0,) * 20)
    return OdometryFields(
        time_usec=int(round(float(t) * 1e6)), frame_id=MAV_FRAME_LOCAL_NED,
        child_frame_id=MAV_FRAME_BODY_FRD,
        x=float(p_ned[0]), y=float(p_ned[1]), z=float(p_ned[2]),
        q=tuple(float(c) for c in q_ned_frd),
        vx=float(v_frd[0]), vy=float(v_frd[1]), vz=float(v_frd[2]),
        rollspeed=math.nan, pitchspeed=math.nan, yawspeed=math.nan,
        pose_covariance=pose_cov, velocity_covariance=vel_cov, reset_counter=int(reset_counter),
        estimator_type=MAV_ESTIMATOR_TYPE_VISION, quality=QUALITY_TRACKED)


def timesync_reply(tc1: int, ts1: int, now_ns: int) -> tuple[int, int] | None:
    """The answer to a TIMESYNC: ``(tc1, ts1)`` = (own time ``now_ns`` [ns], ``ts1``
    echoed) for a request (``tc1`` == 0, PX4's); None for a reply to someone else's
    request (``tc1`` != 0), which needs no answer."""
    if int(tc1) != 0:
        return None
    return int(now_ns), int(ts1)


class VisionForwarder:
    """Which ``uav/pose`` goes to PX4, and with which velocity: each new pose once, on a
    ``cfg.rate_hz`` grid of stamps.

    ``pose(t, p, q)`` and ``twist(t, v)`` return the ODOMETRY messages to send now (a list,
    usually empty or one). mocap_bridge publishes a pose and its twist under one stamp; with
    ``send_velocity`` a pose waits for the twist of its stamp (which follows within the same
    publication) and goes out when it comes; if the next pose comes first, the waiting one
    goes out without a velocity. A repeated or older stamp is never sent again: EKF2 would
    fuse an old sample as new. ``counts``: sent, without velocity, skipped by reason.
    """

    def __init__(self, cfg: OdometrySettings | None = None):
        self.cfg = cfg or OdometrySettings()
        self._period = 1.0 / self.cfg.rate_hz
        self._last_stamp: float | None = None           # newest pose taken (sent or pending)
        self._next_tick: float | None = None
        self._twist: tuple[float, np.ndarray] | None = None
        self._pending: tuple[float, np.ndarray, np.ndarray] | None = None
        self.counts: dict[str, int] = {"sent": 0, "without_velocity": 0, "not_newer": 0,
                                       "rate": 0, "invalid": 0}

    def _fields(self, t: float, p, q, v) -> list[OdometryFields]:
        try:
            out = odometry_fields(t, p, q, v, self.cfg)
        except ValueError:
            self.counts["invalid"] += 1
            return []
        self.counts["sent"] += 1
        if v is None:
            self.counts["without_velocity"] += 1
        return [out]

    def twist(self, t: float, v_map) -> list[OdometryFields]:
        """``uav/twist`` stamped ``t`` [s]: linear velocity (3,) [m/s; map]."""
        v = np.asarray(v_map, dtype=float).reshape(3)
        if not (math.isfinite(float(t)) and np.all(np.isfinite(v))):
            return []
        self._twist = (float(t), v)
        if self._pending is not None and self._pending[0] == float(t):
            (tp, p, q), self._pending = self._pending, None
            return self._fields(tp, p, q, v)
        return []

    def pose(self, t: float, p_map, q_map_flu) -> list[OdometryFields]:
        """``uav/pose`` stamped ``t`` [s]: position [m; map], attitude FLU -> map."""
        if not self.cfg.enabled:
            return []
        t = float(t)
        if self._last_stamp is not None and t <= self._last_stamp:
            self.counts["not_newer"] += 1
            return []
        # Decimation on a grid of stamps k / rate_hz (deterministic, as the mocap bridge's):
        # the first pose at or after each tick goes out; with 50 Hz poses and rate_hz 50
        # every pose, with rate_hz 30 on average 30 of them per second.
        eps = 1e-6 * self._period
        if self._next_tick is not None and t + eps < self._next_tick:
            self.counts["rate"] += 1
            return []
        self._last_stamp = t
        self._next_tick = (math.floor((t + eps) / self._period) + 1) * self._period
        out: list[OdometryFields] = []
        if self._pending is not None:          # its twist never came: without velocity
            (tp, pp, qp), self._pending = self._pending, None
            out += self._fields(tp, pp, qp, None)
        p = np.asarray(p_map, dtype=float)
        q = np.asarray(q_map_flu, dtype=float)
        if not self.cfg.send_velocity:
            return out + self._fields(t, p, q, None)
        if self._twist is not None and self._twist[0] == t:
            return out + self._fields(t, p, q, self._twist[1])
        self._pending = (t, p, q)
        return out
