"""sim_plant in a private context, its time in the test's hands: the watchdog paces an idle
lockstep plant once per watchdog_s of (test-driven) wall time and the mocap comes at the
scenario's rate of sim time; a responding controller drives it one step per setpoint with
no watchdog step; half and non-finite setpoints never reach the plant; disarm stops the
motors (real-time mode: sim time never runs ahead of the wall clock); in MAVLink mode
px4_bridge flies it through the plant's PX4-like peer and offboard loss ends in AUTO.LAND on
the ground; bad parameters refuse to start.
Plus the pure pairing/pacing helpers of core/sim/lockstep.py."""

import json
import math
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, QuaternionStamped, Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import (
    SIM_TIME,
    DrivenWall,
    free_udp_port,
    private_context,
    settle,
    spin_ready,
    spin_until,
    take_over_timer,
)
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, String

from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.flight.pairing import SetpointPairer
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.sim.lockstep import LockstepPacer
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.px4_bridge import Px4Bridge
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.sim_plant import SimPlant

PARAMS = config_dir() / "sim_plant.yaml"
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
HOVER_Z = 1.0


def _params(tmp_path, **changes):
    data = yaml.safe_load(PARAMS.read_text())
    data["/**/sim_plant"]["ros__parameters"].update(changes)
    path = tmp_path / "sim_plant.yaml"
    path.write_text(yaml.safe_dump(data))
    return ["--ros-args", "--params-file", str(path)]


def _hover_scenario(tmp_path, z=HOVER_Z):
    """Started in the air at ``z`` [m], ideal thrust and attitude (no lab imperfections), pad
    far away: a constant level hover setpoint must hold altitude."""
    path = tmp_path / "hover.yaml"
    path.write_text(yaml.safe_dump({
        "name": "hover", "seed": 3,
        "uav": {"start": "air", "start_position": [0.0, 0.0, z]},
        "platform": {"trajectory": {"type": "static", "position": [2.0, 2.0]}},
        "plant": {"thrust_scale": 1.0, "tilt_bias_deg": [0.0, 0.0]},
    }))
    return str(path)


class Rig:
    """The plant plus a helper node that records its output and may answer each /clock."""

    def __init__(self, ctx, answer=None):
        self.helper = rclpy.create_node("test_helper", context=ctx)
        h, qos = self.helper, pipeline_qos()
        self.clock, self.mocap_uav, self.mocap_pad, self.truth, self.diag = [], [], [], [], []
        self.touchdowns = []
        self.answer = answer
        self.pub_att = h.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", qos)
        self.pub_thr = h.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", qos)
        self.pub_arm = h.create_publisher(Bool, "guidance/arm", latched_qos())
        h.create_subscription(Clock, "/clock", self._on_clock, qos)
        h.create_subscription(PoseStamped, "mocap/uav/pose", self.mocap_uav.append, qos)
        h.create_subscription(PoseStamped, "mocap/platform/pose", self.mocap_pad.append, qos)
        h.create_subscription(PoseStamped, "sim/uav/pose", self.truth.append, qos)
        h.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, qos)
        h.create_subscription(String, "sim/touchdown", lambda m: self.touchdowns.append(
            json.loads(m.data)), latched_qos())
        self.node = SimPlant(context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)

    def _on_clock(self, msg):
        self.clock.append(conv.stamp_to_sec(msg.clock))
        if self.answer is not None:
            self.answer(self, msg.clock)

    def sim_s(self):
        return self.node.sim_time_ns * 1e-9

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()


def hover_answer(rig, stamp):
    """A controller that answers each tick with the paired hover setpoint stamped at it."""
    t = conv.stamp_to_sec(stamp)
    att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, LEVEL, 0.5), "map")
    rig.pub_att.publish(att)
    rig.pub_thr.publish(thr)


