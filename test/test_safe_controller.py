"""The controller's failsafe layer in closed loop with the full simulator (ROS-free)."""

import math

import numpy as np
import pytest

from mpc_landing.core.evaluation.mission import load_node_block
from mpc_landing.core.flight import frames
from mpc_landing.core.flight.mocap import MocapConfig, MocapProcessor
from mpc_landing.core.flight.mpc import PositionMPC, Status, load_settings
from mpc_landing.core.flight.safe_controller import Action, SafeController
from mpc_landing.core.flight.types import (
    AttitudeThrustSetpoint,
    Reference,
    Trust,
    VehicleState,
)
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.simulator import Simulator

TS = 0.02


class Loop:
    """Simulator (default scenario's imperfections) + mocap bridge + SafeController."""

    def __init__(self, start=(0.0, 0.0, 1.5)):
        sc = load_scenario("default").with_overrides(**{
            "uav.start": "air", "uav.start_position": list(start), "seed": 3})
        self.sim = Simulator(sc, offboard_failsafe=True)
        self.sim.set_armed(True, 0.0)
        self.safe = SafeController(PositionMPC(load_settings("default")))
        self.proc = MocapProcessor(load_node_block("mocap_bridge.yaml", "mocap", MocapConfig))
        self.state = None
        self.t = 0.0
        self.cut = False          # the UAV state stops reaching the controller
        self.outs = []

    def step(self, ref):
        for body, s in self.sim.mocap_samples():
            if body != "uav":
                continue
            out = self.proc.push(s.t, s.position, s.orientation, t_now=self.t).output
            if out is not None and not self.cut:
                self.state = VehicleState(out.pose.t, out.pose.position, out.twist.linear,
                                          out.pose.orientation)
        co = self.safe.step(self.t, self.state, ref)
        self.outs.append((self.t, co, self.sim.truth()))
        if co.command is not None:
            self.sim.send_setpoint(self.t, AttitudeThrustSetpoint(self.t, co.command.orientation,
                                                                  co.command.thrust))
        self.sim.advance(TS)
        self.t += TS
        return co

    def run(self, seconds, ref_fn):
        for _ in range(int(round(seconds / TS))):
            self.step(ref_fn(self.t))


def tilt_deg(q):
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)))))


def test_state_lost_while_tilted_brakes_level_then_hands_over_to_the_autopilot():
    """After accelerating at 25 deg (the tilt bound) towards a far reference, flying at
    1.9 m/s, the UAV state stops: from the first failsafe period on the commanded tilt is
    at most the braking tilt (atan(2/g) = 11.5 deg) and against the motion, then level and
    descending; after blind_handover_s the stream stops and PX4's offboard-loss Land (the
    sim's emulation) lands and disarms."""
    loop = Loop()
    far = Reference(0.0, np.array([3.0, 0.0, 1.5]))
    loop.run(1.0, lambda t: far)
    assert max(tilt_deg(co.command.orientation) for _, co, _ in loop.outs) > 24.0
    _, co, truth = loop.outs[-1]
    assert truth.uav.velocity[0] > 1.5
    loop.cut = True
    loop.run(12.0, lambda t: far)
    fs = loop.safe.failsafe
    blind = [(t, co, tr) for t, co, tr in loop.outs if co.action is Action.BLIND_DESCENT]
    t_cut = loop.outs[50][0]
    # Stale after stale_timeout_s (0.1 s: the newest sample is then 0.12 s old), that period.
    assert blind and blind[0][0] - t_cut <= fs.stale_timeout_s + 0.02 + 1e-9
    brake = math.degrees(math.atan2(fs.brake_accel, 9.81))
    for t, co, tr in blind:
        assert tilt_deg(co.command.orientation) <= brake + 0.01
        assert co.trust.level is Trust.NONE and "stale" in co.trust.reason
        assert tr.uav.velocity[2] < 0.1                   # never more than a hover: no climb
    # Braking against +x: the first failsafe command pitches back (negative pitch).
    assert frames.euler_from_quat(blind[0][1].command.orientation)[1] < 0.0
    assert tilt_deg(blind[-1][1].command.orientation) < 2.0 and blind[-1][2].uav.velocity[2] < -0.2
    assert blind[-1][0] - blind[0][0] == pytest.approx(fs.blind_handover_s, abs=0.03)
    handover = [t for t, co, tr in loop.outs if co.action is Action.HANDOVER]
    assert handover and all(co.command is None for t, co, tr in loop.outs if t >= handover[0])
    truth = loop.sim.truth()
    assert any("AUTO.LAND" in e for _, e in truth.autopilot_events)
    touch = truth.first_touchdown
    assert touch is not None and touch.surface == "ground" and touch.relative_speed < 0.7
    assert not truth.armed and truth.contact == "ground"     # the autopilot's landing


def test_guidance_silent_holds_then_descends_in_place_and_idles_on_the_ground():
    loop = Loop()
    here = Reference(0.0, np.array([0.0, 0.0, 1.5]))
    loop.run(1.0, lambda t: here)
    loop.run(14.0, lambda t: None)              # no fresh reference from now on
    fs = loop.safe.failsafe
    hold = [tr for t, co, tr in loop.outs if co.action is Action.REFERENCE_HOLD and t < 1.0 + fs.reference_hold_s]
    assert hold and all(abs(tr.uav.position[2] - 1.5) < 0.05 for tr in hold)
    end = loop.outs[-1][1]
    assert end.action is Action.GROUND_IDLE and end.command.thrust == pytest.approx(fs.idle_thrust)
    truth = loop.sim.truth()
    assert truth.contact == "ground" and truth.first_touchdown.relative_speed < 0.6
    xy = truth.uav.position[:2]
    assert np.hypot(*xy) < 0.15                 # in place


def test_solver_exception_is_a_fallback_step_and_counted():
    mpc = PositionMPC(load_settings("default"))

    class Broken:
        name = "daqp"

        def solve(self, *a, **k):
            raise RuntimeError("solver exploded")
    mpc.backend = Broken()
    q = frames.quat_from_euler(0.0, 0.0, 0.0)
    cmd = mpc.step(0.0, VehicleState(0.0, np.zeros(3), np.zeros(3), q),
                   Reference(0.0, np.array([1.0, 0.0, 0.5])))
    assert cmd.status is Status.FALLBACK_SOLVER_ERROR and "solver exploded" in cmd.detail
    assert np.all(np.isfinite(cmd.orientation)) and 0.0 <= cmd.thrust <= 1.0
    assert tilt_deg(cmd.orientation) <= mpc.settings.tilt_max_deg + 1e-6
    assert mpc.fallbacks["FALLBACK_SOLVER_ERROR"] == 1
    # Anything else failing inside the step: a level hover, never an exception.
    mpc._g = None
    cmd = mpc.step(0.02, VehicleState(0.02, np.zeros(3), np.zeros(3), q),
                   Reference(0.02, np.array([1.0, 0.0, 0.5])))
    assert cmd.status is Status.FALLBACK_SOLVER_ERROR and cmd.thrust == mpc.settings.hover_thrust
    assert mpc.fallbacks["FALLBACK_SOLVER_ERROR"] == 2


def test_no_state_since_arming_publishes_nothing():
    safe = SafeController(PositionMPC(load_settings("default")))
    out = safe.step(0.0, None, Reference(0.0, np.zeros(3)))
    assert out.command is None and out.trust.level is Trust.NONE
