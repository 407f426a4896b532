"""Guidance state machine of the paper's §IV, with PX4-precland-style safety knobs.

Frames touched: ``map`` only. Inputs are the UAV pose/twist [m, m/s; map] and the target
estimate (pad centre, top surface) [m, m/s, m/s^2; map]; the output reference r(k) =
[x_r, y_r, z_r, vx_r, vy_r, vz_r] is in ``map`` [m, m/s], with an acceleration
feed-forward [m/s^2; map] and ``yaw = None`` (hold the current heading).

Modes (``types.Mode``) and their switching conditions:

- IDLE: disarmed, reference = current pose, until :meth:`Guidance.start`.
- TAKEOFF (paper §IV-1): climb at ``vz_track`` to ``z_track`` over the take-off point
  (x(0), y(0)); -> PATROL once within ``takeoff_tolerance`` for ``takeoff_hold``.
- PATROL (paper §IV-2): Archimedean spiral in the XY plane whose radius grows to
  ``patrol_radius_max`` and shrinks back (variable amplitude), with the angular speed
  reduced so the reference speed stays under ``patrol_speed_max`` (variable frequency);
  the reference velocity is the spiral's analytic derivative. After a target loss it
  first searches around the platform's *predicted* position for ``search_timeout``
  (PX4 PLD_BTOUT), then restarts the spiral there. -> TRACKING on detection.
- TRACKING (paper §IV-3): reference = estimated platform position/velocity/acceleration
  at ``z_track``; lost target -> PATROL (the paper's rule); centred within
  ``hacc_rad`` for ``track_settle_time`` -> LANDING.
- LANDING (paper §IV-4): descend in the platform frame only while the landing gate is
  open: platform speed under ``vx_max``/``vy_max`` (the paper's x_rdb_max, y_rdb_max),
  horizontal error within ``hacc_rad`` (PLD_HACC_RAD), and, beyond the paper, the
  relative horizontal velocity and the error predicted ``gate_horizon`` ahead both small;
  otherwise hold the current height (the paper's "wait"). Below ``flare_height`` the
  descent slows to ``flare_speed``. Lost target above ``final_approach_height``
  (PLD_FAPPR_ALT) -> PATROL; below it the descent continues on the predicted platform
  for up to ``final_approach_timeout``. Touchdown is decided in the platform frame
  (height above the pad top minus gear height, relative vertical speed) for
  ``touchdown_ticks`` consecutive ticks -> motors off -> LANDED.
- ABORT (safe end): after ``max_searches`` losses (PLD_MAX_SRCH), a patrol or take-off
  timeout, or a geofence breach: hold position for ``abort_hold_time``, descend slowly to
  the ground in place, motors off on contact (mode stays ABORT, disarmed).

Every switch is hysteretic: detection needs ``acquire_ticks`` consecutive detected ticks,
a loss ``lost_ticks`` consecutive undetected ones, and a mode must be held ``min_dwell``
before a non-safety switch. All references are clipped to the geofence box. Time comes
only from the ``t`` arguments; ``dt`` is the difference of consecutive update times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.estimator import extrapolate
from mpc_landing.core.flight.guidance_config import MAX_STEP, GuidanceConfig
from mpc_landing.core.flight.patrol import Spiral
from mpc_landing.core.flight.types import Mode, PoseSample, Reference, TargetEstimate, TwistSample


@dataclass(frozen=True)
class Transition:
    """One mode switch: time [s], from, to, and why."""

    t: float
    from_mode: Mode
    to_mode: Mode
    reason: str


@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance tick: reference r(k) [map], mode, motor arm request, status text."""

    t: float
    reference: Reference
    mode: Mode
    armed: bool
    reason: str


def clip_to_geofence(ref: Reference, lo, hi) -> Reference:
    """``ref`` with its position clipped to the box [lo, hi] [m; map].

    On an axis where the position sits on (or beyond) a face, velocity and acceleration
    components pointing further out are zeroed, so the controller is not asked to push
    through the fence.
    """
    return _clipped(ref.t, _floats(ref.position), _floats(ref.velocity),
                    _floats(ref.acceleration), ref.yaw, _floats(lo), _floats(hi))


