"""Messages <-> core types, in one module. Frames are passed through unchanged (``map``).

ROS quaternions are (x, y, z, w) fields; the core uses (w, x, y, z) arrays. Stamps are
``builtin_interfaces/Time`` on the ROS side and float seconds in the core.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    AccelStamped,
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, String

from mpc_landing.core.flight.frames import quat_from_euler, yaw_from_quat
from mpc_landing.core.flight.types import (
    AttitudeThrustSetpoint,
    AutopilotState,
    PoseSample,
    Reference,
    StateTrust,
    TargetEstimate,
    Trust,
    TwistSample,
    VehicleState,
)


def stamp_to_sec(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (non-negative)."""
    ns = int(round(max(t, 0.0) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def quat_from_msg(q) -> np.ndarray:
    return np.array([q.w, q.x, q.y, q.z], dtype=float)


def _set_quat(dst, q) -> None:
    dst.w, dst.x, dst.y, dst.z = (float(v) for v in q)


def pose_from_msg(msg: PoseStamped) -> PoseSample:
    p = msg.pose.position
    return PoseSample(stamp_to_sec(msg.header.stamp), np.array([p.x, p.y, p.z], dtype=float),
                      quat_from_msg(msg.pose.orientation))


def pose_to_msg(sample: PoseSample, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = sec_to_stamp(sample.t)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
        float(v) for v in sample.position)
    _set_quat(msg.pose.orientation, sample.orientation)
    return msg


def twist_from_msg(msg: TwistStamped) -> TwistSample:
    lin, ang = msg.twist.linear, msg.twist.angular
    return TwistSample(stamp_to_sec(msg.header.stamp), np.array([lin.x, lin.y, lin.z], dtype=float),
                       np.array([ang.x, ang.y, ang.z], dtype=float))


def twist_to_msg(sample: TwistSample, frame_id: str) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = sec_to_stamp(sample.t)
    msg.header.frame_id = frame_id
    lin, ang = msg.twist.linear, msg.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in sample.linear)
    ang.x, ang.y, ang.z = (float(v) for v in sample.angular)
    return msg


def accel_from_msg(msg: AccelStamped) -> np.ndarray:
    a = msg.accel.linear
    return np.array([a.x, a.y, a.z], dtype=float)


def vehicle_state(pose: PoseSample, twist: TwistSample) -> VehicleState:
    """Pose + twist -> the controller's state (stamp of the pose)."""
    return VehicleState(pose.t, pose.position, twist.linear, pose.orientation)


def reference_from_msgs(pose: PoseStamped, twist: TwistStamped,
                        accel: np.ndarray | None = None) -> Reference:
    """``guidance/reference/{pose,twist}`` (+ optional accel) -> Reference; yaw from the pose."""
    ps = pose_from_msg(pose)
    tw = twist_from_msg(twist)
    q = ps.orientation
    n2 = float(q @ q)
    yaw = yaw_from_quat(q / math.sqrt(n2)) if n2 > 1e-18 else None
    return Reference(ps.t, ps.position, tw.linear,
                     np.zeros(3) if accel is None else accel, yaw)


def setpoint_to_msgs(sp: AttitudeThrustSetpoint, frame_id: str
                     ) -> tuple[QuaternionStamped, Vector3Stamped]:
    """The paired ``mpc/attitude_setpoint`` and ``mpc/thrust_setpoint`` (same stamp)."""
    stamp = sec_to_stamp(sp.t)
    att = QuaternionStamped()
    att.header.stamp = stamp
    att.header.frame_id = frame_id
    _set_quat(att.quaternion, sp.orientation)
    thr = Vector3Stamped()
    thr.header.stamp = stamp
    thr.header.frame_id = "base_link"
    thr.vector.z = float(sp.thrust)
    return att, thr


def setpoint_from_msgs(att: QuaternionStamped, thr: Vector3Stamped) -> AttitudeThrustSetpoint:
    """Pair the two setpoint halves; ValueError if their stamps differ."""
    if att.header.stamp != thr.header.stamp:
        raise ValueError("setpoint halves have different stamps")
    return AttitudeThrustSetpoint(stamp_to_sec(att.header.stamp), quat_from_msg(att.quaternion),
                                  float(thr.vector.z))


# --- target estimate and guidance reference (target_estimator -> guidance -> mpc_controller)
# Message types used only here are imported in the functions so this section stays an
# appendix to the module (imports are cached by Python after the first call).


def accel_to_msg(t: float, accel, frame_id: str) -> AccelStamped:
    """Linear acceleration (3,) [m/s^2; frame_id] stamped ``t`` -> AccelStamped (angular 0)."""
    msg = AccelStamped()
    msg.header.stamp = sec_to_stamp(t)
    msg.header.frame_id = frame_id
    a = msg.accel.linear
    a.x, a.y, a.z = (float(v) for v in np.asarray(accel, dtype=float).reshape(3))
    return msg


def reference_to_msgs(ref: Reference, frame_id: str, hold_yaw: float
                      ) -> tuple[PoseStamped, TwistStamped, AccelStamped]:
    """Reference -> ``guidance/reference/{pose,twist,accel}``, all stamped ``ref.t``.

    The pose orientation carries the yaw setpoint (roll = pitch = 0): ``ref.yaw``, or
    ``hold_yaw`` [rad] when the core says "hold the heading" (``ref.yaw is None``), since a
    quaternion cannot say "hold" (``reference_from_msgs`` reads the yaw back).
    """
    yaw = hold_yaw if ref.yaw is None else ref.yaw
    pose = pose_to_msg(PoseSample(ref.t, ref.position, quat_from_euler(0.0, 0.0, yaw)), frame_id)
    twist = twist_to_msg(TwistSample(ref.t, ref.velocity), frame_id)
    return pose, twist, accel_to_msg(ref.t, ref.acceleration, frame_id)


#: ``source`` of the ``target/last_measurement`` TimeReference.
LAST_MEASUREMENT_SOURCE = "platform/pose"


def target_to_msgs(est, frame_id: str):
    """TargetEstimate -> (``target/pose``, ``target/twist``, ``target/accel``,
    ``target/detected``, ``target/last_measurement``).

    pose/twist/accel and the TimeReference's header are stamped ``est.t`` (the estimate
    time); the pose orientation is identity (the estimator does not estimate the pad's
    attitude). ``time_ref`` = ``est.t - est.age``, the stamp of the last accepted
    measurement; before the first one (``age`` infinite) there is none and the fifth
    element is None.
    """
    pose = pose_to_msg(PoseSample(est.t, est.position), frame_id)
    twist = twist_to_msg(TwistSample(est.t, est.velocity), frame_id)
    accel = accel_to_msg(est.t, est.acceleration, frame_id)
    last = None
    if math.isfinite(est.age):
        last = TimeReference(time_ref=sec_to_stamp(est.t - est.age),
                             source=LAST_MEASUREMENT_SOURCE)
        last.header.stamp = pose.header.stamp
        last.header.frame_id = frame_id
    return pose, twist, accel, Bool(data=bool(est.detected)), last


def target_from_msgs(pose: PoseStamped, twist: TwistStamped, accel: AccelStamped,
                     detected: bool, last_measurement_t: float | None, now: float):
    """The guidance's TargetEstimate from the target topics (inverse of ``target_to_msgs``).

    ``t`` = the pose stamp (the estimate time); ``age`` = ``now - last_measurement_t`` [s],
    the time since the last accepted measurement at the consumer's tick ``now`` (inf when
    none has been received), so it keeps growing if the estimator falls silent.
    ``detected`` is passed through, but never true without a measurement time.
    """
    ps = pose_from_msg(pose)
    age = math.inf if last_measurement_t is None else max(0.0, now - last_measurement_t)
    return TargetEstimate(ps.t, ps.position, twist_from_msg(twist).linear, accel_from_msg(accel),
                          bool(detected) and last_measurement_t is not None, age)


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact, for comparing stamps)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    ns = max(int(ns), 0)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def touchdown_to_msg(event, index: int, stamp_offset_s: float = 0.0):
    """A :class:`mpc_landing.core.sim.simulator.TouchdownEvent` -> std_msgs/String with a JSON object.

    Keys: ``index`` (1 = first touchdown of the run), ``t`` [s; sim time plus
    ``stamp_offset_s``], ``surface`` ("pad" | "ground"), ``position`` [m; map],
    ``relative_velocity`` [m/s; map, UAV minus pad], ``relative_speed`` [m/s],
    ``horizontal_offset`` [m; map, CoG minus pad centre], ``offset_pad`` [m; pad frame],
    ``tilt`` [rad].
    """
    import json

    payload = {
        "index": int(index),
        "t": float(event.t) + stamp_offset_s,
        "surface": event.surface,
        "position": [float(v) for v in event.position],
        "relative_velocity": [float(v) for v in event.relative_velocity],
        "relative_speed": float(event.relative_speed),
        "horizontal_offset": [float(v) for v in event.horizontal_offset],
        "offset_pad": [float(v) for v in event.offset_pad],
        "tilt": float(event.tilt),
    }
    return String(data=json.dumps(payload))


