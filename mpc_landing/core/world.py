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

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mpc_landing.core import frames
from mpc_landing.core.plant import QuadrotorParams, QuadrotorPlant, QuadState, hover_state, substeps
from mpc_landing.core.types import AttitudeThrustSetpoint, PoseSample

_TWO_PI = 2.0 * math.pi


def _quat_euler(roll: float, pitch: float, yaw: float) -> tuple:
    """:func:`frames.quat_from_euler` on floats, returning a tuple (per-step hot path)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def _unit_quat(w: float, x: float, y: float, z: float) -> tuple:
    """:func:`frames.quat_normalize` on floats: unit norm, w >= 0; ValueError if zero.

    The norm is taken as np.linalg.norm does (a dot product), so the result is the same
    to the last bit.
    """
    q = np.array((w, x, y, z))
    n = math.sqrt(q.dot(q))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion {[w, x, y, z]} is not finite or has zero norm")
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n


#: :data:`frames.Q_MAP_YUP` as floats.
_Q_MAP_YUP = tuple(frames.Q_MAP_YUP.tolist())


# --- speed profiles ---------------------------------------------------------------------

class _Ramp:
    """Arc length from rest: accelerate at ``accel`` to ``speed``, then cruise."""

    def __init__(self, speed: float, accel: float) -> None:
        self.v = speed
        self.a = accel
        self.t1 = speed / accel
        self.s1 = 0.5 * speed * self.t1

    def __call__(self, tau: float) -> tuple[float, float, float]:
        """(s [m], ds/dt [m/s], d2s/dt2 [m/s^2]) at ``tau`` [s] after the start."""
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau < self.t1:
            return 0.5 * self.a * tau * tau, self.a * tau, self.a
        return self.s1 + self.v * (tau - self.t1), self.v, 0.0


class _RestToRest:
    """Trapezoidal (or triangular) profile covering ``distance`` from rest to rest."""

    def __init__(self, distance: float, speed: float, accel: float) -> None:
        self.d = distance
        self.a = accel
        if distance * accel < speed * speed:
            self.v = math.sqrt(distance * accel)
            self.t1 = self.v / accel
            self.tc = 0.0
        else:
            self.v = speed
            self.t1 = speed / accel
            self.tc = (distance - speed * self.t1) / speed
        self.duration = 2.0 * self.t1 + self.tc

    def __call__(self, tau: float) -> tuple[float, float, float]:
        """(s, ds/dt, d2s/dt2) at ``tau`` [s] into the move; clamped to the end points."""
        a, t1 = self.a, self.t1
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau >= self.duration:
            return self.d, 0.0, 0.0
        if tau < t1:
            return 0.5 * a * tau * tau, a * tau, a
        s1 = 0.5 * a * t1 * t1
        if tau < t1 + self.tc:
            return s1 + self.v * (tau - t1), self.v, 0.0
        r = self.duration - tau
        return self.d - 0.5 * a * r * r, a * r, -a


# --- trajectories -----------------------------------------------------------------------

@dataclass(frozen=True)
class PlatformState:
    """Ground truth of the landing pad at ``t``.

    position: (3,) centre of the pad's top surface [m; map]; velocity: (3,) [m/s; map];
    acceleration: (3,) [m/s^2; map]; yaw: robot heading [rad; map].
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float