def attitude_only_answer(rig, stamp):
    """Half setpoints: an attitude at the tick, a thrust 1 ns later (never the same stamp)."""
    t = conv.stamp_to_sec(stamp)
    att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, LEVEL, 0.5), "map")
    thr.header.stamp = conv.ns_to_stamp(conv.stamp_to_ns(stamp) + 1)
    rig.pub_att.publish(att)
    rig.pub_thr.publish(thr)


# --- the node ------------------------------------------------------------------------------

def test_watchdog_paces_idle_lockstep_and_mocap_follows_sim_time(tmp_path):
    with private_context(_params(tmp_path, watchdog_s=0.01, seed=7)) as ctx:
        rig = Rig(ctx)
        try:
            assert rig.node.scenario.name == "default" and rig.node.scenario.seed == 7
            wall = DrivenWall(rig.node)
            steps = rig.node.pacer.steps
            for k in range(100):                                 # 2 s of sim time
                wall.t += 0.006                                  # 0.6 watchdog_s: not yet
                wall.tick()
                assert steps["watchdog"] == k
                wall.t += 0.006                                  # 1.2 watchdog_s: one step
                wall.tick()
                assert steps["watchdog"] == k + 1
                spin_ready(rig.ex)
            n = steps["watchdog"]
            assert set(steps) == {"watchdog"}                    # nobody sent a setpoint
            assert rig.node.sim_time_ns == n * 20_000_000        # N watchdog periods = N steps
            assert rig.clock[-1] == pytest.approx(n * 0.02, abs=1e-9)
            assert rig.clock[-n:] == pytest.approx([0.02 * (k + 1) for k in range(n)])
            # Mocap at the scenario's 100 Hz of *sim* time, stamped on its grid.
            rate = rig.node.scenario.mocap.rate_hz
            for poses in (rig.mocap_uav, rig.mocap_pad):
                stamps = sorted({conv.stamp_to_ns(m.header.stamp) for m in poses})
                in_1s = [s for s in stamps if 500_000_000 <= s < 1_500_000_000]
                assert abs(len(in_1s) - rate) <= 1, len(in_1s)
                assert all(s % 10_000_000 == 0 for s in in_1s)
            assert rig.mocap_uav[0].header.frame_id == "mocap"
            # Ground truth at 50 Hz of sim time: one per step, on the ground, at rest.
            assert len({conv.stamp_to_ns(m.header.stamp) for m in rig.truth}) >= n
            assert rig.truth[-1].pose.position.z == pytest.approx(rig.node.scenario.plant.gear_height)
        finally:
            rig.close()


