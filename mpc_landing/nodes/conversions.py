"""Messages <-> core types, in one module. Frames are passed through unchanged (``map``).

ROS quaternions are (x, y, z, w) fields; the core uses (w, x, y, z) arrays. Stamps are
``builtin_interfaces/Time`` on the ROS side and float seconds in the core.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (AccelStamped, PoseStamped, QuaternionStamped, TwistStamped,
                               Vector3Stamped)

from mpc_landing.core.types import (AttitudeThrustSetpoint, PoseSample, Reference, TwistSample,
                                    VehicleState)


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
    from mpc_landing.core.frames import yaw_from_quat

    ps = pose_from_msg(pose)
    tw = twist_from_msg(twist)
    q = ps.orientation
    yaw = yaw_from_quat(q / np.linalg.norm(q)) if np.linalg.norm(q) > 1e-9 else None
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
