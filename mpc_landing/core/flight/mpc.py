"""The paper's linear MPC position controller (Δu formulation), ROS-free.

Frames: inputs and outputs in ``map`` (Z-up) with attitudes FLU -> map; internally the
*heading frame* (``map`` rotated by the yaw setpoint), where the model of
:mod:`mpc_landing.core.flight.model` is valid at any heading.

One step (``PositionMPC.step``):

1. reject non-finite input (fallback command, status ``INVALID_INPUT``);
2. rotate state, reference and the previous input into the heading frame;
3. update the disturbance observer with the input that acted since the last step;
4. predict the state forward over the measurement age plus the command-path delay;
5. build the horizon reference r(k+1..k+np) (constant, constant velocity or constant
   acceleration preview of the target);
6. solve the QP of eq. (28) in the absolute inputs U over the control horizon: the paper's
   ``ΔU = D U - E u(k-1)`` makes the input limits (u_min, u_max) constant box bounds, so
   only the linear term changes per step; or apply eq. (31) in closed form;
7. convert u(k) = [u, phi, theta, psi] to a normalised, tilt-compensated collective thrust
   and an attitude quaternion in ``map``.
"""

from __future__ import annotations

import collections
import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError, check_range, config_dir
from mpc_landing.core.flight.model import (
    LinearModel,
    attitude_lag_model,
    augment_delta_u,
    paper_model,
    prediction_matrices,
)
from mpc_landing.core.flight.observer import DisturbanceObserver
from mpc_landing.core.flight.qp import BACKENDS
from mpc_landing.core.flight.schema import param, validate
from mpc_landing.core.flight.state_monitor import DISTURBANCE_Z_MAX, FailsafeSettings
from mpc_landing.core.flight.types import LIFTOFF_M, Reference, VehicleState

MODELS = ("paper", "attitude_lag")
SOLVERS = ("proxsuite", "daqp", "unconstrained")
PREVIEWS = ("constant", "velocity", "acceleration")
#: [s] the oldest measurement the delay compensation extrapolates from.
MAX_PREDICTION_AGE_S = 0.25
#: Composed delay-prediction windows kept (patterns of segment durations; LRU).
WINDOW_CACHE_SIZE = 64