def test_lockstep_waits_for_a_lagging_follower_and_gives_up_on_a_silent_one(tmp_path):
    """A follower ("test/ref", as the guidance's reference): while it answers each /clock
    the plant runs on setpoints alone; stopped, the plant stands (the wall clock stands
    still, so only the follower can release it) and goes on the moment it publishes;
    silent for follower_timeout_s of the plant's wall time, it is given up on (counted)."""
    follow = {"on": True, "stamps": []}

    def answer(rig, stamp):
        hover_answer(rig, stamp)
        if follow["on"]:
            msg = PoseStamped()
            msg.header.stamp = stamp
            rig.pub_ref.publish(msg)
            follow["stamps"].append(conv.stamp_to_ns(stamp))

    params = _params(tmp_path, scenario=_hover_scenario(tmp_path),
                     lockstep_followers=["test/ref"], follower_lag_steps=1,
                     follower_timeout_s=1.0)
    with private_context(params) as ctx:
        rig = Rig(ctx, answer=answer)
        rig.pub_ref = rig.helper.create_publisher(PoseStamped, "test/ref", pipeline_qos())
        try:
            node, pacer = rig.node, rig.node.pacer
            wall = DrivenWall(node)
            heard = lambda: pacer.newest("test/ref") is not None and len(follow["stamps"]) > 3  # noqa: E731,E501
            for _ in range(20):
                if spin_ready(rig.ex, until=heard) or heard():
                    break
                wall.t += pacer.watchdog_s * 1.05
                wall.tick()
            assert heard()
            watchdog_steps = pacer.steps["watchdog"]
            start = rig.sim_s()
            spin_ready(rig.ex, until=lambda: rig.sim_s() >= start + 1.0)
            assert rig.sim_s() == pytest.approx(start + 1.0)
            # Stopped but not yet silent: the step from t to t + 1 needs a stamp >= t - 1 step
            # (its lag), so the plant stands at most 2 steps past the last one, however long.
            follow["on"] = False
            spin_ready(rig.ex, until=lambda: pacer.waits["test/ref"] >= 1)
            stood = rig.sim_s()
            last = max(follow["stamps"]) * 1e-9
            spin_ready(rig.ex)
            assert pacer.waits["test/ref"] >= 1
            assert rig.sim_s() == stood and stood == pytest.approx(last + 0.04)
            # It publishes again: the waiting step goes at once, and the graph runs on.
            follow["on"] = True
            msg = PoseStamped()
            msg.header.stamp = conv.ns_to_stamp(pacer.t_ns)
            rig.pub_ref.publish(msg)
            spin_ready(rig.ex, until=lambda: rig.sim_s() >= stood + 1.0)
            assert rig.sim_s() == pytest.approx(stood + 1.0) and not pacer.given_up
            # Silent: after follower_timeout_s of the plant's wall time it is given up on.
            follow["on"] = False
            spin_ready(rig.ex, until=lambda: pacer.waits["test/ref"] >= 2)
            stood = rig.sim_s()
            wall.t += 0.5
            wall.tick()
            assert rig.sim_s() == stood and not pacer.given_up
            wall.t += 0.55
            wall.tick()
            assert pacer.given_up == {"test/ref": 1}
            spin_ready(rig.ex, until=lambda: rig.sim_s() >= stood + 1.0)
            assert rig.sim_s() == pytest.approx(stood + 1.0)
            assert pacer.given_up == {"test/ref": 1}      # stays given up: no wait per step
            assert pacer.steps["watchdog"] == watchdog_steps    # every step on a setpoint
        finally:
            rig.close()


def test_lockstep_steps_once_per_setpoint_never_on_the_watchdog_and_hovers(tmp_path):
    with private_context(_params(tmp_path, scenario=_hover_scenario(tmp_path))) as ctx:
        rig = Rig(ctx, answer=hover_answer)
        try:
            node = rig.node
            wall = DrivenWall(node)
            applied = lambda: node.counts["setpoints_applied"] >= 1   # noqa: E731
            for _ in range(10):
                # Until the helper has answered a /clock: watchdog_s passes, the plant steps.
                if spin_ready(rig.ex, until=applied) or applied():
                    break
                wall.t += node.pacer.watchdog_s * 1.05
                wall.tick()
            assert applied()
            # From here the wall clock stands still: only setpoints can step the plant, each
            # in the callback that completes it, so the graph runs on by itself.
            start_watchdog = node.pacer.steps["watchdog"]
            start_sim, start_sp = rig.sim_s(), node.pacer.steps["setpoint"]
            wall0 = time.monotonic()
            spin_ready(rig.ex, until=lambda: rig.sim_s() >= start_sim + 2.0)
            print(f"lockstep with a responding controller: "
                  f"{2.0 / (time.monotonic() - wall0):.1f} sim s per wall s (not asserted)")
            assert rig.sim_s() == pytest.approx(start_sim + 2.0)
            assert node.pacer.steps["watchdog"] == start_watchdog
            assert node.pacer.steps["setpoint"] - start_sp == round(2.0 / 0.02)
            # One step per applied setpoint (each one stamped at the tick it answers).
            assert node.pacer.steps["setpoint"] in (node.counts["setpoints_applied"],
                                                    node.counts["setpoints_applied"] - 1)
            assert not node.rejected and not sum(node.pairer.discarded.values())
            assert node.sim.truth().sent == node.counts["setpoints_applied"]
            z = np.array([m.pose.position.z for m in rig.truth])
            assert len(z) >= 100 and np.max(np.abs(z - HOVER_Z)) < 0.03
        finally:
            rig.close()


