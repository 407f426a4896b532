"""Stand-ins for what PX4's SIH simulator lacks: a mocap system and a moving landing pad.

SIH (PX4 SITL's built-in simulator) flies the quadrotor inside PX4 and publishes its ground
truth as HIL_STATE_QUATERNION on the SIH display link (PX4 sends from UDP 19450 + instance
to 19410 + instance). It has no mocap and no pad. This module turns that truth into

- the UAV's mocap pose in ``map`` / FLU (what ``mocap_bridge`` expects on
  ``mocap/uav/pose``), with a mocap-like noise so a vehicle at rest is not bit-identical;
- an ODOMETRY message (LOCAL_NED / BODY_FRD, estimator VISION) with the same pose for EKF2,
  sent back over the display link (never PX4's offboard port: that is px4_bridge's);
- the pad's truth from a scenario's platform path (:mod:`platform_paths`), at ground level
  (SIH has no pad body: the vehicle lands on the ground, the pad is where it should be);
- a touchdown judgement against that truth (offset from the pad centre, relative speed,
  tilt), as :class:`contact.TouchdownEvent`.

Frames and geodesy (checked against PX4's sources):

- SIH reports lat/lon [1e-7 deg] and alt [mm, AMSL] and projects them itself with
  ``MapProjection`` (``src/lib/geo/geo.cpp``): azimuthal equidistant on a sphere of
  6371 km about SIH_LOC_LAT0 / SIH_LOC_LON0 (float32 parameters, so the reference is the
  float32 value), height above SIH_LOC_H0. :class:`GeoOrigin` does the same projection:
  (lat, lon, alt) -> (north, east, down) [m; NED about the origin].
- ``map`` is ENU: map = ENU(NED) + ``map_offset`` (SIH spawns at the NED origin; the offset
  puts that spawn point where the scenario starts the UAV).
- HIL_STATE_QUATERNION's quaternion is the ground-truth attitude FRD -> NED (w, x, y, z);
  :func:`frames.quat_ned_frd_to_map_flu` gives FLU -> map. Its velocity is NED [cm/s].

Nothing here opens a socket: :class:`SihStandIn` takes decoded messages and explicit times
and returns what to publish / send, so it is tested without PX4.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as _mav

from mpc_landing.core.flight import frames
from mpc_landing.core.sim.contact import TouchdownEvent
from mpc_landing.core.sim.platform_paths import build_trajectory

#: PX4's CONSTANTS_RADIUS_OF_EARTH (src/lib/geo/geo.h) [m].
EARTH_RADIUS_M = 6371000.0
#: SIH's default SIH_LOC_LAT0, SIH_LOC_LON0 [deg], SIH_LOC_H0 [m]
#: (src/modules/simulation/simulator_sih/sih_params.c).
SIH_LAT0_DEG, SIH_LON0_DEG, SIH_H0_M = 47.397742, 8.545594, 489.4
#: SIH display link: PX4 sends from 19450 + instance to 19410 + instance
#: (ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink).
SIH_PX4_PORT, SIH_DISPLAY_PORT = 19450, 19410
#: MAVLink ids used here: pymavlink's common.xml values (not hand-typed).
MAVLINK_MSG_ID_HIL_STATE_QUATERNION = _mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS = _mav.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
MAV_CMD_SET_MESSAGE_INTERVAL = _mav.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_FRAME_LOCAL_NED = _mav.MAV_FRAME_LOCAL_NED
MAV_FRAME_BODY_FRD = _mav.MAV_FRAME_BODY_FRD
MAV_ESTIMATOR_TYPE_VISION = _mav.MAV_ESTIMATOR_TYPE_VISION


def _f32(x: float) -> float:
    """``x`` as PX4 stores a float parameter (float32), back as a double."""
    return float(np.float32(x))


@dataclasses.dataclass(frozen=True)
class GeoOrigin:
    """The reference of SIH's local frame: lat0, lon0 [deg], h0 [m, AMSL]. ``float32``:
    round them as PX4's float parameters are (SIH_LOC_* are float32)."""

    lat0_deg: float = SIH_LAT0_DEG
    lon0_deg: float = SIH_LON0_DEG
    h0_m: float = SIH_H0_M
    float32: bool = True

    def __post_init__(self) -> None:
        for name in ("lat0_deg", "lon0_deg", "h0_m"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name}: must be finite, got {v!r}")
        if not -90.0 < self.lat0_deg < 90.0:
            raise ValueError(f"lat0_deg: expected in (-90, 90), got {self.lat0_deg}")
        if not -180.0 <= self.lon0_deg <= 180.0:
            raise ValueError(f"lon0_deg: expected in [-180, 180], got {self.lon0_deg}")

    def _ref(self) -> tuple[float, float, float]:
        f = _f32 if self.float32 else float
        return math.radians(f(self.lat0_deg)), math.radians(f(self.lon0_deg)), f(self.h0_m)

    def project(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(lat, lon) [deg] -> (north, east) [m]: PX4's MapProjection::project."""
        lat0, lon0, _ = self._ref()
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        cos_d_lon = math.cos(lon - lon0)
        arg = min(1.0, max(-1.0, math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_d_lon))
        c = math.acos(arg)
        k = c / math.sin(c) if c != 0.0 else 1.0
        north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_d_lon)
        east = k * cos_lat * math.sin(lon - lon0)
        return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M

    def reproject(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(north, east) [m] -> (lat, lon) [deg]: PX4's MapProjection::reproject."""
        lat0, lon0, _ = self._ref()
        x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c == 0.0:
            return math.degrees(lat0), math.degrees(lon0)
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
        lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
        return math.degrees(lat), math.degrees(lon)

    def ned(self, lat_e7: int, lon_e7: int, alt_mm: int) -> np.ndarray:
        """HIL_STATE_QUATERNION's lat, lon [1e-7 deg], alt [mm] -> (3,) [m; NED]."""
        north, east = self.project(lat_e7 * 1e-7, lon_e7 * 1e-7)
        return np.array([north, east, -(alt_mm * 1e-3 - self._ref()[2])])


@dataclasses.dataclass(frozen=True)
class UavTruth:
    """One ground-truth sample of the UAV, ``map`` frames.

    t: arrival time [s; the caller's clock]; position: (3,) body origin [m; map] (SIH's
    body origin is at ground contact: z = 0 on the ground); q_map_flu: (4,) attitude
    FLU -> map (w, x, y, z); velocity: (3,) [m/s; map]; rates_flu: (3,) [rad/s; FLU].
    """

    t: float
    position: np.ndarray
    q_map_flu: np.ndarray
    velocity: np.ndarray
    rates_flu: np.ndarray

    @property
    def tilt(self) -> float:
        """Angle of body +z from map +z [rad]."""
        return float(math.acos(max(-1.0, min(1.0, frames.rotmat_from_quat(self.q_map_flu)[2, 2]))))


def hil_state_to_truth(msg, t: float, origin: GeoOrigin,
                       map_offset=(0.0, 0.0, 0.0)) -> UavTruth:
    """A decoded HIL_STATE_QUATERNION (pymavlink fields) -> :class:`UavTruth` in ``map``.

    ValueError naming the field if the quaternion is zero / not finite or a position is not
    finite (never a NaN pose)."""
    q = np.asarray(msg.attitude_quaternion, dtype=float)
    n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else float("nan")
    if not (math.isfinite(n) and n > 1e-6):
        raise ValueError(f"attitude_quaternion: not a rotation ({list(q)})")
    p_ned = origin.ned(msg.lat, msg.lon, msg.alt)
    if not np.all(np.isfinite(p_ned)):
        raise ValueError(f"lat/lon/alt: not finite ({msg.lat}, {msg.lon}, {msg.alt})")
    v_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 1e-2
    rates_frd = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
    return UavTruth(t=float(t),
                    position=frames.ned_to_enu(p_ned) + np.asarray(map_offset, dtype=float),
                    q_map_flu=frames.quat_ned_frd_to_map_flu(q / n),
                    velocity=frames.ned_to_enu(v_ned),
                    rates_flu=frames.frd_to_flu(rates_frd))


def odometry_fields(position_map, q_map_flu, time_usec: int) -> dict:
    """ODOMETRY for EKF2 from a mocap pose: position [m; map] -> LOCAL_NED, attitude
    FLU -> map -> FRD -> NED, child BODY_FRD, estimator VISION; velocities and rates unknown
    (NaN, EKF2_EV_CTRL = 11 fuses position and yaw only); NaN first covariance elements so
    EKF2 takes EKF2_EVP_NOISE / EKF2_EVA_NOISE (PX4 mavlink_receiver handle_message_odometry).
    The keyword arguments of pymavlink's ``odometry_encode``."""
    p_ned = frames.enu_to_ned(np.asarray(position_map, dtype=float))
    q_ned = frames.quat_map_flu_to_ned_frd(np.asarray(q_map_flu, dtype=float))
    nan = float("nan")
    cov = [nan] + [0.0] * 20
    return dict(time_usec=int(time_usec), frame_id=MAV_FRAME_LOCAL_NED,
                child_frame_id=MAV_FRAME_BODY_FRD,
                x=float(p_ned[0]), y=float(p_ned[1]), z=float(p_ned[2]),
                q=[float(v) for v in q_ned], vx=nan, vy=nan, vz=nan,
                rollspeed=nan, pitchspeed=nan, yawspeed=nan,
                pose_covariance=list(cov), velocity_covariance=list(cov),
                reset_counter=0, estimator_type=MAV_ESTIMATOR_TYPE_VISION, quality=100)


class Dequantiser:
    """A complementary filter that takes the 1e-7 deg (1.1 cm north, 0.75 cm east here)
    steps out of HIL_STATE_QUATERNION's position with its velocity (exact to 1 cm/s): the
    position is predicted with the mean velocity over the interval and pulled towards the
    measurement with ``gain`` per sample. Differenced at 100 Hz the raw steps read as
    ~1 m/s of velocity noise; after the filter the position error is about 1 mm. A
    measurement more than ``reset_m`` from the prediction (a restart, a teleport) resets."""

    def __init__(self, gain: float = 0.1, reset_m: float = 0.05):
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain: expected in (0, 1], got {gain}")
        self.gain, self.reset_m = float(gain), float(reset_m)
        self._p: np.ndarray | None = None
        self._v: np.ndarray | None = None
        self._t: float | None = None

    def __call__(self, t: float, p_meas: np.ndarray, v: np.ndarray) -> np.ndarray:
        p_meas, v = np.asarray(p_meas, dtype=float), np.asarray(v, dtype=float)
        if self._p is None or t <= self._t:
            p = p_meas.copy() if self._p is None else self._p
        else:
            pred = self._p + 0.5 * (self._v + v) * (t - self._t)
            p = (p_meas.copy() if np.linalg.norm(p_meas - pred) > self.reset_m
                 else pred + self.gain * (p_meas - pred))
        self._p, self._v, self._t = p, v, float(t)
        return p.copy()


class SampleClock:
    """Stamps for samples taken on PX4's clock, on the receiver's clock.

    SIH's truth carries no time; it is sent in the same MAVLink loop as HIL_ACTUATOR_CONTROLS,
    whose ``time_usec`` is PX4's (lockstep) time. Arrival times jitter by tens of ms on a
    loaded machine (bursts, a late poll), which reads as 5-10 cm position "jumps" at 1 m/s;
    PX4's time does not. So a sample is stamped ``source + offset``, the offset following
    the transport delay ``arrival - source`` as a soft minimum: towards a smaller delay with
    ``down`` per sample, towards a larger one with ``up`` (PX4's lockstep clock running
    slower than the wall clock makes the delay grow; at 0.97x real time and 100 Hz the
    stamps then trail by 0.03 / (100 up) = 15 ms). It re-anchors when the delay exceeds the
    offset by ``reset_s`` (PX4 stalled, restarted). A stamp is never after its arrival and
    never before the previous stamp. Times in seconds."""

    def __init__(self, down: float = 0.5, up: float = 0.02, reset_s: float = 0.25):
        if not (0.0 < up <= down <= 1.0 and reset_s > 0.0):
            raise ValueError(f"0 < up <= down <= 1 and reset_s > 0 expected, got {up}, "
                             f"{down}, {reset_s}")
        self.down, self.up, self.reset_s = float(down), float(up), float(reset_s)
        self.offset: float | None = None
        self._last_stamp: float | None = None
        self.resets = 0

    def stamp(self, source_s: float, arrival_s: float) -> float:
        delay = arrival_s - source_s
        if self.offset is None or delay - self.offset > self.reset_s:
            if self.offset is not None:
                self.resets += 1
            self.offset = delay
        else:
            err = delay - self.offset
            self.offset += (self.down if err < 0.0 else self.up) * err
        t = min(source_s + self.offset, arrival_s)
        if self._last_stamp is not None:
            t = max(t, self._last_stamp)
        self._last_stamp = t
        return t


def message_interval_params(msg_id: int, rate_hz: float) -> tuple[float, ...]:
    """MAV_CMD_SET_MESSAGE_INTERVAL params 1..7: message id, interval [us]."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz: expected > 0, got {rate_hz!r}")
    return (float(msg_id), 1e6 / rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class PadPose:
    """The pad's truth: t [s; pad clock]; position (3,) top centre [m; map]; velocity (3,)
    [m/s; map]; yaw [rad; map]; q_map_pad (4,) its attitude (yaw only)."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    yaw: float

    @property
    def q_map_pad(self) -> np.ndarray:
        return frames.quat_from_euler(0.0, 0.0, self.yaw)


class SihStandIn:
    """Mocap, pad and touchdown judge around SIH's truth, driven with explicit times.

    ``scenario``: its platform (path, size, accel) and the UAV's start position (where the
    SIH spawn point lies in ``map``); the pad height is taken as 0 (SIH has no pad body).
    ``platform_speed`` [m/s] overrides the path's speed (None: the scenario's).
    ``wait_for_takeoff``: the pad holds still until the UAV first climbs above
    ``takeoff_alt_m`` (the scenario's geometry at take-off, as in the simulator, whatever
    EKF2 took to settle). ``noise`` (pos_std_m, att_std_deg) and ``rng``: the mocap's noise.
    ``contact_alt_m``: the UAV is on the ground at or below this height [m].
    ``hard_ground``: the truth never goes below z = 0 (SIH's fake ground is soft: after a
    0.5 m/s touchdown its body sank to -0.175 m and rested at -0.045 m, which a real floor
    and a real mocap never show; the guidance reads that as an implausible position)."""

    def __init__(self, scenario, origin: GeoOrigin | None = None,
                 platform_speed: float | None = None, wait_for_takeoff: bool = True,
                 takeoff_alt_m: float = 0.1, contact_alt_m: float = 0.02,
                 noise: tuple[float, float] = (0.0, 0.0), rng: np.random.Generator | None = None,
                 hard_ground: bool = True):
        platform = dataclasses.replace(scenario.platform, height_m=0.0)
        if platform_speed is not None:
            if not hasattr(platform.trajectory, "speed"):
                raise ValueError(f"platform_speed: the scenario's path "
                                 f"'{platform.trajectory.type}' has no single speed")
            if not (math.isfinite(platform_speed) and 0.0 <= platform_speed <= 5.0):
                raise ValueError(f"platform_speed: expected in [0, 5] m/s, got {platform_speed}")
            platform = dataclasses.replace(
                platform, trajectory=dataclasses.replace(platform.trajectory,
                                                         speed=float(platform_speed)))
        self.platform = platform
        self.pad_half_size_m = platform.size_m / 2.0
        self.trajectory = build_trajectory(platform, scenario.seed)
        start = np.asarray(scenario.uav.start_position, dtype=float)
        self.map_offset = np.array([start[0], start[1], 0.0])
        self.origin = origin or GeoOrigin()
        self.wait_for_takeoff = bool(wait_for_takeoff)
        self.takeoff_alt_m = float(takeoff_alt_m)
        self.contact_alt_m = float(contact_alt_m)
        self.pos_std_m, att_std_deg = (float(noise[0]), float(noise[1]))
        self.att_std_rad = math.radians(att_std_deg)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.hard_ground = bool(hard_ground)
        self.dequantise = Dequantiser()
        self.below_ground = 0            # truth samples lifted to the floor
        self.t_start: float | None = None    # pad clock zero [s; caller's clock]
        self.t_takeoff: float | None = None
        self.airborne = False
        self.max_tilt_rad = 0.0
        self.touchdowns: list[TouchdownEvent] = []
        self._last: UavTruth | None = None

    # --- the pad ------------------------------------------------------------------------
    def pad_time(self, t: float) -> float:
        """Time on the pad's path [s]: 0 until it starts (first call / take-off)."""
        if self.t_start is None:
            if not self.wait_for_takeoff:
                self.t_start = t
            return 0.0
        return max(0.0, t - self.t_start)

    def pad(self, t: float) -> PadPose:
        """The pad's truth at ``t`` [s; caller's clock]."""
        tp = self.pad_time(t)
        s = self.trajectory.state(tp)
        return PadPose(t=tp, position=s.position, velocity=s.velocity, yaw=float(s.yaw))

    # --- the UAV ------------------------------------------------------------------------
    def truth(self, msg, t: float) -> UavTruth:
        """HIL_STATE_QUATERNION at ``t`` -> truth in ``map``; updates take-off, tilt and
        touchdown bookkeeping (:meth:`_judge`)."""
        truth = hil_state_to_truth(msg, t, self.origin, self.map_offset)
        truth = dataclasses.replace(truth, position=self.dequantise(t, truth.position,
                                                                     truth.velocity))
        if self.hard_ground and truth.position[2] < 0.0:
            self.below_ground += 1
            p, v = truth.position.copy(), truth.velocity.copy()
            p[2], v[2] = 0.0, max(0.0, v[2])
            truth = dataclasses.replace(truth, position=p, velocity=v)
        self._judge(truth)
        self._last = truth
        return truth

    def mocap(self, truth: UavTruth | PadPose) -> tuple[np.ndarray, np.ndarray]:
        """The mocap's measurement of the UAV's or the pad's truth: (position [m; map], q
        body -> map) with Gaussian noise (position per axis, attitude a small random
        rotation): a real system never repeats a pose bit for bit, even at rest."""
        p = truth.position + (self.rng.normal(0.0, self.pos_std_m, 3) if self.pos_std_m else 0.0)
        q = truth.q_map_flu if isinstance(truth, UavTruth) else truth.q_map_pad
        if self.att_std_rad:
            rv = self.rng.normal(0.0, self.att_std_rad, 3)
            q = frames.quat_multiply(q, frames.quat_from_euler(*rv))
        return p, frames.quat_normalize(q)

    def _judge(self, truth: UavTruth) -> None:
        z = truth.position[2]
        if not self.airborne and z > self.takeoff_alt_m:
            self.airborne = True
            if self.t_takeoff is None:
                self.t_takeoff = truth.t
                if self.t_start is None:
                    self.t_start = truth.t
        if self.airborne:
            self.max_tilt_rad = max(self.max_tilt_rad, truth.tilt)
            if z <= self.contact_alt_m:
                self.airborne = False
                before = self._last if self._last is not None else truth
                self.touchdowns.append(self._touchdown(truth, before))

    def _touchdown(self, truth: UavTruth, before: UavTruth) -> TouchdownEvent:
        pad = self.pad(truth.t)
        offset = truth.position[:2] - pad.position[:2]
        c, s = math.cos(pad.yaw), math.sin(pad.yaw)
        offset_pad = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
        on_pad = bool(np.all(np.abs(offset_pad) <= self.pad_half_size_m))
        return TouchdownEvent(t=truth.t, surface="pad" if on_pad else "ground",
                              position=truth.position.copy(),
                              relative_velocity=before.velocity - pad.velocity,
                              horizontal_offset=offset, offset_pad=offset_pad,
                              tilt=truth.tilt)
