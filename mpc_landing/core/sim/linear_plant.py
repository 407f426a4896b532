"""A light plant for exercising the MPC alone: point mass + attitude lag + command delay.

Frames: ``map`` (Z-up), attitude FLU -> map.

This is not the mission simulator (:mod:`mpc_landing.core.sim.quadrotor`): it is the smallest plant
on which the MPC's claims can be checked exactly — the paper's linear model when
``tau_s = 0`` and ``delay_s = 0``, and the "PX4-like inner loop" case with a first-order
roll/pitch lag and a pure command delay. The thrust acts along the achieved body z axis
(``a = thrust_scale * thrust/hover * g * R e_z - g e_z + disturbance``), so tilt and
thrust interact as on the vehicle.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, VehicleState


@dataclass(frozen=True)
class LinearPlantParams:
    """tau_s: roll/pitch lag [s] (0 = instantaneous); delay_s: command delay [s];
    hover_thrust: normalised thrust that hovers for this plant; thrust_scale: true thrust
    divided by what the controller believes (1.15 = 15 % stronger motors);
    disturbance: constant acceleration [m/s^2; map]; dt_s: integration step [s]."""

    tau_s: float = 0.0
    delay_s: float = 0.0
    hover_thrust: float = 0.5
    thrust_scale: float = 1.0
    gravity: float = 9.81
    disturbance: tuple = (0.0, 0.0, 0.0)
    dt_s: float = 0.002


class LinearPlant:
    """Integrates the light plant; ``step(t, dt, setpoint)`` with explicit time."""

    def __init__(self, params: LinearPlantParams, position=(0.0, 0.0, 0.0), yaw: float = 0.0):
        self.p = params
        self.t = 0.0
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(3)
        self.roll = 0.0
        self.pitch = 0.0
        self.yaw = yaw
        self._queue: collections.deque = collections.deque()
        self._active = AttitudeThrustSetpoint(0.0, frames.quat_from_euler(0, 0, yaw),
                                              params.hover_thrust)

    def state(self) -> VehicleState:
        return VehicleState(self.t, self.position.copy(), self.velocity.copy(),
                            frames.quat_from_euler(self.roll, self.pitch, self.yaw))

    def send(self, sp: AttitudeThrustSetpoint) -> None:
        """Queue a setpoint; it acts ``delay_s`` after its stamp."""
        self._queue.append(sp)

    def step(self, dt: float) -> None:
        p = self.p
        n = max(1, int(round(dt / p.dt_s)))
        h = dt / n
        d = np.asarray(p.disturbance, dtype=float)
        for _ in range(n):
            while self._queue and self._queue[0].t + p.delay_s <= self.t + 1e-9:
                self._active = self._queue.popleft()
            r_cmd, p_cmd, y_cmd = frames.euler_from_quat(self._active.orientation)
            if p.tau_s > 0.0:
                k = 1.0 - math.exp(-h / p.tau_s)
                self.roll += k * (r_cmd - self.roll)
                self.pitch += k * (p_cmd - self.pitch)
            else:
                self.roll, self.pitch = r_cmd, p_cmd
            self.yaw = y_cmd
            rot = frames.rotmat_from_quat(frames.quat_from_euler(self.roll, self.pitch, self.yaw))
            acc = (p.thrust_scale * self._active.thrust / p.hover_thrust * p.gravity) * rot[:, 2]
            acc[2] -= p.gravity
            acc += d
            self.position += self.velocity * h + 0.5 * acc * h * h
            self.velocity += acc * h
            self.t += h


@dataclass(frozen=True)
class ClosedLoopLog:
    """Arrays over the run, one row per 50 Hz step: t [s]; position, velocity [m, m/s; map];
    reference position [m; map]; u (n, 4) the paper's [u N, phi, theta rad (heading frame),
    psi rad]; thrust normalised; tilt [rad] of the command; status strings; step_time_s."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    reference: np.ndarray
    u: np.ndarray
    thrust: np.ndarray
    tilt: np.ndarray
    status: tuple
    step_time_s: np.ndarray
    solve_time_s: np.ndarray
    active: np.ndarray
    qp_time_s: np.ndarray | None = None   # QP update + solve [s] (MPC commands only)


def run_closed_loop(controller, plant: LinearPlant, reference_fn, duration_s: float,
                    stop=None) -> ClosedLoopLog:
    """Fly ``controller`` (anything with ``step(t, state, ref) -> command``) on ``plant``.

    reference_fn(t) -> Reference, or reference_fn(t, state) when it needs the vehicle state
    (a waypoint sequencer). The command is sent with the step's stamp and the plant
    integrates one controller period between steps; ``stop()`` true ends the run early.
    """
    import inspect

    wants_state = len(inspect.signature(reference_fn).parameters) == 2
    ts = controller.settings.ts_s
    n = int(round(duration_s / ts))
    rows = {k: [] for k in ("t", "p", "v", "r", "u", "thr", "tilt", "st", "dt", "sdt", "act",
                            "qdt")}
    for k in range(n):
        t = plant.t
        state = plant.state()
        ref = reference_fn(t, state) if wants_state else reference_fn(t)
        cmd = controller.step(t, state, ref)
        plant.send(AttitudeThrustSetpoint(t, cmd.orientation, cmd.thrust))
        rows["t"].append(t)
        rows["p"].append(state.position)
        rows["v"].append(state.velocity)
        rows["r"].append(ref.position)
        rows["u"].append(cmd.u)
        rows["thr"].append(cmd.thrust)
        r, p, _ = frames.euler_from_quat(cmd.orientation)
        rows["tilt"].append(math.acos(max(-1.0, min(1.0, math.cos(r) * math.cos(p)))))
        rows["st"].append(cmd.status.value)
        rows["dt"].append(cmd.step_time_s)
        rows["sdt"].append(cmd.solve_time_s)
        rows["act"].append(cmd.active_constraints)
        rows["qdt"].append(getattr(cmd, "qp_time_s", 0.0))
        plant.step(ts)
        if stop is not None and stop():
            break
    a = {k: np.array(v) for k, v in rows.items() if k != "st"}
    return ClosedLoopLog(a["t"], a["p"], a["v"], a["r"], a["u"], a["thr"], a["tilt"],
                         tuple(rows["st"]), a["dt"], a["sdt"], a["act"], a["qdt"])