class Trajectory:
    """Planar motion of the pad centre as a pure function of time (subclasses).

    :meth:`xy` returns ``(x, y, vx, vy, ax, ay, yaw)`` [m, m/s, m/s^2; map, rad] as floats;
    the array methods add z (the pad top height, constant).
    """

    #: Pad top above the ground [m]; :func:`build_trajectory` sets it from the scenario.
    height = 0.0

    def xy(self, t: float) -> tuple:  # pragma: no cover - interface
        raise NotImplementedError

    def position(self, t: float) -> np.ndarray:
        """Pad centre, top surface (3,) [m; map]."""
        x, y, *_ = self.xy(t)
        return np.array([x, y, self.height])

    def velocity(self, t: float) -> np.ndarray:
        """(3,) [m/s; map]."""
        s = self.xy(t)
        return np.array([s[2], s[3], 0.0])

    def acceleration(self, t: float) -> np.ndarray:
        """(3,) [m/s^2; map]."""
        s = self.xy(t)
        return np.array([s[4], s[5], 0.0])

    def yaw(self, t: float) -> float:
        """Robot heading [rad; map]."""
        return self.xy(t)[6]

    def state(self, t: float) -> PlatformState:
        """Everything at once."""
        x, y, vx, vy, ax, ay, yaw = self.xy(t)
        return PlatformState(t=float(t), position=np.array([x, y, self.height]),
                             velocity=np.array([vx, vy, 0.0]),
                             acceleration=np.array([ax, ay, 0.0]), yaw=yaw)


class StaticTrajectory(Trajectory):
    """A pad that does not move: ``position`` (x, y) [m; map], ``heading`` [rad]."""

    def __init__(self, position, heading: float = 0.0) -> None:
        self._s = (float(position[0]), float(position[1]), 0.0, 0.0, 0.0, 0.0, float(heading))

    def xy(self, t: float) -> tuple:
        return self._s


