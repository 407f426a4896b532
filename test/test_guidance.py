"""Guidance state machine driven by synthetic poses (no simulator, no estimator).

The UAV in :class:`World` tracks the reference perfectly with one tick of delay and rests
on the pad or the floor on contact; the target estimate is synthesised from the true
platform motion, so every test controls exactly what the guidance sees.
"""

import math

import numpy as np
import pytest

from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.guidance import Guidance, clip_to_geofence
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.land_detector import LandStage
from mpc_landing.core.flight.patrol import Spiral
from mpc_landing.core.flight.types import (
    AutopilotState,
    Mode,
    PoseSample,
    Reference,
    StateTrust,
    TargetEstimate,
    Trust,
    TwistSample,
)

DT = 0.02
TAN30 = math.tan(math.radians(30.0))


def cone_visible(t, uav, pad):
    """Pad inside a 30 deg cone under a level UAV."""
    h = uav[2] - pad[2]
    return h > 0.0 and math.hypot(uav[0] - pad[0], uav[1] - pad[1]) <= h * TAN30


class World:
    """Perfect-tracking UAV + scripted platform + synthetic target estimate."""

    def __init__(self, cfg=None, pad=None, visible=None, start=0.2, home=(0.0, 0.0)):
        self.cfg = cfg if cfg is not None else GuidanceConfig()
        self.g = Guidance(self.cfg)
        # pad(t) -> (position [m; map] of the pad top, velocity [m/s; map])
        self.pad = pad if pad is not None else (lambda t: (np.array([0.0, 0.0, 0.2]),
                                                           np.zeros(3)))
        self.visible = visible if visible is not None else (lambda t, u, p: True)
        self.p = np.array([home[0], home[1], self.cfg.ground_z + self.cfg.gear_height])
        self.v = np.zeros(3)
        self.t = 0.0
        self.follow = True
        self.pressed = False
        self.armed_last = False
        self.thrust = None             # override of the thrust the World reports
        self.controller_silent = False  # no thrust at all (a controller not streaming)
        self.trust = None              # the controller's verdict (StateTrust) to pass
        self.autopilot = None          # the autopilot's report (AutopilotState) to pass
        if start is not None:
            self.g.start(start)
        self.out = None
        self.outs = []
        self._seen = None

    def estimate(self):
        pp, pv = self.pad(self.t)
        if self.visible(self.t, self.p, pp):
            self._seen = self.t
            return TargetEstimate(self.t, pp, pv, np.zeros(3), True, 0.0)
        age = math.inf if self._seen is None else self.t - self._seen
        # NaNs prove the guidance never uses an estimate flagged undetected.
        return TargetEstimate(self.t, np.full(3, np.nan), np.full(3, np.nan), np.zeros(3),
                              False, age)

    def step(self):
        # The controller's thrust as the land detector reads it: hover in the air, the
        # controller's floor (half hover) while the gear is pressed onto a surface.
        thrust = (0.25 if self.pressed else 0.5) if self.armed_last else None
        if self.thrust is not None:
            thrust = self.thrust
        if self.controller_silent:
            thrust = None
        self.out = self.g.update(self.t, PoseSample(self.t, self.p.copy()),
                                 TwistSample(self.t, self.v.copy()), self.estimate(),
                                 thrust=thrust, trust=self.trust, autopilot=self.autopilot)
        assert self.out.armed or not self.armed_last or self.g.finished, \
            "motors off without the end of the mission"
        self.armed_last = self.out.armed
        self.outs.append(self.out)
        t_next = self.t + DT
        if self.out.armed and self.follow:
            r = self.out.reference
            self.v = np.array(r.velocity, dtype=float)
            self.p = np.array(r.position, dtype=float)
        elif not self.out.armed:
            self.v = np.zeros(3)
        pp, pv = self.pad(t_next)
        on_pad = math.hypot(self.p[0] - pp[0], self.p[1] - pp[1]) < 0.3
        floor = self.cfg.ground_z + self.cfg.gear_height
        self.pressed = False
        if on_pad and self.p[2] < pp[2] + self.cfg.gear_height:
            self.p[2] = pp[2] + self.cfg.gear_height
            self.v[2] = pv[2]
            self.pressed = True
        elif self.p[2] < floor:
            self.p[2], self.v[2] = floor, 0.0
            self.pressed = True
        if not self.out.armed and on_pad and self.p[2] <= pp[2] + self.cfg.gear_height + 1e-9:
            self.p[:2] = pp[:2]  # carried by the platform once landed
        self.t = t_next
        return self.out

    def run_until(self, cond, t_max=60.0):
        while self.t < t_max:
            self.step()
            if cond(self):
                return self.out
        raise AssertionError(f"condition not met by t = {self.t:.2f} s, mode {self.g.mode}, "
                             f"reason {self.out.reason!r}")

    def run_for(self, duration):
        for _ in range(int(round(duration / DT))):
            self.step()
        return self.out

    def modes(self):
        return [tr.to_mode for tr in self.g.transitions]


def in_mode(mode):
    return lambda w: w.g.mode == mode


def moving_pad(v=(0.2, 0.0, 0.0), p0=(0.0, 0.0, 0.2)):
    v, p0 = np.asarray(v, dtype=float), np.asarray(p0, dtype=float)
    return lambda t: (p0 + v * t, v.copy())


# --- take-off and the nominal mission --------------------------------------------------------

def test_idle_until_start_then_takeoff_reference():
    w = World(start=1.0)
    p0 = w.p.copy()
    out = w.step()
    assert out.mode == Mode.IDLE and not out.armed
    np.testing.assert_allclose(out.reference.position, p0)
    w.run_until(in_mode(Mode.TAKEOFF))
    assert w.out.armed and w.g.transitions[0].t == pytest.approx(1.0)
    out = w.step()
    # Paper §IV-1: [x(0), y(0), z ramp to z_track, 0, 0, vz_track].
    np.testing.assert_allclose(out.reference.position[:2], [0.0, 0.0])
    np.testing.assert_allclose(out.reference.velocity, [0.0, 0.0, w.cfg.vz_track])
    assert out.reference.yaw is None


def test_takeoff_switches_after_hold_time():
    w = World(visible=lambda t, u, p: False,
              pad=lambda t: (np.array([3.0, 3.0, 0.2]), np.zeros(3)))  # take off from the floor
    w.run_until(in_mode(Mode.PATROL))
    tr = w.g.transitions[-1]
    assert (tr.from_mode, tr.to_mode) == (Mode.TAKEOFF, Mode.PATROL)
    # The climb starts at the controller's first setpoint, one tick after the request at
    # 0.2 s; 0.05 -> 1.0 m at 0.5 m/s, tolerance 0.1 m: within tolerance 1.7 s later, then
    # takeoff_hold = 1 s.
    assert tr.t == pytest.approx(0.2 + DT + (0.9 - 0.05) / 0.5 + 1.0, abs=2 * DT)


def test_takeoff_waits_for_the_controller_without_an_autopilot_report():
    # The simulated topic link reports no autopilot state: a controller process still
    # starting (no thrust) must neither get a climbing reference nor run out the take-off
    # clock (a CI run aborted "take-off not finished" while mpc_controller had no state).
    w = World(visible=lambda t, u, p: False,
              pad=lambda t: (np.array([3.0, 3.0, 0.2]), np.zeros(3)))
    w.controller_silent = True
    z0 = float(w.p[2])
    w.run_for(w.cfg.takeoff_timeout - 1.0)
    assert w.g.mode == Mode.TAKEOFF and w.out.armed
    assert w.out.reason == "waiting for the controller's setpoints"
    assert all(o.reference.position[2] == pytest.approx(z0) for o in w.outs[10:])
    w.controller_silent = False          # it streams from here on
    t_first = w.t
    w.run_until(in_mode(Mode.PATROL))
    tr = w.g.transitions[-1]
    assert (tr.from_mode, tr.to_mode) == (Mode.TAKEOFF, Mode.PATROL)
    assert tr.t == pytest.approx(t_first + (0.9 - 0.05) / 0.5 + 1.0, abs=2 * DT)


def test_takeoff_aborts_named_when_the_controller_never_streams():
    w = World(visible=lambda t, u, p: False)
    w.controller_silent = True
    w.run_until(in_mode(Mode.ABORT), t_max=w.cfg.takeoff_timeout + 1.0)
    tr = w.g.transitions[-1]
    assert tr.to_mode == Mode.ABORT
    assert tr.reason == (f"the controller sent no setpoint within {w.cfg.takeoff_timeout:g} s "
                         f"of the take-off request")
    assert tr.t == pytest.approx(0.2 + w.cfg.takeoff_timeout, abs=2 * DT)
    # Nothing ever flew it and it has not moved: motors off at once, the mission over.
    assert not w.out.armed and w.g.finished
    assert w.g.end_reason.startswith("take-off cancelled, never left the ground")


def test_takeoff_without_controller_keeps_the_motors_on_if_the_vehicle_moved():
    # The vehicle rose although no setpoint came (something else flies it): no motor cut;
    # the ABORT lands it in place as every abort does.
    w = World(visible=lambda t, u, p: False)
    w.controller_silent = True
    w.follow = False
    w.run_for(1.0)
    w.p[2] += 0.5
    w.run_until(in_mode(Mode.ABORT), t_max=w.cfg.takeoff_timeout + 1.0)
    assert w.out.armed and not w.g.finished


def test_full_mission_lands_on_moving_platform():
    # Platform circling the take-off point (r = 0.6 m, 0.12 m/s): found by the spiral.
    def pad(t):
        w = 0.2
        return (np.array([0.6 * math.cos(w * t), 0.6 * math.sin(w * t), 0.2]),
                np.array([-0.6 * w * math.sin(w * t), 0.6 * w * math.cos(w * t), 0.0]))

    w = World(pad=pad, visible=cone_visible)
    w.run_until(lambda w: w.g.finished, t_max=80.0)
    assert w.modes() == [Mode.TAKEOFF, Mode.PATROL, Mode.TRACKING, Mode.LANDING, Mode.LANDED]
    assert not w.out.armed and w.g.disarmed_at is not None
    assert "touchdown" in w.g.transitions[-1].reason
    pp, _ = pad(w.t)
    assert math.hypot(w.p[0] - pp[0], w.p[1] - pp[1]) < w.cfg.hacc_rad
    # Patrol references respected the speed bound.
    patrol = [o for o in w.outs if o.mode == Mode.PATROL]
    speeds = [math.hypot(*o.reference.velocity[:2]) for o in patrol]
    assert max(speeds) <= w.cfg.patrol_speed_max + 1e-9


# --- patrol spiral -------------------------------------------------------------------------

