"""Physical and inner-loop parameters of the simulated quadrotor (AR.Drone 2.0 frame).

Frames: body FLU for inertia, drag and rates; ``map`` (Z up) for gravity. The values not in
the paper (inertia, arm length, motor constants) carry their source next to them. Used by
:mod:`mpc_landing.core.sim.quadrotor` (rigid body, motors) and
:mod:`mpc_landing.core.sim.attitude_loop` (the PX4-like attitude controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpc_landing.core.flight.config import (
    ConfigError,
    check_positive,
    check_range,
    check_vector,
)

_DEG = math.pi / 180.0
_SIN45 = math.sqrt(0.5)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical and inner-loop parameters of the simulated quadrotor (SI units).

    Values not given by the paper come from published AR.Drone 2.0 data, cited per field.
    Where no published number was found, the value is an estimate and says why.

    Rigid body and motors
    ---------------------
    mass : [kg] 0.538, the paper's AR.Drone 2.0 frame with a PX4 board (the m of eq. (17),
        docs/design.md, "The paper").
    gravity : [m/s^2] 9.81, the paper's g.
    inertia : (Ixx, Iyy, Izz) [kg m^2; FLU] (2.237568e-3, 2.985236e-3, 4.80374e-3):
        AR.Drone 2.0 identified values reported by Q. Li, "Grey-box system identification
        of a quadrotor unmanned aerial vehicle", MSc thesis, TU Delft, 2014, as they appear
        in public AR.Drone 2.0 simulation models (an ``ArDrone2`` ``iParameters.m``); that
        identification was done at 0.429 kg. The 0.11 kg PX4 board and battery sit near the
        centre, so the inertia is kept (estimate: a 0.11 kg mass within 3 cm of the CoG
        adds < 1e-4 kg m^2).
    arm_length : [m] 0.1785, motor axis to CoG (same source, AR.Drone 2.0).
    k_f : [N/(rad/s)^2] 8.048e-6, rotor thrust constant of eq. (5) (same source). Check:
        at the hover speed the AR.Drone developer guide reports (28 500 rpm at the motor,
        8.625:1 gear, i.e. 346 rad/s at the rotor) this gives 4 x 0.96 N = 3.9 N, the weight
        of the stock 0.4 kg drone.
    k_tau : [N m/(rad/s)^2] 2.423e-7, rotor drag-torque constant of eq. (6) (same
        source); k_c = k_tau / k_f = 0.030 m.
    motor_tau : [s] 0.025, first-order time constant of the rotor speed. Estimate: no
        AR.Drone figure was found; 20-30 ms is the usual value for brushless motors with
        ~20 cm propellers (the design brief's range).
    hover_thrust : [-] 0.5, normalized collective thrust that holds hover in the
        controller's belief (PX4's MPC_THR_HOVER convention). Full thrust (1.0) is
        ``mass * gravity / hover_thrust`` = 10.6 N, a thrust-to-weight ratio of 2.
        Estimate: the stock AR.Drone hovers near mid-throttle with its 0.4 kg; with the
        heavier 0.538 kg frame the ratio 2 is kept as the brief's default.
    thrust_scale : [-] 1.0, true thrust / believed thrust (k_f and k_tau of the real
        rotors are multiplied by it). 0.98 makes the real vehicle 2 % weaker than the
        controller thinks (a battery sagging, a hover-thrust error).
    drag : (dx, dy, dz) [N s/m; FLU] (0.20, 0.20, 0.10), linear drag force per unit of
        body-frame velocity. Estimate: Parrot's 5 m/s top speed at the 12 deg tilt limit of
        the AR.Drone firmware gives d = m g tan(12 deg) / 5 m/s = 0.22 N s/m horizontally
        (for 0.538 kg); the vertical value is a guess at half of it.

    Inner loop (PX4-like)
    ---------------------
    att_p : (roll, pitch, yaw) [1/s] (5.0, 5.0, 2.8): attitude P gains. PX4's defaults are
        MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8; roll/pitch are lowered to 5.0 because
        this plant has no gyro filtering or ESC delay, with which 6.5 settles a 10 deg step
        in 0.32 s, faster than a real PX4 on this frame; 5.0 gives 0.455 s, inside the
        paper's < 0.6 s and without overshoot.
    yaw_weight : [-] 0.4, PX4's MC_YAW_WEIGHT: yaw is given less priority than tilt.
    rate_max : (roll, pitch, yaw) [rad/s] (3.84, 3.84, 3.49): rate setpoint limits, PX4's
        MC_ROLLRATE_MAX, MC_PITCHRATE_MAX = 220 deg/s, MC_YAWRATE_MAX = 200 deg/s.
    rate_p : (roll, pitch, yaw) [1/s] (20, 20, 10): rate loop P, as angular acceleration
        per rate error (PX4 normalizes torque by its actuator range instead); with the
        25 ms motor lag the roll/pitch rate loop is a well-damped ~28 rad/s loop.
    rate_i : [1/s^2] rate loop I gains; rate_d : [-] rate loop D gains (on the measured
        rate); rate_i_max : [rad/s^2] integrator limit.
    tilt_bias_deg : (roll, pitch) [deg] (0, 0): the attitude estimate of the inner loop is
        off by this rotation (a mis-levelled IMU); the vehicle settles with its true tilt
        off by minus this amount.

    Integration and landing gear
    ----------------------------
    dt_internal : [s] 0.002 (500 Hz), RK4 step and inner-loop period; at most 0.002.
    gear_height : [m] 0.05, landing-gear contact point below the CoG (AR.Drone 2.0 with
        the indoor hull stands a few cm tall; estimate).
    footprint_radius : [m] 0.12, horizontal radius of the gear footprint: the UAV rests on
        the pad as long as its CoG is within the pad square grown by this radius (estimate,
        the motors sit 0.18 m from the centre).
    gear_friction : [-] 0.8, Coulomb friction coefficient of the gear on ground and pad
        (estimate for rubber feet on plywood).
    """

    mass: float = 0.538
    gravity: float = 9.81
    inertia: tuple = (2.237568e-3, 2.985236e-3, 4.80374e-3)
    arm_length: float = 0.1785
    k_f: float = 8.048e-6
    k_tau: float = 2.423e-7
    motor_tau: float = 0.025
    hover_thrust: float = 0.5
    thrust_scale: float = 1.0
    drag: tuple = (0.20, 0.20, 0.10)
    att_p: tuple = (5.0, 5.0, 2.8)
    yaw_weight: float = 0.4
    rate_max: tuple = (220.0 * _DEG, 220.0 * _DEG, 200.0 * _DEG)
    rate_p: tuple = (20.0, 20.0, 10.0)
    rate_i: tuple = (8.0, 8.0, 4.0)
    rate_d: tuple = (0.05, 0.05, 0.0)
    rate_i_max: float = 20.0
    tilt_bias_deg: tuple = (0.0, 0.0)
    dt_internal: float = 0.002
    gear_height: float = 0.05
    footprint_radius: float = 0.12
    gear_friction: float = 0.8

    def __post_init__(self) -> None:
        for name in ("mass", "gravity", "arm_length", "k_f", "k_tau", "rate_i_max"):
            check_positive(name, getattr(self, name))
        check_range("motor_tau", self.motor_tau, 0.001, 0.5)
        check_range("hover_thrust", self.hover_thrust, 0.05, 0.95)
        check_range("thrust_scale", self.thrust_scale, 0.5, 1.5)
        check_range("yaw_weight", self.yaw_weight, 0.0, 1.0, lo_open=True)
        check_range("dt_internal", self.dt_internal, 1e-4, 0.002)
        check_range("gear_height", self.gear_height, 0.0, 1.0)
        check_range("footprint_radius", self.footprint_radius, 0.0, 1.0)
        check_range("gear_friction", self.gear_friction, 0.0, 5.0)
        vectors = {"inertia": 3, "drag": 3, "att_p": 3, "rate_max": 3, "rate_p": 3,
                   "rate_i": 3, "rate_d": 3, "tilt_bias_deg": 2}
        for name, size in vectors.items():
            vec = check_vector(name, getattr(self, name), size)
            object.__setattr__(self, name, vec)
        for i, v in enumerate(self.inertia):
            check_positive(f"inertia[{i}]", v)
        for name in ("att_p", "rate_max", "rate_p"):
            for i, v in enumerate(getattr(self, name)):
                check_positive(f"{name}[{i}]", v)
        for name in ("drag", "rate_i", "rate_d"):
            for i, v in enumerate(getattr(self, name)):
                check_range(f"{name}[{i}]", v, 0.0)
        for i, v in enumerate(self.tilt_bias_deg):
            check_range(f"tilt_bias_deg[{i}]", v, -10.0, 10.0)
        ixx, iyy, izz = self.inertia
        # Triangle inequality of principal moments: anything else is not a rigid body.
        if ixx + iyy < izz * (1 - 1e-9) or iyy + izz < ixx or izz + ixx < iyy:
            raise ConfigError(f"inertia: {self.inertia} violates the triangle inequality")

    @property
    def max_total_thrust(self) -> float:
        """Collective thrust at normalized thrust 1.0, as the controller believes [N]."""
        return self.mass * self.gravity / self.hover_thrust

    @property
    def max_motor_speed(self) -> float:
        """Rotor speed at full thrust [rad/s]."""
        return math.sqrt(self.max_total_thrust / 4.0 / self.k_f)

    @property
    def lever_arm(self) -> float:
        """k_a of eq. (11) for the X frame: arm_length * sin(45 deg) [m]."""
        return self.arm_length * _SIN45

    @property
    def hover_motor_speed(self) -> float:
        """Rotor speed that holds the true vehicle in hover [rad/s]."""
        return math.sqrt(self.mass * self.gravity / 4.0 / (self.k_f * self.thrust_scale))