def trust_to_msg(trust: StateTrust):
    """The controller's verdict on the UAV state -> ``mpc/state_trust`` (std_msgs/String,
    JSON ``{"t", "level", "reason", "since"}``: times [s] on the controller's clock, level
    one of TRUSTED | VELOCITY_ONLY | NONE)."""
    import json

    return String(data=json.dumps({"t": float(trust.t), "level": trust.level.value,
                                   "reason": trust.reason, "since": float(trust.since)}))


def trust_from_msg(msg) -> StateTrust:
    """``mpc/state_trust`` -> StateTrust; ValueError naming what is wrong."""
    import json

    try:
        d = json.loads(msg.data)
        return StateTrust(float(d["t"]), Trust(d["level"]), str(d.get("reason", "")),
                          float(d.get("since", d["t"])))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"mpc/state_trust: not a verdict ({exc}): {msg.data[:80]!r}") from None


def autopilot_from_msg(msg, now: float) -> AutopilotState | None:
    """``px4/state`` (px4_bridge's JSON ``{"mode", "armed", ...}``) -> AutopilotState at
    ``now`` [s], None while the bridge does not know PX4's state (mode UNKNOWN)."""
    import json

    try:
        d = json.loads(msg.data)
        mode, armed = str(d["mode"]), bool(d["armed"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"px4/state: not a PX4 state ({exc}): {msg.data[:80]!r}") from None
    if mode == "UNKNOWN":
        return None
    return AutopilotState(now, armed, mode == "OFFBOARD")