def test_spiral_velocity_is_the_derivative_and_speed_is_bounded():
    sp = Spiral(angular_speed=0.6, radial_speed=0.05, r_min=0.0, r_max=1.5, speed_max=0.8)
    sp.restart(np.zeros(2))
    offs, vels, radii = [], [], []
    for _ in range(int(90.0 / DT)):
        o, v, _ = sp.step(DT)
        offs.append(o)
        vels.append(v)
        radii.append(sp.r)
    offs, vels = np.array(offs), np.array(vels)
    fd = np.diff(offs, axis=0) / DT
    mid = 0.5 * (vels[1:] + vels[:-1])
    assert np.max(np.linalg.norm(fd - mid, axis=1)) < 0.01   # analytic derivative
    assert np.max(np.linalg.norm(vels, axis=1)) <= 0.8 + 1e-9
    # Radius grows to r_max (at t = 30 s) then shrinks: variable amplitude.
    k_max = int(np.argmax(radii))
    assert radii[k_max] == pytest.approx(1.5)
    assert k_max * DT == pytest.approx(30.0, abs=0.1)
    k_min = k_max + int(np.argmin(radii[k_max:]))
    assert radii[k_min] == pytest.approx(0.0, abs=1e-9)    # back to the centre at 60 s
    assert k_min * DT == pytest.approx(60.0, abs=0.1)
    assert radii[-1] == pytest.approx(1.5, abs=0.01)       # and out again at 90 s
    # Angular speed reduced at large radius: 0.8 m/s / 1.5 m < 0.6 rad/s.
    assert np.linalg.norm(vels[k_max]) == pytest.approx(0.8, rel=1e-6)


def test_patrol_reference_is_continuous_from_takeoff():
    w = World(visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    refs = [w.step().reference.position for _ in range(200)]
    steps = np.linalg.norm(np.diff(np.array(refs), axis=0), axis=1)
    assert np.max(steps) <= w.cfg.patrol_speed_max * DT + 1e-9
    assert all(o.reference.position[2] == pytest.approx(w.cfg.z_track) for o in w.outs[-200:])


def test_patrol_transit_to_far_center():
    cfg = GuidanceConfig(patrol_center=(3.0, 0.0), patrol_radius_max=1.0)
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    w.step()
    assert "transit" in w.out.reason
    refs = np.array([w.step().reference.position for _ in range(300)])
    steps = np.linalg.norm(np.diff(refs, axis=0), axis=1)
    assert np.max(steps) <= cfg.patrol_speed_max * DT + 1e-9
    assert "spiral" in w.out.reason  # 2 m at 0.8 m/s: arrived within 6 s


def test_patrol_timeout_aborts():
    cfg = GuidanceConfig(patrol_timeout=5.0)
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.ABORT))
    assert "patrol" in w.g.transitions[-1].reason


# --- detection hysteresis -------------------------------------------------------------------

def test_acquisition_needs_consecutive_ticks_and_dwell():
    flicker = {"on": set()}
    w = World(visible=lambda t, u, p: round(t / DT) in flicker["on"])
    w.run_until(in_mode(Mode.PATROL))
    w.run_for(1.0)
    k = round(w.t / DT)
    flicker["on"] = {k + 1, k + 3, k + 5}  # isolated single-tick detections
    w.run_for(0.5)
    assert w.g.mode == Mode.PATROL
    k = round(w.t / DT)
    flicker["on"] = set(range(k, k + 1000))
    w.run_until(in_mode(Mode.TRACKING))
    assert round(w.g.transitions[-1].t / DT) == k + w.cfg.acquire_ticks - 1


def test_min_dwell_delays_patrol_to_tracking():
    w = World()  # platform visible all the time
    w.run_until(in_mode(Mode.TRACKING))
    t_patrol = [tr.t for tr in w.g.transitions if tr.to_mode == Mode.PATROL][0]
    t_track = w.g.transitions[-1].t
    assert t_track - t_patrol == pytest.approx(w.cfg.min_dwell, abs=DT + 1e-9)


def test_single_tick_dropout_does_not_leave_tracking():
    drop = {"k": None}
    w = World(visible=lambda t, u, p: round(t / DT) != drop["k"])
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(0.6)
    drop["k"] = round(w.t / DT)
    w.run_for(0.2)
    assert w.g.mode == Mode.TRACKING
    assert all(np.all(np.isfinite(o.reference.position)) for o in w.outs)


# --- tracking and its lost-target fallback -------------------------------------------------------

def test_tracking_reference_is_platform_at_z_track():
    w = World(pad=moving_pad((0.2, 0.1, 0.0)), visible=lambda t, u, p: True,
              cfg=GuidanceConfig(track_settle_time=30.0))
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(1.0)
    pp, pv = w.pad(w.out.t)
    np.testing.assert_allclose(w.out.reference.position, [pp[0], pp[1], w.cfg.z_track])
    np.testing.assert_allclose(w.out.reference.velocity, [pv[0], pv[1], 0.0])


def test_lost_in_tracking_searches_predicted_position_then_patrols():
    lost = {"t": math.inf}
    cfg = GuidanceConfig(track_settle_time=30.0)
    w = World(cfg, pad=moving_pad((0.3, 0.0, 0.0)),
              visible=lambda t, u, p: t < lost["t"])
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(1.0)
    lost["t"] = w.t
    w.run_until(in_mode(Mode.PATROL))
    tr = w.g.transitions[-1]
    assert tr.from_mode == Mode.TRACKING and "search 1/3" in tr.reason
    # Loss declared after lost_ticks undetected ticks.
    assert tr.t - lost["t"] == pytest.approx((cfg.lost_ticks - 1) * DT, abs=1e-9)
    assert w.g.search_count == 1
    # During the search the reference stays within search_radius of the predicted platform
    # (last estimate + v (t - t_last)), which here is the true platform.
    w.step()
    assert "searching" in w.out.reason
    for _ in range(int(cfg.search_prediction_max / DT) - 10):
        out = w.step()
        pp, _ = w.pad(out.t)
        assert math.hypot(*(out.reference.position[:2] - pp[:2])) <= cfg.search_radius + 0.02
    # After search_timeout the spiral restarts around the prediction.
    w.run_until(lambda w: "spiral" in w.out.reason)
    assert w.t - tr.t == pytest.approx(cfg.search_timeout, abs=2 * DT)


def test_reacquired_during_search_goes_back_to_tracking():
    vis = {"on": True}
    w = World(GuidanceConfig(track_settle_time=30.0), visible=lambda t, u, p: vis["on"])
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(1.0)
    vis["on"] = False
    w.run_until(in_mode(Mode.PATROL))
    w.run_for(1.0)
    vis["on"] = True
    w.run_until(in_mode(Mode.TRACKING), t_max=w.t + 1.0)
    assert w.modes()[-2:] == [Mode.PATROL, Mode.TRACKING]


# --- landing -------------------------------------------------------------------------------

def landing_world(cfg=None, pad=None, visible=None):
    w = World(cfg, pad=pad if pad is not None else moving_pad((0.3, 0.0, 0.0)),
              visible=visible)
    w.run_until(in_mode(Mode.LANDING))
    return w


def test_descends_with_flare_and_lands():
    w = landing_world()
    w.run_for(0.2)
    assert w.out.reason == "descending"
    assert w.out.reference.velocity[2] == pytest.approx(-w.cfg.descent_speed)
    w.run_until(lambda w: w.out.reason == "flare")
    assert w.out.reference.velocity[2] == pytest.approx(-w.cfg.flare_speed)
    pp, _ = w.pad(w.t)
    assert w.p[2] - pp[2] - w.cfg.gear_height < w.cfg.flare_height + 0.02
    w.run_until(in_mode(Mode.LANDED))
    assert not w.out.armed


def test_touchdown_needs_contact_then_low_thrust_held_through_the_stages():
    w = landing_world()
    cfg = w.cfg
    contact, low = [], []
    while w.g.mode == Mode.LANDING:
        pp, pv = w.pad(w.t)
        h = w.p[2] - pp[2] - cfg.gear_height  # platform frame: gear above the pad top
        contact.append(h < cfg.touchdown_height and abs(w.v[2] - pv[2]) < cfg.touchdown_vz
                       and math.hypot(*(w.p[:2] - pp[:2])) < cfg.touchdown_radius)
        low.append(w.pressed)     # World commands 0.25 (<= land_thrust_max) when pressed
        w.step()
    # Ground contact after touchdown_ticks, then maybe landed and landed, each held: the
    # last contact_ticks + (maybe_landed_time + landed_time) / DT ticks all in contact, and
    # the low thrust for the two time stages.
    n_low = int(round((cfg.maybe_landed_time + cfg.landed_time) / DT))
    assert all(contact[-(cfg.touchdown_ticks + n_low):])
    assert all(low[-n_low:])
    first = contact.index(True)
    assert len(contact) - first >= cfg.touchdown_ticks + n_low
    tr = w.g.transitions[-1]
    assert tr.to_mode == Mode.LANDED and "relative vz" in tr.reason and "thrust 0.25" in tr.reason
    assert w.g.disarmed_at == tr.t and not w.out.armed
    # The height command pressed the gear onto the pad, never deeper than touchdown_push.
    zs = [o.reference.position[2] for o in w.outs if o.mode == Mode.LANDING]
    assert 0.2 + cfg.gear_height - cfg.touchdown_push - 1e-9 <= min(zs) < 0.2 + cfg.gear_height


def test_contact_at_hover_thrust_never_switches_the_motors_off():
    """A height and a velocity that say "on the pad" are not enough: a vehicle still held
    up by its rotors (hover thrust: an offset mocap, a lagging descent) stays armed."""
    w = landing_world()
    cfg = w.cfg
    w.follow = False
    for _ in range(int(3.0 / DT)):
        pp, pv = w.pad(w.t)
        w.p = np.array([pp[0], pp[1], pp[2] + cfg.gear_height + 0.01])
        w.v = pv.copy()
        w.pressed = False                  # the World then reports hover thrust
        w.step()
    assert w.g.mode == Mode.LANDING and w.out.armed
    # The same at a thrust that cannot hold it in the air: landed within the stage times.
    for _ in range(cfg.touchdown_ticks + 15):
        pp, pv = w.pad(w.t)
        w.p = np.array([pp[0], pp[1], pp[2] + cfg.gear_height + 0.01])
        w.v = pv.copy()
        w.pressed = True
        w.step()
    assert w.g.mode == Mode.LANDED and not w.out.armed