def _floats(x) -> list:
    """Array-like ``x`` as a flat list of Python floats."""
    return np.asarray(x, dtype=float).reshape(-1).tolist()


def _all_finite(*vectors) -> bool:
    for vec in vectors:
        for x in vec:
            if not math.isfinite(x):
                return False
    return True


def _clipped(t: float, p: list, v: list, a: list, yaw, lo: list, hi: list) -> Reference:
    """:func:`clip_to_geofence` on lists of floats (per axis, as np.clip and the masks)."""
    pc, vc, ac = [], [], []
    for x, vi, ai, lo_i, h in zip(p, v, a, lo, hi):
        at_hi = x >= h
        at_lo = x <= lo_i
        pc.append(lo_i if x < lo_i else (h if x > h else x))
        vc.append(0.0 if (at_hi and vi > 0) or (at_lo and vi < 0) else vi)
        ac.append(0.0 if (at_hi and ai > 0) or (at_lo and ai < 0) else ai)
    return Reference(t, np.array(pc), np.array(vc), np.array(ac), yaw)


def _approach(value: float, target: float, max_step: float) -> float:
    """``value`` moved towards ``target`` by at most ``max_step``."""
    if abs(target - value) <= max_step:
        return target
    return value + math.copysign(max_step, target - value)


def _valid_target(target: TargetEstimate) -> bool:
    return (bool(target.detected)
            and _all_finite(_floats(target.position), _floats(target.velocity),
                            _floats(target.acceleration)))


PATROL_TRANSIT = "transit"
PATROL_SPIRAL = "spiral"
PATROL_SEARCH = "search"


