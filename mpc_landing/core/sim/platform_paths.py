"""Paths of the ground robot carrying the pad: pure functions of time.

Frames: ``map`` (Z up); positions [m], velocities [m/s], accelerations [m/s^2], heading
[rad]. Kinds ``static``, ``line``, ``circle``, ``figure8``, ``polyline`` and ``random``, built
from a scenario's ``platform`` block by :func:`build_trajectory`; every one starts from rest
and changes speed at the platform's ``accel_max``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames

_TWO_PI = 2.0 * math.pi


def quat_euler(roll: float, pitch: float, yaw: float) -> tuple:
    """:func:`frames.quat_from_euler` on floats, returning a tuple (per-step hot path)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def unit_quat(w: float, x: float, y: float, z: float) -> tuple:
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
Q_MAP_YUP_TUPLE = tuple(frames.Q_MAP_YUP.tolist())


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


class _Schedule:
    """Arc length under a speed schedule: from rest towards ``speed``, then at each
    ``(tau_i, v_i)`` of ``schedule`` (tau_i [s] after the start, increasing) towards v_i, every
    change at ``accel`` [m/s^2] (a speed not reached before the next change is left
    where it got to). An empty schedule is :class:`_Ramp`."""

    def __init__(self, speed: float, accel: float, schedule=()) -> None:
        self.a = float(accel)
        changes = [(0.0, float(speed))] + [(float(t), float(v)) for t, v in schedule]
        # Segment k starts at (tau, s, v) and heads for its target speed.
        self._starts: list[float] = []
        self._segs: list[tuple[float, float, float, float]] = []
        s0 = v0 = 0.0
        for k, (tk, target) in enumerate(changes):
            self._starts.append(tk)
            self._segs.append((tk, s0, v0, target))
            if k + 1 < len(changes):
                s0, v0, _ = self._in_segment(k, changes[k + 1][0] - tk)

    def _in_segment(self, k: int, dt: float) -> tuple[float, float, float]:
        _, s0, v0, target = self._segs[k]
        a = math.copysign(self.a, target - v0) if target != v0 else 0.0
        t_ramp = abs(target - v0) / self.a
        if dt < t_ramp:
            return s0 + v0 * dt + 0.5 * a * dt * dt, v0 + a * dt, a
        s1 = s0 + v0 * t_ramp + 0.5 * a * t_ramp * t_ramp
        return s1 + target * (dt - t_ramp), target, 0.0

    def __call__(self, tau: float) -> tuple[float, float, float]:
        """(s [m], ds/dt [m/s], d2s/dt2 [m/s^2]) at ``tau`` [s] after the start."""
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        k = bisect.bisect_right(self._starts, tau) - 1
        return self._in_segment(k, tau - self._starts[k])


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
                 clockwise: bool = False, start_angle: float = 0.0, delay: float = 0.0,
                 schedule=()) -> None:
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.r = float(radius)
        self.dir = -1.0 if clockwise else 1.0
        self.th0 = float(start_angle)
        self.ramp = _Schedule(speed, accel, schedule) if schedule else _Ramp(speed, accel)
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
                 heading: float = 0.0, delay: float = 0.0, schedule=()) -> None:
        self.cx, self.cy = float(centre[0]), float(centre[1])
        self.a = float(size)
        self.c, self.s = math.cos(heading), math.sin(heading)
        self.ramp = _Schedule(speed, accel, schedule) if schedule else _Ramp(speed, accel)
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


class ShiftedTrajectory(Trajectory):
    """``inner`` ahead by ``phase`` [s]: at time t it is where ``inner`` is at t + phase."""

    def __init__(self, inner: Trajectory, phase: float) -> None:
        self.inner, self.phase = inner, float(phase)

    def xy(self, t: float) -> tuple:
        return self.inner.xy(t + self.phase)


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
                                deg(cfg.start_angle_deg), d, cfg.speed_schedule)
    elif kind == "figure8":
        traj = Figure8Trajectory(cfg.centre, cfg.size_m, cfg.speed, a, deg(cfg.heading_deg), d,
                                 cfg.speed_schedule)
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
    phase = getattr(platform, "start_phase_s", 0.0)
    if phase:
        traj = ShiftedTrajectory(traj, phase)
    traj.height = platform.height_m
    return traj