def test_no_touchdown_while_still_descending_fast():
    # A UAV passing through the contact height at the descent speed is not "landed".
    cfg = GuidanceConfig()
    w = landing_world(cfg)
    w.follow = False
    pp, pv = w.pad(w.t)
    w.p = np.array([pp[0], pp[1], pp[2] + cfg.gear_height + 0.02])
    w.v = np.array([pv[0], pv[1], -0.5])
    for _ in range(cfg.touchdown_ticks + 2):
        pp, pv = w.pad(w.t)
        w.p[:2] = pp[:2]
        w.step()
    assert w.g.mode == Mode.LANDING


def test_velocity_gated_pause_and_resume():
    speed = {"vx": 0.3}
    x = {"x": 0.0, "t": 0.0}

    def pad(t):
        # Platform position integrates the scripted speed (continuous position).
        if t > x["t"]:
            x["x"] += speed["vx"] * (t - x["t"])
            x["t"] = t
        return np.array([x["x"], 0.0, 0.2]), np.array([speed["vx"], 0.0, 0.0])

    w = landing_world(GuidanceConfig(reference_speed_max=3.0), pad=pad)
    w.run_for(0.3)
    z_before = w.out.reference.position[2]
    assert w.out.reason == "descending"
    speed["vx"] = 1.5  # > vx_max = 1.0: the paper's "wait"
    w.run_for(0.1)
    assert w.out.reason.startswith("waiting") and "vx" in w.out.reason
    zs = [w.step().reference.position[2] for _ in range(50)]
    # Holds the altitude it had when the gate closed (the UAV trails the ramp by a tick).
    assert max(zs) - min(zs) < 1e-9 and zs[0] == pytest.approx(z_before, abs=1e-9)
    assert all(o.reference.velocity[2] == 0.0 for o in w.outs[-50:])
    assert w.g.mode == Mode.LANDING
    speed["vx"] = 0.3
    w.run_for(0.2)
    assert w.out.reason == "descending"
    assert w.out.reference.position[2] < zs[-1]
    w.run_until(in_mode(Mode.LANDED))


def test_gate_hysteresis_keeps_descending_just_over_the_limit():
    speed = {"vx": 0.3}

    def pad(t):
        return np.array([0.0, 0.0, 0.2]), np.array([speed["vx"], 0.0, 0.0])

    def set_speed(vx):
        speed["vx"] = vx
        w.v[0] = vx  # the UAV already matches it: only the platform-speed test changes

    # Velocity reported, position fixed: the gate sees the platform speed only.
    w = landing_world(pad=pad)
    w.run_for(0.2)
    assert w.out.reason == "descending"
    set_speed(1.1)  # above vx_max = 1.0 but inside 1.25 x while the gate is open
    w.run_for(0.1)
    assert w.out.reason == "descending"
    set_speed(1.3)
    w.run_for(0.04)
    assert w.out.reason.startswith("waiting")
    set_speed(1.1)  # a closed gate uses the plain limit: keeps waiting
    w.run_for(0.2)
    assert w.out.reason.startswith("waiting") and "1.00 m/s" in w.out.reason
    set_speed(0.9)
    w.run_for(0.1)
    assert w.out.reason == "descending"


def test_gate_uses_relative_velocity_and_predicted_error():
    w = landing_world()
    w.follow = False
    pp, pv = w.pad(w.t)
    w.p = np.array([pp[0] + 0.1, pp[1], pp[2] + 0.6])
    # Moving away from the platform at 0.25 m/s relative: within rel_speed_max (0.3), but
    # the error predicted 0.5 s ahead is 0.1 + 0.125 > hacc_rad = 0.2.
    w.v = pv + np.array([0.25, 0.0, 0.0])
    for _ in range(3):
        w.p[:2] = w.pad(w.t)[0][:2] + [0.1, 0.0]
        w.step()
    assert "predicted error" in w.out.reason
    w.v = pv + np.array([0.4, 0.0, 0.0])
    w.p[:2] = w.pad(w.t)[0][:2] + [0.1, 0.0]
    w.step()
    assert "relative speed" in w.out.reason


def test_lost_in_landing_above_final_approach_returns_to_patrol():
    vis = {"on": True}
    w = landing_world(visible=lambda t, u, p: vis["on"])
    w.run_for(0.3)
    pp, _ = w.pad(w.t)
    assert w.p[2] - pp[2] - w.cfg.gear_height > w.cfg.final_approach_height
    vis["on"] = False
    w.run_until(in_mode(Mode.PATROL), t_max=w.t + 0.5)
    tr = w.g.transitions[-1]
    assert tr.from_mode == Mode.LANDING and "above the final-approach" in tr.reason
    # Back up to z_track at vz_track.
    out = w.step()
    assert out.reference.velocity[2] == pytest.approx(w.cfg.vz_track)


def test_lost_below_final_approach_continues_on_prediction_and_lands():
    vis = {"on": True}
    w = landing_world(visible=lambda t, u, p: vis["on"])

    def height(w):
        return w.p[2] - w.pad(w.t)[0][2] - w.cfg.gear_height

    w.run_until(lambda w: height(w) < w.cfg.final_approach_height - 0.05)
    vis["on"] = False
    w.run_for(0.1)
    assert w.g.mode == Mode.LANDING and "predicted platform" in w.out.reason
    # Contact within the final-approach timeout; the detector's stages then finish even
    # though the target age passes it.
    w.run_until(lambda w: w.g.mode != Mode.LANDING, t_max=w.t + 1.5)
    assert w.g.mode == Mode.LANDED  # touched down on the predicted pad, never patrolled
    assert Mode.PATROL not in w.modes()[2:]


def test_lost_below_final_approach_too_long_returns_to_patrol():
    vis = {"on": True}
    w = landing_world(visible=lambda t, u, p: vis["on"])

    def height(w):
        return w.p[2] - w.pad(w.t)[0][2] - w.cfg.gear_height

    w.run_until(lambda w: height(w) < w.cfg.final_approach_height - 0.05)
    w.follow = False  # e.g. ground effect: the UAV stays 0.2 m up
    vis["on"] = False
    t_lost = w.t
    w.run_until(in_mode(Mode.PATROL), t_max=w.t + 3.0)
    tr = w.g.transitions[-1]
    assert tr.from_mode == Mode.LANDING and "below the final-approach" in tr.reason
    assert tr.t - t_lost == pytest.approx(w.cfg.final_approach_timeout + DT, abs=2 * DT)


# --- search cap and abort ------------------------------------------------------------------

def test_search_cap_leads_to_abort_then_lands_in_place():
    vis = {"on": True}
    cfg = GuidanceConfig(track_settle_time=30.0, max_searches=3)
    w = World(cfg, visible=lambda t, u, p: vis["on"])
    for attempt in range(1, 4):
        w.run_until(in_mode(Mode.TRACKING))
        w.run_for(0.6)
        vis["on"] = False
        w.run_until(in_mode(Mode.PATROL))
        assert w.g.search_count == attempt
        w.run_for(0.5)
        vis["on"] = True
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(0.6)
    vis["on"] = False
    w.run_until(in_mode(Mode.ABORT))
    assert "search cap reached (3/3)" in w.g.transitions[-1].reason
    # Hold position for abort_hold_time ...
    t_abort = w.g.transitions[-1].t
    xy = w.out.reference.position[:2].copy()
    z0 = w.out.reference.position[2]
    w.run_for(cfg.abort_hold_time - 0.1)
    np.testing.assert_allclose(w.out.reference.position, [xy[0], xy[1], z0])
    # ... then descend slowly in place ...
    w.run_for(0.5)
    assert w.out.reference.velocity[2] == pytest.approx(-cfg.abort_descent_speed)
    np.testing.assert_allclose(w.out.reference.position[:2], xy)
    # ... and switch the motors off on the ground (the platform moved away? no: it is at the
    # origin here, so the UAV lands on it or next to it - either way contact stops it).
    w.run_until(lambda w: w.g.finished, t_max=w.t + 10.0)
    assert w.g.mode == Mode.ABORT and not w.out.armed
    assert w.g.disarmed_at > t_abort + cfg.abort_hold_time


def test_abort_lands_on_the_floor_away_from_the_platform():
    cfg = GuidanceConfig(patrol_timeout=3.0)
    w = World(cfg, pad=lambda t: (np.array([3.0, 3.0, 0.2]), np.zeros(3)),
              visible=lambda t, u, p: False)
    w.run_until(lambda w: w.g.finished, t_max=30.0)
    assert w.g.mode == Mode.ABORT
    assert w.p[2] == pytest.approx(cfg.ground_z + cfg.gear_height)


# --- geofence ------------------------------------------------------------------------------

def test_clip_to_geofence_hand_values():
    ref = Reference(0.0, np.array([5.0, -0.5, 4.0]), np.array([1.0, -1.0, -0.5]),
                    np.array([0.5, 0.2, 1.0]))
    out = clip_to_geofence(ref, (-4.0, -4.0, 0.0), (4.0, 4.0, 3.0))
    np.testing.assert_allclose(out.position, [4.0, -0.5, 3.0])
    # x at the +x face moving out: zeroed; y inside: kept; z at the top moving down: kept.
    np.testing.assert_allclose(out.velocity, [0.0, -1.0, -0.5])
    np.testing.assert_allclose(out.acceleration, [0.0, 0.2, 0.0])


def test_references_stay_inside_geofence():
    cfg = GuidanceConfig(geofence_min=(-1.0, -1.0, -0.2), geofence_max=(1.0, 1.0, 2.0),
                         patrol_center=(0.8, 0.0), patrol_radius_max=1.0)
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_for(40.0)
    pos = np.array([o.reference.position for o in w.outs])
    assert np.all(pos >= np.array(cfg.geofence_min) - 1e-12)
    assert np.all(pos <= np.array(cfg.geofence_max) + 1e-12)
    assert np.max(pos[:, 0]) == pytest.approx(1.0)  # the spiral was really clipped