@dataclass(frozen=True)
class ObserverSettings:
    """Disturbance observer (offset-free tracking); variances per 20 ms step."""

    enabled: bool = param(True, "", "disturbance observer on (offset-free tracking) or off")
    q_state: float = param(1e-6, "-", "process noise of the physical states (variance per "
                           "step)", "(0, 1]")
    q_disturbance: float = param(1e-4, "-", "random walk of the disturbances (variance per "
                                 "step; bigger = faster)", "(0, 1]")
    r_measurement: float = param(1e-4, "-", "measurement noise of position, velocity and "
                                 "attitude (variance)", "(0, 1]")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class MPCSettings:
    """Everything that defines the controller (``mpc_controller`` node, ``mpc.*``).

    The input limits are the paper's ``u_max = -u_min = [0.5 mg, 45°, 45°, 180°]``, kept
    as a thrust key in units of the weight and an angle key in degrees; the 4-vectors
    [thrust deviation in m*g, roll deg, pitch deg, yaw deg] the controller uses are the
    properties :attr:`u_max`, :attr:`u_min` and :attr:`du_max`. ``w_y`` weighs
    [x, y, z, vx, vy, vz] errors, ``w_du`` the moves of [u, phi, theta, psi] (the paper's W_y
    and W_Δu, squared in the cost as eq. 28).
    """

    #: Keys of older params files and what replaced them (named in the error).
    RENAMED = {"u_max": "thrust_max_g + angle_max_deg", "u_min": "thrust_min_g + angle_min_deg",
               "du_max": "thrust_step_max_g + angle_step_max_deg"}

    name: str = param("default", "", "configuration label (reports, logs)")
    model: str = param("attitude_lag", "", "prediction model: paper = eq. (17), the attitude "
                       "follows its command at once; attitude_lag = eq. (17) plus a first-order "
                       "roll/pitch lag", choices=MODELS)
    mass_kg: float = param(0.538, "kg", "vehicle mass [paper]", "[0.01, 100]")
    gravity: float = param(9.81, "m/s^2", "gravity [paper]", "[9.7, 9.9]")
    ts_s: float = param(0.02, "s", "sampling time [paper: 50 Hz]", "[0.001, 0.1]")
    tau_attitude_s: float = param(0.3, "s", "roll/pitch lag of the inner loop in the "
                                  "attitude_lag model (unused by the paper model)",
                                  "[0.005, 1]")
    drag_per_s: tuple[float, ...] = param((0.0, 0.0, 0.0), "1/s", "linear drag per axis "
                                          "(x, y, z) in the model", "[0, 10]", sizes=3)
    n_p: int = param(25, "steps", "prediction horizon, at least n_c", "[1, 400]")
    n_c: int = param(25, "steps", "control horizon", "[1, 200]")
    w_y: tuple[float, ...] = param((9.0, 9.0, 6.0, 3.0, 3.0, 2.0), "-", "weights of the "
                                   "[x, y, z, vx, vy, vz] errors (the paper's W_y), at least "
                                   "one > 0", "[0, 1000]", sizes=6)
    w_du: tuple[float, ...] = param((3.0, 60.0, 60.0, 0.1), "-", "weights of the moves of "
                                    "[u, phi, theta, psi] (the paper's W_du)", "(0, 1000]",
                                    sizes=4)
    thrust_max_g: float = param(0.5, "g", "largest thrust above hover, as vertical "
                                "acceleration in units of gravity (0.5 = 0.5 m g) [paper]",
                                "(0, 1]")
    thrust_min_g: float = param(-0.5, "g", "largest thrust below hover, negative, in units of "
                                "gravity [paper: -0.5]", "[-1, 0)")
    angle_max_deg: tuple[float, ...] = param((45.0, 45.0, 180.0), "deg", "upper bounds of the "
                                             "roll, pitch (each at most 89) and yaw inputs in "
                                             "the heading frame [paper]", "(0, 180]", sizes=3)
    angle_min_deg: tuple[float, ...] = param((-45.0, -45.0, -180.0), "deg", "lower bounds of "
                                             "the roll, pitch (each at least -89) and yaw "
                                             "inputs [paper]", "[-180, 0)", sizes=3)
    thrust_step_max_g: float = param(0.0, "g", "largest thrust change per step; 0 together "
                                     "with an empty angle_step_max_deg: no move limits",
                                     "[0, 1]")
    angle_step_max_deg: tuple[float, ...] = param((), "deg", "largest roll, pitch and yaw "
                                                  "change per step; empty: no move limits "
                                                  "(set both move limits or neither)",
                                                  "(0, 180]", sizes=(0, 3))
    solver: str = param("daqp", "", "QP solver of eq. (28), or unconstrained = the closed "
                        "form eq. (31)", choices=SOLVERS)
    preview: str = param("acceleration", "", "reference over the horizon: constant (the "
                         "paper), constant velocity or constant acceleration of the target",
                         choices=PREVIEWS)
    hover_thrust: float = param(0.5, "-", "normalised collective thrust (0..1) that hovers",
                                "[0.05, 0.95]")
    tilt_max_deg: float = param(25.0, "deg", "bound on the combined tilt of the attitude "
                                "setpoint", "[1, 89]")
    compensate_delay: bool = param(True, "", "predict the state over the measurement age and "
                                   "the input delay before solving")
    input_delay_s: float = param(0.15, "s", "command path delay to compensate (link plus "
                                 "attitude-loop dead time)", "[0, 0.5]")
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    failsafe: FailsafeSettings = field(default_factory=FailsafeSettings)

    def __post_init__(self):
        validate(self)
        if self.n_p < self.n_c:
            raise ConfigError(f"n_p: {self.n_p} is below n_c = {self.n_c} (the prediction "
                              f"horizon holds the control horizon)")
        if not any(self.w_y):
            raise ConfigError("w_y: at least one output weight must be > 0")
        for i, axis in enumerate(("roll", "pitch")):
            check_range(f"angle_max_deg[{i}]", self.angle_max_deg[i], 0.0, 89.0, lo_open=True)
            check_range(f"angle_min_deg[{i}]", self.angle_min_deg[i], -89.0, 0.0, hi_open=True)
        if (self.thrust_step_max_g > 0.0) != bool(self.angle_step_max_deg):
            raise ConfigError("thrust_step_max_g: set both move limits (thrust_step_max_g > 0 "
                              "and 3 angle_step_max_deg values) or neither")

    @property
    def u_max(self) -> tuple[float, ...]:
        """Upper input bounds [thrust deviation in m*g, roll deg, pitch deg, yaw deg]."""
        return (self.thrust_max_g, *self.angle_max_deg)

    @property
    def u_min(self) -> tuple[float, ...]:
        """Lower input bounds, same units as :attr:`u_max`."""
        return (self.thrust_min_g, *self.angle_min_deg)

    @property
    def du_max(self) -> tuple[float, ...] | None:
        """Per-step move limits, same units as :attr:`u_max`; None: none."""
        if not self.angle_step_max_deg:
            return None
        return (self.thrust_step_max_g, *self.angle_step_max_deg)

    @property
    def u_scale(self) -> np.ndarray:
        """Factors from the units of :attr:`u_max` [m g, deg, deg, deg] to [N, rad, rad, rad]."""
        d = math.pi / 180.0
        return np.array([self.mass_kg * self.gravity, d, d, d])


#: Shipped configurations: name -> params file under config/.
SHIPPED = {"default": "mpc_controller.yaml", "paper": "mpc_controller_paper.yaml"}


def load_settings(name_or_path: str) -> MPCSettings:
    """MPC settings by shipped name (``default``, ``paper``) or from a params file.

    The file is the mpc_controller node's ROS 2 params file (``mpc_controller:
    ros__parameters: {rate_hz: ..., mpc: {...}}``), read and checked whole (every key
    known, every value in range), so the node and the ROS-free core read the very same
    values and refuse the same mistakes.
    """
    from mpc_landing.core.flight.node_params import MpcControllerParams
    from mpc_landing.core.flight.params_file import load_node_params

    path = config_dir() / SHIPPED[name_or_path] if name_or_path in SHIPPED else name_or_path
    return load_node_params(path, MpcControllerParams, "mpc_controller").mpc


