"""The data that crosses the node boundaries (docs/design.md, "Topics"), as small frozen dataclasses.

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
    guidance has none); yaw: desired heading [rad; map], ``None`` = hold the current one;
    tilt_max: a bound on the combined tilt for this step [rad] (the guidance keeps the pad
    in a body camera's view), ``None`` = the controller's own bound only.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float | None = None
    tilt_max: float | None = None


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
    #: Search cap reached, a timeout, or the geofence (breach or predicted stopping point
    #: outside it): hold position, then land in place.
    ABORT = "ABORT"
    #: Loss of information with the UAV position still trusted (the state came back after
    #: a loss, the guidance joined a flight, the autopilot left OFFBOARD): hold position,
    #: then land in place; never back to a landing on the pad.
    FAILSAFE_HOLD = "FAILSAFE_HOLD"
    #: The UAV position is not trusted (stale, frozen, jumped or implausible): the
    #: controller flies level and descends at a set rate; motors off only on a confirmed
    #: ground contact judged without the position (velocity and thrust).
    FAILSAFE_DESCEND = "FAILSAFE_DESCEND"


#: [m] a vehicle that has moved this far from where its take-off began has left
#: the ground: five standard deviations of a noisy lab mocap (4 mm), the height an
#: unmodelled 0.5 m/s^2 sag moves a vehicle in 0.3 s. The controller's observer learns the
#: vertical disturbance, and the take-off's climb re-bases on the vehicle, from there on.
LIFTOFF_M = 0.02

#: Modes in which the guidance holds the motors on and flies.
FLYING_MODES = frozenset({Mode.TAKEOFF, Mode.PATROL, Mode.TRACKING, Mode.LANDING, Mode.ABORT,
                          Mode.FAILSAFE_HOLD, Mode.FAILSAFE_DESCEND})

#: Modes whose end (motors off) is a safe end away from the pad.
SAFE_END_MODES = frozenset({Mode.ABORT, Mode.FAILSAFE_HOLD, Mode.FAILSAFE_DESCEND})


class Trust(str, enum.Enum):
    """How far the UAV state (``uav/pose`` + ``uav/twist``) can be believed."""

    #: Fresh, changing, consistent with the commanded motion: position and velocity usable.
    TRUSTED = "TRUSTED"
    #: Fresh and self-consistent again, but the position jumped away from where the
    #: commanded motion put it (and stays there): velocity usable, absolute position not.
    VELOCITY_ONLY = "VELOCITY_ONLY"
    #: Stale, frozen or implausible: nothing usable.
    NONE = "NONE"


@dataclass(frozen=True)
class StateTrust:
    """The controller's verdict on the UAV state (``mpc/state_trust``).

    t: time of the verdict [s]; level: :class:`Trust`; reason: why (empty when trusted
    from the start); since: time the level was entered [s].
    """

    t: float
    level: Trust
    reason: str = ""
    since: float = 0.0

    @property
    def trusted(self) -> bool:
        return self.level is Trust.TRUSTED


@dataclass(frozen=True)
class AutopilotState:
    """What the autopilot (PX4, or the sim's stand-in) reports about itself.

    t: time of the report [s]; armed: motors armed; offboard: in OFFBOARD mode (the
    companion has authority); landed: the autopilot's own land detector says landed
    (``None`` when not reported).
    """

    t: float
    armed: bool
    offboard: bool = True
    landed: bool | None = None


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