def test_geofence_breach_aborts():
    w = World(visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    w.follow = False
    w.p = np.array([4.6, 0.0, 1.0])  # outside the 4 m box by more than the 0.5 m margin
    w.step()
    assert w.g.mode == Mode.ABORT and "geofence" in w.g.transitions[-1].reason
    np.testing.assert_allclose(w.out.reference.position, [4.0, 0.0, 1.0])


# --- input checks and configuration ----------------------------------------------------------

def test_stale_uav_pose_goes_to_failsafe_descend_and_holds_last_reference():
    w = World(visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    last = w.out.reference
    out = w.g.update(w.t, PoseSample(w.t - 0.5, w.p), TwistSample(w.t, w.v),
                     TargetEstimate(w.t, np.zeros(3)))
    assert "0.500 s old" in out.reason and out.mode == Mode.FAILSAFE_DESCEND and out.armed
    assert "UAV state lost" in w.g.transitions[-1].reason
    np.testing.assert_allclose(out.reference.position, last.position)
    np.testing.assert_allclose(out.reference.velocity, np.zeros(3))
    # Fresh again: hold, then land in place; never back to the patrol. Not at once: the
    # state must stay good for failsafe_recover_time first (hysteresis).
    w.t += DT
    w.run_for(0.1)
    assert w.g.mode == Mode.FAILSAFE_DESCEND
    w.run_for(w.cfg.failsafe_recover_time)
    assert w.g.mode == Mode.FAILSAFE_HOLD and "trusted again" in w.g.transitions[-1].reason
    w.run_until(lambda w: w.g.finished, t_max=w.t + 20.0)
    assert w.g.mode == Mode.FAILSAFE_HOLD and not w.out.armed
    # The pad (at the origin, 0.2 m high, never seen) was under it: landed on a surface of
    # unknown height, by standstill at a thrust that cannot hold it in the air.
    assert w.p[2] - w.cfg.gear_height == pytest.approx(0.2)
    assert "landed on the surface under it" in w.g.end_reason
    assert Mode.PATROL not in w.modes()[w.modes().index(Mode.FAILSAFE_DESCEND):]


def test_time_backwards_and_bad_state_raise():
    g = Guidance()
    g.update(1.0, PoseSample(1.0, np.zeros(3)), TwistSample(1.0, np.zeros(3)),
             TargetEstimate(1.0, np.zeros(3)))
    with pytest.raises(ValueError, match="backwards"):
        g.update(0.5, PoseSample(0.5, np.zeros(3)), TwistSample(0.5, np.zeros(3)),
                 TargetEstimate(0.5, np.zeros(3)))
    with pytest.raises(ValueError, match="bad UAV state"):
        g.update(1.1, PoseSample(1.1, np.array([np.nan, 0, 0])),
                 TwistSample(1.1, np.zeros(3)), TargetEstimate(1.1, np.zeros(3)))


def test_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="hacc_rad"):
        GuidanceConfig(hacc_rad=-0.2)
    with pytest.raises(ConfigError, match="geofence_min"):
        GuidanceConfig(geofence_min=(5.0, -4.0, 0.0))
    with pytest.raises(ConfigError, match="z_track"):
        GuidanceConfig(z_track=5.0)
    with pytest.raises(ConfigError, match="patrol_center"):
        GuidanceConfig(patrol_center=(1.0, 2.0, 3.0))
    with pytest.raises(ConfigError, match="max_searches"):
        GuidanceConfig(max_searches=1.5)
    with pytest.raises(ConfigError, match="flare_speed"):
        GuidanceConfig(flare_speed=1.0)
    with pytest.raises(ConfigError, match="hac_rad"):
        from_mapping(GuidanceConfig, {"hac_rad": 0.2})
    cfg = from_mapping(GuidanceConfig, {"geofence_min": [-2.0, -2.0, -0.1], "vx_max": 0.5})
    assert cfg.geofence_min == (-2.0, -2.0, -0.1) and cfg.vx_max == 0.5


def test_alternating_spiral_reverses_its_sense_at_each_bounce():
    sp = Spiral(angular_speed=0.6, radial_speed=0.5, r_min=0.0, r_max=1.0, speed_max=5.0,
                alternate=True)
    thetas, spins = [], []
    for _ in range(400):
        sp.step(0.02)
        thetas.append(sp.theta)
        spins.append(sp.spin)
    d = np.diff(thetas)
    assert (d > 0).any() and (d < 0).any()            # turned both ways
    assert spins.count(-1.0) > 50 and spins.count(1.0) > 50
    fixed = Spiral(0.6, 0.5, 0.0, 1.0, 5.0)
    assert all(np.diff([fixed.step(0.02) and fixed.theta for _ in range(400)]) > 0)


# --- safety: failsafe modes, restart, geofence, land detection ---------------------------

def test_controller_verdict_switches_to_failsafe_and_never_back_to_landing():
    w = landing_world()
    w.run_for(0.3)
    w.trust = StateTrust(w.t, Trust.NONE, "frozen: 2 bit-identical poses while flying")
    w.follow = False                         # the controller flies its own descent
    w.step()
    tr = w.g.transitions[-1]
    assert tr.to_mode == Mode.FAILSAFE_DESCEND and "NONE: frozen" in tr.reason
    assert w.out.armed
    # Blind: nothing trusted can confirm a landing, whatever the state says.
    w.pressed = True
    w.run_for(3.0)
    assert w.g.mode == Mode.FAILSAFE_DESCEND and w.out.armed
    w.trust = StateTrust(w.t, Trust.TRUSTED, "consistent again after 3.1 s")
    w.follow = True
    w.run_for(w.cfg.failsafe_recover_time + 0.1)
    assert w.g.mode == Mode.FAILSAFE_HOLD and "trusted again" in w.g.transitions[-1].reason
    w.run_until(lambda w: w.g.finished, t_max=w.t + 30.0)
    assert Mode.LANDING not in w.modes()[w.modes().index(Mode.FAILSAFE_DESCEND):]
    assert w.g.mode == Mode.FAILSAFE_HOLD and not w.out.armed and "landed" in w.g.end_reason


def test_a_state_that_comes_and_goes_gives_one_failsafe_not_a_flapping_one():
    """The trust lost and back every 0.2 s for 10 s (a mocap glitching on a busy
    computer): one FAILSAFE_DESCEND, no FAILSAFE_HOLD until the state has stayed good for
    failsafe_recover_time; a second loss from the hold waits twice as long."""
    w = landing_world()
    w.run_for(0.3)
    for k in range(50):
        level = Trust.NONE if k % 2 == 0 else Trust.TRUSTED
        w.trust = StateTrust(w.t, level, "jump: test" if level is Trust.NONE else "")
        w.run_for(0.2)
    into = [tr.to_mode for tr in w.g.transitions]
    assert into.count(Mode.FAILSAFE_DESCEND) == 1 and Mode.FAILSAFE_HOLD not in into
    w.run_for(w.cfg.failsafe_recover_time + 0.1)
    assert w.g.mode == Mode.FAILSAFE_HOLD
    w.trust = StateTrust(w.t, Trust.NONE, "jump: test")
    w.step()
    w.trust = StateTrust(w.t, Trust.TRUSTED, "")
    w.run_for(1.5 * w.cfg.failsafe_recover_time)
    assert w.g.mode == Mode.FAILSAFE_DESCEND and w.g.failsafe_losses == 2
    w.run_for(0.6 * w.cfg.failsafe_recover_time)
    assert w.g.mode == Mode.FAILSAFE_HOLD


def test_velocity_only_lands_without_position_and_stays_untrusted():
    cfg = GuidanceConfig()
    w = landing_world(cfg)
    w.trust = StateTrust(w.t, Trust.VELOCITY_ONLY, "position jumped 0.50 m and stays there")
    w.step()
    assert w.g.mode == Mode.FAILSAFE_DESCEND and w.g.position_lost
    # Trusted again later (a restarted controller): the position stays lost this flight.
    w.trust = StateTrust(w.t, Trust.TRUSTED, "")
    w.run_for(0.5)
    assert w.g.mode == Mode.FAILSAFE_DESCEND
    # On the ground at a thrust no vehicle hovers at: landed after the unknown-surface time.
    w.trust = StateTrust(w.t, Trust.VELOCITY_ONLY, "position jumped 0.50 m and stays there")
    w.follow = False
    w.p[2], w.v[:] = cfg.ground_z + cfg.gear_height, 0.0
    w.thrust = 0.5                                    # hovering thrust: no landing
    w.run_for(3.0)
    assert w.out.armed
    w.thrust = 0.25                                   # (in contact already: the timers run)
    n = int(round((cfg.unknown_surface_time + cfg.landed_time) / DT))
    w.run_for((n - 2) * DT)
    assert w.out.armed                                # not before its stages
    w.run_for(4 * DT)
    assert not w.out.armed and "landed without position" in w.g.end_reason


def test_lagging_descent_in_abort_is_not_ground_contact():
    """Issue 7: ABORT's 'stalled' rule (commanded down, not moving) switched the motors off
    1.8 m up. The vehicle now lags for 5 s at hover thrust in mid-air: motors stay on."""
    cfg = GuidanceConfig(patrol_timeout=3.0)
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.ABORT), t_max=20.0)
    w.run_for(cfg.abort_hold_time + 0.5)
    w.follow = False                                   # the vehicle does not descend
    w.v = np.zeros(3)
    z = w.p[2]
    w.run_for(5.0)
    assert w.p[2] == z > 0.5 and w.out.armed and w.g.mode == Mode.ABORT
    assert w.p[2] - w.out.reference.position[2] == pytest.approx(cfg.descent_lead)


@pytest.mark.parametrize("evidence,expect", [
    ("autopilot", "the autopilot reports armed"),
    ("thrust", "the controller is streaming setpoints"),
    ("motion", "gear 1.15 m above the floor, vz -0.40 m/s"),
])
def test_guidance_started_in_flight_joins_and_never_disarms(evidence, expect):
    cfg = GuidanceConfig()
    w = World(cfg, start=None)
    w.p = np.array([1.0, 0.5, 1.2])
    w.v = np.array([0.0, 0.0, -0.4]) if evidence == "motion" else np.zeros(3)
    if evidence == "autopilot":
        w.autopilot = AutopilotState(0.0, armed=True)
    elif evidence == "thrust":
        w.thrust = 0.5
    w.g.start(0.0)                                     # autostart: must not take off again
    out = w.step()
    assert out.mode == Mode.FAILSAFE_HOLD and out.armed
    assert w.g.transitions[0].reason.startswith(f"joined in flight: {expect}")
    np.testing.assert_allclose(out.reference.position[:2], [1.0, 0.5])
    w.thrust = None
    w.follow = True
    w.run_until(lambda w: w.g.finished, t_max=30.0)    # armed every tick (World asserts)
    assert w.p[2] - cfg.gear_height < 0.21              # on the pad (0.2 m) or the floor


def test_guidance_started_on_a_disarmed_vehicle_stays_idle():
    """On the pad, 0.25 m above the floor, the autopilot says disarmed: no join, no arm."""
    w = World(start=None)
    w.p = np.array([0.0, 0.0, 0.25])
    w.autopilot = AutopilotState(0.0, armed=False)
    w.run_for(1.0)
    assert w.g.mode == Mode.IDLE and not w.out.armed and not w.g.transitions


def test_autopilot_leaving_offboard_ends_the_landing_and_its_disarm_ends_the_mission():
    w = landing_world()
    w.autopilot = AutopilotState(w.t, armed=True, offboard=True)
    w.run_for(0.2)
    w.autopilot = AutopilotState(w.t, armed=True, offboard=False)
    w.step()
    assert w.g.mode == Mode.FAILSAFE_HOLD and "left OFFBOARD" in w.g.transitions[-1].reason
    w.autopilot = AutopilotState(w.t, armed=False, offboard=False)
    w.step()
    assert w.g.finished and "the autopilot disarmed" in w.g.end_reason