class Status(str, enum.Enum):
    """How the command of one step was obtained."""

    OK = "OK"                              #: QP solved (or closed form requested)
    FALLBACK_QP_FAILED = "FALLBACK_QP_FAILED"  #: QP failed; clipped closed-form step used
    #: the QP backend (or the step around it) raised; clipped closed-form step (or, if the
    #: step itself failed, level hover at the last yaw) used, the exception in ``detail``
    FALLBACK_SOLVER_ERROR = "FALLBACK_SOLVER_ERROR"
    INVALID_INPUT = "INVALID_INPUT"        #: non-finite input; level hover at last yaw
    #: not the MPC's: the onboard failsafe's command (blind descent, ground idle), see
    #: :mod:`mpc_landing.core.flight.safe_controller`
    FAILSAFE = "FAILSAFE"


@dataclass(slots=True)
class MPCCommand:
    """One controller output (a plain slotted record: built once per step, a frozen
    dataclass took 1.7-1.8 us to build, this 0.4-0.6, ``scripts/bench_micro.py``; nothing
    downstream modifies it).

    u: [u N, phi rad, theta rad, psi rad] the paper's input, phi/theta in the heading frame,
    psi the yaw setpoint [rad; map]; orientation: (w, x, y, z) desired FLU -> map; thrust:
    normalised collective thrust 0..1; disturbance: estimated [m/s^2; map] acceleration;
    step_time_s / solve_time_s: wall time of the whole step / the QP call [s]; qp_time_s:
    the QP's update (linear term and move bounds from the state) plus its solve [s], what a
    bare QP implementation of the same problem would cost.
    """

    t: float
    status: Status
    u: np.ndarray
    orientation: np.ndarray
    thrust: float
    active_constraints: int = 0
    iterations: int = 0
    solve_time_s: float = 0.0
    step_time_s: float = 0.0
    qp_time_s: float = 0.0
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status is Status.OK


def _rotate_tilt(phi: float, theta: float, angle: float) -> tuple[float, float]:
    """Roll/pitch pair re-expressed in a frame turned by ``-angle`` about z.

    Small-angle tilt acts as the horizontal vector ``(theta, -phi)`` (ax = g theta,
    ay = -g phi), which rotates like any other horizontal vector.
    """
    c, s = math.cos(angle), math.sin(angle)
    tx, ty = theta, -phi
    return -(s * tx + c * ty), c * tx - s * ty


