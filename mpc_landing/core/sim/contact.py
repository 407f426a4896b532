"""Ground and pad contact of the simulated UAV, and the touchdown events it reports.

Frames: ``map`` (Z up) and the pad frame (x along the robot's heading, z up, origin at the
centre of the pad's top surface). Contacts are resolved by projection after each internal
plant step (no stiff spring: a fast descent cannot tunnel through a 2 ms step); the pad is
a horizontal square the gear lands on only when it comes down onto the top surface from
above, with inelastic impact and Coulomb friction (a landed UAV rides along).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.sim.platform_paths import Trajectory, quat_euler
from mpc_landing.core.sim.quadrotor import QuadrotorPlant
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams


@dataclass(frozen=True)
class TouchdownEvent:
    """The first contact after a flight.

    t: [s]; surface: "pad" or "ground"; position: (3,) UAV CoG [m; map];
    relative_velocity: (3,) UAV minus pad velocity just before impact [m/s; map] (for the
    ground too, so a near miss can be judged); horizontal_offset: (2,) CoG minus pad
    centre [m; map]; offset_pad: (2,) the same in the pad frame (x along the robot
    heading) [m]; tilt: angle of body +z from vertical [rad].
    """

    t: float
    surface: str
    position: np.ndarray
    relative_velocity: np.ndarray
    horizontal_offset: np.ndarray
    offset_pad: np.ndarray
    tilt: float

    @property
    def relative_speed(self) -> float:
        """|relative_velocity| [m/s]."""
        return float(np.linalg.norm(self.relative_velocity))


class ContactModel:
    """Ground plane (z = 0) and the moving pad top; resolved after each plant step.

    Impact is inelastic (the approach velocity along the surface normal is removed), the
    normal impulse bounds the friction impulse (Coulomb, ``gear_friction``), so a UAV
    resting with motors off sticks to the pad as long as the pad accelerates less than
    ``mu g``, and rides with it exactly (its offset in the pad frame is frozen). While
    pressed onto a surface, the gear levels the airframe (roll and pitch relax with a
    30 ms time constant) and the inner loop's integrators are frozen, as PX4 does on the
    ground.
    """

    #: Time constant of the levelling of a UAV pressed on a surface [s].
    LEVEL_TAU = 0.03
    #: Clearance [m] the gear must have had above the surface for a new touchdown event.
    AIRBORNE_CLEARANCE = 0.02

    def __init__(self, params: QuadrotorParams, trajectory: Trajectory, pad_size: float,
                 pad_height: float, surface0: str | None = None) -> None:
        self.gear = params.gear_height
        self.reach = 0.5 * pad_size + params.footprint_radius
        self.pad_top = pad_height
        self.mu = params.gear_friction
        self.traj = trajectory
        #: Surface the UAV touches now: "ground", "pad" or None.
        self.surface = surface0
        self.touchdowns: list[TouchdownEvent] = []
        # A UAV that starts in the air has been airborne: its first contact is an event.
        self._clearance = math.inf if surface0 is None else 0.0
        self._prev_gz = None
        self._stuck = None  # (offset_x, offset_y, yaw_offset) in the surface frame
        self._prev_pad_yaw = None

    def _over_pad(self, x: float, y: float, pad: tuple) -> tuple[bool, float, float]:
        dx, dy = x - pad[0], y - pad[1]
        c, s = math.cos(pad[6]), math.sin(pad[6])
        ox, oy = c * dx + s * dy, -s * dx + c * dy
        return abs(ox) <= self.reach and abs(oy) <= self.reach, ox, oy

    def resolve(self, t: float, h: float, plant: QuadrotorPlant) -> None:
        """Apply the contacts to ``plant`` after its step ending at ``t`` [s] (length h)."""
        x = plant.raw
        gz = x[2] - self.gear
        prev_gz = gz if self._prev_gz is None else self._prev_gz
        self._prev_gz = gz
        top = self.pad_top
        # The pad only matters near its height; skip evaluating the trajectory otherwise.
        near = gz < top + 0.05 or self.surface == "pad"
        pad = self.traj.xy(t) if near else None
        surface = None
        if pad is not None and gz < top:
            # Only from above (crossing test between two steps), or while already on it.
            over = self._over_pad(x[0], x[1], pad)[0]
            if over and (prev_gz >= top - 1e-9 or self.surface == "pad"):
                surface = "pad"
        if surface is None and gz < 0.0:
            surface = "ground"
        if surface is None:
            if self.surface is not None:
                self.surface = None
                self._stuck = None
                self._clearance = 0.0
            above_pad = pad is not None and gz >= top and self._over_pad(x[0], x[1], pad)[0]
            floor = top if above_pad else 0.0
            self._clearance = max(self._clearance, gz - floor)
            plant.grounded = False
            self._prev_pad_yaw = pad[6] if pad is not None else None
            return

        if surface == "pad":
            sz, svx, svy, syaw = top, pad[2], pad[3], pad[6]
            if self._prev_pad_yaw is None:
                yaw_rate = 0.0
            else:
                # Clipped: a heading that jumps (a shuttle reversing without a pause) must
                # not turn into a huge carried velocity; the pose itself is set exactly.
                yaw_rate = frames.wrap_angle(syaw - self._prev_pad_yaw) / h
                yaw_rate = max(-math.pi, min(math.pi, yaw_rate))
            self._prev_pad_yaw = syaw
            # Surface velocity at the UAV's location: the pad turns as well as translates.
            svx -= yaw_rate * (x[1] - pad[1])
            svy += yaw_rate * (x[0] - pad[0])
        else:
            sz, svx, svy, syaw, yaw_rate = 0.0, 0.0, 0.0, 0.0, 0.0
            self._prev_pad_yaw = pad[6] if pad is not None else None
        vx, vy, vz = x[3], x[4], x[5]
        if surface != self.surface:
            if self.surface is None and self._clearance > self.AIRBORNE_CLEARANCE:
                self._record(t, surface, x, pad)
            self._stuck = None
            self._clearance = 0.0
            self.surface = surface
        n_imp = -vz if vz < 0.0 else 0.0
        plant.grounded = True
        # Friction: remove the horizontal slip up to mu times the normal impulse.
        rx, ry = vx - svx, vy - svy
        slip = math.hypot(rx, ry)
        cap = self.mu * n_imp
        stick = slip <= cap + 1e-12
        if stick:
            nvx, nvy = svx, svy
        else:
            nvx, nvy = vx - rx / slip * cap, vy - ry / slip * cap
        px, py = x[0], x[1]
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        wx, wy, wz = x[10], x[11], x[12]
        if n_imp > 0.0:
            roll, pitch, yaw = frames.euler_from_quat((qw, qx, qy, qz))
            k = math.exp(-h / self.LEVEL_TAU)
            roll *= k
            pitch *= k
            wx *= k
            wy *= k
            if stick:
                if self._stuck is None:
                    # Freeze where the UAV sits in the surface frame, then carry it exactly.
                    bx, by = (pad[0], pad[1]) if surface == "pad" else (0.0, 0.0)
                    dx, dy = px - bx, py - by
                    c, s = math.cos(syaw), math.sin(syaw)
                    self._stuck = (c * dx + s * dy, -s * dx + c * dy,
                                   frames.wrap_angle(yaw - syaw))
                ox, oy, oyaw = self._stuck
                c, s = math.cos(syaw), math.sin(syaw)
                rxw, ryw = c * ox - s * oy, s * ox + c * oy
                base_x, base_y = (pad[0], pad[1]) if surface == "pad" else (0.0, 0.0)
                px, py = base_x + rxw, base_y + ryw
                if surface == "pad":
                    nvx, nvy = pad[2] - yaw_rate * ryw, pad[3] + yaw_rate * rxw
                yaw = syaw + oyaw
                wz = yaw_rate
            else:
                self._stuck = None
                wz *= k
            plant.constrain(position=(px, py, sz + self.gear), velocity=(nvx, nvy, 0.0),
                            orientation=quat_euler(roll, pitch, yaw), body_rates=(wx, wy, wz))
        else:
            # Penetrating while already moving up (lift-off under way): only project.
            self._stuck = None
            plant.constrain(position=(px, py, sz + self.gear), velocity=(nvx, nvy, vz))
        self._prev_gz = sz

    def _record(self, t: float, surface: str, x: list, pad: tuple | None) -> None:
        if pad is None:
            pad = self.traj.xy(t)
        q = (x[6], x[7], x[8], x[9])
        tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))))
        dx, dy = x[0] - pad[0], x[1] - pad[1]
        c, s = math.cos(pad[6]), math.sin(pad[6])
        self.touchdowns.append(TouchdownEvent(
            t=t, surface=surface, position=np.array(x[0:3]),
            relative_velocity=np.array([x[3] - pad[2], x[4] - pad[3], x[5]]),
            horizontal_offset=np.array([dx, dy]),
            offset_pad=np.array([c * dx + s * dy, -s * dx + c * dy]), tilt=tilt))