def test_implausible_depth_is_a_failsafe_descent():
    cfg = GuidanceConfig()
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    w.follow = False
    w.p[2] = cfg.ground_z + cfg.gear_height - cfg.implausible_depth - 0.05
    w.step()
    assert w.g.mode == Mode.FAILSAFE_DESCEND and "implausible" in w.g.transitions[-1].reason


def test_geofence_acts_on_the_stopping_point_before_the_breach():
    cfg = GuidanceConfig(patrol_timeout=300.0)
    w = World(cfg, visible=lambda t, u, p: False)
    w.run_until(in_mode(Mode.PATROL))
    w.follow = False
    hi = cfg.geofence_max[0] + cfg.geofence_breach_margin
    w.p = np.array([2.5, 0.0, 1.0])
    w.v = np.array([4.0, 0.0, 0.0])                    # stops at 2.5 + 1.0 + 2.67 > 4.5
    w.step()
    assert w.g.mode == Mode.ABORT and "stopping point" in w.g.transitions[-1].reason
    assert w.p[0] < hi                                 # before the breach, not after
    np.testing.assert_allclose(w.out.reference.position[:2], [2.5, 0.0])


def test_reference_speed_towards_the_fence_stops_inside_it():
    cfg = GuidanceConfig()
    g = Guidance(cfg)
    a, tr = cfg.geofence_brake_accel, cfg.geofence_reaction_time
    for x in (3.0, 4.0, 4.4):
        d = cfg.geofence_max[0] + cfg.geofence_breach_margin - x
        v = g._speed_towards(d)
        assert v * tr + v * v / (2 * a) == pytest.approx(d)      # stops exactly at the box
    g.mode = Mode.PATROL
    ref = g._limit(Reference(0.0, np.array([3.5, 0.0, 1.0]), np.array([2.0, 0.5, 0.0])),
                   np.array([3.5, 0.0, 1.0]))
    # The reference stops at the fence (0.5 m away), the breach margin beyond it is left
    # for the UAV's overshoot of its reference.
    assert ref.velocity[0] == pytest.approx(g._speed_towards(cfg.geofence_max[0] - 3.5))
    assert ref.velocity[0] < g._speed_towards(1.0)
    assert ref.velocity[0] < 2.0
    assert ref.velocity[1] == 0.5                      # along the face: unbounded


# --- losses that do not accumulate, waiting, the autopilot, the camera (issue 10) ---------

def test_brief_loss_within_lost_timeout_is_flown_on_the_prediction_not_a_search():
    lost = {"from": math.inf, "to": math.inf}
    cfg = GuidanceConfig(track_settle_time=30.0, lost_timeout=1.0)
    w = World(cfg, pad=moving_pad((0.3, 0.0, 0.0)),
              visible=lambda t, u, p: not (lost["from"] <= t < lost["to"]))
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(1.0)
    lost["from"], lost["to"] = w.t, w.t + 0.8           # shorter than lost_timeout
    w.run_for(0.6)
    assert w.g.mode == Mode.TRACKING and w.g.search_count == 0
    assert "on prediction" in w.out.reason
    # The reference is the prediction (last estimate + v dt), which is the true pad here.
    pp, _ = w.pad(w.out.t)
    assert np.allclose(w.out.reference.position[:2], pp[:2], atol=1e-9)
    w.run_for(1.0)
    assert w.g.mode == Mode.TRACKING and w.g.search_count == 0
    # A loss longer than lost_timeout is a search.
    lost["from"], lost["to"] = w.t, math.inf
    w.run_until(in_mode(Mode.PATROL), t_max=w.t + 2.0)
    assert w.t - lost["from"] == pytest.approx(cfg.lost_timeout, abs=2 * DT)
    assert w.g.search_count == 1


def test_search_count_restarts_after_stable_tracking():
    vis = {"on": True}
    cfg = GuidanceConfig(track_settle_time=30.0, search_reset_time=2.0)
    w = World(cfg, visible=lambda t, u, p: vis["on"])
    w.run_until(in_mode(Mode.TRACKING))
    for k in range(1, 3):
        w.run_for(1.0)
        vis["on"] = False
        w.run_until(in_mode(Mode.PATROL))
        assert w.g.search_count == k
        vis["on"] = True
        t_on = w.t                                      # detected again from this tick
        w.run_until(in_mode(Mode.TRACKING), t_max=w.t + 1.0)
    w.run_for(t_on + 1.9 - w.t)
    assert w.g.search_count == 2                        # not yet 2 s
    w.run_until(lambda w: w.g.search_count == 0, t_max=w.t + 0.2)
    assert w.t - t_on == pytest.approx(2.0, abs=2 * DT)
    assert "search count 2 -> 0" in w.g.events[-1][1]
    # Without the reset (the default), the third loss would be the last search allowed.
    assert GuidanceConfig().search_reset_time == 0.0


def test_platform_too_fast_waits_at_the_tracking_height_and_lands_when_it_slows():
    speed = {"v": 0.3}
    x = {"x": 0.0, "t": 0.0}

    def pad(t):
        if t > x["t"]:
            x["x"] += speed["v"] * (t - x["t"])
            x["t"] = t
        return np.array([x["x"], 0.0, 0.2]), np.array([speed["v"], 0.0, 0.0])

    cfg = GuidanceConfig(z_track=2.0, reference_speed_max=3.0, platform_speed_max=1.0,
                         gate_climb_after=0.5, geofence_min=(-50.0, -50.0, -0.2),
                         geofence_max=(50.0, 50.0, 3.0))
    w = landing_world(cfg, pad=pad)
    w.run_for(0.5)
    assert w.out.reason == "descending"
    z_low = w.out.reference.position[2]
    speed["v"] = 1.5
    w.run_for(0.1)
    assert "platform too fast" in w.out.reason and w.out.reason.startswith("waiting")
    w.run_for(0.5)
    assert w.out.reason.startswith("climbing to wait")
    assert w.out.reference.velocity[2] == pytest.approx(cfg.vz_track)
    w.run_for(4.0)
    # Back at z_track above the pad, still LANDING (the gate does not end the mission).
    assert w.out.reference.position[2] == pytest.approx(cfg.z_track, abs=1e-9)
    assert w.g.mode == Mode.LANDING and z_low < cfg.z_track - 0.3
    speed["v"] = 0.3
    w.run_for(0.3)
    assert w.out.reason == "descending"
    w.run_until(in_mode(Mode.LANDED))


def test_gate_closes_on_the_predicted_platform_speed():
    g = Guidance(GuidanceConfig(platform_speed_max=1.0, gate_horizon=0.5))
    p, v = np.array([0.0, 0.0, 1.0]), np.array([0.8, 0.0, 0.0])
    tp, tv = np.array([0.0, 0.0, 0.2]), np.array([0.8, 0.0, 0.0])
    assert g._gate(p, v, tp, tv, np.zeros(3)) == ""
    # 0.8 + 0.5 s x 0.5 m/s^2 = 1.05 m/s ahead: closed before the platform is too fast.
    assert "platform too fast: 1.05" in g._gate(p, v, tp, tv, np.array([0.5, 0.0, 0.0]))


def test_takeoff_waits_for_the_autopilot_armed_in_offboard():
    w = World(start=0.0, home=(2.0, 0.0))
    w.autopilot = AutopilotState(0.0, armed=False, offboard=False)
    w.run_for(1.0)
    z0 = w.cfg.ground_z + w.cfg.gear_height
    assert w.g.mode == Mode.TAKEOFF and w.out.armed
    assert w.out.reference.position[2] == pytest.approx(z0) and "waiting for the autopilot" \
        in w.out.reason
    w.autopilot = AutopilotState(w.t, armed=True, offboard=False)
    w.run_for(0.5)
    assert w.out.reference.position[2] == pytest.approx(z0) and w.g.mode == Mode.TAKEOFF
    w.autopilot = AutopilotState(w.t, armed=True, offboard=True)
    w.run_for(1.0)
    assert w.out.reference.position[2] > z0 + 0.4 * w.cfg.vz_track
    # Never armed in OFFBOARD: the take-off timeout ends it, named.
    w2 = World(start=0.0, home=(2.0, 0.0))
    w2.autopilot = AutopilotState(0.0, armed=False, offboard=False)
    w2.run_until(in_mode(Mode.ABORT), t_max=w2.cfg.takeoff_timeout + 1.0)
    assert "did not report armed in OFFBOARD" in w2.g.transitions[-1].reason


def test_autopilot_back_in_offboard_is_recognised_and_the_hold_moves_there():
    w = landing_world()
    w.autopilot = AutopilotState(w.t, armed=True, offboard=True)
    w.run_for(0.2)
    w.autopilot = AutopilotState(w.t, armed=True, offboard=False)
    w.step()
    assert w.g.mode == Mode.FAILSAFE_HOLD
    # The autopilot flies it meanwhile (here: 0.5 m sideways, 0.3 m lower).
    w.follow = False
    w.p = w.p + np.array([0.5, 0.0, -0.3])
    w.run_for(0.5)
    w.autopilot = AutopilotState(w.t, armed=True, offboard=True)
    out = w.step()
    assert "back in OFFBOARD" in w.g.events[-1][1]
    assert w.g.mode == Mode.FAILSAFE_HOLD
    assert np.allclose(out.reference.position, w.p, atol=1e-9)


def _tracking_world(cfg):
    w = World(cfg, pad=lambda t: (np.array([0.0, 0.0, 0.2]), np.zeros(3)))
    w.run_until(in_mode(Mode.TRACKING))
    return w


def test_tilt_bound_keeps_the_pad_in_a_body_camera_cone():
    cfg = GuidanceConfig(track_settle_time=30.0, view_tilt_bound=True,
                         camera_half_angle_deg=35.0, view_margin_deg=5.0,
                         view_tilt_min_deg=10.0)
    w = _tracking_world(cfg)
    g = w.g
    for e, h in ((0.0, 1.8), (0.3, 1.8), (0.2, 0.6)):
        p = np.array([e, 0.0, 0.2 + h])
        bound = g._view_tilt(p)
        assert bound == pytest.approx(math.radians(30.0) - math.atan2(e, h), abs=1e-12)
        # Tilted by the bound in the worst direction the pad is at the cone minus the margin.
        assert math.degrees(bound + math.atan2(e, h)) == pytest.approx(30.0)
    # The pad is out of any bounded view (close above it, far off): no bound.
    assert g._view_tilt(np.array([0.3, 0.0, 0.4])) is None
    p_before = w.p.copy()
    out = w.step()
    assert out.reference.tilt_max == pytest.approx(g._view_tilt(p_before), abs=1e-12)
    # A gimballed camera needs none, and neither does PATROL.
    w2 = _tracking_world(GuidanceConfig(track_settle_time=30.0, view_tilt_bound=True,
                                        camera_axis="world"))
    assert w2.out.reference.tilt_max is None
    assert all(o.reference.tilt_max is None for o in w.outs if o.mode == Mode.PATROL)


