"""Frames, rotations and the ROS <-> PX4 conversions, in one place.

Frames touched:

- ``map``: the world frame of the ROS side, REP-103, right-handed, X east/forward of the
  arena, Y north/left, Z up ("ENU-style").
- ``FLU``: the body frame of the ROS side (x forward, y left, z up).
- ``NED`` / ``FRD``: the world and body frames of PX4 (x north, y east, z down; x forward,
  y right, z down). Names that carry these frames end in ``_ned`` / ``_frd`` and are only
  used here and in the PX4 bridge.
- ``mocap`` frames that are Y-up (Motive/OptiTrack default) are converted to ``map`` by
  :func:`yup_to_zup`.

Quaternions are numpy arrays ``(w, x, y, z)`` (the MAVLink order, not the ROS message
field order), unit norm, Hamilton convention; ``q_a_b`` rotates vectors from frame ``b`` to
frame ``a``. Euler angles are the ZYX (yaw-pitch-roll) intrinsic sequence used by the
paper's eq. (2) and (16): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

Vectors change frames by permutation and sign (no floating rotation), as MAVROS and
px4_ros_com do: ENU (x, y, z) -> NED (y, x, -z); FLU (x, y, z) -> FRD (x, -y, -z).
"""

from __future__ import annotations

import math

import numpy as np

SQRT_HALF = math.sqrt(0.5)

#: Rotation from ``map`` (ENU) to NED, (w, x, y, z): a 180 deg turn about (1, 1, 0)/sqrt 2.
Q_NED_ENU = np.array([0.0, SQRT_HALF, SQRT_HALF, 0.0])
#: Rotation from FRD to FLU (and back): a 180 deg turn about x.
Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with non-negative w; raises ValueError on a zero or non-finite one."""
    q = np.asarray(q, dtype=float)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion {q.tolist()} is not finite or has zero norm")
    q = q / n
    return -q if q[0] < 0.0 else q


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of the ZYX Euler angles [rad]: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ])


def euler_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a unit quaternion; pitch in [-pi/2, pi/2]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_from_quat(q: np.ndarray) -> float:
    """Heading [rad] (ZYX yaw) of a unit quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rotmat_from_quat(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit (w, x, y, z) quaternion (body -> world)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_rotmat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a 3x3 rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2.0
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2.0
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2.0
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    return quat_normalize(np.array(q))


def rotate_z(v: np.ndarray, angle: float) -> np.ndarray:
    """Rotate the x, y components of a vector by ``angle`` [rad] about z (z untouched); a
    new float array (the arithmetic on Python floats: the controller calls it every step)."""
    vals = np.asarray(v, dtype=float).tolist()
    c, s = math.cos(angle), math.sin(angle)
    x, y = vals[0], vals[1]
    vals[0], vals[1] = c * x - s * y, s * x + c * y
    return np.array(vals)


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


# --- ROS (map/ENU, FLU) <-> PX4 (NED, FRD): one named function per direction ---------------

def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """Vector in ``map`` (ENU) -> NED: (x, y, z) -> (y, x, -z)."""
    return np.array([v_enu[1], v_enu[0], -v_enu[2]])


def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """Vector in NED -> ``map`` (ENU): (x, y, z) -> (y, x, -z)."""
    return np.array([v_ned[1], v_ned[0], -v_ned[2]])


def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD: (x, y, z) -> (x, -y, -z)."""
    return np.array([v_flu[0], -v_flu[1], -v_flu[2]])


def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body vector FRD -> FLU: (x, y, z) -> (x, -y, -z)."""
    return np.array([v_frd[0], -v_frd[1], -v_frd[2]])


def quat_map_flu_to_ned_frd(q_map_flu: np.ndarray) -> np.ndarray:
    """Attitude FLU->map (ROS) to FRD->NED (PX4): ``q_ned_enu ⊗ q ⊗ q_flu_frd``.

    World-frame change multiplies on the left, body-frame change on the right.
    """
    return quat_normalize(quat_multiply(quat_multiply(Q_NED_ENU, q_map_flu), Q_FLU_FRD))


def quat_ned_frd_to_map_flu(q_ned_frd: np.ndarray) -> np.ndarray:
    """Attitude FRD->NED (PX4) to FLU->map (ROS); inverse of :func:`quat_map_flu_to_ned_frd`."""
    q_enu_ned = quat_conjugate(Q_NED_ENU)
    q_frd_flu = quat_conjugate(Q_FLU_FRD)
    return quat_normalize(quat_multiply(quat_multiply(q_enu_ned, q_ned_frd), q_frd_flu))


# --- mocap ----------------------------------------------------------------------------------

#: Y-up mocap frame (x, y up, z) -> map Z-up: x_map = x, y_map = -z, z_map = y
#: (Motive's default: x right, y up, z towards the viewer). A rotation of +90 deg about x.
R_MAP_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
Q_MAP_YUP = quat_from_rotmat(R_MAP_YUP)


def yup_to_zup(p_yup: np.ndarray, q_yup_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose in a Y-up mocap frame -> pose in ``map`` (Z-up); the body frame is unchanged.

    Assumes the rigid body was defined in the mocap software with its own axes x forward,
    y up, z right-or-back consistent with the world frame, i.e. the body frame follows the
    same Y-up -> Z-up re-labelling: body FLU = R_MAP_YUP applied on both sides.
    """
    p_map = R_MAP_YUP @ np.asarray(p_yup, dtype=float)
    q_map = quat_multiply(quat_multiply(Q_MAP_YUP, q_yup_body), quat_conjugate(Q_MAP_YUP))
    return p_map, quat_normalize(q_map)
