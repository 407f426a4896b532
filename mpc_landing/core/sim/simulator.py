"""The world around the simulated quadrotor: the moving landing pad, contact, the sim.

Contents:

- platform trajectories (``static``, ``line``, ``circle``, ``figure8``, ``polyline``,
  ``random``): each a pure function of time giving the pad centre's position, velocity,
  acceleration and heading; every one starts from rest and changes speed at the
  platform's ``accel_max``;
- :class:`ContactModel`: ground plane and the raised pad top, with landing gear,
  inelastic impact, Coulomb friction (stick while resting, so a landed UAV rides along)
  and touchdown events;
- :class:`Simulator`: plant + platform + contact + communication link + mocap model, all
  on explicit sim time, random numbers from generators seeded by the scenario.

Frames touched: ``map`` (Z up; every position [m; map], velocity [m/s; map], heading
[rad; map] here), body FLU of the UAV through :mod:`plant`, the pad frame (x along the
robot's heading, z up, origin at the centre of the pad's top surface) for footprint
tests and offsets, and optionally a Y-up mocap frame for the published samples
(``mocap.y_up``; converted with the inverse of :func:`frames.yup_to_zup`).

Contact model (why it is built this way): contacts are resolved after every internal
plant step by projection, not with a stiff spring, so a fast descent cannot tunnel
through the 2 ms step and no stiffness needs tuning. The pad is a horizontal square
(its side faces are not modelled): the UAV lands on it only when its gear comes down
onto the top surface from above (crossing test between two steps) while its CoG lies
within the square grown by the gear's footprint radius. A UAV that is on the ground
next to the pad is not pushed by the robot.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.types import (
    AttitudeThrustSetpoint,
    AutopilotState,
    InvalidSetpoint,
    PoseSample,
)
from mpc_landing.core.sim.autopilot import OFFBOARD, OffboardFailsafe
from mpc_landing.core.sim.contact import ContactModel, TouchdownEvent
from mpc_landing.core.sim.platform_paths import (
    Q_MAP_YUP_TUPLE,
    PlatformState,
    build_trajectory,
    quat_euler,
    unit_quat,
)
from mpc_landing.core.sim.quadrotor import (
    QuadrotorPlant,
    QuadState,
    hover_state,
    substeps,
)
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams

# --- speed profiles ---------------------------------------------------------------------


# --- trajectories -----------------------------------------------------------------------


# --- contact ----------------------------------------------------------------------------


# --- simulator --------------------------------------------------------------------------

@dataclass(frozen=True)
class Truth:
    """Ground truth for evaluation only; no controller may read it.

    t: [s]; uav: plant state; armed: motors on (as applied after the link delay);
    platform: pad state; contact: surface the UAV touches now ("ground", "pad", None);
    touchdowns: every touchdown after a flight, in order; setpoint: the setpoint the inner
    loop is flying now; sent/dropped/applied: setpoints through the link (counts);
    autopilot_mode: OFFBOARD or AUTO.LAND (with the offboard failsafe, else OFFBOARD);
    autopilot_events: (t, text) of the autopilot's mode changes.
    """

    t: float
    uav: QuadState
    armed: bool
    platform: PlatformState
    contact: str | None
    touchdowns: tuple
    setpoint: AttitudeThrustSetpoint | None
    sent: int = 0
    dropped: int = 0
    applied: int = 0
    autopilot_mode: str = OFFBOARD
    autopilot_events: tuple = ()

    @property
    def first_touchdown(self) -> TouchdownEvent | None:
        """The first touchdown event, or None."""
        return self.touchdowns[0] if self.touchdowns else None


class Simulator:
    """Plant + moving pad + contact + link + mocap, stepped on explicit sim time.

    API::

        sim = Simulator(load_scenario("default"))
        sim.set_armed(True)                  # through the link delay
        sim.send_setpoint(sim.t, sp)         # AttitudeThrustSetpoint, through the link
        sim.advance(0.02)                    # physics for 20 ms
        for body, pose in sim.mocap_samples():  # "uav" / "platform" PoseSamples since last call
            ...
        sim.truth()                          # ground truth (evaluation only)

    The link delivers each setpoint ``link.delay_s`` plus a uniform ``[0, jitter_s]``
    after its send time, in send order (a later setpoint never overtakes an earlier one),
    and drops it with probability ``link.dropout_prob``. Arm/disarm requests take the
    same fixed delay and are never dropped (MAVLink commands are acknowledged and
    retried). Mocap samples are taken at ``mocap.rate_hz`` on the internal step grid,
    stamped with the time of the state they show, with Gaussian position noise and a
    random small rotation; each body's sample is lost with ``mocap.dropout_prob``.
    Random streams: mocap ``default_rng([seed, 2])``, link ``[seed, 3]``, disturbance
    ``[seed, 4]``, :attr:`rng_detection` ``[seed, 5]`` for the camera model that the
    caller runs (the random walk path uses ``[seed, 1]``).

    offboard_failsafe: the plant's autopilot emulates PX4's offboard-loss failsafe
    (:class:`autopilot.OffboardFailsafe`: no setpoint for 1 s while armed -> AUTO.LAND,
    setpoints back -> OFFBOARD), instead of holding the last setpoint for ever. Off for
    the plant-only tests; the mission runner and sim_plant switch it on.
    ``external_force`` [N; map] is added to the scenario's disturbance (fault injection).
    """

    def __init__(self, scenario, offboard_failsafe: bool = False) -> None:
        self.scenario = scenario
        self.autopilot = OffboardFailsafe() if offboard_failsafe else None
        #: Extra external force on the UAV [N; map] (fault injection), or None.
        self.external_force: tuple | None = None
        seed = scenario.seed
        self._rng_mocap = np.random.default_rng([seed, 2])
        self._rng_link = np.random.default_rng([seed, 3])
        self._rng_dist = np.random.default_rng([seed, 4])
        #: Generator for the camera detection model (``CameraModel(..., rng=...)``).
        self.rng_detection = np.random.default_rng([seed, 5])
        params: QuadrotorParams = scenario.plant
        self.params = params
        pf = scenario.platform
        self.trajectory = build_trajectory(pf, seed)
        uav = scenario.uav
        yaw = math.radians(uav.start_yaw_deg)
        q0 = frames.quat_from_euler(0.0, 0.0, yaw)
        surface0 = None
        armed0 = False
        if uav.start == "ground":
            x0, y0 = uav.start_position[0], uav.start_position[1]
            state0 = QuadState(t=0.0, position=np.array([x0, y0, params.gear_height]),
                               orientation=q0)
            surface0 = "ground"
        elif uav.start == "pad":
            p = self.trajectory.xy(0.0)
            state0 = QuadState(t=0.0,
                               position=np.array([p[0], p[1], pf.height_m + params.gear_height]),
                               velocity=np.array([p[2], p[3], 0.0]), orientation=q0)
            surface0 = "pad"
        else:
            state0 = hover_state(params, uav.start_position, yaw)
            armed0 = True
        self.plant = QuadrotorPlant(params, state0)
        self.contact = ContactModel(params, self.trajectory, pf.size_m, pf.height_m, surface0)
        self.plant.grounded = surface0 is not None
        self._armed = armed0
        self._pending_sp = None
        if armed0:
            self._pending_sp = AttitudeThrustSetpoint(0.0, q0, params.hover_thrust)
        self._queue: deque = deque()
        self._last_arrival = -math.inf
        self._sent = self._dropped = self._applied = 0
        mc = scenario.mocap
        self._mocap_period = 1.0 / mc.rate_hz
        self._mocap_k = 0
        self._mocap_out: list = []
        self._pos_std = mc.pos_noise_std_m
        self._att_std = math.radians(mc.att_noise_std_deg)
        # Without mocap dropout the mocap stream only ever draws normals, so they can be
        # drawn ahead in blocks: the same sequence as one rng.normal(0, std, 3) per use.
        self._mocap_prefetch = mc.dropout_prob <= 0.0
        self._mocap_buf: list = []
        self._mocap_i = 0
        dist = scenario.disturbance
        m = params.mass
        self._f_const = tuple(m * a for a in dist.accel)
        self._gust_std = dist.gust_std
        self._gust_tau = dist.gust_tau_s
        self._gust = [0.0, 0.0, 0.0]
        self._gust_buf = None
        self._gust_i = 0
        self._t = 0.0
        self._sample_mocap()

    # -- inputs -------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Sim time [s]."""
        return self._t

    def send_setpoint(self, t: float, sp: AttitudeThrustSetpoint) -> None:
        """Send a setpoint at time ``t`` [s] over the link; :class:`InvalidSetpoint` (a
        ValueError naming the field) if it is not finite."""
        if not math.isfinite(t):
            raise InvalidSetpoint("t", f"non-finite send time {t!r}")
        if not isinstance(sp, AttitudeThrustSetpoint):
            raise InvalidSetpoint("type", f"expected AttitudeThrustSetpoint, got "
                                          f"{type(sp).__name__}")
        q = np.asarray(sp.orientation, dtype=float).reshape(-1)
        ok = q.shape == (4,)
        if ok:
            w, x, y, z = q.tolist()
            ok = (math.isfinite(w) and math.isfinite(x) and math.isfinite(y)
                  and math.isfinite(z) and math.sqrt(w * w + x * x + y * y + z * z) >= 1e-9)
        if not ok:
            raise InvalidSetpoint("orientation", f"expected 4 finite values, not all zero, "
                                                 f"got {q.tolist()}")
        if not math.isfinite(float(sp.thrust)):
            raise InvalidSetpoint("thrust", f"non-finite value {sp.thrust!r}")
        self._sent += 1
        link = self.scenario.link
        if link.dropout_prob > 0.0 and self._rng_link.random() < link.dropout_prob:
            self._dropped += 1
            return
        jitter = self._rng_link.uniform(0.0, link.jitter_s) if link.jitter_s > 0.0 else 0.0
        self._enqueue(t + link.delay_s + jitter, "sp", sp)

    def set_armed(self, armed: bool, t: float | None = None) -> None:
        """Request motors on/off at ``t`` [s] (default now); applied after ``link.delay_s``."""
        t = self._t if t is None else float(t)
        if not math.isfinite(t):
            raise ValueError(f"t: non-finite time {t!r}")
        self._enqueue(t + self.scenario.link.delay_s, "arm", bool(armed))

    def _enqueue(self, arrival: float, kind: str, payload) -> None:
        arrival = max(arrival, self._last_arrival)
        self._last_arrival = arrival
        self._queue.append((arrival, kind, payload))

    # -- physics ------------------------------------------------------------------------

    def advance(self, dt: float) -> None:
        """Integrate plant, contact, link and mocap by ``dt`` [s] (dt >= 0)."""
        if not math.isfinite(dt) or dt < 0.0:
            raise ValueError(f"dt: expected a finite value >= 0, got {dt!r}")
        if dt == 0.0:
            return
        n, h = substeps(dt, self.params.dt_internal)
        t_end = self._t + dt
        plant = self.plant
        contact = self.contact
        queue = self._queue
        for i in range(n):
            t = self._t
            while queue and queue[0][0] <= t + 1e-9:
                _, kind, payload = queue.popleft()
                if kind == "sp":
                    self._pending_sp = payload
                    self._applied += 1
                    if self.autopilot is not None:
                        self.autopilot.setpoint(t)
                else:
                    self._armed = payload
            if self.autopilot is not None:
                self._autopilot_step(t)
            force = self._force(h)
            plant.step(t, h, self._pending_sp, self._armed, force)
            self._pending_sp = None
            self._t = t_end if i == n - 1 else t + h
            contact.resolve(self._t, h, plant)
            if self._t >= (self._mocap_k * self._mocap_period) - 1e-9:
                self._sample_mocap()

    def _autopilot_step(self, t: float) -> None:
        """The emulated autopilot before a plant step: in AUTO.LAND it flies its own
        descent (from the truth, as PX4's estimator would) and disarms when it lands."""
        ap = self.autopilot
        if not self._armed:
            ap.update(t, False, 0.0, 0.0, False, 0.0)
            return
        if ap.mode == OFFBOARD and ap.armed and ap.setpoint_age(t) <= ap.of_loss_t:
            return                       # the cheap common case, every internal step
        x = self.plant.raw
        yaw = frames.yaw_from_quat((x[6], x[7], x[8], x[9]))
        sp, disarm = ap.update(t, True, yaw, x[5], self.contact.surface is not None,
                               self.params.hover_thrust)
        if sp is not None:
            self._pending_sp = AttitudeThrustSetpoint(t, sp[0], sp[1])
        if disarm:
            self._armed = False

    @property
    def armed(self) -> bool:
        """Motors armed, as applied at the plant (after the link delay)."""
        return bool(self._armed)

    def autopilot_flies_alone(self, step_s: float) -> bool:
        """The emulated autopilot is armed and nobody has streamed a setpoint for two
        steps of ``step_s`` [s]: its failsafe flies (or is about to), not the companion."""
        ap = self.autopilot
        return ap is not None and self._armed and ap.setpoint_age(self._t) > 2.0 * step_s

    def autopilot_state(self) -> AutopilotState:
        """What the autopilot reports now (armed as applied, mode); no physics truth."""
        mode = self.autopilot.mode if self.autopilot is not None else OFFBOARD
        return AutopilotState(self._t, bool(self._armed), mode == OFFBOARD)

    def _force(self, h: float):
        base = self._force_base(h)
        ef = self.external_force
        if ef is None:
            return base
        b = base if base is not None else (0.0, 0.0, 0.0)
        return (b[0] + ef[0], b[1] + ef[1], b[2] + ef[2])

    def _force_base(self, h: float):
        fc = self._f_const
        if self._gust_std <= 0.0:
            return fc if (fc[0] or fc[1] or fc[2]) else None
        # First-order Gauss-Markov gust per axis, exact discretization over h.
        if self._gust_buf is None or self._gust_i + 3 > len(self._gust_buf):
            self._gust_buf = self._rng_dist.standard_normal(3 * 1024).tolist()
            self._gust_i = 0
        a = math.exp(-h / self._gust_tau)
        b = self._gust_std * math.sqrt(1.0 - a * a)
        buf, i, g = self._gust_buf, self._gust_i, self._gust
        for k in range(3):
            g[k] = a * g[k] + b * buf[i + k]
        self._gust_i = i + 3
        m = self.params.mass
        return (fc[0] + m * g[0], fc[1] + m * g[1], fc[2] + m * g[2])

    # -- outputs ------------------------------------------------------------------------

    def _noisy(self, p, q) -> tuple[np.ndarray, np.ndarray]:
        """Mocap sample of position ``p`` [m; map] and attitude ``q`` (w, x, y, z) FLU -> map.

        Gaussian position noise, a small random body rotation, unit quaternion with
        w >= 0, then the Y-up mocap frame if configured. On Python floats (it runs for
        both bodies at the mocap rate), with the same random draws and arithmetic as the
        numpy/frames form.
        """
        px, py, pz = p
        if self._pos_std > 0.0:
            nx, ny, nz = self._mocap_normal3(self._pos_std)
            px, py, pz = px + nx, py + ny, pz + nz
        aw, ax, ay, az = q
        if self._att_std > 0.0:
            # q * (1, half-angle vector): a small random rotation in the body frame.
            bx, by, bz = self._mocap_normal3(self._att_std)
            bx, by, bz = 0.5 * bx, 0.5 * by, 0.5 * bz
            bw = 1.0
            aw, ax, ay, az = (aw * bw - ax * bx - ay * by - az * bz,
                              aw * bx + ax * bw + ay * bz - az * by,
                              aw * by - ax * bz + ay * bw + az * bx,
                              aw * bz + ax * by - ay * bx + az * bw)
        aw, ax, ay, az = unit_quat(aw, ax, ay, az)
        if self.scenario.mocap.y_up:
            # p_yup = R_MAP_YUP^T p: (x, y, z) -> (x, z, -y).
            px, py, pz = px, pz, -py
            # Inverse of frames.yup_to_zup: q_yup = Q_MAP_YUP^-1 * q_map * Q_MAP_YUP.
            cw, cx, cy, cz = Q_MAP_YUP_TUPLE
            iw, ix, iy, iz = cw, -cx, -cy, -cz
            aw, ax, ay, az = (iw * aw - ix * ax - iy * ay - iz * az,
                              iw * ax + ix * aw + iy * az - iz * ay,
                              iw * ay - ix * az + iy * aw + iz * ax,
                              iw * az + ix * ay - iy * ax + iz * aw)
            aw, ax, ay, az = unit_quat(aw * cw - ax * cx - ay * cy - az * cz,
                                        aw * cx + ax * cw + ay * cz - az * cy,
                                        aw * cy - ax * cz + ay * cw + az * cx,
                                        aw * cz + ax * cy - ay * cx + az * cw)
        return np.array([px, py, pz]), np.array([aw, ax, ay, az])

    def _mocap_normal3(self, std: float) -> tuple[float, float, float]:
        """Three draws of ``self._rng_mocap.normal(0.0, std, 3)``, as floats."""
        if not self._mocap_prefetch:
            a, b, c = self._rng_mocap.normal(0.0, std, 3).tolist()
            return a, b, c
        i = self._mocap_i
        if i + 3 > len(self._mocap_buf):
            self._mocap_buf = self._rng_mocap.standard_normal(3 * 1024).tolist()
            i = 0
        a, b, c = self._mocap_buf[i:i + 3]
        self._mocap_i = i + 3
        # numpy's normal is loc + scale * z with loc = 0.0.
        return 0.0 + std * a, 0.0 + std * b, 0.0 + std * c

    def _sample_mocap(self) -> None:
        mc = self.scenario.mocap
        t = self._t
        x = self.plant.raw
        rng = self._rng_mocap
        if mc.dropout_prob <= 0.0 or rng.random() >= mc.dropout_prob:
            p, q = self._noisy((x[0], x[1], x[2]), (x[6], x[7], x[8], x[9]))
            self._mocap_out.append(("uav", PoseSample(t=t, position=p, orientation=q)))
        if mc.dropout_prob <= 0.0 or rng.random() >= mc.dropout_prob:
            s = self.trajectory.xy(t)
            p, q = self._noisy((s[0], s[1], self.trajectory.height), quat_euler(0.0, 0.0, s[6]))
            self._mocap_out.append(("platform", PoseSample(t=t, position=p, orientation=q)))
        self._mocap_k += 1
        # Skip sample slots the step grid jumped over (only when dt_internal > mocap period).
        while self._mocap_k * self._mocap_period <= t + 1e-9:
            self._mocap_k += 1

    def mocap_samples(self) -> list[tuple[str, PoseSample]]:
        """(body, PoseSample) for "uav" and "platform" produced since the last call, in time order.

        Frame: ``map`` (Z up), or the Y-up mocap frame when ``mocap.y_up`` is set.
        """
        out = self._mocap_out
        self._mocap_out = []
        return out

    def platform_state(self, t: float | None = None) -> PlatformState:
        """Ground truth of the pad at ``t`` (default now); evaluation only."""
        return self.trajectory.state(self._t if t is None else t)

    def truth(self) -> Truth:
        """Ground-truth snapshot (evaluation only)."""
        return Truth(t=self._t, uav=self.plant.state, armed=self.plant.armed,
                     platform=self.trajectory.state(self._t), contact=self.contact.surface,
                     touchdowns=tuple(self.contact.touchdowns), setpoint=self.plant.setpoint,
                     sent=self._sent, dropped=self._dropped, applied=self._applied,
                     autopilot_mode=self.autopilot.mode if self.autopilot else OFFBOARD,
                     autopilot_events=tuple(self.autopilot.events) if self.autopilot else ())