def test_patrol_pitch_from_the_camera_footprint():
    cfg = GuidanceConfig(z_track=2.0, pad_top_height=0.3, camera_half_angle_deg=15.0,
                         patrol_tilt_margin_deg=3.0, patrol_overlap=0.2, patrol_pitch_auto=True)
    g = Guidance(cfg)
    r_fp = 1.7 * math.tan(math.radians(12.0))
    assert g.footprint_radius == pytest.approx(r_fp)
    assert g.patrol_pitch == pytest.approx(2.0 * r_fp * 0.8)
    wide = Guidance(GuidanceConfig(z_track=2.0, pad_top_height=0.3, camera_half_angle_deg=35.0,
                                   patrol_pitch_auto=True))
    assert wide.patrol_pitch == pytest.approx(2.0 * 1.7 * math.tan(math.radians(32.0)) * 0.8)
    # The spiral's turns are one pitch apart whatever the angular speed (speed-limited).
    sp = Spiral(0.6, 0.05, 0.0, 50.0, 1.5, pitch=0.5)
    sp.restart(np.array([3.0, 0.0]))
    theta0, r0 = sp.theta, sp.r
    while sp.theta - theta0 < 2.0 * math.pi:
        off, vel, _ = sp.step(0.001)
        assert math.hypot(*vel) <= 1.5 + 1e-6
    assert sp.r - r0 == pytest.approx(0.5, abs=2e-3)
    with pytest.raises(ValueError, match="pitch"):
        Spiral(0.6, 0.05, 0.0, 5.0, 1.5, pitch=0.0)


def test_search_widens_with_the_prediction_age_and_stays_in_the_fence():
    lost = {"t": math.inf}
    cfg = GuidanceConfig(track_settle_time=30.0, search_widen_speed=0.5, search_radius=0.5,
                         patrol_radius_max=3.0, search_timeout=30.0)
    w = World(cfg, pad=moving_pad((0.0, 0.0, 0.0), p0=(3.5, 0.0, 0.2)),
              visible=lambda t, u, p: t < lost["t"], home=(3.5, 0.0))
    w.run_until(in_mode(Mode.TRACKING))
    w.run_for(1.0)
    lost["t"] = w.t
    w.run_until(in_mode(Mode.PATROL))
    w.run_for(1.0)
    age = w.t - lost["t"]
    assert w.g._search_spiral.r_max == pytest.approx(0.5 + 0.5 * age, abs=0.02)
    w.run_for(10.0)
    assert w.g._search_spiral.r_max == pytest.approx(1.5)   # half the patrol radius
    # The search region (centre shifted in) stays inside the fence (x <= 4).
    xs = [o.reference.position[0] for o in w.outs[-400:]]
    assert max(xs) <= cfg.geofence_max[0] + 1e-9


def test_an_operator_land_request_lands_in_place_with_its_reason():
    """request_land in TRACKING: ABORT at the next tick with the reason, the reference held
    over the vehicle's position and descending; in IDLE it cancels a pending take-off."""
    from mpc_landing.core.flight.guidance import Guidance
    from mpc_landing.core.flight.types import Mode

    g = Guidance()
    assert g.request_land(0.0) == "not flying: take-off cancelled"
    g.start(0.0)
    g.mode = Mode.TRACKING
    g.armed = True
    assert g.request_land(1.0, "the test") == "landing in place from TRACKING"
    assert g.mode is Mode.TRACKING                    # acted on at the next update
    import numpy as np

    from mpc_landing.core.flight.types import PoseSample, TargetEstimate, TwistSample
    p = np.array([0.4, -0.2, 1.5])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    no_target = TargetEstimate(1.0, np.zeros(3), np.zeros(3), np.zeros(3), False, 10.0)
    out = g.update(1.0, PoseSample(1.0, p, q), TwistSample(1.0, np.zeros(3)), no_target, 0.5)
    assert g.mode is Mode.ABORT and any("land requested by the test" in tr.reason
                                        for tr in g.transitions)
    assert np.allclose(out.reference.position[:2], p[:2], atol=1e-9)
    assert out.reference.position[2] <= p[2] + 1e-9
    assert g.request_land(2.0) == "already ABORT: landing as that mode does"


# --- touchdown gate (final approach) ---------------------------------------------------------

class OffsetWorld(World):
    """The UAV follows the reference with a horizontal offset [m] and an extra velocity."""

    offset = np.zeros(2)
    extra_v = np.zeros(2)
    lift = 0.0          # [m] the UAV's height above where the World puts it

    def step(self):
        out = super().step()
        if self.out.armed and self.follow:
            self.p[:2] += self.offset
            self.v[:2] += self.extra_v
            self.p[2] += self.lift
        return out


def gate_world(cfg=None):
    w = OffsetWorld(cfg, pad=moving_pad((0.3, 0.0, 0.0)))
    w.run_until(in_mode(Mode.LANDING))
    return w


def gear_height(w):
    pp, _ = w.pad(w.t)
    return float(w.p[2] - pp[2] - w.cfg.gear_height)


def test_touchdown_gate_holds_above_the_pad_until_the_touchdown_is_predicted_centred():
    w = gate_world(GuidanceConfig(touchdown_gate_patience=0.0))   # limits that never grow
    c = w.cfg
    w.offset = np.array([0.06, 0.0])  # 6 cm off the centre: 2x the gate's 3 cm
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    # 6 cm less the 6 mm the pad moves in the tick the World's UAV trails it by.
    assert "predicted touchdown error 0.054 > 0.030 m" in w.out.reason
    hs = []
    for _ in range(150):  # 3 s: holds, never lands
        w.step()
        hs.append(gear_height(w))
    assert w.g.mode == Mode.LANDING and all(o.reason.startswith("holding") for o in w.outs[-150:])
    # It holds where a level camera's cone (less its margin) still covers the 5.4 cm error,
    # above the gate's own height: steady once there.
    want = max(c.touchdown_gate_height,
               min(w.g._view_height(0.054) - c.gear_height,
                   c.touchdown_gate_height + c.descent_lead - 0.02))
    assert want > c.touchdown_gate_height
    assert max(hs[-50:]) - min(hs[-50:]) < 1e-9
    assert hs[-1] == pytest.approx(want, abs=0.011)
    w.offset = np.zeros(2)  # centred again: the flare goes on and lands on the centre
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 5.0)
    pp, _ = w.pad(w.t)
    assert math.hypot(w.p[0] - pp[0], w.p[1] - pp[1]) < 0.01


def test_touchdown_gate_waits_on_relative_speed_and_on_the_error_it_predicts():
    w = gate_world(GuidanceConfig(touchdown_gate_patience=0.0))
    w.extra_v = np.array([0.0, 0.15])  # 0.15 m/s sideways > touchdown_gate_speed 0.1
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    assert "relative speed 0.15 > 0.10 m/s" in w.out.reason
    # 1 cm off and moving away at 0.08 m/s: inside the speed limit, but over the time to
    # contact at flare_speed it touches down 1 + 0.08 t_c cm off; towards the centre it
    # passes. Judged with the gate closed (no hysteresis).
    w.extra_v = np.zeros(2)
    w.run_for(0.1)
    g = w.g
    pp, pv = w.pad(w.t)
    h = w.cfg.touchdown_gate_height
    p = np.array([pp[0] + 0.01, pp[1], pp[2] + w.cfg.gear_height + h])
    g._td_open = False
    away = g._touchdown_gate(p, pv + np.array([0.08, 0.0, 0.0]), pp, pv, np.zeros(3), h)
    t_c = h / w.cfg.flare_speed
    assert away == f"predicted touchdown error {0.01 + 0.08 * t_c:.3f} > 0.030 m"
    g._td_open = False
    towards = g._touchdown_gate(p, pv - np.array([0.02, 0.0, 0.0]), pp, pv, np.zeros(3), h)
    assert towards == ""
    # The pad's acceleration, weighted by gate_accel_weight (1 here, the dataclass default:
    # the UAV does not follow it): 1 cm + 0.5 x 0.5 m/s^2 x t_c^2 = 5 cm.
    g._td_open = False
    accel = g._touchdown_gate(p, pv, pp, pv, np.array([-0.5, 0.0, 0.0]), h)
    assert g.cfg.gate_accel_weight == 1.0
    assert accel == f"predicted touchdown error {0.01 + 0.25 * t_c ** 2:.3f} > 0.030 m"


@pytest.mark.parametrize("weight, holds", [(0.0, False), (0.25, False), (1.0, True)])
def test_touchdown_gate_counts_the_pads_acceleration_by_gate_accel_weight(weight, holds):
    """The touchdown gate's predicted error at contact carries weight x a t_c^2 / 2 of the
    pad's acceleration (t_c = height / flare_speed): 1 cm off over a pad accelerating at
    0.5 m/s^2 away from the UAV is 5 cm with weight 1 (holds), 2 cm with 0.25 and 1 cm with
    0 (both pass the 3 cm gate)."""
    c = GuidanceConfig(touchdown_gate_patience=0.0, gate_accel_weight=weight)
    g = Guidance(c)
    g._t = 10.0
    h = c.touchdown_gate_height
    pp, pv = np.array([1.0, 0.0, 0.2]), np.array([0.3, 0.0, 0.0])
    p = np.array([pp[0] + 0.01, pp[1], pp[2] + c.gear_height + h])
    why = g._touchdown_gate(p, pv, pp, pv, np.array([-0.5, 0.0, 0.0]), h)
    t_c = h / c.flare_speed
    e = 0.01 + weight * 0.5 * 0.5 * t_c ** 2
    assert (e > c.touchdown_gate_error) == holds
    if holds:
        assert why == f"predicted touchdown error {e:.3f} > 0.030 m"
    else:
        assert why == "" and g._td_open


def test_touchdown_gate_off_lands_with_the_offset():
    w = gate_world(GuidanceConfig(touchdown_gate_height=0.0))
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.pressed, t_max=w.t + 10.0)  # first contact
    pp, _ = w.pad(w.t)
    assert math.hypot(w.p[0] - pp[0], w.p[1] - pp[1]) == pytest.approx(0.06, abs=0.01)
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 10.0)
    assert not any(o.reason.startswith("holding") for o in w.outs)