def test_half_and_non_finite_setpoints_never_reach_the_plant(tmp_path):
    args = _params(tmp_path, scenario=_hover_scenario(tmp_path), watchdog_s=0.01,
                   diagnostics_period_s=0.1)
    with private_context(args) as ctx:
        rig = Rig(ctx, answer=attitude_only_answer)
        try:
            node = rig.node
            wall = DrivenWall(node)
            for _ in range(25):                                  # 0.5 s of sim time
                wall.t += 0.0105
                wall.tick()
                spin_ready(rig.ex)
            assert rig.sim_s() == pytest.approx(0.5)
            assert node.counts["setpoints_received"] == 0 and node.sim.truth().sent == 0
            assert node.pairer.discarded["attitude"] >= 10 and node.pairer.discarded["thrust"] >= 10
            assert set(node.pacer.steps) == {"watchdog"}
            # A complete pair with a NaN quaternion: paired, rejected, counted, never applied.
            rig.answer = None
            t = rig.clock[-1]
            att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, LEVEL, 0.5), "map")
            att.quaternion.x = math.nan
            rig.pub_att.publish(att)
            rig.pub_thr.publish(thr)
            spin_ready(rig.ex)
            assert node.rejected["invalid_orientation"] == 1
            assert node.counts["setpoints_applied"] == 0 and node.sim.truth().sent == 0
            rig.diag.clear()
            assert spin_until(rig.ex, lambda: rig.diag)          # its steady timer: 0.1 s
            values = {kv.key: kv.value for kv in rig.diag[-1].status[0].values}
            assert int(values["half_discarded.attitude"]) >= 10
            assert values["rejected.invalid_orientation"] == "1"
            assert values["count.setpoints_received"] == "1"
            assert "count.setpoints_applied" not in values
        finally:
            rig.close()


def test_disarm_stops_the_motors_in_real_time_mode_and_touchdown_is_reported(tmp_path):
    z0 = 0.5
    args = _params(tmp_path, scenario=_hover_scenario(tmp_path, z0), mode="realtime")
    with private_context(args) as ctx:
        rig = Rig(ctx)
        try:
            settle(rig.ex, lambda: rig.sim_s() >= 0.3, "0.3 s of sim time")
            truth = rig.node.sim.truth()
            assert truth.armed and np.all(truth.uav.motor_speeds > 100.0)
            rig.pub_arm.publish(Bool(data=False))
            settle(rig.ex, lambda: not rig.node.sim.truth().armed, "the disarm")
            # Motors off: it falls to the ground, and the touchdown is published once.
            settle(rig.ex, lambda: rig.touchdowns, "the touchdown")
            truth = rig.node.sim.truth()
            assert not truth.armed and np.all(truth.uav.motor_speeds < 1.0)
            assert rig.truth[-1].pose.position.z < z0 - 0.2
            td = rig.touchdowns[0]
            assert td["index"] == 1 and td["surface"] == "ground"
            assert td["relative_velocity"][2] < -0.5 and td["t"] <= rig.sim_s()
            assert td["position"][2] == pytest.approx(truth.uav.position[2], abs=0.01)
            # Real time: only the steady-clock timer (period step_s) steps it, exactly one
            # step_s per firing, so sim time cannot run ahead of the wall clock (on a busy
            # machine it falls behind; speed is the bench's, not asserted here).
            assert set(rig.node.pacer.steps) == {"timer"}
            step_s = rig.node.params["step_s"]
            assert rig.sim_s() == pytest.approx(rig.node.pacer.steps["timer"] * step_s)
        finally:
            rig.close()


