"""The position controller with its onboard failsafe layer (what ``mpc_controller`` runs).

Frames: ``map`` (Z up) for positions [m], velocities [m/s], accelerations [m/s^2];
attitudes (w, x, y, z) FLU -> map; thrust normalised 0..1. Time only from arguments.

:class:`SafeController` wraps a position controller (the MPC, or a baseline with the same
interface) and a :class:`~mpc_landing.core.flight.state_monitor.StateMonitor`. Each step,
with the monitor's verdict on the UAV state and whether a fresh reference came:

============  ===============  ==========================================================
trust         reference        action
============  ===============  ==========================================================
TRUSTED       fresh            NOMINAL: the controller on the guidance's reference
TRUSTED       none (guidance   REFERENCE_HOLD: hold where the reference was lost for
              silent)          ``reference_hold_s``, then descend in place (the controller
                               on a descending reference)
VELOCITY_ONLY any              POSITION_LOST_DESCENT: PX4's "Land" without position: level
                               attitude, the measured horizontal velocity damped, the
                               vertical speed held at ``descent_speed`` (a low-gain PI on
                               the measured vz: robust to offsets, noise and delay)
NONE          any              BLIND_DESCENT: the same law at once (within the period the
                               fault is seen: the old tilt is never flown on), on the
                               monitor's prediction from the commands instead of a
                               measurement; after ``blind_handover_s`` HANDOVER: no
                               setpoints, PX4's offboard-loss Land takes over
============  ===============  ==========================================================

The descent law ramps the thrust down when the vertical speed stays near zero although it
commands a descent (ground contact: PX4's Land does the same), so that a vehicle on the
ground comes to a thrust no vehicle can hover at.

REFERENCE_HOLD and POSITION_LOST_DESCENT end in GROUND_IDLE (level, ``idle_thrust``) once
the controller's own land detector confirms a vertical standstill at low thrust for
``land_time_s``; the guidance, when alive, switches the motors off on its own confirmed
detection. BLIND_DESCENT never goes idle (nothing measured can confirm a landing). Nothing here raises: an
exception of the wrapped controller gives a level hover at the last yaw, counted.
"""

from __future__ import annotations

import collections
import enum
import math
import time
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.land_detector import (
    LandDetector,
    LandStage,
    unknown_surface_contact,
)
from mpc_landing.core.flight.mpc import MPCCommand, PositionMPC, Status
from mpc_landing.core.flight.state_monitor import (
    DISTURBANCE_Z_MAX,
    FailsafeSettings,
    StateMonitor,
)
from mpc_landing.core.flight.types import Reference, StateTrust, Trust, VehicleState

#: The descent law's vertical speed loop: proportional [1/s] and integral [1/s^2] gains
#: on the vertical speed error, giving an acceleration [m/s^2]; low for a wide delay margin
#: (crossover ~1.5 rad/s: 20 deg of phase lost to 0.25 s of delay).
DESCENT_KP = 1.5
DESCENT_KI = 1.0

#: Vertical acceleration bounds of the descent law [m/s^2].
DESCENT_AZ_MIN, DESCENT_AZ_MAX = -5.0, 2.0

#: Blind, the thrust may exceed the modelled hover only to brake a descent faster than the
#: set rate, by this vertical acceleration at most [m/s^2].
BLIND_BRAKE_AZ = 1.5

#: Vertical standstill this long while descending means ground contact: ramp the thrust
#: down [s], at this rate [m/s^2 per s].
CONTACT_RAMP_AFTER_S = 0.3
CONTACT_RAMP_RATE = 5.0


class Action(str, enum.Enum):
    """What the controller flies this step (see the module docstring)."""

    NOMINAL = "NOMINAL"
    REFERENCE_HOLD = "REFERENCE_HOLD"
    POSITION_LOST_DESCENT = "POSITION_LOST_DESCENT"
    BLIND_DESCENT = "BLIND_DESCENT"
    GROUND_IDLE = "GROUND_IDLE"
    HANDOVER = "HANDOVER"
    #: failsafe disabled and an input missing or stale: no setpoint (the old behaviour)
    NO_INPUT = "NO_INPUT"


@dataclass(frozen=True)
class ControlOutput:
    """One step: ``command`` to publish (None: publish nothing), the state verdict,
    the action and a human-readable detail."""

    t: float
    command: MPCCommand | None
    trust: StateTrust
    action: Action
    detail: str = ""


