"""sim_plant in a private context: the watchdog paces an idle lockstep plant and the mocap
comes at the scenario's rate of sim time; a responding controller drives it one step per
setpoint, faster than real time, with no watchdog step; half and non-finite setpoints never
reach the plant; disarm stops the motors (real-time mode); in MAVLink mode px4_bridge flies it through the
plant's PX4-like peer and offboard loss ends in AUTO.LAND on the ground; bad parameters
refuse to start.
Plus the pure pairing/pacing helpers of core/sim/lockstep.py."""

import json
import math
import pathlib
import socket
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
from ros_helpers import private_context, spin_until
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
        h.create_subscription(DiagnosticArray, "sim_plant/diagnostics", self.diag.append, qos)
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
            wall0 = time.monotonic()
            assert spin_until(rig.ex, lambda: rig.sim_s() >= 2.0 and rig.clock
                              and rig.clock[-1] >= 2.0, 10.0, step_s=0.002)
            wall = time.monotonic() - wall0
            steps = rig.node.pacer.steps
            n = steps["watchdog"]
            assert set(steps) == {"watchdog"}                    # nobody sent a setpoint
            assert rig.node.sim_time_ns == n * 20_000_000        # N watchdog periods = N steps
            assert 0.3 * wall / 0.01 <= n <= wall / 0.01 + 1     # about one step per 10 ms
            assert rig.clock[-1] == pytest.approx(n * 0.02, abs=1e-9)
            # Mocap at the scenario's 100 Hz of *sim* time, stamped on its grid.
            rate = rig.node.scenario.mocap.rate_hz
            for poses in (rig.mocap_uav, rig.mocap_pad):
                stamps = sorted({conv.stamp_to_ns(m.header.stamp) for m in poses})
                in_1s = [s for s in stamps if 500_000_000 <= s < 1_500_000_000]
                assert abs(len(in_1s) - rate) <= 1, len(in_1s)
                assert all(s % 10_000_000 == 0 for s in in_1s)
            assert rig.mocap_uav[0].header.frame_id == "mocap"
            # Ground truth at 50 Hz of sim time: one per step, on the ground, at rest.
            assert len({conv.stamp_to_ns(m.header.stamp) for m in rig.truth}) >= n - 2
            assert rig.truth[-1].pose.position.z == pytest.approx(rig.node.scenario.plant.gear_height)
        finally:
            rig.close()


def test_lockstep_steps_once_per_setpoint_faster_than_real_time_and_hovers(tmp_path):
    with private_context(_params(tmp_path, scenario=_hover_scenario(tmp_path))) as ctx:
        rig = Rig(ctx, answer=hover_answer)
        try:
            assert spin_until(rig.ex, lambda: rig.node.counts["setpoints_applied"] >= 1, 5.0,
                              step_s=0.001)
            start_watchdog = rig.node.pacer.steps["watchdog"]
            start_sim, wall0 = rig.sim_s(), time.monotonic()
            assert spin_until(rig.ex, lambda: rig.sim_s() >= start_sim + 2.0, 10.0, step_s=0.001)
            wall = time.monotonic() - wall0
            speed = (rig.sim_s() - start_sim) / wall
            print(f"lockstep with a responding controller: {speed:.1f} sim s per wall s")
            assert wall < 2.0                                    # faster than real time
            node = rig.node
            assert node.pacer.steps["watchdog"] == start_watchdog   # never waited it out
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
            assert spin_until(rig.ex, lambda: rig.sim_s() >= 0.5, 10.0, step_s=0.002)
            node = rig.node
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
            assert spin_until(rig.ex, lambda: node.rejected["invalid_orientation"] == 1, 5.0)
            assert node.counts["setpoints_applied"] == 0 and node.sim.truth().sent == 0
            rig.diag.clear()
            assert spin_until(rig.ex, lambda: rig.diag, 5.0)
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
            wall0 = time.monotonic()
            spin_until(rig.ex, lambda: False, 0.3)
            truth = rig.node.sim.truth()
            assert truth.armed and np.all(truth.uav.motor_speeds > 100.0)
            rig.pub_arm.publish(Bool(data=False))
            assert spin_until(rig.ex, lambda: not rig.node.sim.truth().armed, 5.0)
            # Motors off: it falls to the ground, and the touchdown is published once.
            assert spin_until(rig.ex, lambda: rig.touchdowns, 5.0)
            truth = rig.node.sim.truth()
            assert not truth.armed and np.all(truth.uav.motor_speeds < 1.0)
            assert rig.truth[-1].pose.position.z < z0 - 0.2
            td = rig.touchdowns[0]
            assert td["index"] == 1 and td["surface"] == "ground"
            assert td["relative_velocity"][2] < -0.5 and td["t"] <= rig.sim_s()
            assert td["position"][2] == pytest.approx(truth.uav.position[2], abs=0.01)
            # Real time: sim time follows the wall clock (a loaded machine may lag; the timer
            # may already have stepped while the rig was being built, before wall0).
            wall = time.monotonic() - wall0
            assert 0.5 * wall <= rig.sim_s() <= wall + 0.1
            assert set(rig.node.pacer.steps) == {"timer"}
        finally:
            rig.close()