def test_real_time_without_clock_stamps_on_the_wall_clock(tmp_path):
    with private_context(_params(tmp_path, mode="realtime", publish_clock=False)) as ctx:
        before_ns = time.time_ns()
        rig = Rig(ctx)
        try:
            settle(rig.ex, lambda: len(rig.mocap_uav) >= 5, "5 mocap samples")
            assert not rig.clock                                   # no /clock at all
            # Stamps = the wall clock at start + sim time (on the mocap's 10 ms grid).
            node = rig.node
            assert before_ns <= node._t0_ns <= time.time_ns()
            for m in rig.mocap_uav:
                offset = conv.stamp_to_ns(m.header.stamp) - node._t0_ns
                assert offset % 10_000_000 == 0 and 0 <= offset <= node.sim_time_ns
        finally:
            rig.close()


def test_mavlink_mode_flies_through_px4_bridge_and_auto_lands_on_offboard_loss(tmp_path):
    """sim_plant (link mavlink, lockstep) + px4_bridge on sim time, as in the sim_mavlink
    profile, in one executor; the helper plays mpc_controller (each /clock answered with the
    hover setpoint stamped at it). The test owns the plant's wall clock (its PX4-like peer
    runs on it, as PX4 on its own clock) and both steady ticks: each round the wall clock
    advances one period, the bridge ticks (it streams its latest fresh setpoint), then the
    plant (the peer takes the setpoint and the plant steps: lockstep at the bridge's rate)."""
    listen, send = free_udp_port(), free_udp_port()
    args = _params(tmp_path, scenario=_hover_scenario(tmp_path), link="mavlink",
                   mavlink_listen_port=listen, mavlink_send_port=send)
    period = 0.0201                  # wall time per round [s]: one bridge period, and a bit
    with private_context(args) as ctx:
        rig = Rig(ctx)
        bridge = Px4Bridge(context=ctx, parameter_overrides=SIM_TIME + [
            Parameter("url", value=f"udpin:127.0.0.1:{send}"),
            Parameter("receive_mode", value="poll")])    # the link read at the test's ticks
        rig.ex.add_node(bridge)
        bridge_tick = take_over_timer(bridge, bridge._on_tick)
        take_over_timer(bridge, bridge._on_receive)      # the link is read at the tick only
        peer, node = rig.node.peer, rig.node
        wall = DrivenWall(node)
        streaming = [True]
        last_sp = [0, None]          # SET_ATTITUDE_TARGETs at the peer, wall time of the last

        def answer(r, stamp):
            if streaming[0]:
                hover_answer(r, stamp)
        rig.answer = answer

        def run(rounds, until):
            for _ in range(rounds):
                if until():
                    return True
                wall.t += period
                bridge_tick()
                wall.tick()
                spin_ready(rig.ex)
                if peer.counts["SET_ATTITUDE_TARGET"] > last_sp[0]:
                    last_sp[:] = [peer.counts["SET_ATTITUDE_TARGET"], wall.t]
            return until()

        try:
            assert all(name not in ("mpc/attitude_setpoint", "guidance/arm")
                       for name, _ in node.get_subscriber_names_and_types_by_node(
                           "sim_plant", node.get_namespace()))
            rig.pub_arm.publish(Bool(data=True))
            spin_ready(rig.ex)
            assert run(750, lambda: peer.armed and node.sim.truth().armed       # 15 s
                       and node.counts["setpoints_applied"] > 0), (peer.events,
                                                                   bridge.session.counts)
            assert peer.mode == "OFFBOARD"
            rig.truth.clear()
            sim0, steps0 = rig.sim_s(), node.pacer.steps["setpoint"]
            run(100, lambda: False)                                  # 2 s at the bridge's rate
            assert node.pacer.steps["setpoint"] - steps0 == 100      # one step per round
            assert rig.sim_s() - sim0 == pytest.approx(2.0)
            z = np.array([m.pose.position.z for m in rig.truth])
            assert len(z) >= 50 and np.max(np.abs(z - HOVER_Z)) < 0.05, (z.min(), z.max())
            # Setpoints stop: the bridge streams the last one while fresh (0.1 s of sim time),
            # then stops; 1 s of silence later the peer switches to AUTO.LAND and lands it.
            streaming[0] = False
            assert run(250, lambda: peer.mode == "AUTO.LAND")
            t_loss = [t for t, e in peer.events if e == "offboard lost: AUTO.LAND"][0]
            assert 1.0 < t_loss - last_sp[1] <= 1.0 + period + 1e-9
            assert peer.armed and node.sim.truth().armed
            assert run(1000, lambda: not peer.armed and not node.sim.truth().armed), (
                peer.events, node.sim.truth().uav.position)
            # Motors spin down with their lag (watchdog steps now: nobody streams).
            assert run(1000, lambda: np.all(node.sim.truth().uav.motor_speeds < 1.0))
            truth = node.sim.truth()
            assert truth.contact == "ground"
            assert truth.uav.position[2] == pytest.approx(node.scenario.plant.gear_height,
                                                          abs=0.02)
            assert rig.touchdowns and rig.touchdowns[0]["surface"] == "ground"
            assert abs(rig.touchdowns[0]["relative_velocity"][2]) < 1.0   # a gentle descent
            assert node.counts["autoland_setpoints"] > 0 and node.pacer.steps["autopilot"] > 0
        finally:
            rig.ex.remove_node(bridge)
            bridge.destroy_node()
            rig.close()


