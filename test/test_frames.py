"""Frame conversions with hand-computed values (as MAVROS tests them) and invariants."""

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mpc_landing.core.flight import frames

angles = st.floats(-math.pi, math.pi, allow_nan=False)


def assert_same_rotation(q1, q2, tol=1e-9):
    """q and -q are the same rotation (w = 0 leaves the sign to rounding)."""
    assert abs(abs(float(np.dot(q1, q2))) - 1.0) < tol, (q1, q2)


def test_vectors_by_permutation_and_sign():
    np.testing.assert_array_equal(frames.enu_to_ned(np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(frames.ned_to_enu(np.array([2.0, 1.0, -3.0])), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(frames.flu_to_frd(np.array([1.0, 2.0, 3.0])), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(frames.frd_to_flu(np.array([1.0, -2.0, -3.0])), [1.0, 2.0, 3.0])


def test_attitude_hand_cases():
    s = math.sqrt(0.5)
    # Level, nose along ENU x (east): in NED that is yaw +90 deg about down.
    q = frames.quat_map_flu_to_ned_frd(np.array([1.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(q, [s, 0.0, 0.0, s], atol=1e-12)
    # Level, nose north (ENU yaw +90 deg): NED yaw 0 -> identity.
    q = frames.quat_map_flu_to_ned_frd(frames.quat_from_euler(0.0, 0.0, math.pi / 2))
    np.testing.assert_allclose(q, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    # Nose north, FLU roll +r (right-handed about forward: the left wing goes up, the right
    # wing down) is FRD roll +r: both rotate right-handed about the same forward axis.
    r = math.radians(10.0)
    q = frames.quat_map_flu_to_ned_frd(frames.quat_from_euler(r, 0.0, math.pi / 2))
    roll, pitch, yaw = frames.euler_from_quat(q)
    assert math.isclose(roll, r, abs_tol=1e-12) and abs(pitch) < 1e-12 and abs(yaw) < 1e-12
    # FLU pitch +p (nose down, accelerates forward) is FRD pitch -p (FRD +pitch = nose up).
    q = frames.quat_map_flu_to_ned_frd(frames.quat_from_euler(0.0, r, math.pi / 2))
    roll, pitch, yaw = frames.euler_from_quat(q)
    assert math.isclose(pitch, -r, abs_tol=1e-12) and abs(roll) < 1e-12


@settings(max_examples=300, deadline=None)
@example(0.0, 0.0, math.pi)   # w = 0: the sign of q is arbitrary
@given(angles, st.floats(-1.5, 1.5), angles)
def test_round_trips_and_norm(roll, pitch, yaw):
    q = frames.quat_from_euler(roll, pitch, yaw)
    assert math.isclose(np.linalg.norm(q), 1.0, abs_tol=1e-12)
    r2, p2, y2 = frames.euler_from_quat(q)
    assert_same_rotation(frames.quat_from_euler(r2, p2, y2), q)
    q_ned = frames.quat_map_flu_to_ned_frd(q)
    assert math.isclose(np.linalg.norm(q_ned), 1.0, abs_tol=1e-12)
    assert_same_rotation(frames.quat_ned_frd_to_map_flu(q_ned), q)
    # The conversion is a change of frames: body vectors map consistently.
    v_flu = np.array([0.3, -1.2, 2.0])
    lhs = frames.enu_to_ned(frames.rotmat_from_quat(q) @ v_flu)
    rhs = frames.rotmat_from_quat(q_ned) @ frames.flu_to_frd(v_flu)
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)
    assert_same_rotation(frames.quat_from_rotmat(frames.rotmat_from_quat(q)), q)


def test_euler_matches_paper_eq16_thrust_direction():
    # eq. (16): thrust direction = [s(phi)s(psi) + c(phi)s(theta)c(psi),
    #                                -s(phi)c(psi) + c(phi)s(theta)s(psi), c(phi)c(theta)]
    phi, theta, psi = 0.2, -0.3, 1.1
    z = frames.rotmat_from_quat(frames.quat_from_euler(phi, theta, psi))[:, 2]
    expected = [math.sin(phi) * math.sin(psi) + math.cos(phi) * math.sin(theta) * math.cos(psi),
                -math.sin(phi) * math.cos(psi) + math.cos(phi) * math.sin(theta) * math.sin(psi),
                math.cos(phi) * math.cos(theta)]
    np.testing.assert_allclose(z, expected, atol=1e-12)


def test_yup_to_zup_hand_case():
    # Y-up (x right, y up, z toward viewer): a point 2 m up, 1 m toward the viewer
    p, q = frames.yup_to_zup(np.array([0.5, 2.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(p, [0.5, -1.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(q, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_normalize_rejects_bad_quaternions():
    import pytest
    with pytest.raises(ValueError, match="zero norm"):
        frames.quat_normalize(np.zeros(4))
    with pytest.raises(ValueError, match="not finite"):
        frames.quat_normalize(np.array([np.nan, 0, 0, 1.0]))


# --- cross-checks against scipy.spatial.transform.Rotation (scalar-last quaternions) --------


def _scipy_q(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


@settings(max_examples=200)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_euler_conversions_match_scipy_zyx(roll, pitch, yaw):
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    q = frames.quat_from_euler(roll, pitch, yaw)
    assert_same_rotation(q, _scipy_q(r))
    np.testing.assert_allclose(frames.rotmat_from_quat(q), r.as_matrix(), atol=1e-12)
    y2, p2, r2 = r.as_euler("ZYX")
    got = frames.euler_from_quat(q)
    np.testing.assert_allclose([frames.wrap_angle(got[0] - r2), got[1] - p2,
                                frames.wrap_angle(got[2] - y2)], 0.0, atol=1e-9)
    assert abs(frames.wrap_angle(frames.yaw_from_quat(q) - y2)) < 1e-9


quats = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: float(np.linalg.norm(v)) > 1e-3)


@settings(max_examples=200)
@given(quats, quats)
def test_products_and_matrices_match_scipy(a, b):
    qa, qb = frames.quat_normalize(np.array(a)), frames.quat_normalize(np.array(b))
    ra = Rotation.from_quat([qa[1], qa[2], qa[3], qa[0]])
    rb = Rotation.from_quat([qb[1], qb[2], qb[3], qb[0]])
    assert_same_rotation(frames.quat_multiply(qa, qb), _scipy_q(ra * rb))
    assert_same_rotation(frames.quat_conjugate(qa), _scipy_q(ra.inv()))
    assert_same_rotation(frames.quat_from_rotmat(ra.as_matrix()), qa)
    np.testing.assert_allclose(frames.rotmat_from_quat(qa), ra.as_matrix(), atol=1e-12)