class Guidance:
    """The mission state machine; ``update`` once per 50 Hz tick."""

    def __init__(self, cfg: GuidanceConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else GuidanceConfig()
        c = self.cfg
        self.transitions: list[Transition] = []
        self.mode = Mode.IDLE
        self.armed = False
        self.search_count = 0
        #: Time [s] the motors were switched off (touchdown or end of ABORT), or None.
        self.disarmed_at: float | None = None
        self._start_t: float | None = None
        self._t: float | None = None
        self._t_entry = 0.0
        self._detect_in_row = 0
        self._lost_in_row = 0
        self._last_good: TargetEstimate | None = None
        self._last_ref: Reference | None = None
        self._lo = np.asarray(c.geofence_min, dtype=float)
        self._hi = np.asarray(c.geofence_max, dtype=float)
        # The same bounds as float lists for the per-tick checks [m; map].
        self._lo_f = self._lo.tolist()
        self._hi_f = self._hi.tolist()
        self._breach_lo = (self._lo - c.geofence_breach_margin).tolist()
        self._breach_hi = (self._hi + c.geofence_breach_margin).tolist()
        # The target of the current tick and whether it is usable (see _target_now).
        self._tick_target: TargetEstimate | None = None
        self._tick_target_ok = False
        # take-off
        self._home = np.zeros(2)
        self._z_cmd = 0.0
        self._hold_since: float | None = None
        # patrol
        self._spiral = Spiral(c.patrol_angular_speed, c.patrol_radial_speed,
                              c.patrol_radius_min, c.patrol_radius_max, c.patrol_speed_max,
                              c.patrol_alternate)
        self._search_spiral = Spiral(c.patrol_angular_speed, c.search_radial_speed, 0.0,
                                     c.search_radius, c.reference_speed_max)
        self._phase = PATROL_SPIRAL
        self._center = np.zeros(2)
        self._xy_cmd = np.zeros(2)
        self._transit_goal = np.zeros(2)
        self._search_since = 0.0
        self._pending_search = False
        # tracking / landing
        self._settle_since: float | None = None
        self._h_cmd = 0.0
        self._gate_open = False
        self._gate_pass = 0
        self._touch = 0
        # abort
        self._abort_xy = np.zeros(2)
        self._abort_since = 0.0
        self._handlers = {
            Mode.IDLE: self._idle,
            Mode.TAKEOFF: self._takeoff,
            Mode.PATROL: self._patrol,
            Mode.TRACKING: self._tracking,
            Mode.LANDING: self._landing,
            Mode.LANDED: self._landed,
            Mode.ABORT: self._abort,
        }

    # --- public ---------------------------------------------------------------------------

    def start(self, t: float) -> None:
        """Take-off request at time ``t`` [s]; acted on by the next :meth:`update` in IDLE."""
        if not math.isfinite(t):
            raise ValueError(f"Guidance.start: non-finite time {t!r}")
        if self._start_t is None:
            self._start_t = float(t)

    @property
    def finished(self) -> bool:
        """The mission is over: LANDED, or ABORT with the motors off."""
        return self.mode == Mode.LANDED or (self.mode == Mode.ABORT and not self.armed)

    def update(self, t: float, uav_pose: PoseSample, uav_twist: TwistSample,
               target: TargetEstimate) -> GuidanceOutput:
        """One tick at time ``t`` [s]; returns the reference and the mode.

        Raises ValueError when ``t`` goes backwards or the UAV pose/twist is not finite.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"Guidance.update: non-finite time {t!r}")
        if self._t is not None and t < self._t:
            raise ValueError(f"Guidance.update: time went backwards ({t!r} < {self._t!r})")
        dt = 0.0 if self._t is None else min(t - self._t, MAX_STEP)
        self._t = t
        p = np.asarray(uav_pose.position, dtype=float)
        v = np.asarray(uav_twist.linear, dtype=float)
        if p.shape != (3,) or v.shape != (3,) or not _all_finite(p.tolist(), v.tolist()):
            raise ValueError(f"Guidance.update: bad UAV state position={p.tolist()} "
                             f"velocity={v.tolist()}")

        valid = _valid_target(target)
        self._tick_target, self._tick_target_ok = target, valid
        if valid:
            self._detect_in_row += 1
            self._lost_in_row = 0
            self._last_good = target
        else:
            self._detect_in_row = 0
            self._lost_in_row += 1

        stale = max(t - float(uav_pose.t), t - float(uav_twist.t))
        if stale > self.cfg.pose_timeout and self.mode != Mode.IDLE:
            ref = self._last_ref if self._last_ref is not None else Reference(t, p.copy())
            ref = Reference(t, ref.position, ref.velocity, ref.acceleration, ref.yaw)
            return GuidanceOutput(t, ref, self.mode, self.armed,
                                  f"stale UAV state ({stale:.3f} s old): holding last reference")

        flying = self.mode in (Mode.TAKEOFF, Mode.PATROL, Mode.TRACKING, Mode.LANDING)
        if flying:
            px, py, pz = p.tolist()
            blo, bhi = self._breach_lo, self._breach_hi
            if (px < blo[0] or py < blo[1] or pz < blo[2]
                    or px > bhi[0] or py > bhi[1] or pz > bhi[2]):
                self._switch(t, Mode.ABORT, f"geofence breach at {np.round(p, 2).tolist()}", p)

        handler = self._handlers
        # A handler may switch mode; the new mode's handler then produces this tick's
        # reference so that no tick is emitted from a mode that was just left.
        for _ in range(3):
            mode = self.mode
            ref, status = handler[mode](t, dt, p, v, target)
            if self.mode == mode:
                break
        ref = self._limit(ref)
        self._last_ref = ref
        return GuidanceOutput(t, ref, self.mode, self.armed, status)

    # --- helpers --------------------------------------------------------------------------

    def _switch(self, t: float, to: Mode, reason: str, p: np.ndarray) -> None:
        if to == self.mode:
            return
        self.transitions.append(Transition(t, self.mode, to, reason))
        self.mode = to
        self._t_entry = t
        if to == Mode.TAKEOFF:
            self.armed = True
            self._home = p[:2].copy()
            self._z_cmd = float(p[2])
            self._hold_since = None
        elif to == Mode.PATROL:
            self._enter_patrol(t, p)
        elif to == Mode.TRACKING:
            self._settle_since = None
            self._z_cmd = self._current_z_cmd(p)
        elif to == Mode.LANDING:
            tgt = self._last_good
            self._h_cmd = float(p[2] - tgt.position[2] - self.cfg.gear_height)
            self._gate_open = False
            self._gate_pass = 0
            self._touch = 0
        elif to == Mode.LANDED:
            self.armed = False
            self.disarmed_at = t
        elif to == Mode.ABORT:
            self._abort_xy = np.clip(p[:2], self._lo[:2], self._hi[:2])
            self._z_cmd = float(np.clip(p[2], self._lo[2], self._hi[2]))
            self._abort_since = t
            self._touch = 0

    def _current_z_cmd(self, p: np.ndarray) -> float:
        # Continue from the last reference altitude so a switch does not step z.
        return float(self._last_ref.position[2]) if self._last_ref is not None else float(p[2])

    def _dwell_ok(self, t: float) -> bool:
        return t - self._t_entry >= self.cfg.min_dwell

    @property
    def _acquired(self) -> bool:
        return self._detect_in_row >= self.cfg.acquire_ticks

    @property
    def _lost(self) -> bool:
        return self._lost_in_row >= self.cfg.lost_ticks

    def _climb(self, dt: float) -> tuple[float, float]:
        """z_cmd slewed to z_track at vz_track; returns (z_ref [m], vz_ref [m/s])."""
        before = self._z_cmd
        self._z_cmd = _approach(self._z_cmd, self.cfg.z_track, self.cfg.vz_track * dt)
        if self._z_cmd == self.cfg.z_track:
            return self._z_cmd, 0.0
        return self._z_cmd, math.copysign(self.cfg.vz_track, self.cfg.z_track - before)

    def _target_now(self, t: float, target: TargetEstimate):
        """(p, v, a) [map] of the platform: the estimate if usable, else the prediction."""
        ok = self._tick_target_ok if target is self._tick_target else _valid_target(target)
        if ok:
            return (np.asarray(target.position, dtype=float),
                    np.asarray(target.velocity, dtype=float),
                    np.asarray(target.acceleration, dtype=float))
        return self._predicted(t)

    def _predicted(self, t: float):
        """(p, v, a) [map] extrapolated from the last detected estimate.

        The guidance node only sees the published estimate, so it predicts with the same
        kinematics as the estimator (:func:`estimator.extrapolate`), for at most
        ``search_prediction_max``; past that the platform is assumed to have stopped.
        """
        g = self._last_good
        horizon = min(t, g.t + self.cfg.search_prediction_max)
        pp, vv = extrapolate(g, horizon)
        if horizon < t:
            return pp, np.zeros(3), np.zeros(3)
        return pp, vv, np.asarray(g.acceleration, dtype=float)

    def _target_age(self, t: float, target: TargetEstimate) -> float:
        if math.isfinite(target.age):
            return float(target.age)
        g = self._last_good
        return g.age + (t - g.t)

    def _on_lost(self, t: float, why: str, p: np.ndarray) -> None:
        if self.search_count >= self.cfg.max_searches:
            self._switch(t, Mode.ABORT, f"{why}; search cap reached "
                                        f"({self.search_count}/{self.cfg.max_searches})", p)
            return
        self.search_count += 1
        self._pending_search = True
        self._switch(t, Mode.PATROL, f"{why}; search {self.search_count}/"
                                     f"{self.cfg.max_searches} around the predicted platform", p)

    def _limit(self, ref: Reference) -> Reference:
        vx, vy, vz = _floats(ref.velocity)
        vmax = self.cfg.reference_speed_max
        # math.hypot and np.hypot agree to an ulp: away from the limit the fast one decides;
        # near it (and for the scaling) numpy's, as always.
        if math.hypot(vx, vy) > 0.999 * vmax:
            vh = float(np.hypot(vx, vy))
            if vh > vmax:
                k = vmax / vh
                vx, vy = vx * k, vy * k
        return _clipped(ref.t, _floats(ref.position), [vx, vy, vz], _floats(ref.acceleration),
                        ref.yaw, self._lo_f, self._hi_f)

    # --- modes ----------------------------------------------------------------------------

    def _hold_here(self, t: float, p: np.ndarray) -> Reference:
        return Reference(t, p.copy())

    def _idle(self, t, dt, p, v, target):
        if self._start_t is not None and t >= self._start_t:
            self._switch(t, Mode.TAKEOFF, "take-off requested", p)
            return self._hold_here(t, p), "take-off requested"
        return self._hold_here(t, p), "idle, disarmed"

    def _takeoff(self, t, dt, p, v, target):
        c = self.cfg
        z_ref, vz_ref = self._climb(dt)
        ref = Reference(t, np.array([self._home[0], self._home[1], z_ref]),
                        np.array([0.0, 0.0, vz_ref]))
        if abs(p[2] - c.z_track) <= c.takeoff_tolerance:
            if self._hold_since is None:
                self._hold_since = t
            if t - self._hold_since >= c.takeoff_hold and self._dwell_ok(t):
                self._switch(t, Mode.PATROL, f"reached z_track {c.z_track:g} m", p)
                return ref, "z_track reached"
        else:
            self._hold_since = None
        if t - self._t_entry > c.takeoff_timeout:
            self._switch(t, Mode.ABORT, f"take-off not finished after {c.takeoff_timeout:g} s", p)
        return ref, f"climbing to z_track {c.z_track:g} m"

    def _enter_patrol(self, t: float, p: np.ndarray) -> None:
        c = self.cfg
        self._z_cmd = self._current_z_cmd(p)
        start = (self._last_ref.position[:2].copy() if self._last_ref is not None
                 else p[:2].copy())
        self._xy_cmd = start
        if self._pending_search and self._last_good is not None:
            self._pending_search = False
            self._phase = PATROL_SEARCH
            self._search_since = t
            centre, _, _ = self._predicted(t)
            self._search_spiral.restart(start - centre[:2])
            return
        self._pending_search = False
        self._center = (np.asarray(c.patrol_center, dtype=float) if c.patrol_center
                        else self._home.copy())
        self._begin_spiral(start)

    def _begin_spiral(self, start: np.ndarray) -> None:
        offset = start - self._center
        rho = float(np.hypot(*offset))
        self._spiral.restart(offset)
        if rho > self.cfg.patrol_radius_max + 0.05:
            # Far from the spiral: fly straight to its nearest point first.
            self._phase = PATROL_TRANSIT
            self._transit_goal = self._center + offset / rho * self.cfg.patrol_radius_max
        else:
            self._phase = PATROL_SPIRAL

    def _patrol(self, t, dt, p, v, target):
        c = self.cfg
        if self._acquired and self._dwell_ok(t):
            self._switch(t, Mode.TRACKING, "target detected", p)
            return self._last_ref, "target detected"
        if t - self._t_entry > c.patrol_timeout:
            self._switch(t, Mode.ABORT, f"no target after {c.patrol_timeout:g} s of patrol", p)
            return self._last_ref, "patrol timeout"
        z_ref, vz_ref = self._climb(dt)
        acc = np.zeros(3)
        if self._phase == PATROL_SEARCH:
            centre, cvel, _ = self._predicted(t)
            centre = np.clip(centre, self._lo, self._hi)
            off, sv, sa = self._search_spiral.step(dt)
            self._xy_cmd = centre[:2] + off
            vel = np.array([cvel[0] + sv[0], cvel[1] + sv[1], vz_ref])
            acc[:2] = sa
            status = (f"searching around the predicted platform ({t - self._search_since:.1f}/"
                      f"{c.search_timeout:g} s, search {self.search_count}/{c.max_searches})")
            if t - self._search_since >= c.search_timeout:
                # Restart the patrol spiral where the platform was last predicted.
                self._center = centre[:2].copy()
                self._begin_spiral(self._xy_cmd.copy())
                status = "search timed out: spiral restarted around the prediction"
        elif self._phase == PATROL_TRANSIT:
            d = self._transit_goal - self._xy_cmd
            dist = float(np.hypot(*d))
            step = c.patrol_speed_max * dt
            if dist <= step:
                self._xy_cmd = self._transit_goal.copy()
                self._phase = PATROL_SPIRAL
                vel = np.array([0.0, 0.0, vz_ref])
            else:
                self._xy_cmd = self._xy_cmd + d / dist * step
                vxy = d / dist * c.patrol_speed_max
                vel = np.array([vxy[0], vxy[1], vz_ref])
            status = "patrol: transit to the spiral"
        else:
            off, sv, sa = self._spiral.step(dt)
            self._xy_cmd = self._center + off
            vel = np.array([sv[0], sv[1], vz_ref])
            acc[:2] = sa
            status = f"patrol spiral r = {self._spiral.r:.2f} m"
        ref = Reference(t, np.array([self._xy_cmd[0], self._xy_cmd[1], z_ref]), vel, acc)
        return ref, status

    def _tracking(self, t, dt, p, v, target):
        c = self.cfg
        if self._lost and self._dwell_ok(t):
            self._on_lost(t, "target lost in TRACKING", p)
            return self._last_ref, "target lost"
        tp, tv, ta = self._target_now(t, target)
        z_ref, vz_ref = self._climb(dt)
        ref = Reference(t, np.array([tp[0], tp[1], z_ref]), np.array([tv[0], tv[1], vz_ref]),
                        np.array([ta[0], ta[1], 0.0]))
        err = math.hypot(p[0] - tp[0], p[1] - tp[1])
        if not self._lost and err <= c.hacc_rad:
            if self._settle_since is None:
                self._settle_since = t
            if t - self._settle_since >= c.track_settle_time and self._dwell_ok(t):
                self._switch(t, Mode.LANDING, f"centred within {c.hacc_rad:g} m for "
                                              f"{c.track_settle_time:g} s", p)
                return ref, "start landing"
        else:
            self._settle_since = None
        status = "tracking" if not self._lost else "tracking on prediction (target lost)"
        return ref, f"{status}, horizontal error {err:.2f} m"

    def _gate(self, p, v, tp, tv, ta) -> str:
        """'' if descending is allowed now, else the reason it is not."""
        c = self.cfg
        k = c.gate_hysteresis if self._gate_open else 1.0
        if abs(tv[0]) > c.vx_max * k:
            return f"platform too fast: |vx| {abs(tv[0]):.2f} > {c.vx_max * k:.2f} m/s"
        if abs(tv[1]) > c.vy_max * k:
            return f"platform too fast: |vy| {abs(tv[1]):.2f} > {c.vy_max * k:.2f} m/s"
        # Per component on floats (thresholds only, so math.hypot is as good as numpy's).
        ex, ey = float(p[0] - tp[0]), float(p[1] - tp[1])
        err = math.hypot(ex, ey)
        if err > c.hacc_rad * k:
            return f"horizontal error {err:.2f} > {c.hacc_rad * k:.2f} m"
        rvx, rvy = float(v[0] - tv[0]), float(v[1] - tv[1])
        vrel = math.hypot(rvx, rvy)
        if vrel > c.rel_speed_max * k:
            return (f"relative speed {vrel:.2f} > "
                    f"{c.rel_speed_max * k:.2f} m/s")
        h = c.gate_horizon
        e_pred = math.hypot(ex + rvx * h - 0.5 * float(ta[0]) * h * h,
                            ey + rvy * h - 0.5 * float(ta[1]) * h * h)
        if e_pred > c.hacc_rad * k:
            return (f"predicted error in {h:g} s {e_pred:.2f} > "
                    f"{c.hacc_rad * k:.2f} m")
        return ""

    def _landing(self, t, dt, p, v, target):
        c = self.cfg
        tp, tv, ta = self._target_now(t, target)
        h_uav = float(p[2] - tp[2] - c.gear_height)  # gear above the pad top [m]
        on_prediction = False
        if self._lost:
            age = self._target_age(t, target)
            low = h_uav < c.final_approach_height
            if low and age <= c.final_approach_timeout:
                on_prediction = True
            elif low:
                self._on_lost(t, f"target lost for {age:.2f} s below the final-approach "
                                 f"height {c.final_approach_height:g} m", p)
                return self._last_ref, "target lost in final approach"
            elif self._dwell_ok(t):
                self._on_lost(t, "target lost in LANDING above the final-approach height", p)
                return self._last_ref, "target lost"
            else:
                on_prediction = True
        vz_rel = float(v[2] - tv[2])
        err = math.hypot(p[0] - tp[0], p[1] - tp[1])

        if (h_uav < c.touchdown_height and abs(vz_rel) < c.touchdown_vz
                and err < c.touchdown_radius):
            self._touch += 1
        else:
            self._touch = 0
        if self._touch >= c.touchdown_ticks:
            self._switch(t, Mode.LANDED, f"touchdown on the platform: height {h_uav:.3f} m, "
                                         f"relative vz {vz_rel:.2f} m/s", p)
            return self._hold_here(t, p), "motors off"

        why_not = self._gate(p, v, tp, tv, ta)
        if why_not:
            if self._gate_open:
                # Gate closes at once (safety first) and holds the height reached.
                self._gate_open = False
                self._h_cmd = h_uav
            self._gate_pass = 0
        else:
            self._gate_pass += 1
            if self._gate_pass >= c.gate_open_ticks:
                self._gate_open = True

        vz_ref = float(tv[2])
        if self._gate_open:
            speed = c.flare_speed if h_uav < c.flare_height else c.descent_speed
            if self._h_cmd > -c.touchdown_push:
                vz_ref -= speed
            # Ramp the height command down, never below the push depth, and never more
            # than descent_lead below the UAV (anti-windup when the vehicle lags).
            lower = max(-c.touchdown_push, h_uav - c.descent_lead)
            self._h_cmd = max(self._h_cmd - speed * dt, min(self._h_cmd, lower))
            status = "flare" if h_uav < c.flare_height else "descending"
        elif why_not:
            status = f"waiting at {h_uav:.2f} m: {why_not}"
        else:
            status = (f"waiting at {h_uav:.2f} m: gate opening "
                      f"({self._gate_pass}/{c.gate_open_ticks})")
        if on_prediction:
            status += " (on the predicted platform)"
        z_ref = float(tp[2]) + c.gear_height + self._h_cmd
        ref = Reference(t, np.array([tp[0], tp[1], z_ref]), np.array([tv[0], tv[1], vz_ref]),
                        np.array([ta[0], ta[1], 0.0]))
        return ref, status

    def _landed(self, t, dt, p, v, target):
        return self._hold_here(t, p), "landed, motors off"

    def _abort(self, t, dt, p, v, target):
        c = self.cfg
        if not self.armed:
            return self._hold_here(t, p), "abort: on the ground, motors off"
        vz_ref = 0.0
        status = "abort: holding position"
        if t - self._abort_since >= c.abort_hold_time:
            floor = max(c.ground_z + c.gear_height - c.touchdown_push, float(p[2]) - c.descent_lead)
            new = max(self._z_cmd - c.abort_descent_speed * dt, floor)
            if new < self._z_cmd:
                vz_ref = -c.abort_descent_speed
                self._z_cmd = new
            status = "abort: descending to land in place"
            h_ground = float(p[2] - c.ground_z - c.gear_height)
            # Contact: near the floor, or commanded down but not moving (landed on
            # something, e.g. the platform).
            stalled = float(p[2]) - self._z_cmd >= 0.9 * c.descent_lead
            if abs(v[2]) < c.touchdown_vz and (h_ground < c.touchdown_height or stalled):
                self._touch += 1
            else:
                self._touch = 0
            if self._touch >= c.touchdown_ticks:
                self.armed = False
                self.disarmed_at = t
                return self._hold_here(t, p), "abort: ground contact, motors off"
        ref = Reference(t, np.array([self._abort_xy[0], self._abort_xy[1], self._z_cmd]),
                        np.array([0.0, 0.0, vz_ref]))
        return ref, status