@pytest.mark.parametrize("changes,message", [
    ({"link": "mavlink", "mavlink_listen_port": 0}, r"parameter 'mavlink_listen_port'"),
    ({"link": "mavlink", "mavlink_send_port": 70000}, r"parameter 'mavlink_send_port'"),
    ({"link": "mavlink", "mavlink_listen_port": 14999, "mavlink_send_port": 14999},
     r"parameter 'mavlink_send_port'.*differ"),
    ({"link": "serial"}, r"parameter 'link': 'serial' is not one of topics, mavlink"),
])
def test_bad_mavlink_parameter_refuses_to_start_naming_it(tmp_path, changes, message):
    # The ports not under test are free ones: never PX4 SITL's defaults, even if a refusal
    # came only after the peer had bound its socket.
    ports = {"mavlink_listen_port": free_udp_port(), "mavlink_send_port": free_udp_port()}
    with private_context(_params(tmp_path, **{**ports, **changes})) as ctx:
        with pytest.raises(StartupError, match=message):
            SimPlant(context=ctx)


@pytest.mark.parametrize("changes,message", [
    ({"mode": "warp"}, r"parameter 'mode': 'warp' is not one of lockstep, realtime"),
    ({"step_s": -1.0}, r"parameter 'step_s'.*\[0.001, 1.0\]"),
    ({"watchdog_s": 0.0}, r"parameter 'watchdog_s'"),
    ({"scenario": "no_such_scenario"}, r"parameter 'scenario'.*no such shipped scenario"),
    ({"publish_clock": False}, r"parameter 'publish_clock'.*realtime only"),
    ({"use_sim_time": True}, r"parameter 'use_sim_time'.*clock source"),
])
def test_bad_parameter_refuses_to_start_naming_it(tmp_path, changes, message):
    with private_context(_params(tmp_path, **changes)) as ctx:
        with pytest.raises(StartupError, match=message):
            SimPlant(context=ctx)


