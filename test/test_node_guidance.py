"""guidance in a private context on sim time (the test's /clock, 10 ms steps): take-off with
autostart, latched mode/arm, tracking a detected target, stale input, the start service, the
target wire format, bad parameters."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import HANG_S, SIM_TIME, SimClock, private_context, spin_until
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.flight.types import PoseSample, TargetEstimate, TwistSample
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.guidance import GuidanceNode
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import latched_qos, pipeline_qos

PARAMS = str(config_dir() / "guidance.yaml")
YAW = 0.4
DT = 0.01                      # sim time per test step [s]: the UAV state's 100 Hz
TICKS_PER_S = 50               # the node's rate_hz


def _args(*extra):
    return ["--ros-args", "--params-file", PARAMS, *extra]


class Rig:
    """The guidance on sim time plus a helper that plays mocap_bridge and target_estimator
    and owns the /clock."""

    def __init__(self, ctx):
        self.node = GuidanceNode(context=ctx, parameter_overrides=SIM_TIME)
        self.helper = h = rclpy.create_node("test_helper", context=ctx)
        qos, latched = pipeline_qos(), latched_qos()
        self.pub_pose = h.create_publisher(PoseStamped, "uav/pose", qos)
        self.pub_twist = h.create_publisher(TwistStamped, "uav/twist", qos)
        self.pub_target = [h.create_publisher(TwistStamped if k == "twist" else
                                              AccelStamped if k == "accel" else PoseStamped,
                                              f"target/{k}", qos)
                           for k in ("pose", "twist", "accel")]
        self.pub_last = h.create_publisher(TimeReference, "target/last_measurement", qos)
        self.pub_detected = h.create_publisher(Bool, "target/detected", qos)
        self.pub_thrust = h.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", qos)
        self.ref_pose, self.ref_twist, self.ref_accel = [], [], []
        self.modes, self.arm, self.status = [], [], []
        h.create_subscription(PoseStamped, "guidance/reference/pose", self.ref_pose.append, qos)
        h.create_subscription(TwistStamped, "guidance/reference/twist", self.ref_twist.append, qos)
        h.create_subscription(AccelStamped, "guidance/reference/accel", self.ref_accel.append, qos)
        h.create_subscription(String, "guidance/mode", lambda m: self.modes.append(m.data), latched)
        h.create_subscription(Bool, "guidance/arm", lambda m: self.arm.append(m.data), latched)
        h.create_subscription(String, "guidance/status", lambda m: self.status.append(m.data),
                              latched)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.uav = np.array([0.3, -0.2, 0.05])
        self.send_pose = True
        self.target = None             # t -> TargetEstimate, or None: nothing detected
        self.estimator_up = True       # False: the estimator is silent (no target/detected)
        self.controller = True         # plays mpc_controller: hover thrust while armed
        self.sent_targets: list[TargetEstimate] = []
        self.clock = SimClock(self.ex, h, [self.node])

    def now(self):
        return self.clock.t

    def feed(self, t):
        """Each step: the UAV state stamped ``t`` (100 Hz); every other step the target
        (50 Hz, on the odd 10 ms, between the node's ticks), as the real publishers would."""
        if self.send_pose:
            q = frames.quat_from_euler(0.0, 0.0, YAW)
            self.pub_pose.publish(conv.pose_to_msg(PoseSample(t, self.uav, q), "map"))
            self.pub_twist.publish(conv.twist_to_msg(TwistSample(t, np.zeros(3)), "map"))
        if self.controller and self.arm[-1:] == [True]:
            thr = Vector3Stamped()
            thr.header.stamp = conv.sec_to_stamp(t)
            thr.vector.z = 0.5
            self.pub_thrust.publish(thr)
        if self.clock.steps % 2 == 1 and self.estimator_up and self.target is None:
            self.pub_detected.publish(Bool(data=False))
        if self.clock.steps % 2 == 1 and self.estimator_up and self.target is not None:
            est = self.target(t)
            *stamped, detected, last = conv.target_to_msgs(est, "map")
            self.pub_detected.publish(detected)
            if last is not None:
                self.pub_last.publish(last)
            for pub, msg in zip(self.pub_target, stamped):
                pub.publish(msg)
            self.sent_targets.append(est)

    def run(self, seconds, until=None):
        """Step for ``seconds`` [s] of sim time or until ``until()``."""
        return self.clock.run(seconds, DT, before=self.feed, until=until)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()


def test_autostart_takes_off_arms_and_climbs_toward_z_track():
    # The helper feeds on the wall clock between spins: under load a gap over 0.1 s would be
    # a (correct) failsafe, not what this test is about.
    with private_context(_args("-p", "stale_timeout_s:=0.5")) as ctx:
        rig = Rig(ctx)
        try:
            z_track, vz = rig.node.cfg.z_track, rig.node.cfg.vz_track
            assert (z_track, vz) == (2.0, 0.5)
            # On sim time no steady wait (the lockstep plant waits for the pipeline): the
            # take-off comes at the first tick with a fresh state and the estimator heard.
            assert rig.node.params["autostart_steady_s"] == 1.0
            assert rig.node._autostart.steady_s == 0.0
            assert rig.run(3.0, until=lambda: rig.modes[-1:] == ["TAKEOFF"])
            tr = rig.node.guidance.transitions
            assert [(x.from_mode.value, x.to_mode.value) for x in tr] == [("IDLE", "TAKEOFF")]
            first = conv.pose_from_msg(rig.ref_pose[0]).t
            assert tr[0].t - first <= 0.05
            n0 = len(rig.ref_pose)
            assert rig.run(3.0, until=lambda: len(rig.ref_pose) >= n0 + 40)
            # Latched depth 1: IDLE is gone if TAKEOFF came before the helper matched.
            assert rig.modes in (["IDLE", "TAKEOFF"], ["TAKEOFF"])
            assert rig.arm in ([False, True], [True])
            poses = [conv.pose_from_msg(m) for m in rig.ref_pose[n0 - 1:]]
            twists = [conv.twist_from_msg(m) for m in rig.ref_twist[n0 - 1:]]
            z = np.array([p.position[2] for p in poses])
            t = np.array([p.t for p in poses])
            # z_cmd starts at the UAV's height and is slewed at vz_track: z - z0 = vz (t - t0),
            # until it is descent_lead above a vehicle that does not lift (this one stands):
            # then it waits for it.
            lead = rig.node.cfg.descent_lead
            waiting = np.array([tw.linear[2] == 0.0 for tw in twists])
            waiting[0] = False
            climbing = ~waiting
            assert np.all(np.diff(z[climbing]) > 0) and z[-1] < z_track and waiting[-1]
            np.testing.assert_allclose(z[climbing] - z[0], vz * (t[climbing] - t[0]), atol=1e-6)
            np.testing.assert_allclose(z[waiting], z[0] + lead, atol=1e-9)
            assert z[0] == pytest.approx(rig.uav[2], abs=1e-9)
            for p, tw, up in zip(poses[1:], twists[1:], climbing[1:]):
                np.testing.assert_allclose(p.position[:2], rig.uav[:2], atol=1e-12)
                np.testing.assert_allclose(tw.linear, [0.0, 0.0, vz if up else 0.0], atol=1e-12)
                assert frames.yaw_from_quat(p.orientation) == pytest.approx(YAW, abs=1e-9)
            assert all(m.header.frame_id == "map" for m in rig.ref_pose)
            for a, b, c in zip(rig.ref_pose, rig.ref_twist, rig.ref_accel):   # one stamp
                assert a.header.stamp == b.header.stamp == c.header.stamp
            assert rig.status[-1] == "climbing to z_track 2 m"

            # A subscriber created now still learns the current mode and arm state.
            late = rclpy.create_node("late_listener", context=ctx)
            got_mode, got_arm = [], []
            late.create_subscription(String, "guidance/mode", lambda m: got_mode.append(m.data),
                                     latched_qos())
            late.create_subscription(Bool, "guidance/arm", lambda m: got_arm.append(m.data),
                                     latched_qos())
            rig.ex.add_node(late)
            assert spin_until(rig.ex, lambda: got_mode and got_arm)   # no time needed
            rig.run(0.2)
            assert got_mode == ["TAKEOFF"] and got_arm == [True]   # only the current one
            rig.ex.remove_node(late)
            late.destroy_node()
        finally:
            rig.close()


def test_autostart_waits_for_the_target_estimator():
    # A graph still starting: the UAV state is steady but the estimator has not spoken
    # yet (its process joins late, and with it a discovery burst): no take-off.
    with private_context(_args()) as ctx:
        rig = Rig(ctx)
        try:
            rig.estimator_up = False
            rig.run(2.0)
            assert rig.modes[-1:] == ["IDLE"] and rig.arm[-1:] == [False]
            assert rig.node.counts["autostart_waits"] > 0
            rig.estimator_up = True
            t_up = rig.now()
            assert rig.run(1.0, until=lambda: rig.modes[-1:] == ["TAKEOFF"])
            assert rig.node.guidance.transitions[0].t - t_up <= 0.05
        finally:
            rig.close()


def test_detected_target_is_tracked_and_its_loss_sends_back_to_patrol():
    v_target = np.array([0.2, 0.0, 0.0])
    with private_context(_args()) as ctx:
        rig = Rig(ctx)
        try:
            rig.uav = np.array([0.0, 0.0, 2.0])                  # already at z_track
            t0 = rig.now()

            def target(t):
                p = np.array([1.0, 0.5, 0.3]) + v_target * (t - t0)
                return TargetEstimate(t, p, v_target, np.zeros(3), True, 0.01)
            rig.target = target
            assert rig.run(6.0, until=lambda: rig.modes[-1:] == ["TRACKING"])
            assert [tr.to_mode.value for tr in rig.node.guidance.transitions] == [
                "TAKEOFF", "PATROL", "TRACKING"]
            assert rig.modes[-2:] == ["PATROL", "TRACKING"]
            n = len(rig.ref_pose)
            rig.run(0.5)
            assert len(rig.ref_pose) - n == 0.5 * TICKS_PER_S           # one per tick
            tracked = list(zip(rig.ref_pose[n + 2:], rig.ref_twist[n + 2:]))
            sent_t = np.array([e.t for e in rig.sent_targets])
            for pm, tm in tracked:
                ref, vel = conv.pose_from_msg(pm), conv.twist_from_msg(tm)
                # The reference is the newest estimate received before the tick, at z_track.
                k = int(np.argmin(np.abs(sent_t - ref.t) + 1e9 * (sent_t > ref.t + 1e-6)))
                cand = [e for e in rig.sent_targets[max(0, k - 5):k + 1]
                        if np.allclose(e.position[:2], ref.position[:2], atol=1e-9)]
                assert cand, f"reference {ref.position} is not a recent target position"
                np.testing.assert_allclose(ref.position[:2], target(ref.t).position[:2],
                                           atol=0.2 * 0.05)
                assert ref.position[2] == pytest.approx(2.0, abs=1e-9)
                np.testing.assert_allclose(vel.linear, [0.2, 0.0, 0.0], atol=1e-12)
            assert rig.node.guidance.mode.value == "TRACKING" and rig.arm[-1] is True

            # The estimator falls silent: after target_timeout_s the estimate counts as not
            # detected, after lost_ticks the target is lost -> PATROL (search).
            rig.target = None
            rig.estimator_up = False
            assert rig.run(3.0, until=lambda: rig.modes[-1:] == ["PATROL"])
            assert rig.node.counts["target_stale"] >= 1
            assert rig.node.guidance.transitions[-1].reason.startswith("target lost in TRACKING")
        finally:
            rig.close()


def test_stale_uav_pose_stops_references_goes_failsafe_and_keeps_the_motors_on():
    with private_context(_args()) as ctx:
        rig = Rig(ctx)
        try:
            assert rig.run(3.0, until=lambda: len(rig.ref_pose) >= 10 and rig.arm[-1:] == [True])
            arm = list(rig.arm)
            rig.send_pose = False
            rig.run(0.3)                                      # > stale_timeout_s = 0.1
            n, skipped = len(rig.ref_pose), rig.node.counts["skipped_stale"]
            # stale from 0.1 s on; on sim time the node first waits sim_wait_ticks (5)
            assert skipped >= 5
            rig.run(0.4)
            assert len(rig.ref_pose) == n                     # no reference from stale state
            assert rig.node.counts["skipped_stale"] - skipped == 0.4 * TICKS_PER_S  # every tick
            assert rig.status[-1].startswith("no UAV state: stale uav/pose, uav/twist")
            # In flight: FAILSAFE_DESCEND (the controller descends on its own), motors on.
            assert rig.modes[-2:] == ["TAKEOFF", "FAILSAFE_DESCEND"] and rig.arm == arm
            assert rig.node.guidance.transitions[-1].reason.startswith("UAV state lost")
            rig.send_pose = True
            assert rig.run(2.0, until=lambda: len(rig.ref_pose) > n + 5)
            # Back, and good for failsafe_recover_time (hysteresis): hold, then land in
            # place; never back to the take-off.
            wait = rig.node.cfg.failsafe_recover_time
            assert rig.run(wait + 2.0, until=lambda: rig.modes[-1] == "FAILSAFE_HOLD")
            assert rig.arm[-1] is True
        finally:
            rig.close()


def test_without_autostart_the_start_service_takes_off():
    with private_context(_args("-p", "autostart:=false")) as ctx:
        rig = Rig(ctx)
        try:
            client = rig.helper.create_client(Trigger, "guidance/start")
            assert client.wait_for_service(timeout_sec=HANG_S)
            rig.run(0.5)
            # The tick at the start has no UAV pose yet; every later one a reference.
            assert rig.modes == ["IDLE"] and rig.arm == [False]
            assert len(rig.ref_pose) == 0.5 * TICKS_PER_S

            def call():
                future = client.call_async(Trigger.Request())
                assert spin_until(rig.ex, future.done)             # no time needed
                return future.result()
            first = call()
            assert first.success and first.message == "take-off requested"
            assert rig.run(2.0, until=lambda: rig.arm == [False, True])
            assert rig.modes == ["IDLE", "TAKEOFF"]
            second = call()
            assert not second.success and "already started" in second.message
        finally:
            rig.close()


def test_target_wire_format_carries_the_measurement_time():
    est = TargetEstimate(100.0, np.array([1.0, 2.0, 0.3]), np.array([0.5, 0.0, 0.0]),
                         np.array([0.0, 0.1, 0.0]), True, 0.25)
    pose, twist, accel, detected, last = conv.target_to_msgs(est, "map")
    assert pose.header.stamp == twist.header.stamp == accel.header.stamp == last.header.stamp
    assert conv.stamp_to_sec(last.time_ref) == pytest.approx(99.75, abs=1e-9)
    back = conv.target_from_msgs(pose, twist, accel, detected.data,
                                 conv.stamp_to_sec(last.time_ref), now=100.02)
    assert back.t == pytest.approx(100.0) and back.detected
    assert back.age == pytest.approx(0.27, abs=1e-9)          # at the consumer's tick
    np.testing.assert_allclose(back.position, est.position)
    np.testing.assert_allclose(back.velocity, est.velocity)
    np.testing.assert_allclose(back.acceleration, est.acceleration)
    # No measurement yet: no time reference, infinite age, never detected.
    *_, none = conv.target_to_msgs(TargetEstimate(5.0, np.zeros(3)), "map")
    assert none is None
    back = conv.target_from_msgs(pose, twist, accel, True, None, now=100.0)
    assert math.isinf(back.age) and not back.detected


def _bad_params(tmp_path, edit):
    data = yaml.safe_load(pathlib.Path(PARAMS).read_text())
    edit(data["/**/guidance"]["ros__parameters"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("edit,message", [
    (lambda p: p["guidance"].__setitem__("hacc_rad", -1.0), "guidance.hacc_rad"),
    (lambda p: p["guidance"].__setitem__("geofence_min", [-4.0, 5.0, -0.2]),
     "guidance.geofence_min"),
    (lambda p: p.__setitem__("stale_timeout_s", 99.0), "stale_timeout_s"),
])
def test_bad_params_fail_at_startup_naming_the_parameter(tmp_path, edit, message):
    with private_context(["--ros-args", "--params-file", _bad_params(tmp_path, edit)]) as ctx:
        with pytest.raises(StartupError, match=message):
            GuidanceNode(context=ctx)


def test_ros2_run_executable_is_installed_and_refuses_bad_params(tmp_path):
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / "guidance"
    assert exe.exists(), "package not installed into this environment (scripts/setup_env.sh)"
    bad = _bad_params(tmp_path, lambda p: p["guidance"].__setitem__("hacc_rad", -1.0))
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", bad], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "guidance.hacc_rad" in proc.stderr + proc.stdout


def test_timeouts_are_live_parameters_within_their_range():
    from rclpy.parameter import Parameter

    with private_context(_args()) as ctx:
        node = GuidanceNode(context=ctx)
        try:
            ok, = node.set_parameters([Parameter("stale_timeout_s", value=0.3)])
            assert ok.successful and node.params["stale_timeout_s"] == 0.3
            bad, = node.set_parameters([Parameter("target_timeout_s", value=10.0)])
            assert not bad.successful and node.params["target_timeout_s"] == 0.1
            frozen, = node.set_parameters([Parameter("guidance.hacc_rad", value=0.5)])
            assert not frozen.successful and node.cfg.hacc_rad == 0.2      # read-only
        finally:
            node.destroy_node()