class LineTrajectory(Trajectory):
    """Straight line from ``start`` along ``heading``.

    With ``length`` set the robot shuttles between ``start`` and ``start + length *
    (cos heading, sin heading)``: each leg a trapezoidal speed profile from rest to rest
    at ``speed`` / ``accel``, then a ``pause`` [s] at the end during which it turns on the
    spot (heading + pi, linearly over the pause). With ``length`` None it accelerates
    once and drives on forever (the scenario check rejects it if it leaves the arena).
    """

    def __init__(self, start, heading: float, speed: float, accel: float,
                 length: float | None = None, pause: float = 1.0, delay: float = 0.0) -> None:
        self.x0, self.y0 = float(start[0]), float(start[1])
        self.hd = float(heading)
        self.ux, self.uy = math.cos(heading), math.sin(heading)
        self.delay = float(delay)
        self.length = length
        self.pause = float(pause)
        if length is None:
            self.ramp = _Ramp(speed, accel)
        else:
            self.leg = _RestToRest(float(length), speed, accel)
            self.period = self.leg.duration + self.pause

    def xy(self, t: float) -> tuple:
        tau = t - self.delay
        if self.length is None:
            s, v, a = self.ramp(tau)
            return (self.x0 + s * self.ux, self.y0 + s * self.uy, v * self.ux, v * self.uy,
                    a * self.ux, a * self.uy, self.hd)
        if tau <= 0.0:
            return self.x0, self.y0, 0.0, 0.0, 0.0, 0.0, self.hd
        k = int(tau // self.period)
        tl = tau - k * self.period
        s, v, a = self.leg(tl)
        forward = k % 2 == 0
        heading = self.hd if forward else self.hd + math.pi
        if tl > self.leg.duration and self.pause > 0.0:
            heading += math.pi * (tl - self.leg.duration) / self.pause
        if forward:
            sgn, xs, ys = 1.0, self.x0, self.y0
        else:
            sgn = -1.0
            xs, ys = self.x0 + self.length * self.ux, self.y0 + self.length * self.uy
        ux, uy = sgn * self.ux, sgn * self.uy
        return xs + s * ux, ys + s * uy, v * ux, v * uy, a * ux, a * uy, frames.wrap_angle(heading)


class CircleTrajectory(Trajectory):
    """Circle of ``radius`` about ``centre``, starting at polar angle ``start_angle`` [rad].

    Speed ramps from rest at ``accel`` to ``speed``; counter-clockwise unless ``clockwise``.
    """

    def __init__(self, centre, radius: float, speed: float, accel: float,
                 clockwise: bool = False, start_angle: float = 0.0, delay: float = 0.0) -> None:
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.r = float(radius)
        self.dir = -1.0 if clockwise else 1.0
        self.th0 = float(start_angle)
        self.ramp = _Ramp(speed, accel)
        self.delay = float(delay)

    def xy(self, t: float) -> tuple:
        s, v, a = self.ramp(t - self.delay)
        th = self.th0 + self.dir * s / self.r
        c, sn = math.cos(th), math.sin(th)
        tx, ty = -self.dir * sn, self.dir * c
        cen = v * v / self.r
        return (self.cx + self.r * c, self.cy + self.r * sn, v * tx, v * ty,
                a * tx - cen * c, a * ty - cen * sn, math.atan2(ty, tx))


class Figure8Trajectory(Trajectory):
    """Figure-eight (lemniscate of Gerono) at constant path speed after a ramp.

    Local curve (before rotation by ``heading``): ``(a sin phi, a/2 sin 2 phi)`` with
    ``a = size`` [m], i.e. 2*size long and size wide, crossing itself at ``centre`` where the
    robot starts. The path parameter is re-parametrized by arc length (a dense table,
    inverted by interpolation) so ``speed`` is the true ground speed.
    """

    _N = 4096

    def __init__(self, centre, size: float, speed: float, accel: float,
                 heading: float = 0.0, delay: float = 0.0) -> None:
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.a = float(size)
        self.c, self.s = math.cos(heading), math.sin(heading)
        self.ramp = _Ramp(speed, accel)
        self.delay = float(delay)
        phi = np.linspace(0.0, _TWO_PI, self._N + 1)
        speed_phi = self.a * np.hypot(np.cos(phi), np.cos(2.0 * phi))
        steps = 0.5 * (speed_phi[1:] + speed_phi[:-1]) * np.diff(phi)
        arc = np.concatenate([[0.0], np.cumsum(steps)])
        self._phi = phi.tolist()
        self._arc = arc.tolist()
        self.perimeter = float(arc[-1])

    def _phi_of(self, s: float) -> float:
        k, rem = divmod(s, self.perimeter)
        arc, phi = self._arc, self._phi
        i = min(bisect.bisect_right(arc, rem) - 1, self._N - 1)
        f = (rem - arc[i]) / (arc[i + 1] - arc[i])
        p = phi[i] + f * (phi[i + 1] - phi[i])
        # One Newton step on the exact path speed sharpens the table's linear inverse.
        sp = self.a * math.hypot(math.cos(p), math.cos(2.0 * p))
        sp_i = self.a * math.hypot(math.cos(phi[i]), math.cos(2.0 * phi[i]))
        s_p = arc[i] + 0.5 * (sp_i + sp) * (p - phi[i])
        p += (rem - s_p) / sp
        return k * _TWO_PI + p

    def xy(self, t: float) -> tuple:
        s, v, acc = self.ramp(t - self.delay)
        a = self.a
        p = self._phi_of(s)
        sp, cp = math.sin(p), math.cos(p)
        s2, c2 = math.sin(2.0 * p), math.cos(2.0 * p)
        lx, ly = a * sp, 0.5 * a * s2
        d1x, d1y = a * cp, a * c2
        d2x, d2y = -a * sp, -2.0 * a * s2
        ln = math.hypot(d1x, d1y)
        ln_d = (d1x * d2x + d1y * d2y) / ln
        pd = v / ln
        pdd = (acc - ln_d * pd * pd) / ln
        vx, vy = d1x * pd, d1y * pd
        ax, ay = d2x * pd * pd + d1x * pdd, d2y * pd * pd + d1y * pdd
        c, sn = self.c, self.s
        return (self.cx + c * lx - sn * ly, self.cy + sn * lx + c * ly,
                c * vx - sn * vy, sn * vx + c * vy, c * ax - sn * ay, sn * ax + c * ay,
                math.atan2(sn * d1x + c * d1y, c * d1x - sn * d1y))


class PolylineTrajectory(Trajectory):
    """Waypoint legs, each from rest to rest at its own speed, with stops at waypoints.

    ``waypoints``: (n, 2) [m; map]; ``speeds``: per leg [m/s] (n - 1 legs, n when ``loop``
    closes the polygon back to the first waypoint); ``stops``: per waypoint [s], the wait
    after arriving there (``stops[0]`` only applies when a loop comes back). During a stop
    the robot turns on the spot to the next leg's heading. Without ``loop`` it stays at
    the last waypoint.
    """

    def __init__(self, waypoints, speeds, stops, accel: float, loop: bool = False,
                 delay: float = 0.0) -> None:
        wp = [(float(p[0]), float(p[1])) for p in waypoints]
        n = len(wp)
        legs = n if loop else n - 1
        if n < 2 or len(speeds) != legs or len(stops) != n:
            raise ValueError(f"waypoints/speeds/stops: need >= 2 waypoints, {legs} speeds and "
                             f"{n} stops, got {n}, {len(speeds)}, {len(stops)}")
        self.delay = float(delay)
        self.loop = loop
        self._segs = []  # (t_start, kind, data)
        t = 0.0
        for i in range(legs):
            a, b = wp[i], wp[(i + 1) % n]
            dx, dy = b[0] - a[0], b[1] - a[1]
            dist = math.hypot(dx, dy)
            heading = math.atan2(dy, dx)
            prof = _RestToRest(dist, speeds[i], accel)
            self._segs.append((t, "move", (a, dx / dist, dy / dist, prof, heading)))
            t += prof.duration
            j = (i + 1) % n
            stop = stops[j]
            nxt = i + 1 if (i + 1 < legs) else (0 if loop else None)
            if nxt is not None:
                c, d = wp[nxt], wp[(nxt + 1) % n]
                next_heading = math.atan2(d[1] - c[1], d[0] - c[0])
            else:
                next_heading = heading
            self._segs.append((t, "stop", (b, heading, next_heading, stop)))
            t += stop
        self.period = t
        self._starts = [s[0] for s in self._segs]
        first = self._segs[0][2]
        self._rest0 = (first[0][0], first[0][1], 0.0, 0.0, 0.0, 0.0, first[4])
        last = self._segs[-1][2]
        self._rest_end = (last[0][0], last[0][1], 0.0, 0.0, 0.0, 0.0, last[2])

    def xy(self, t: float) -> tuple:
        tau = t - self.delay
        if tau <= 0.0:
            return self._rest0
        if self.loop:
            tau = tau % self.period
        elif tau >= self.period:
            return self._rest_end
        i = bisect.bisect_right(self._starts, tau) - 1
        t0, kind, data = self._segs[i]
        if kind == "move":
            (x0, y0), ux, uy, prof, heading = data
            s, v, a = prof(tau - t0)
            return x0 + s * ux, y0 + s * uy, v * ux, v * uy, a * ux, a * uy, heading
        (x, y), h0, h1, dur = data
        turn = frames.wrap_angle(h1 - h0)
        f = min(1.0, (tau - t0) / dur) if dur > 0.0 else 1.0
        return x, y, 0.0, 0.0, 0.0, 0.0, frames.wrap_angle(h0 + f * turn)


class RandomWalkTrajectory(Trajectory):
    """Seeded random walk: piecewise constant acceleration, bounded speed, kept in an area.

    Every ``segment`` [s] the robot draws a target speed in [speed_min, speed_max] and a
    turn rate in [-turn_rate_max, turn_rate_max] [rad/s]; the segment's constant
    acceleration (map frame) moves its velocity towards that target, limited to
    ``accel``. Speed stays within speed_max (convexity). When the point where it could
    stop lies outside the area (``centre`` +- ``half_extent``), the target velocity points
    back to the centre instead. Position is exactly quadratic within a segment, so the
    motion is a pure function of time; segments are generated lazily and
    deterministically from ``rng``.
    """

    def __init__(self, rng: np.random.Generator, centre, half_extent, speed_min: float,
                 speed_max: float, accel: float, turn_rate_max: float, segment: float,
                 start=None, heading: float = 0.0, delay: float = 0.0) -> None:
        self.rng = rng
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.hx, self.hy = float(half_extent[0]), float(half_extent[1])
        self.vmin, self.vmax = float(speed_min), float(speed_max)
        self.amax = float(accel)
        self.wmax = float(turn_rate_max)
        self.T = float(segment)
        self.delay = float(delay)
        sx, sy = (self.cx, self.cy) if start is None else (float(start[0]), float(start[1]))
        # Each segment: (x0, y0, vx0, vy0, ax, ay, heading_at_start).
        self._segs: list = []
        self._next = (sx, sy, 0.0, 0.0, float(heading))

    def _extend(self) -> None:
        x, y, vx, vy, hd = self._next
        T, amax = self.T, self.amax
        speed = math.hypot(vx, vy)
        if speed > 1e-6:
            hd = math.atan2(vy, vx)
        v_t = self.rng.uniform(self.vmin, self.vmax)
        hd_t = hd + self.rng.uniform(-self.wmax, self.wmax) * T
        tvx, tvy = v_t * math.cos(hd_t), v_t * math.sin(hd_t)
        # Would the robot, after this segment and a full stop, still be in the area?
        ex = x + 0.5 * (vx + tvx) * T + tvx * v_t / (2.0 * amax)
        ey = y + 0.5 * (vy + tvy) * T + tvy * v_t / (2.0 * amax)
        if abs(ex - self.cx) > self.hx or abs(ey - self.cy) > self.hy:
            back = math.atan2(self.cy - y, self.cx - x)
            tvx, tvy = v_t * math.cos(back), v_t * math.sin(back)
        ax, ay = (tvx - vx) / T, (tvy - vy) / T
        an = math.hypot(ax, ay)
        if an > amax:
            ax, ay = ax * amax / an, ay * amax / an
        self._segs.append((x, y, vx, vy, ax, ay, hd))
        nvx, nvy = vx + ax * T, vy + ay * T
        self._next = (x + vx * T + 0.5 * ax * T * T, y + vy * T + 0.5 * ay * T * T, nvx, nvy, hd)

    def xy(self, t: float) -> tuple:
        tau = t - self.delay
        if tau <= 0.0:
            if not self._segs:
                self._extend()
            s = self._segs[0]
            return s[0], s[1], 0.0, 0.0, 0.0, 0.0, s[6]
        k = int(tau // self.T)
        while len(self._segs) <= k:
            self._extend()
        x, y, vx, vy, ax, ay, hd = self._segs[k]
        r = tau - k * self.T
        nvx, nvy = vx + ax * r, vy + ay * r
        yaw = math.atan2(nvy, nvx) if math.hypot(nvx, nvy) > 1e-3 else hd
        return (x + vx * r + 0.5 * ax * r * r, y + vy * r + 0.5 * ay * r * r,
                nvx, nvy, ax, ay, yaw)


def build_trajectory(platform, seed: int) -> Trajectory:
    """The :class:`Trajectory` described by a scenario's ``platform`` section.

    ``seed`` is the scenario seed; the random walk draws from its own generator
    ``default_rng([seed, 1])`` (or ``[trajectory.seed, 1]``) so that noise elsewhere never
    changes the path.
    """
    cfg = platform.trajectory
    a = platform.accel_max
    d = platform.start_delay_s
    deg = math.radians
    kind = cfg.type
    if kind == "static":
        traj = StaticTrajectory(cfg.position, deg(cfg.heading_deg))
    elif kind == "line":
        traj = LineTrajectory(cfg.start, deg(cfg.heading_deg), cfg.speed, a, cfg.length_m,
                              cfg.pause_s, d)
    elif kind == "circle":
        traj = CircleTrajectory(cfg.centre, cfg.radius_m, cfg.speed, a, cfg.clockwise,
                                deg(cfg.start_angle_deg), d)
    elif kind == "figure8":
        traj = Figure8Trajectory(cfg.centre, cfg.size_m, cfg.speed, a, deg(cfg.heading_deg), d)
    elif kind == "polyline":
        n = len(cfg.waypoints)
        legs = n if cfg.loop else n - 1
        speeds = cfg.speeds if len(cfg.speeds) > 1 else cfg.speeds * legs
        stops = cfg.stops_s if len(cfg.stops_s) > 1 else cfg.stops_s * n
        traj = PolylineTrajectory(cfg.waypoints, speeds, stops, a, cfg.loop, d)
    elif kind == "random":
        s = seed if cfg.seed is None else cfg.seed
        traj = RandomWalkTrajectory(np.random.default_rng([s, 1]), cfg.centre, cfg.half_extent_m,
                                    cfg.speed_min, cfg.speed_max, a,
                                    deg(cfg.turn_rate_max_deg_s), cfg.segment_s,
                                    cfg.start, deg(cfg.heading_deg), d)
    else:  # pragma: no cover - the scenario parser only builds known types
        raise ValueError(f"platform.trajectory.type: unknown type {kind!r}")
    traj.height = platform.height_m
    return traj


# --- contact ----------------------------------------------------------------------------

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
                            orientation=_quat_euler(roll, pitch, yaw), body_rates=(wx, wy, wz))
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


# --- simulator --------------------------------------------------------------------------

@dataclass(frozen=True)
class Truth:
    """Ground truth for evaluation only; no controller may read it.

    t: [s]; uav: plant state; armed: motors on (as applied after the link delay);
    platform: pad state; contact: surface the UAV touches now ("ground", "pad", None);
    touchdowns: every touchdown after a flight, in order; setpoint: the setpoint the inner
    loop is flying now; sent/dropped/applied: setpoints through the link (counts).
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
    """

    def __init__(self, scenario) -> None:
        self.scenario = scenario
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
        """Send a setpoint at time ``t`` [s] over the link; ValueError if it is not finite."""
        if not math.isfinite(t):
            raise ValueError(f"t: non-finite send time {t!r}")
        if not isinstance(sp, AttitudeThrustSetpoint):
            raise ValueError(f"sp: expected AttitudeThrustSetpoint, got {type(sp).__name__}")
        q = np.asarray(sp.orientation, dtype=float).reshape(-1)
        ok = q.shape == (4,)
        if ok:
            w, x, y, z = q.tolist()
            ok = (math.isfinite(w) and math.isfinite(x) and math.isfinite(y)
                  and math.isfinite(z) and math.sqrt(w * w + x * x + y * y + z * z) >= 1e-9)
        if not ok:
            raise ValueError(f"sp.orientation: expected 4 finite values, not all zero, "
                             f"got {q.tolist()}")
        if not math.isfinite(float(sp.thrust)):
            raise ValueError(f"sp.thrust: non-finite value {sp.thrust!r}")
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
                else:
                    self._armed = payload
            force = self._force(h)
            plant.step(t, h, self._pending_sp, self._armed, force)
            self._pending_sp = None
            self._t = t_end if i == n - 1 else t + h
            contact.resolve(self._t, h, plant)
            if self._t >= (self._mocap_k * self._mocap_period) - 1e-9:
                self._sample_mocap()

    def _force(self, h: float):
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
        aw, ax, ay, az = _unit_quat(aw, ax, ay, az)
        if self.scenario.mocap.y_up:
            # p_yup = R_MAP_YUP^T p: (x, y, z) -> (x, z, -y).
            px, py, pz = px, pz, -py
            # Inverse of frames.yup_to_zup: q_yup = Q_MAP_YUP^-1 * q_map * Q_MAP_YUP.
            cw, cx, cy, cz = _Q_MAP_YUP
            iw, ix, iy, iz = cw, -cx, -cy, -cz
            aw, ax, ay, az = (iw * aw - ix * ax - iy * ay - iz * az,
                              iw * ax + ix * aw + iy * az - iz * ay,
                              iw * ay - ix * az + iy * aw + iz * ax,
                              iw * az + ix * ay - iy * ax + iz * aw)
            aw, ax, ay, az = _unit_quat(aw * cw - ax * cx - ay * cy - az * cz,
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
            p, q = self._noisy((s[0], s[1], self.trajectory.height), _quat_euler(0.0, 0.0, s[6]))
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
                     sent=self._sent, dropped=self._dropped, applied=self._applied)