def test_touchdown_gate_patience_lands_a_steady_offset_once_the_limits_have_grown():
    """A platform that never gives a centred moment: the limits grow by their own value per
    ``touchdown_gate_patience`` of holding, so 5.4 cm passes a 3 cm gate after
    (5.4 / 3 - 1) x 2 s = 1.6 s, not at the time limit."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=2.0))
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    t_hold = w.t
    w.run_until(lambda w: not w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    assert w.t - t_hold == pytest.approx(2.0 * (0.054 / 0.03 - 1.0), abs=0.05)
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 5.0)


def test_touchdown_gate_patience_stops_growing_the_limits_at_its_cap():
    """touchdown_gate_patience_max 1.5: the 3 cm gate grows to 4.5 cm and no further, so the
    steady 5.4 cm offset the uncapped patience lands after 1.6 s (test above) is held for 4 s,
    2.5x that (the UAV waits: a better moment or the mission's time limit ends it; the test
    world's pad reaches the geofence after ~7 s); once the offset is 4 cm (3.4 cm judged,
    under the grown 4.5 cm) the gate opens at once."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=2.0, touchdown_gate_patience_max=1.5))
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    for _ in range(200):
        w.step()
        assert w.out.reason.startswith("holding"), w.out.reason
    assert w.g._td_held_s > 3.9
    assert "predicted touchdown error 0.054 > 0.045 m" in w.out.reason
    w.offset = np.array([0.04, 0.0])
    w.run_for(0.1)
    assert not w.out.reason.startswith("holding")
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 5.0)


@pytest.mark.parametrize("bad", [0.5, -1.0, 101.0, math.nan])
def test_touchdown_gate_patience_max_that_would_shrink_the_limits_is_named(bad):
    with pytest.raises(ConfigError, match="touchdown_gate_patience_max"):
        GuidanceConfig(touchdown_gate_patience_max=bad)


def test_touchdown_gate_loss_while_holding_backs_up_instead_of_landing_on_the_prediction():
    vis = {"on": True}
    w = OffsetWorld(GuidanceConfig(touchdown_gate_patience=0.0, lost_timeout=1.5,
                                   gate_climb_after=1.0),
                    pad=moving_pad((0.3, 0.0, 0.0)),
                    visible=lambda t, u, p: vis["on"])
    w.run_until(in_mode(Mode.LANDING))
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    h0 = gear_height(w)
    vis["on"] = False                     # the pad braked out of the small footprint
    w.run_for(0.5)
    assert w.g.mode == Mode.LANDING and "climbing to wait" in w.out.reason
    assert "out of view" in w.out.reason and gear_height(w) > h0 + 0.05