class PositionMPC:
    """The outer position loop: state + reference in, attitude + thrust setpoint out."""

    def __init__(self, settings: MPCSettings):
        self.settings = s = settings
        if s.model == "paper":
            self.model: LinearModel = paper_model(s.mass_kg, s.gravity, s.ts_s, s.drag_per_s)
        else:
            self.model = attitude_lag_model(s.mass_kg, s.gravity, s.ts_s, s.tau_attitude_s,
                                            s.drag_per_s)
        m = self.model
        nx, nu, nd = m.nx, m.nu, m.nd
        self.nx, self.nu, self.nd = nx, nu, nd
        # The MPC predicts with the disturbance as constant states (zero when the observer
        # is off), so its prediction and the observer's agree exactly.
        a_full = np.block([[m.a, m.bd], [np.zeros((nd, nx)), np.eye(nd)]])
        b_full = np.vstack([m.b, np.zeros((nd, nu))])
        c_full = np.hstack([m.c, np.zeros((m.ny, nd))])
        self.a_aug, self.b_aug, self.c_aug = augment_delta_u(a_full, b_full, c_full)
        self.F, self.Phi = prediction_matrices(self.a_aug, self.b_aug, self.c_aug, s.n_p, s.n_c)
        n_p, n_c = s.n_p, s.n_c
        self.qy = np.kron(np.eye(n_p), np.diag(np.square(s.w_y)))
        self.sdu = np.kron(np.eye(n_c), np.diag(np.square(s.w_du)))
        # ΔU = D U - E u(k-1)
        self.D = np.eye(n_c * nu) - np.eye(n_c * nu, k=-nu)
        self.E = np.zeros((n_c * nu, nu))
        self.E[:nu, :] = np.eye(nu)
        phi_t_q = self.Phi.T @ self.qy
        hess_du = phi_t_q @ self.Phi + self.sdu
        self.H = 2.0 * self.D.T @ hess_du @ self.D
        self.H = 0.5 * (self.H + self.H.T)
        # Reference over the horizon: r = P [p_ref; v_ref; a_ref] (heading frame).
        self.P = _preview_matrix(s.preview, s.n_p, s.ts_s)
        # Linear term of the QP in U (see module docstring), folded into one matrix acting on
        # [x; d; u(k-1); p_ref; v_ref; a_ref]:
        #   g = 2 D' (Phi' Q (F X - Phi E u_prev - r) - S E u_prev).
        m1 = 2.0 * self.D.T @ phi_t_q
        m2 = 2.0 * self.D.T @ self.sdu @ self.E
        g_x = m1 @ self.F
        g_x[:, nx + nd:] -= m1 @ self.Phi @ self.E + m2
        self._g = np.hstack([g_x, -m1 @ self.P])
        # Eq. (31): dU* = -K (F X - r), K = (Phi' Q Phi + S)^-1 Phi' Q, in the same layout.
        self.K = np.linalg.solve(hess_du, phi_t_q)
        self._k = np.hstack([-self.K @ self.F, self.K @ self.P])
        self._h_inv = np.linalg.inv(self.H)
        self.u_hi = np.array(s.u_max) * s.u_scale
        self.u_lo = np.array(s.u_min) * s.u_scale
        self.lb = np.tile(self.u_lo, n_c)
        self.ub = np.tile(self.u_hi, n_c)
        # "At the bound": within 1e-7 of lb or ub, as |z - mid| >= half - 1e-7.
        self._mid, self._half_tol = 0.5 * (self.ub + self.lb), 0.5 * (self.ub - self.lb) - 1e-7
        self.du_hi = None if s.du_max is None else np.array(s.du_max) * s.u_scale
        self.backend = None
        if s.solver != "unconstrained":
            if self.du_hi is None:
                self.backend = BACKENDS[s.solver](self.H, self.lb, self.ub)
            else:
                cl, cu = self._move_bounds(np.zeros(nu))
                self.backend = BACKENDS[s.solver](self.H, self.lb, self.ub, self.D, cl, cu)
        self._rot_t = np.eye(3)
        self._mg = s.mass_kg * s.gravity
        # Mean over one step of exp(-t/tau): the share of the attitude error still left.
        r = s.ts_s / s.tau_attitude_s
        self._lag_mean = (1.0 - math.exp(-r)) / r
        self._tilt_max = math.radians(s.tilt_max_deg)
        self._zero_d = np.zeros(nd)
        self._windows: collections.OrderedDict = collections.OrderedDict()
        self._seen: collections.OrderedDict = collections.OrderedDict()   # keys seen once
        self._window = WindowPredictor(self.model, MAX_PREDICTION_AGE_S + s.input_delay_s
                                       + s.ts_s)
        #: Steps by fallback status (diagnostics): FALLBACK_QP_FAILED, FALLBACK_SOLVER_ERROR.
        self.fallbacks: collections.Counter = collections.Counter()
        self.observer = None
        if s.observer.enabled:
            o = s.observer
            self.observer = DisturbanceObserver(m, o.q_state, o.q_disturbance, o.r_measurement)
        self.reset()

    # --- state ------------------------------------------------------------------------

    def reset(self, keep_disturbance: bool = False) -> None:
        """Forget the previous input, warm start, held heading and disturbance estimate.

        keep_disturbance: keep the observer's disturbance estimate (its state restarts
        from the next measurement), for a restart after the failsafe flew the vehicle.
        """
        d = None
        if keep_disturbance and self.observer is not None and self.observer.xo is not None:
            d = self._rotate_state(np.concatenate([np.zeros(self.nx), self.observer.disturbance]),
                                   self._yaw_frame or 0.0)[self.nx:]
        self._d_restart = d                       # [map-aligned] disturbance for the restart
        self._u_prev = np.zeros(self.nu)          # heading frame of self._yaw_frame
        self._yaw_frame: float | None = None      # [rad; map] frame of _u_prev
        self._yaw_hold: float | None = None
        self._z_prev = np.tile(self._u_prev, self.settings.n_c)
        # (t_issue [s], applied input), inputs in the current heading frame
        self._history: collections.deque = collections.deque(maxlen=64)
        self._last_cmd: MPCCommand | None = None
        # [m; map] where the vehicle was at the first step after the reset, until it has
        # moved LIFTOFF_M from there (then None): see _observe. A restart in the air
        # (keep_disturbance) learns from its first step.
        self._rest_p: np.ndarray | None = None
        self._rest_pending = not keep_disturbance
        if self.observer is not None:
            self.observer.reset()

    def _observe(self, position, x: np.ndarray, u_acting) -> np.ndarray:
        """The observer's update with the measured heading-frame state ``x``; ``position``
        [m; map] the measured position. Until the vehicle has moved ``LIFTOFF_M`` from where
        it was at the first step after a fresh reset, the vertical disturbance is bounded
        by ``DISTURBANCE_Z_MAX`` (a 10 % thrust error): standing on the ground, the ground's
        reaction to a thrust above hover, or the autopilot's motor spool-up, would read as
        a push down without limit and wind the thrust up before lift-off; a vehicle
        started in the air learns its model error (a weak battery) within the bound at
        once. The horizontal channels learn from the first step."""
        p = np.asarray(position, dtype=float)
        if self._rest_pending:
            self._rest_p, self._rest_pending = p.copy(), False
        if self._rest_p is not None and float(np.linalg.norm(p - self._rest_p)) > LIFTOFF_M:
            self._rest_p = None
        obs = self.observer
        d = obs.update(x, u_acting)
        if self._rest_p is None:
            return d
        dz = float(obs.xo[self.nx + 2])
        obs.xo[self.nx + 2] = min(max(dz, -DISTURBANCE_Z_MAX), DISTURBANCE_Z_MAX)
        return obs.disturbance

    def _move_bounds(self, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        du = np.tile(self.du_hi, self.settings.n_c)
        shift = self.E @ u_prev
        return -du + shift, du + shift

    def _rotate_state(self, x: np.ndarray, angle: float) -> np.ndarray:
        """Model state (or observer state) turned by ``angle`` about z (see _rotate_tilt)."""
        x = x.copy()
        x[0:3] = frames.rotate_z(x[0:3], angle)
        x[3:6] = frames.rotate_z(x[3:6], angle)
        if self.nx == 8:
            x[6], x[7] = _rotate_tilt(x[6], x[7], angle)
        if len(x) > self.nx:  # disturbance part of an observer state
            d = x[self.nx:]
            d[0:3] = frames.rotate_z(d[0:3], angle)
            if self.nd == 5:
                d[3], d[4] = _rotate_tilt(d[3], d[4], angle)
        return x

    @staticmethod
    def _rotate_input(u: np.ndarray, angle: float) -> np.ndarray:
        u = u.copy()
        u[1], u[2] = _rotate_tilt(u[1], u[2], angle)
        return u

    # --- the step ---------------------------------------------------------------------

    def step(self, t: float, state: VehicleState, ref: Reference) -> MPCCommand:
        """One control step at time ``t`` [s] (the time the command is issued).

        Never raises: a QP backend that raises gives the clipped closed-form step, any
        other failure inside the step a level hover at the last yaw, both with status
        ``FALLBACK_SOLVER_ERROR`` (counted in :attr:`fallbacks`).
        """
        t0 = time.perf_counter()
        problem = invalid_input(t, state, ref)
        if problem:
            return self._fallback_hover(t, problem, t0)
        try:
            return self._step(t, state, ref, t0)
        except Exception as exc:  # noqa: BLE001 - a flight node must not die of it
            self.fallbacks[Status.FALLBACK_SOLVER_ERROR.value] += 1
            return self._fallback_hover(t, f"step raised {type(exc).__name__}: {exc}", t0,
                                        Status.FALLBACK_SOLVER_ERROR)

    def _step(self, t: float, state: VehicleState, ref: Reference, t0: float) -> MPCCommand:
        s = self.settings
        qw, qx, qy, qz = state.orientation.tolist()
        qn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        roll_m, pitch_m, yaw_meas = frames.euler_from_quat((qw * qn, qx * qn, qy * qn, qz * qn))
        if ref.yaw is not None:
            yaw = frames.wrap_angle(ref.yaw)
        else:
            if self._yaw_hold is None:
                self._yaw_hold = yaw_meas
            yaw = self._yaw_hold
        if self._yaw_frame is not None and self._yaw_frame != yaw:
            turn = self._yaw_frame - yaw
            self._u_prev = self._rotate_input(self._u_prev, turn)
            self._history = collections.deque(
                ((ti, self._rotate_input(u, turn)) for ti, u in self._history), maxlen=64)
            if self.observer is not None:
                self.observer.rotate(lambda xo: self._rotate_state(xo, turn))
        self._yaw_frame = yaw

        # map -> heading frame for the five vectors at once (rows).
        c, sn = math.cos(yaw), math.sin(yaw)
        rot_t = self._rot_t
        rot_t[0, 0] = c
        rot_t[1, 0] = sn
        rot_t[0, 1] = -sn
        rot_t[1, 1] = c
        vecs = np.array((state.position, state.velocity, ref.position, ref.velocity,
                         ref.acceleration), dtype=float) @ rot_t
        if self.nx == 8:
            # ZYX roll/pitch are unchanged by a turn about z; a heading that differs from the
            # frame's turns the tilt vector with it.
            yaw_rel = yaw_meas - yaw
            if abs(yaw_rel) > 1e-9:
                roll_m, pitch_m = _rotate_tilt(roll_m, pitch_m, yaw_rel)
            x = np.concatenate((vecs[0], vecs[1], (roll_m, pitch_m)))
        else:
            x = np.concatenate((vecs[0], vecs[1]))

        d = self._zero_d
        if self.observer is not None:
            if self._d_restart is not None:
                # Restart after a failsafe: the state from this measurement, the
                # disturbance learnt before (map-aligned, into this heading frame).
                d_h = self._rotate_state(np.concatenate([np.zeros(self.nx), self._d_restart]),
                                         -yaw)[self.nx:]
                self.observer.xo = np.concatenate([x, d_h])
                self._d_restart = None
            d = self._observe(state.position, x, self._acting_input(state.t))

        x = self._predict_delay(t, state.t, x, d)
        # The state now stands at the time the command will act; the reference must be taken
        # at the same time, or a moving target is tracked that much late.
        lead = t - ref.t + (s.input_delay_s if s.compensate_delay else 0.0)
        if lead != 0.0 and s.preview != "constant":
            vecs[2] += vecs[3] * lead
            if s.preview == "acceleration":
                vecs[2] += 0.5 * vecs[4] * lead * lead
                vecs[3] += vecs[4] * lead
        w = np.concatenate((x, d, self._u_prev, vecs[2:].ravel()))
        status, detail, active, iters, solve_dt, qp_dt = Status.OK, "", 0, 0, 0.0, 0.0
        if self.backend is None:
            du = self._k @ w
            u0 = np.clip(self._u_prev + du[:self.nu], self.u_lo, self.u_hi)
            z = (np.cumsum(du.reshape(s.n_c, self.nu), axis=0) + self._u_prev).reshape(-1)
        else:
            t_qp = time.perf_counter()
            g = self._g @ w
            # The shifted previous solution (daqp keeps its own active set instead).
            z_warm = (np.concatenate([self._z_prev[self.nu:], self._z_prev[-self.nu:]])
                      if getattr(self.backend, "warm_start", True) else None)
            try:
                if self.du_hi is not None:
                    cl, cu = self._move_bounds(self._u_prev)
                    res = self.backend.solve(g, z_warm, self.nu, cl, cu)
                else:
                    res = self.backend.solve(g, z_warm, self.nu)
            except Exception as exc:  # noqa: BLE001 - a backend failure is a fallback step
                res = None
                status = Status.FALLBACK_SOLVER_ERROR
                detail = f"{self.backend.name} raised {type(exc).__name__}: {exc}"
            qp_dt = time.perf_counter() - t_qp
            if res is not None:
                iters, solve_dt = res.iterations, res.solve_time_s
            if res is not None and res.success and math.isfinite(res.z @ res.z):
                z = np.minimum(np.maximum(res.z, self.lb, out=res.z), self.ub, out=res.z)
                active = int(np.count_nonzero(np.abs(z - self._mid) >= self._half_tol))
            else:
                z = np.minimum(np.maximum(-self._h_inv @ g, self.lb), self.ub)
                if res is not None:
                    status = Status.FALLBACK_QP_FAILED
                    detail = f"{self.backend.name}: {res.status}"
            if status is not Status.OK:
                self.fallbacks[status.value] += 1
            u0 = z[:self.nu]
        self._z_prev = z
        tilt_now = (float(x[6]), float(x[7])) if self.nx == 8 else None
        tilt_max = (self._tilt_max if ref.tilt_max is None
                    else min(self._tilt_max, float(ref.tilt_max)))
        cmd = self._output(t, u0, yaw, status, detail, active, iters, solve_dt, d, t0, tilt_now,
                           tilt_max, qp_dt)
        return cmd

    def _predict_delay(self, t: float, t_meas: float, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        """State propagated from the measurement time to when the new command acts.

        The command issued now reaches the vehicle ``input_delay_s`` later; the commands
        acting until then are those issued in the last ``age + input_delay_s`` seconds.
        """
        if not self.settings.compensate_delay or not self._history:
            return x
        delay = self.settings.input_delay_s
        # An old measurement is not extrapolated far: staleness is the caller's guard (the
        # node refuses inputs older than its stale_timeout_s), this bound only keeps the
        # loop below short.
        t_start = max(t_meas, t - MAX_PREDICTION_AGE_S)
        if t + delay - t_start < 1e-6:
            return x
        t_end = t + delay
        # The commands acting over (t_start, t_end): the newest one issued before the
        # window opened, then each later one from its arrival time on.
        hist = self._history
        k = len(hist) - 1
        while k > 0 and hist[k][0] + delay > t_start:
            k -= 1
        # The window as segments (duration, input) ...
        durations, inputs = [], []
        tcur = t_start
        u_act = None
        for j in range(k, len(hist)):
            ti, u = hist[j]
            t_on = ti + delay
            if t_on <= tcur:
                u_act = u
                continue
            if u_act is not None:
                dt = (t_on if t_on < t_end else t_end) - tcur
                if dt > 1e-6:
                    durations.append(dt)
                    inputs.append(u_act)
            tcur = t_on if t_on < t_end else t_end
            if tcur >= t_end:
                u_act = None
                break
            u_act = u
        if u_act is not None and t_end - tcur > 1e-6:
            durations.append(t_end - tcur)
            inputs.append(u_act)
        if not durations:
            return x
        # ... flown in one product: x_end = Mx x + Mu [u_1; ...; u_k] + Md d, the matrices
        # composed once per pattern of segment durations (on a regular grid, as in lockstep
        # and the ROS-free runner, the pattern repeats every step).
        key = tuple([round(dt, 5) for dt in durations])
        if key not in self._windows and not self._seen_once(key):
            # A pattern seen for the first time (on the wall clock the stamps jitter and
            # most are): from the tabulated exponential, not composed.
            return self._window.predict(x, d, durations, inputs)
        mx, mu, md = self._window_matrices(key)
        return mx @ x + mu @ np.concatenate(inputs) + md @ d

    def _seen_once(self, key: tuple) -> bool:
        """True if ``key`` was seen before (then it is worth composing); records it."""
        if key in self._seen:
            del self._seen[key]
            return True
        self._seen[key] = None
        if len(self._seen) > WINDOW_CACHE_SIZE:
            self._seen.popitem(last=False)
        return False

    def _window_matrices(self, key: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Mx, Mu, Md) of the segments of durations ``key`` [s], composed (cached, LRU)."""
        hit = self._windows.get(key)
        if hit is not None:
            self._windows.move_to_end(key)
            return hit
        nx = self.nx
        mx = np.eye(nx)
        md = np.zeros((nx, self.nd))
        blocks = []
        for dt in key:
            a_dt, b_dt, bd_dt = self.model.discretize(dt)
            mx = a_dt @ mx
            md = a_dt @ md + bd_dt
            blocks = [a_dt @ blk for blk in blocks]
            blocks.append(b_dt)
        mu = np.hstack(blocks) if blocks else np.zeros((nx, 0))
        hit = (mx, mu, md)
        self._windows[key] = hit
        if len(self._windows) > WINDOW_CACHE_SIZE:
            self._windows.popitem(last=False)
        return hit

    def _acting_input(self, t_meas: float) -> np.ndarray | None:
        """The command that acted on the vehicle just before ``t_meas`` (issued at least
        ``input_delay_s`` earlier); None before any command. The observer must be driven by
        what the vehicle felt, not by the newest command, or the delay reads as a disturbance.
        """
        if not self._history:
            return None
        delay = self.settings.input_delay_s if self.settings.compensate_delay else 0.0
        for ti, u in reversed(self._history):
            if ti + delay <= t_meas + 1e-9:
                return u
        return self._history[0][1]

    def _output(self, t, u0, yaw, status, detail, active, iters, solve_dt, d, t0,
                tilt_now=None, tilt_max=None, qp_dt=0.0) -> MPCCommand:
        thrust_n, u_phi, u_theta, u_psi = u0.tolist()
        tilt_act = None
        if tilt_now is not None:
            # The thrust acts at once, the attitude only through the lag: compensate the tilt
            # the vehicle will have on average over the coming step, not the commanded one.
            k = self._lag_mean
            goal = (u_phi + float(d[3]), u_theta + float(d[4]))   # where the lag converges
            tilt_act = (goal[0] + k * (tilt_now[0] - goal[0]), goal[1] + k * (tilt_now[1] - goal[1]))
        phi, theta, q, thrust = attitude_thrust(thrust_n, u_phi, u_theta, yaw,
                                                self._mg, self.settings.hover_thrust,
                                                self._tilt_max if tilt_max is None
                                                else tilt_max, tilt_act)
        applied = np.array((thrust_n, phi, theta, u_psi))
        self._u_prev = applied
        self._history.append((t, applied))
        d_map = frames.rotate_z(d[:3], yaw) if self.nd else np.zeros(3)
        cmd = MPCCommand(t=t, status=status, u=np.array((thrust_n, phi, theta, yaw)),
                         orientation=q, thrust=thrust, active_constraints=active,
                         iterations=iters, solve_time_s=solve_dt,
                         step_time_s=time.perf_counter() - t0, qp_time_s=qp_dt,
                         disturbance=d_map, detail=detail)
        self._last_cmd = cmd
        return cmd

    def _fallback_hover(self, t: float, problem: str, t0: float,
                        status: Status = Status.INVALID_INPUT) -> MPCCommand:
        """Level attitude at the last yaw, hover thrust: bounded, never NaN."""
        yaw = self._yaw_frame if self._yaw_frame is not None else 0.0
        return MPCCommand(t=t, status=status,
                          u=np.array([0.0, 0.0, 0.0, yaw]),
                          orientation=frames.quat_from_euler(0.0, 0.0, yaw),
                          thrust=self.settings.hover_thrust,
                          step_time_s=time.perf_counter() - t0, detail=problem)


class WindowPredictor:
    """The delay window over segments of any durations, in a fixed number of array operations.

    With the augmented generator ``Z = [[Ac, Bc, Bdc], [0, 0, 0]]`` and ``Phi(tau) =
    expm(Z tau) = [[Ad, Bu, Bdd], [0, I]]``, an input ``u_j`` acting from ``tau_j`` to
    ``tau_(j+1)`` before the window's end contributes ``(Bu(tau_j) - Bu(tau_(j+1))) u_j``, so

        x_end = Ad(T) x + sum_j (Bu(tau_j) - Bu(tau_(j+1))) u_j + Bdd(T) d,  T = tau_0.

    ``Phi(tau)`` is ``Phi(k h) Phi(r)``: ``Phi(k h)`` from a table on the grid ``h`` (built on
    first use by repeated products of the exact ``Phi(h)``), ``Phi(r)``, ``r < h``, from its
    Taylor series to an order whose remainder is below 1e-16. Measured against the exact
    segment-by-segment flight: agrees to 1e-10 (``test_mpc``); a jittered wall-clock window of
    9 segments costs one table lookup and a handful of batched products instead of 9
    matrix exponentials.
    """

    def __init__(self, model: LinearModel, max_tau_s: float):
        self._model = model
        self._max_tau = max_tau_s
        self._table = None

    def _build(self) -> None:
        m = self._model
        n, nu, nd = m.nx, m.nu, m.nd
        size = n + nu + nd
        z = np.zeros((size, size))
        z[:n, :n] = m.ac
        z[:n, n:n + nu] = m.bc
        z[:n, n + nu:] = m.bdc
        norm = float(np.abs(z).sum(axis=0).max())
        h = min(m.ts / 20.0, 0.05 / max(norm, 1e-9))
        # On the 1e-5 s grid that LinearModel.discretize caches (and rounds) by.
        h = max(math.floor(h * 1e5) / 1e5, 1e-5)
        nu_h = norm * h
        order, term = 1, nu_h
        while order < 20:
            term *= nu_h / (order + 1)
            if term < 1e-17:
                break
            order += 1
        k = int(math.ceil(self._max_tau / h)) + 2
        # Phi(h) from the model's own exact ZOH: [[Ad, B, Bd], [0, I]].
        step = np.eye(size)
        step[:n] = np.hstack(m.discretize(h))
        table = np.empty((k, n, size))
        full = np.eye(size)
        for i in range(k):
            table[i] = full[:n]
            full = full @ step
        # Phi(r) = sum_i (Z^i / i!) r^i: the powers flattened, so Phi of every r is one product.
        powers = np.empty((order + 1, size * size))
        zi = np.eye(size)
        for i in range(order + 1):
            powers[i] = (zi / math.factorial(i)).ravel()
            zi = zi @ z
        self._h, self._table, self._powers = h, table, powers
        self._exponents = np.arange(order + 1)

    def predict(self, x: np.ndarray, d: np.ndarray, durations, inputs) -> np.ndarray:
        """x at the end of the segments ``durations`` [s] flown with ``inputs``."""
        if self._table is None:
            self._build()
        n, nu = self._model.nx, self._model.nu
        taus = np.cumsum(np.asarray(durations, dtype=float)[::-1])[::-1]
        kk = np.minimum((taus / self._h).astype(np.intp), len(self._table) - 1)
        r = taus - kk * self._h
        size = self._table.shape[2]
        phi_r = (np.power.outer(r, self._exponents) @ self._powers).reshape(-1, size, size)
        top = self._table[kk] @ phi_r
        bu = top[:, :, n:n + nu]
        dbu = bu.copy()
        dbu[:-1] -= bu[1:]
        # sum_j dBu_j u_j as one product: [dBu_0 ... dBu_k] [u_0; ...; u_k]
        u = np.concatenate(inputs)
        return (top[0, :, :n] @ x + dbu.transpose(1, 0, 2).reshape(n, -1) @ u
                + top[0, :, n + nu:] @ d)


def attitude_thrust(thrust_n: float, phi: float, theta: float, yaw: float, mg: float,
                    hover_thrust: float, tilt_max: float, tilt_actual=None
                    ) -> tuple[float, float, np.ndarray, float]:
    """The paper's [u, phi, theta] + yaw setpoint -> (phi, theta, quaternion, thrust 0..1).

    thrust_n: deviation from hover [N]; phi, theta: heading-frame roll/pitch [rad]; yaw
    [rad; map]; mg: weight [N]; tilt_max [rad]: roll and pitch are scaled together until the
    combined tilt meets it. The collective thrust is normalised with ``hover_thrust`` and
    divided by cos(phi) cos(theta) — of ``tilt_actual`` (phi, theta) when given, the attitude
    the vehicle will really have while this thrust acts — so the vertical acceleration is
    the model's u/m.
    """
    cos_tilt = math.cos(phi) * math.cos(theta)
    if cos_tilt < math.cos(tilt_max):
        # Fixed-point iteration on the common scale; converges in a few steps below 90 deg.
        k = 1.0
        for _ in range(6):
            tilt = math.acos(max(-1.0, min(1.0, math.cos(k * phi) * math.cos(k * theta))))
            k *= tilt_max / tilt
        phi, theta = phi * k, theta * k
        cos_tilt = math.cos(phi) * math.cos(theta)
    if tilt_actual is not None:
        cos_tilt = math.cos(tilt_actual[0]) * math.cos(tilt_actual[1])
    thrust = hover_thrust * (mg + thrust_n) / mg / max(cos_tilt, 0.1)
    thrust = min(1.0, max(0.0, thrust))
    return phi, theta, frames.quat_from_euler(phi, theta, yaw), thrust


def _preview_matrix(mode: str, n_p: int, ts: float) -> np.ndarray:
    """(6 n_p, 9) map from [p; v; a] of the target to r(k+1..k+n_p) = [pos; vel] per step.

    constant: r = [p; v]; velocity: p + v t; acceleration: p + v t + a t^2/2, v + a t.
    """
    out = np.zeros((6 * n_p, 9))
    eye = np.eye(3)
    for i in range(n_p):
        tau = (i + 1) * ts
        pos = out[6 * i:6 * i + 3]
        vel = out[6 * i + 3:6 * i + 6]
        pos[:, 0:3] = eye
        vel[:, 3:6] = eye
        if mode in ("velocity", "acceleration"):
            pos[:, 3:6] = tau * eye
        if mode == "acceleration":
            pos[:, 6:9] = 0.5 * tau * tau * eye
            vel[:, 6:9] = tau * eye
    return out


def invalid_input(t: float, state: VehicleState, ref: Reference) -> str:
    """Name of the first non-finite or malformed input, '' when all are usable."""
    tm = getattr(ref, "tilt_max", None)
    if tm is not None and not (isinstance(tm, (int, float)) and 0.0 < tm <= math.pi / 2):
        return f"reference.tilt_max: {tm!r} is not in (0, pi/2] rad"
    try:
        # Fast path: a sum of squares is finite only if every entry is (NaN and inf
        # propagate; an overflow of absurd values falls through to the named checks).
        q = state.orientation
        flat = np.concatenate(((t, state.t), state.position, state.velocity, q,
                               ref.position, ref.velocity, ref.acceleration))
        if (flat.size == 21 and flat.dtype.kind == "f" and math.isfinite(flat @ flat)
                and (ref.yaw is None or math.isfinite(ref.yaw))
                and flat[8:12] @ flat[8:12] > 1e-12):
            return ""
    except (TypeError, ValueError):
        pass
    checks = (("t", [t], 1), ("state.t", [state.t], 1), ("state.position", state.position, 3),
              ("state.velocity", state.velocity, 3), ("state.orientation", state.orientation, 4),
              ("reference.position", ref.position, 3), ("reference.velocity", ref.velocity, 3),
              ("reference.acceleration", ref.acceleration, 3))
    for name, value, size in checks:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return f"{name}: not numeric ({value!r})"
        if arr.size != size:
            return f"{name}: expected {size} values, got {arr.size}"
        if not np.all(np.isfinite(arr)):
            return f"{name}: non-finite value {arr.tolist()}"
        if np.abs(arr).max() > 1e154:
            return f"{name}: value out of range {arr.tolist()}"
    if ref.yaw is not None and not math.isfinite(ref.yaw):
        return f"reference.yaw: non-finite value {ref.yaw!r}"
    q = np.asarray(state.orientation, dtype=float)
    if q @ q <= 1e-12:
        return "state.orientation: zero quaternion"
    return ""
