"""The data that crosses the node boundaries (DESIGN §2), as small frozen dataclasses.

Each type mirrors one topic so that the ROS-free runner and the node graph exchange exactly
the same information. All positions and velocities are in ``map`` (Z-up), orientations are
(w, x, y, z) quaternions rotating body FLU into ``map``, times ``t`` are seconds on the
clock of whoever produced the sample (sim time in simulation).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np


def finite_vector(name: str, value, size: int) -> np.ndarray:
    """``value`` as a float array of ``size`` finite entries; ValueError naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} values, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite value in {arr.tolist()}")
    return arr


def finite_scalar(name: str, value) -> float:
    """``value`` as a finite float; ValueError naming ``name`` otherwise."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: non-finite value {value!r}")
    return v


@dataclass(frozen=True)
class PoseSample:
    """A stamped pose (``uav/pose``, ``platform/pose``, ``target/pose``).

    t: stamp [s]; position: (3,) [m; map]; orientation: (4,) (w, x, y, z) FLU -> map.
    """

    t: float
    position: np.ndarray
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))


@dataclass(frozen=True)
class TwistSample:
    """A stamped twist (``uav/twist``, ``target/twist``).

    t: stamp [s]; linear: (3,) [m/s; map]; angular: (3,) [rad/s; FLU body].
    """

    t: float
    linear: np.ndarray
    angular: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Reference:
    """The guidance output r(k) of the paper (``guidance/reference/{pose,twist}``).

    t: stamp [s]; position: (3,) [m; map]; velocity: (3,) [m/s; map];
    acceleration: (3,) [m/s^2; map], feed-forward for the horizon preview (zero when the
    guidance has none); yaw: desired heading [rad; map], ``None`` = hold the current one.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float | None = None


@dataclass(frozen=True)
class AttitudeThrustSetpoint:
    """``mpc/attitude_setpoint`` + ``mpc/thrust_setpoint``, always paired by one stamp.

    t: stamp [s]; orientation: (4,) (w, x, y, z) desired FLU -> map; thrust: normalized
    collective thrust along body +z, 0..1 (PX4's convention; hover is ``hover_thrust``).
    """

    t: float
    orientation: np.ndarray
    thrust: float


class InvalidSetpoint(ValueError):
    """A setpoint refused by its receiver; ``field`` names what was wrong ("t", "type",
    "orientation", "thrust"), so callers count refusals by it, not by the message text."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class Mode(str, enum.Enum):
    """Guidance phases (``guidance/mode``): the paper's four plus the safety ends."""

    IDLE = "IDLE"
    TAKEOFF = "TAKEOFF"
    PATROL = "PATROL"
    TRACKING = "TRACKING"
    LANDING = "LANDING"
    LANDED = "LANDED"
    #: Search cap reached or geofence breach: hold position, then land in place.
    ABORT = "ABORT"


@dataclass(frozen=True)
class VehicleState:
    """The UAV state the controller consumes (``uav/pose`` + ``uav/twist``).

    t: stamp of the measurement [s]; position: (3,) [m; map]; velocity: (3,) [m/s; map];
    orientation: (4,) (w, x, y, z) FLU -> map.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))


@dataclass(frozen=True)
class TargetEstimate:
    """The target estimator's output (``target/pose``, ``target/twist``, ``target/detected``).

    t: time the estimate refers to [s] (the estimator's update time; between measurements
    the state is predicted forward to it); position: (3,) pad centre, top surface [m; map];
    velocity: (3,) [m/s; map]; acceleration: (3,) [m/s^2; map] (zero for the
    constant-velocity and the paper's estimator); detected: a measurement arrived within
    the estimator's ``lost_timeout``; age: time since the last accepted measurement [s]
    (``inf`` before the first one).
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    detected: bool = False
    age: float = math.inf