@dataclass
class _InPlace:
    """A descent in place: anchor (x, y) [m; map], height command [m; map], start [s]."""

    kind: Action
    x: float
    y: float
    z_cmd: float
    t0: float
    t_last: float


class SafeController:
    """Controller + state monitor + failsafe actions; ``step`` once per control period.

    controller: a :class:`PositionMPC` or a baseline (``settings`` with ``ts_s``,
    ``mass_kg``, ``gravity``, ``hover_thrust``, ``tilt_max_deg``; ``reset()``; ``step``);
    failsafe: the settings (default: ``controller.settings.failsafe`` if it has one).
    """

    def __init__(self, controller, failsafe: FailsafeSettings | None = None):
        self.controller = controller
        s = controller.settings
        self.settings = s
        self.failsafe = fs = (failsafe if failsafe is not None
                              else getattr(s, "failsafe", None) or FailsafeSettings())
        self.hover = float(s.hover_thrust)
        self.gravity = float(s.gravity)
        self.mass = float(s.mass_kg)
        self.tilt_max = math.radians(float(s.tilt_max_deg))
        self.monitor = StateMonitor(fs, self.hover, self.gravity)
        self._land = LandDetector(3, fs.land_time_s, 0.0)
        #: Steps per action, and the wrapped controller's exceptions ("exception").
        self.counts: collections.Counter = collections.Counter()
        self.reset()

    def reset(self) -> None:
        """New flight (arm change): forget the controller's and the monitor's state."""
        self.controller.reset()
        self.monitor.reset()
        self._in_place: _InPlace | None = None
        self._land.reset()
        self._yaw = None            # [rad; map] of the last command
        self._thrust: float | None = None
        self._dz = 0.0              # vertical disturbance estimate [m/s^2]
        self._blind = None          # the predictor flown blind
        self._law: dict | None = None   # state of the descent law
        self._was = Trust.TRUSTED
        self.action = Action.NOMINAL
        self.last_error = ""

    # --- the step ----------------------------------------------------------------------

    def step(self, t: float, state: VehicleState | None, ref: Reference | None,
             state_age_s: float | None = None) -> ControlOutput:
        """One step at ``t`` [s]: ``state`` the newest UAV sample (None: none yet; its age
        is judged here: ``state_age_s`` [s] when the caller judges it by arrival, a node's
        :class:`input_guards.Freshness`; None: ``t - state.t``), ``ref`` the guidance's
        reference if fresh, else None."""
        fs = self.failsafe
        if not fs.enabled:
            age = (t - state.t if state_age_s is None else state_age_s) if state else 0.0
            if state is None or ref is None or age > fs.stale_timeout_s:
                return self._out(t, None, StateTrust(t, Trust.TRUSTED), Action.NO_INPUT,
                                 "stale or missing input")
            return self._out(t, self._run(t, state, ref), StateTrust(t, Trust.TRUSTED),
                             Action.NOMINAL)
        trust = self.monitor.assess(t, state, age_s=state_age_s)
        level = trust.level
        if level is not Trust.NONE and self._was is Trust.NONE:
            # Back from flying blind: the controller restarts from the measurement with the
            # disturbance it had learnt (its previous input is not what the vehicle flew).
            self._restart_controller()
        if level is Trust.VELOCITY_ONLY and self._was is not Trust.VELOCITY_ONLY:
            self._in_place = None
        self._was = level
        if level is not Trust.NONE:
            self._blind = None
        if level is Trust.TRUSTED:
            self._law = None
        if level is Trust.TRUSTED and ref is not None:
            self._in_place = None
            self._land.reset()
            return self._out(t, self._run(t, state, ref), trust, Action.NOMINAL)
        if level is Trust.TRUSTED:
            return self._descend_in_place(t, state, trust, Action.REFERENCE_HOLD,
                                          fs.reference_hold_s)
        if level is Trust.VELOCITY_ONLY:
            return self._descent(t, trust, state)
        return self._descent(t, trust, None)

    def _out(self, t, cmd, trust, action, detail="") -> ControlOutput:
        self.action = action
        self.counts[action.value] += 1
        if cmd is not None:
            self._thrust = float(cmd.thrust)
            self._yaw = float(cmd.u[3])
            if cmd.status is not Status.FAILSAFE:
                self._dz = float(cmd.disturbance[2])
            if cmd.status is not Status.INVALID_INPUT:
                self.monitor.command(t, cmd.orientation, cmd.thrust, self._dz)
        return ControlOutput(t, cmd, trust, action, detail)

    def _run(self, t: float, state: VehicleState, ref: Reference) -> MPCCommand:
        """The wrapped controller's step; an exception becomes a level hover, counted."""
        t0 = time.perf_counter()
        try:
            return self.controller.step(t, state, ref)
        except Exception as exc:  # noqa: BLE001 - a flight node must not die of it
            self.counts["exception"] += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return self._level(t, self.hover, Status.FALLBACK_SOLVER_ERROR,
                               f"controller raised {self.last_error}", t0)

    def _restart_controller(self) -> None:
        ctrl = self.controller
        if isinstance(ctrl, PositionMPC):
            ctrl.reset(keep_disturbance=True)
        else:
            ctrl.reset()

    def _level(self, t: float, thrust: float, status: Status, detail: str, t0: float,
               phi: float = 0.0, theta: float = 0.0) -> MPCCommand:
        yaw = self._yaw if self._yaw is not None else 0.0
        thrust = min(max(float(thrust), 0.0), 1.0)
        return MPCCommand(t=t, status=status, u=np.array([0.0, phi, theta, yaw]),
                          orientation=frames.quat_from_euler(phi, theta, yaw), thrust=thrust,
                          step_time_s=time.perf_counter() - t0, detail=detail)

    # --- descents in place ---------------------------------------------------------------

    def _descend_in_place(self, t: float, state: VehicleState, trust: StateTrust,
                          kind: Action, hold: float) -> ControlOutput:
        """REFERENCE_HOLD: the controller holds, then descends on a ramped reference."""
        fs = self.failsafe
        t0 = time.perf_counter()
        p = np.asarray(state.position, dtype=float)
        d = self._in_place
        if d is None or d.kind is not kind:
            d = self._in_place = _InPlace(kind, float(p[0]), float(p[1]), float(p[2]), t, t)
            self._land.reset()
        dt = max(0.0, t - d.t_last)
        d.t_last = t
        vz_ref = 0.0
        if t - d.t0 >= hold:
            new = max(d.z_cmd - fs.descent_speed * dt, float(p[2]) - fs.descent_lead_m)
            if new < d.z_cmd:
                vz_ref = -fs.descent_speed
                d.z_cmd = new
        stage = self._land.update(t, unknown_surface_contact(state.velocity, fs.land_speed_max),
                                  self._thrust, fs.land_thrust_ratio * self.hover)
        if stage is LandStage.LANDED:
            cmd = self._level(t, fs.idle_thrust, Status.FAILSAFE,
                              "landed (standstill at low thrust): ground idle", t0)
            return self._out(t, cmd, trust, Action.GROUND_IDLE, cmd.detail)
        what = "holding, guidance silent" if t - d.t0 < hold else "descending in place"
        ref = Reference(t, np.array([d.x, d.y, d.z_cmd]), np.array([0.0, 0.0, vz_ref]))
        return self._out(t, self._run(t, state, ref), trust, kind, f"{what} (no fresh reference)")

    # --- the descent law (velocity only, or blind) -----------------------------------------

    def _descent(self, t: float, trust: StateTrust, state: VehicleState | None) -> ControlOutput:
        """Level, damp the horizontal velocity, hold ``descent_speed`` down: on the measured
        velocity (``state``) or, blind, on the monitor's prediction."""
        fs = self.failsafe
        t0 = time.perf_counter()
        kind = Action.BLIND_DESCENT if state is None else Action.POSITION_LOST_DESCENT
        law = self._law
        if law is None or law["kind"] is not kind:
            law = self._law = {"kind": kind, "since": t, "t": t, "iz": 0.0,
                               "still": None, "ramp": 0.0}
            self._land.reset()
            self._in_place = None
        dt = max(0.0, min(t - law["t"], 0.1))
        law["t"] = t
        if kind is Action.BLIND_DESCENT:
            if self._blind is None:
                self._blind = self.monitor.predicted(t)
            pr = self._blind
            if pr is None:
                # No sample since arming: nothing to fly on, and nothing flown yet.
                return self._out(t, None, trust, Action.NO_INPUT, "no UAV state yet")
            if t - law["since"] >= fs.blind_handover_s:
                return self._out(t, None, trust, Action.HANDOVER,
                                 f"no trusted state for {t - law['since']:.1f} s: setpoints "
                                 f"stopped, PX4's offboard-loss failsafe lands")
            self.monitor._advance(pr, t)
            vx, vy, vz = pr.v
            lx, ly = pr.a_h
        else:
            vx, vy, vz = (float(x) for x in state.velocity)
            lx, ly = self.monitor.tilt_acceleration(t)
        g = self.gravity
        # Horizontal: damp the velocity (drag helps), level once it is small.
        ax, ay = -vx / fs.brake_time_s, -vy / fs.brake_time_s
        ax += fs.drag_per_s * vx
        ay += fs.drag_per_s * vy
        ah = math.hypot(ax, ay)
        if ah > fs.brake_accel:
            ax, ay = ax * fs.brake_accel / ah, ay * fs.brake_accel / ah
        if math.hypot(vx, vy) < 0.05:
            ax = ay = 0.0
        # Vertical: PI on the speed error; a standstill while descending ramps it down.
        err = -fs.descent_speed - vz
        if abs(vz) < fs.land_speed_max:
            law["still"] = t if law["still"] is None else law["still"]
        else:
            law["still"] = None
            law["ramp"] = 0.0
        if law["still"] is not None and t - law["still"] >= CONTACT_RAMP_AFTER_S:
            law["ramp"] = max(law["ramp"] - CONTACT_RAMP_RATE * dt, DESCENT_AZ_MIN)
        else:
            law["iz"] = min(max(law["iz"] + DESCENT_KI * err * dt, -2.0), 2.0)
        az = DESCENT_KP * err + law["iz"] + law["ramp"]
        az = min(max(az, DESCENT_AZ_MIN), DESCENT_AZ_MAX)
        # Thrust: the vertical part of what the vehicle's (lagged) tilt gives. Blind, the
        # controller's last disturbance estimate (bounded) stands in for the integrator;
        # on a measured velocity the integrator alone (the estimate may be what diverged).
        cos_act = 1.0 / math.sqrt(1.0 + (lx * lx + ly * ly) / (g * g))
        dz = (min(max(self._dz, -DISTURBANCE_Z_MAX), DISTURBANCE_Z_MAX)
              if kind is Action.BLIND_DESCENT else 0.0)
        ratio = (g + az - dz) / g
        if kind is Action.BLIND_DESCENT:
            # Open loop the model's error cannot be corrected: never more than what the
            # model says hovers (so a thrust error can slow the descent but never climb),
            # except to brake a descent faster than the set rate, by BLIND_BRAKE_AZ at most.
            extra = BLIND_BRAKE_AZ if vz < -fs.descent_speed - 0.05 else 0.0
            ratio = min(ratio, (g - dz + extra) / g)
        thrust = min(max(self.hover * ratio / cos_act, 0.5 * self.hover), 1.0)
        yaw = self._yaw if self._yaw is not None else 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        hx, hy = c * ax + s * ay, -s * ax + c * ay       # map -> heading frame
        theta, phi = math.atan2(hx, g), -math.atan2(hy, math.hypot(hx, g))
        if kind is Action.POSITION_LOST_DESCENT:
            stage = self._land.update(t, unknown_surface_contact((vx, vy, vz), fs.land_speed_max),
                                      self._thrust, fs.land_thrust_ratio * self.hover)
            if stage is LandStage.LANDED:
                cmd = self._level(t, fs.idle_thrust, Status.FAILSAFE,
                                  "landed (standstill at low thrust): ground idle", t0)
                return self._out(t, cmd, trust, Action.GROUND_IDLE, cmd.detail)
        what = "blind descent" if kind is Action.BLIND_DESCENT else "descent on velocity"
        detail = (f"{what}: level, damping {math.hypot(vx, vy):.2f} m/s, vz {vz:+.2f} -> "
                  f"-{fs.descent_speed:g} m/s ({trust.reason})")
        cmd = self._level(t, thrust, Status.FAILSAFE, detail, t0, phi, theta)
        return self._out(t, cmd, trust, kind, detail)