def test_ros2_run_executable_is_installed_and_refuses_bad_params(tmp_path):
    """The installed `lib/mpc_landing/sim_plant` (what ros2 run executes) exits 2."""
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / "sim_plant"
    assert exe.exists(), "package not installed into this environment (scripts/setup_env.sh)"
    proc = subprocess.run([str(exe), *_params(tmp_path, mode="warp")], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "parameter 'mode'" in proc.stderr + proc.stdout


# --- the pure helpers (core/sim/lockstep.py) ---------------------------------------------------

def test_pairer_pairs_by_equal_stamp_and_counts_what_never_pairs():
    p = SetpointPairer(max_pending=3)
    assert p.offer("attitude", 100, "a100") is None
    assert p.offer("thrust", 101, "t101") is None                  # other stamp: no pair
    assert p.offer("thrust", 100, "t100") == (100, "a100", "t100")
    assert p.discarded == {}                                       # t101 may still pair
    assert p.offer("attitude", 90, "a90") is None                  # older than a pair: dropped
    assert p.discarded["attitude"] == 1
    assert p.offer("attitude", 120, "a120") is None
    assert p.offer("thrust", 120, "t120") == (120, "a120", "t120")
    assert p.discarded["thrust"] == 1                              # t101 lost its chance
    for s in (200, 201, 202, 203):
        p.offer("attitude", s, s)
    assert p.pending("attitude") == 3 and p.discarded["attitude"] == 2
    assert p.expire(203) == 2 and p.pending("attitude") == 1
    assert p.paired == 2


def test_pacer_steps_on_a_current_setpoint_or_the_watchdog():
    pacer = LockstepPacer(20_000_000, watchdog_s=0.2)
    pacer.start(10.0)
    assert pacer.due(10.19) is None
    assert pacer.due(10.25) == "watchdog"
    assert pacer.stepped("watchdog", 10.2) == 20_000_000
    pacer.setpoint(0)                                              # for the old step: not enough
    assert pacer.due(10.21) is None
    pacer.setpoint(20_000_000)
    assert pacer.due(10.21) == "setpoint"
    pacer.stepped("setpoint", 10.21)
    assert pacer.due(10.22) is None and pacer.t_ns == 40_000_000
    assert pacer.steps == {"watchdog": 1, "setpoint": 1}
    with pytest.raises(ValueError, match="step_ns"):
        LockstepPacer(0, 0.2)


STEP = 20_000_000


def _ready_pacer(**kw):
    """A pacer with followers "ref" and "est" that has a current setpoint at t = 0."""
    pacer = LockstepPacer(STEP, watchdog_s=0.2, followers=("ref", "est"), **kw)
    pacer.start(0.0)
    pacer.setpoint(0)
    return pacer


def test_pacer_waits_for_a_follower_behind_by_more_than_the_lag():
    pacer = _ready_pacer(follower_lag_steps=1, follower_timeout_s=1.0)
    # Never heard: not waited for (before the nodes start, or a follower not in this graph).
    assert pacer.due(0.0) == "setpoint"
    pacer.stepped("setpoint", 0.0)                                  # t = 1 step
    pacer.setpoint(STEP)
    # One stamp: its period is unknown, not waited for yet (it might tick at any rate).
    pacer.follower("ref", -STEP, 0.0)
    pacer.follower("est", -STEP, 0.0)
    assert pacer.due(0.0) == "setpoint"
    pacer.stepped("setpoint", 0.0)                                  # t = 2 steps
    pacer.setpoint(2 * STEP)
    pacer.follower("ref", 0, 0.0)
    pacer.follower("est", 0, 0.0)
    assert pacer.due(0.0) is None                                   # 2 steps behind
    pacer.follower("ref", STEP, 0.0)
    pacer.follower("est", STEP, 0.0)
    assert pacer.due(0.01) == "setpoint"                            # both 1 step behind: ok
    pacer.waits.clear()
    pacer.stepped("setpoint", 0.01)                                 # t = 3 steps
    pacer.setpoint(3 * STEP)
    pacer.follower("ref", 0, 0.0)
    pacer.follower("est", 0, 0.0)
    # Both 2 steps behind: the step waits, however long the watchdog has been due.
    assert pacer.due(0.5) is None
    assert pacer.waits == {"ref": 1, "est": 1}
    pacer.follower("ref", 2 * STEP, 0.6)
    assert pacer.due(0.6) is None                                   # est still behind
    pacer.follower("est", 3 * STEP, 0.7)
    assert pacer.due(0.7) == "setpoint"
    assert pacer.waits == {"ref": 1, "est": 1} and not pacer.given_up   # one wait per step
    pacer.stepped("setpoint", 0.7)
    pacer.setpoint(4 * STEP)
    # A repeated (or older) stamp is no progress.
    pacer.follower("ref", 2 * STEP, 0.71)
    pacer.follower("ref", STEP, 0.71)
    assert pacer.due(0.72) is None and pacer.newest("ref") == 2 * STEP


def test_pacer_gives_up_on_a_silent_follower_until_it_advances():
    pacer = _ready_pacer(follower_lag_steps=0, follower_timeout_s=1.0)
    for name in ("ref", "est"):
        pacer.follower(name, -STEP, 0.0)
        pacer.follower(name, 0, 0.0)
    pacer.stepped("setpoint", 5.0)     # the plant itself stood still for 5 s before this step
    pacer.setpoint(STEP)
    pacer.follower("est", STEP, 5.1)
    # "ref" last advanced 5 s ago, but the wait only began now: it gets its full second.
    assert pacer.due(5.2) is None
    assert pacer.due(6.1) is None
    assert pacer.due(6.25) == "setpoint"
    assert pacer.given_up == {"ref": 1}
    assert pacer.take_given_up() == ["ref"] and pacer.take_given_up() == []   # once
    pacer.stepped("setpoint", 6.25)
    # Given up: the next steps do not wait for it (each would cost a second otherwise).
    pacer.setpoint(2 * STEP)
    pacer.follower("est", 2 * STEP, 6.26)
    assert pacer.due(6.26) == "setpoint"
    pacer.stepped("setpoint", 6.26)
    # It advances again (still behind): waited for again, and given up again only after a
    # second without progress.
    pacer.follower("ref", STEP, 6.3)
    pacer.setpoint(3 * STEP)
    pacer.follower("est", 3 * STEP, 6.3)
    assert pacer.due(6.3) is None
    pacer.follower("ref", 3 * STEP, 6.4)
    assert pacer.due(6.4) == "setpoint" and pacer.given_up == {"ref": 1}


def test_pacer_allows_a_slower_follower_its_own_period():
    """A follower at 10 Hz (5 steps) with a lag of 1 step: between its ticks it trails by
    up to 5 steps and is not waited for (it could not tick before the plant steps)."""
    pacer = LockstepPacer(STEP, watchdog_s=0.2, followers=("slow",), follower_lag_steps=1)
    pacer.start(0.0)
    pacer.follower("slow", -5 * STEP, 0.0)
    # The pacer's clock is passed in: here the test's own, a millisecond per step.
    now = 0.0
    for k in range(30):
        if k % 5 == 0:
            pacer.follower("slow", k * STEP, now)
        pacer.setpoint(k * STEP)
        assert pacer.due(now) == "setpoint", k
        pacer.stepped("setpoint", now)
        now += 0.001
    assert not pacer.waits
    # Without its tick at 30 steps it is waited for.
    pacer.setpoint(31 * STEP)
    pacer.stepped("setpoint", now)
    pacer.setpoint(32 * STEP)
    assert pacer.due(now) is None and pacer.waits == {"slow": 1}


@pytest.mark.parametrize("kw, match", [
    ({"follower_lag_steps": -1}, "follower_lag_steps"),
    ({"follower_timeout_s": 0.0}, "follower_timeout_s"),
    ({"followers": ("a", "a")}, "repeated"),
])
def test_pacer_refuses_bad_follower_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        LockstepPacer(STEP, 0.2, **kw)
    with pytest.raises(KeyError, match="not one of"):
        LockstepPacer(STEP, 0.2, followers=("a",)).follower("b", 0, 0.0)