def test_real_time_without_clock_stamps_on_the_wall_clock(tmp_path):
    with private_context(_params(tmp_path, mode="realtime", publish_clock=False)) as ctx:
        rig = Rig(ctx)
        try:
            assert spin_until(rig.ex, lambda: len(rig.mocap_uav) >= 5, 5.0)
            assert not rig.clock                                   # no /clock at all
            stamp = conv.stamp_to_sec(rig.mocap_uav[-1].header.stamp)
            assert abs(stamp - time.time()) < 0.5
        finally:
            rig.close()


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def test_mavlink_mode_flies_through_px4_bridge_and_auto_lands_on_offboard_loss(tmp_path):
    """sim_plant (link mavlink, lockstep) + px4_bridge in one executor. The helper and the
    bridge are on the wall clock (no use_sim_time): the helper stamps its paired hover
    setpoints with its own wall clock, which is what the bridge's freshness check compares
    against; the plant ignores the stamps in this mode (the peer is the input)."""
    listen, send = _free_port(), _free_port()
    args = _params(tmp_path, scenario=_hover_scenario(tmp_path), link="mavlink",
                   mavlink_listen_port=listen, mavlink_send_port=send)
    with private_context(args) as ctx:
        rig = Rig(ctx)
        bridge = Px4Bridge(context=ctx, parameter_overrides=[
            Parameter("url", value=f"udpin:127.0.0.1:{send}")])
        rig.ex.add_node(bridge)
        peer, node = rig.node.peer, rig.node
        streaming, last = [True], [0.0]

        def between():
            if streaming[0] and time.monotonic() - last[0] >= 0.02:
                last[0] = time.monotonic()
                t = rig.helper.get_clock().now().nanoseconds * 1e-9
                att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, LEVEL, 0.5), "map")
                rig.pub_att.publish(att)
                rig.pub_thr.publish(thr)

        try:
            assert all(name not in ("mpc/attitude_setpoint", "guidance/arm")
                       for name, _ in node.get_subscriber_names_and_types_by_node(
                           "sim_plant", node.get_namespace()))
            rig.pub_arm.publish(Bool(data=True))
            wall0 = time.monotonic()
            assert spin_until(rig.ex, lambda: peer.armed and node.sim.truth().armed
                              and node.counts["setpoints_applied"] > 0, 15.0, step_s=0.002,
                              between=between), (peer.events, bridge.session.counts)
            print(f"mavlink: OFFBOARD + armed after {time.monotonic() - wall0:.2f} s wall")
            assert peer.mode == "OFFBOARD"
            rig.truth.clear()
            sim0, wall1 = rig.sim_s(), time.monotonic()
            assert spin_until(rig.ex, lambda: rig.sim_s() >= sim0 + 2.0, 10.0, step_s=0.002,
                              between=between)
            speed = (rig.sim_s() - sim0) / (time.monotonic() - wall1)
            print(f"mavlink lockstep: {speed:.2f} sim s per wall s")
            z = np.array([m.pose.position.z for m in rig.truth])
            assert len(z) >= 50 and np.max(np.abs(z - HOVER_Z)) < 0.05, (z.min(), z.max())
            assert node.pacer.steps["setpoint"] > 50
            # Setpoints stop: > 1 s later the peer switches to AUTO.LAND and lands it.
            streaming[0] = False
            t_stop = time.monotonic()
            assert spin_until(rig.ex, lambda: peer.mode == "AUTO.LAND", 5.0, step_s=0.002)
            assert time.monotonic() - t_stop > 1.0
            assert peer.armed and node.sim.truth().armed
            assert spin_until(rig.ex, lambda: not peer.armed and not node.sim.truth().armed,
                              20.0, step_s=0.002), (peer.events, node.sim.truth().uav.position)
            print(f"mavlink: landed and disarmed {time.monotonic() - t_stop:.2f} s after the "
                  f"setpoints stopped")
            # Motors spin down with their lag (watchdog steps now: nobody streams).
            assert spin_until(rig.ex, lambda: np.all(node.sim.truth().uav.motor_speeds < 1.0),
                              10.0, step_s=0.002)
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
    with private_context(_params(tmp_path, **changes)) as ctx:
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