def test_gate_closing_at_the_touchdown_hold_climbs_to_keep_the_pad_in_view():
    """Holding at the touchdown gate (0.12 m above the pad: a footprint of a few cm), the
    pad brakes away, 0.3 m off (beyond hacc_rad): the landing gate closes and the UAV
    climbs until a level camera's cone covers the error, in LANDING, the pad still in view.
    It used to hold 0.12 m, lose the pad, and search again from z_track (braking_corners:
    four such cycles, then the time limit). From MAYBE_LANDED on it never climbs."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=0.0, gate_climb_after=1.0))
    c = w.cfg
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    w.run_for(0.5)
    h0 = gear_height(w)
    assert h0 < c.final_approach_height and w.g._may_back_up(h0)
    w.offset = np.array([0.3, 0.0])
    w.run_for(0.1)
    # 0.3 m less the 6 mm the pad moves in the tick the World's UAV trails it by.
    assert "horizontal error 0.29 > 0.20 m" in w.out.reason
    assert "climbing to wait" in w.out.reason
    w.run_for(2.0)
    want = w.g._view_height(0.294) - c.gear_height
    assert w.g.mode == Mode.LANDING
    assert gear_height(w) == pytest.approx(want, abs=0.02) and want > h0 + 0.3
    # The rule's own limits: at a first contact still with the gear above contact_gap, not
    # with it on the pad (at or below contact_gap), not once the detector is nearly sure
    # (MAYBE_LANDED, LANDED), not with the touchdown gate off.
    w.g._land.stage = LandStage.GROUND_CONTACT
    assert w.g._may_back_up(c.contact_gap + 0.001)
    assert not w.g._may_back_up(c.contact_gap) and not w.g._may_back_up(0.0)
    for stage in (LandStage.MAYBE_LANDED, LandStage.LANDED):
        w.g._land.stage = stage
        assert not w.g._may_back_up(0.01)
    off = Guidance(GuidanceConfig(touchdown_gate_height=0.0))
    assert not off._may_back_up(0.01)


def test_pad_braking_under_the_gear_at_first_contact_climbs_away_instead_of_pressing_on():
    """The gear a few millimetres above the pad (the detector's first contact), the pad
    brakes: 0.4 m/s relative speed, beyond rel_speed_max. The UAV used to hold there and
    press on (the first contact's push, 0.25 m below the pad), so the pad ran under it and
    took it 10-20 cm off at 0.5 m/s (braking_corners, 4 of 91 runs). Now the push waits for
    the landing gate, and the UAV climbs away from its own height (not from the push's
    command) and lands once the relative motion is gone."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=0.0, gate_climb_after=1.0))
    c = w.cfg
    w.run_until(lambda w: w.g._land.stage is LandStage.GROUND_CONTACT, t_max=w.t + 30.0)
    w.lift = 0.01                         # the gear 1 cm above the pad, beyond contact_gap
    w.step()
    h0 = gear_height(w)
    assert c.contact_gap < h0 <= 0.02 and w.g._land.stage is LandStage.GROUND_CONTACT
    w.extra_v = np.array([0.4, 0.0])      # the pad brakes under the gear
    w.run_for(0.1)
    assert w.g.mode == Mode.LANDING and "relative speed 0.40 > 0.30 m/s" in w.out.reason
    assert w.g._land.stage <= LandStage.GROUND_CONTACT
    # No push: the command never goes below the UAV's own height while the gate is closed.
    assert w.g._h_cmd >= h0 - 1e-9
    w.lift = 0.0
    w.run_for(0.5)
    # Up to where a level camera's cone covers the error plus its margin, and waiting there.
    assert w.out.reason.startswith("waiting at") and "relative speed 0.40" in w.out.reason
    pp, _ = w.pad(w.t)
    err = math.hypot(w.p[0] - pp[0], w.p[1] - pp[1])
    assert gear_height(w) == pytest.approx(w.g._view_height(err) - c.gear_height, abs=0.005)
    assert gear_height(w) > h0 + 0.1
    assert w.g._land.stage is LandStage.AIRBORNE and w.g.mode == Mode.LANDING
    w.extra_v = np.zeros(2)               # the pad runs straight again
    t_calm = w.t
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 20.0)
    last = w.g.transitions[-1]
    assert last.t > t_calm and "touchdown on the platform" in last.reason


def test_first_contact_on_the_pad_with_the_landing_gate_closed_presses_on():
    """PX4 SIH has no pad body: its vehicle stops on the ground under the moving pad, so at
    every touchdown the relative speed is the pad's (0.4-0.5 m/s on a 0.5 m/s circle) and
    the landing gate closes. Climbing away from each such contact kept the circle from
    landing in 300 s (120 touchdowns). With the gear at most contact_gap above the pad the
    contact's push goes on and the land detector finishes; higher (the braking pad of the
    test above) it still climbs away."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=0.0, gate_climb_after=1.0))
    c = w.cfg
    w.run_until(lambda w: w.g._land.stage is LandStage.GROUND_CONTACT, t_max=w.t + 30.0)
    assert gear_height(w) <= c.contact_gap
    w.extra_v = np.array([-0.45, 0.0])            # measured as if stopped on the ground
    k_contact = len(w.outs)
    w.run_for(0.1)
    assert "relative speed 0.45 > 0.30 m/s" in w.out.reason   # the landing gate is closed
    assert w.g._h_cmd < -0.005        # and it presses on (the gentle push's ramp, 0.15 m/s)
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 5.0)
    assert not any(o.reason.startswith("climbing") for o in w.outs[k_contact:])


def test_touchdown_gate_patience_counts_only_the_time_held():
    """Held 1 s at a 6 cm offset (limits x1.5), then 0.3 m off for 1.5 s (the landing gate
    closes, the UAV climbs away), then back at 6 cm: the limits are still x1.5, not x2.25
    (the old clock ran from the first judgment and passed the second attempt at once), and
    the gate passes once 1.6 s have been held in all, (5.4 / 3 - 1) x 2 s."""
    w = gate_world(GuidanceConfig(touchdown_gate_patience=2.0, gate_climb_after=1.0))
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    w.run_for(1.0)
    assert w.g._td_held_s == pytest.approx(1.0, abs=0.03)
    w.offset = np.array([0.3, 0.0])
    w.run_for(1.5)
    assert "waiting at 0.6" in w.out.reason and gear_height(w) > 0.5   # climbed to view it
    held = w.g._td_held_s
    assert held == pytest.approx(1.0, abs=0.05)         # the climb and wait did not count
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    w.run_until(lambda w: not w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    assert w.g._td_held_s == pytest.approx(2.0 * (0.054 / 0.03 - 1.0), abs=0.05)
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 5.0)


# --- the final touch: gentle flare, ramped push, the hold's feed-forward, flare lead ----------

class AccelWorld(World):
    """The estimate carries the pad's acceleration ``pad_accel(t)`` (World reports zero)."""

    def __init__(self, *a, pad_accel=None, **kw):
        self.pad_accel = pad_accel
        super().__init__(*a, **kw)

    def estimate(self):
        est = super().estimate()
        if est.detected and self.pad_accel is not None:
            est = TargetEstimate(est.t, est.position, est.velocity, self.pad_accel(self.t),
                                 True, 0.0)
        return est


def circle_pad(speed, radius, z=0.2):
    """A pad on a circle about the origin at ``speed`` [m/s]: (pose, velocity), accel."""
    w = speed / radius

    def pad(t):
        c, s = math.cos(w * t), math.sin(w * t)
        return np.array([radius * c, radius * s, z]), np.array([-speed * s, speed * c, 0.0])

    def accel(t):
        return -w * w * pad(t)[0] * np.array([1.0, 1.0, 0.0])
    return pad, accel


def _flare_profile(w):
    """(gear height the tick judged, the reference's vertical speed relative to the pad) for
    every "flare" tick of the landing, up to the land detector's contact stage."""
    rows = []
    t_max = w.t + 30.0
    while w.g.mode == Mode.LANDING and w.g._land.stage < LandStage.GROUND_CONTACT:
        assert w.t < t_max, f"no contact by t = {w.t:.2f} s: {w.out.reason}"
        h = gear_height(w)
        _, pv = w.pad(w.t)
        out = w.step()
        if out.reason == "flare":
            rows.append((h, float(out.reference.velocity[2] - pv[2])))
    return rows


@pytest.mark.parametrize("kind, gentle", [
    ("slow line 0.3 m/s", True),
    ("fast circle 0.8 m/s, r 2 m", False),      # faster than gentle_pad_speed 0.55
    ("slow circle 0.5 m/s, r 0.35 m", False),   # 0.71 m/s^2 > gentle_pad_accel 0.6
    ("slow circle 0.5 m/s, r 2 m", True),       # 0.125 m/s^2
])
def test_gentle_flare_below_gentle_height_over_a_slow_smooth_platform_only(kind, gentle):
    # The flare alone, never held; this World lands 2.6 s after TRACKING began.
    c = GuidanceConfig(touchdown_gate_height=0.0, gentle_window=1.0)
    if kind.startswith("slow line"):
        w = AccelWorld(c, pad=moving_pad((0.3, 0.0, 0.0)))
    else:
        pad, accel = circle_pad(0.8 if kind.startswith("fast") else 0.5,
                                0.35 if "0.35" in kind else 2.0)
        w = AccelWorld(c, pad=pad, pad_accel=accel)
    w.run_until(in_mode(Mode.LANDING))
    rows = _flare_profile(w)
    high = [vz for h, vz in rows if c.gentle_height + 0.005 < h < c.flare_height - 0.005]
    low = [vz for h, vz in rows if 0.0 < h < c.gentle_height - 0.005]
    assert len(high) > 20 and len(low) > 5
    assert high == pytest.approx([-c.flare_speed] * len(high))
    want = c.gentle_flare_speed if gentle else c.flare_speed
    assert low == pytest.approx([-want] * len(low))
    w.run_until(in_mode(Mode.LANDED), t_max=w.t + 20.0)


def _spiky_accel(t):
    """A gentle pad's noisy acceleration estimate: 0.2 m/s^2, every tenth 20 ms tick 0.9
    (above gentle_pad_accel 0.6), as a fast-tuned filter's is."""
    return np.array([0.9 if int(round(t / 0.02)) % 10 == 0 else 0.2, 0.0, 0.0])


@pytest.mark.parametrize("filter_s, accel, gentle", [
    (0.0, _spiky_accel, False),                            # raw: each spike restarts the window
    (0.5, _spiky_accel, True),                             # low-passed: ~0.27 m/s^2, gentle
    (0.5, lambda t: np.array([0.7, 0.0, 0.0]), False),     # a real 0.7 m/s^2 stays 0.7
])
def test_gentle_judgment_low_passes_the_estimates_by_gentle_filter_s(filter_s, accel, gentle):
    c = GuidanceConfig(touchdown_gate_height=0.0, gentle_window=1.0, gentle_filter_s=filter_s)
    w = AccelWorld(c, pad=moving_pad((0.3, 0.0, 0.0)), pad_accel=accel)
    w.run_until(in_mode(Mode.LANDING))
    low = [vz for h, vz in _flare_profile(w) if 0.0 < h < c.gentle_height - 0.005]
    want = c.gentle_flare_speed if gentle else c.flare_speed
    assert len(low) > 5 and low == pytest.approx([-want] * len(low))


def test_gentle_filter_s_bad_values_are_named():
    for bad in (-0.1, 11.0, math.nan):
        with pytest.raises(ConfigError, match="gentle_filter_s"):
            GuidanceConfig(gentle_filter_s=bad)


def test_gentle_flare_needs_the_platform_gentle_for_its_window():
    """Gentle for less than its window (TRACKING to the last 10 cm, 2.6 s here): not yet."""
    c = GuidanceConfig(touchdown_gate_height=0.0, gentle_window=3.0)
    w = AccelWorld(c, pad=moving_pad((0.3, 0.0, 0.0)))
    w.run_until(in_mode(Mode.LANDING))
    low = [vz for h, vz in _flare_profile(w) if 0.0 < h < c.gentle_height - 0.005]
    assert low and low == pytest.approx([-c.flare_speed] * len(low))


@pytest.mark.parametrize("rate, window, ramped", [
    (0.15, 0.5, True),       # a gentle platform (0.3 m/s, straight, gentle for 0.5 s)
    (0.0, 0.5, False),       # no ramp configured: at once
    (0.15, 30.0, False),     # not gentle (long enough): at once, the turning pads' rule
])
def test_contact_ramps_the_push_over_a_gentle_platform_only(rate, window, ramped):
    c = GuidanceConfig(touchdown_push_rate=rate, gentle_window=window)
    w = landing_world(c)
    w.run_until(lambda w: w.g._land.stage >= LandStage.GROUND_CONTACT, t_max=w.t + 20.0)
    pp, _ = w.pad(w.t)
    top = pp[2] + c.gear_height            # the gear on the pad
    zs = []
    while w.g.mode == Mode.LANDING:
        zs.append(float(w.step().reference.position[2]))
    zs = np.array(zs)
    # The World holds the UAV on the pad: the command goes down from there, never below the
    # push depth (the ramp need not reach it: LANDED comes once the thrust is low).
    assert zs.min() >= top - c.touchdown_push - 1e-9
    if ramped:
        steps = -np.diff(zs)
        assert steps.max() == pytest.approx(rate * DT, rel=1e-6)
        # From the command or the UAV's height, whichever is lower (the flare's command
        # runs up to flare_lead below the UAV): no step. zs[0] is the second tick in
        # contact (run_until's last step was the first).
        assert zs[0] >= top - c.flare_lead - 2 * rate * DT - 1e-9
    else:
        assert zs[0] == pytest.approx(top - c.touchdown_push)
    assert w.g.mode == Mode.LANDED


@pytest.mark.parametrize("gentle", [True, False])
def test_touchdown_hold_feeds_forward_the_commands_own_rate_over_a_gentle_platform(gentle):
    """Holding at the touchdown gate over a gentle platform: the reference's vertical speed
    is what the height command does this tick (a millimetre's correction is no 0.5 m/s
    climb). Otherwise the full climb speed while the command rises (the turning pads'
    tuning)."""
    c = GuidanceConfig(touchdown_gate_patience=0.0, gentle_window=0.0,
                       gentle_flare_speed=0.08 if gentle else 0.0)
    w = gate_world(c)
    w.offset = np.array([0.06, 0.0])
    w.run_until(lambda w: w.out.reason.startswith("holding"), t_max=w.t + 10.0)
    rows = []
    for _ in range(100):
        h_before = w.g._h_cmd
        out = w.step()
        assert out.reason.startswith("holding")
        rows.append((out.reference.velocity[2], (w.g._h_cmd - h_before) / DT))
    vz, dh = np.array(rows).T
    if gentle:
        np.testing.assert_allclose(vz, dh, atol=1e-9)
        assert np.all(vz <= c.vz_track + 1e-9) and np.all(vz >= -c.flare_speed - 1e-9)
        assert abs(vz[-1]) < 1e-9 and abs(dh[-1]) < 1e-9     # steady at its height
    else:
        # Only the full speeds, also for a step of under a millimetre: the chatter that
        # bounced the UAV (here +0.5 / -0.3 m/s on alternate ticks).
        assert set(np.round(vz, 9).tolist()) <= {0.0, c.vz_track, -c.flare_speed}
        assert ((np.abs(dh) * DT < 1e-3) & (np.abs(vz) > 0.1)).sum() > 10


@pytest.mark.parametrize("gentle", [True, False])
def test_flare_command_runs_at_most_flare_lead_below_the_uav_over_every_platform(gentle):
    """Below flare_height the command leads the UAV by at most flare_lead (3 cm), over a
    gentle platform and over a turning one alike (with descent_lead's 0.3 m there, a UAV
    coming down from a view-keeping climb crossed the touchdown gate's height at 0.4 m/s
    under a 0.15 m/s flare)."""
    c = GuidanceConfig(touchdown_gate_height=0.0, gentle_window=0.0,
                       gentle_flare_speed=0.08 if gentle else 0.0)
    w = landing_world(c, pad=moving_pad((0.0, 0.0, 0.0)))
    w.run_until(lambda w: w.out.reason == "flare")
    w.follow = False            # the UAV stops above the pad (it lags its command)
    leads = []
    for _ in range(100):
        out = w.step()
        assert out.reason == "flare"
        leads.append(w.p[2] - out.reference.position[2])
        assert out.reference.velocity[2] == pytest.approx(-c.flare_speed)
    assert max(leads) == pytest.approx(c.flare_lead)
    assert c.flare_lead < c.descent_lead


@pytest.mark.parametrize("changes, key", [
    ({"flare_lead": 0.5, "descent_lead": 0.3}, "flare_lead"),
    ({"gentle_flare_speed": 0.2, "flare_speed": 0.15}, "gentle_flare_speed"),
    ({"gentle_height": 0.0}, "gentle_height"),
    ({"touchdown_push_rate": -0.1}, "touchdown_push_rate"),
])
def test_final_touch_settings_are_validated_by_name(changes, key):
    with pytest.raises(ConfigError, match=key):
        GuidanceConfig(**changes)


@pytest.mark.parametrize("weight, descends", [(1.0, False), (0.0, True), (0.5, True)])
def test_landing_gate_counts_the_pads_acceleration_by_gate_accel_weight(weight, descends):
    """A pad circling at 1 m/s on a 0.5 m radius (2 m/s^2 centripetal), the UAV on it: the
    old prediction (weight 1) took the pad's acceleration as unfollowed for gate_horizon,
    0.5 * 2 * 0.5^2 = 0.25 m > hacc_rad, and never let the UAV descend although it tracks
    the pad exactly (a twisty_random pad closed the gate at every turn). Weight 0 judges the
    error and relative velocity (what the UAV does not follow shows there); 0.5 predicts
    0.125 m, inside the gate."""
    pad, accel = circle_pad(1.0, 0.5)
    c = GuidanceConfig(gate_accel_weight=weight, touchdown_gate_height=0.0)
    w = AccelWorld(c, pad=pad, pad_accel=accel)
    w.run_until(in_mode(Mode.LANDING))
    h0 = gear_height(w)
    w.run_for(2.0)
    if descends:
        assert gear_height(w) < h0 - 0.5
    else:
        assert abs(gear_height(w) - h0) < 0.02
        assert "predicted error in 0.5 s 0.2" in w.out.reason and "> 0.20 m" in w.out.reason
    assert w.g.mode == Mode.LANDING


def test_gate_accel_weight_out_of_range_is_named():
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(ConfigError, match="gate_accel_weight"):
            GuidanceConfig(gate_accel_weight=bad)
