"""target_estimator in a private context on sim time (the test's /clock, 10 ms steps): the
velocity of a constant-velocity platform, detected -> false after lost_timeout, the
measurement time carried for the age, bad input and bad parameters."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import SIM_TIME, SimClock, private_context, spin_until
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool

from mpc_landing.core.flight.config import config_dir
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import pipeline_qos
from mpc_landing.nodes.target_estimator import TargetEstimatorNode

PARAMS = str(config_dir() / "target_estimator.yaml")
DT = 0.01                         # sim time per test step [s]
P0, V = np.array([0.4, -0.2, 0.3]), np.array([0.5, -0.3, 0.0])


class Rig:
    """The estimator on sim time plus a helper that plays the camera, records the target
    topics and owns the /clock."""

    def __init__(self, ctx):
        self.node = TargetEstimatorNode(context=ctx, parameter_overrides=SIM_TIME)
        self.helper = h = rclpy.create_node("test_helper", context=ctx)
        qos = pipeline_qos()
        self.pub = h.create_publisher(PoseStamped, "platform/pose", qos)
        self.pose, self.twist, self.accel, self.last = [], [], [], []
        self.detected = []                       # (sim time at receipt [s], value)
        h.create_subscription(PoseStamped, "target/pose", self.pose.append, qos)
        h.create_subscription(TwistStamped, "target/twist", self.twist.append, qos)
        h.create_subscription(AccelStamped, "target/accel", self.accel.append, qos)
        h.create_subscription(TimeReference, "target/last_measurement", self.last.append, qos)
        h.create_subscription(Bool, "target/detected",
                              lambda m: self.detected.append((self.now(), m.data)), qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.camera_on = True
        self.sent: list[float] = []              # stamps of the published measurements [s]
        self._t0 = None
        self.clock = SimClock(self.ex, h, [self.node])

    def now(self) -> float:
        """Sim time [s] (the node's clock, which follows the test's /clock)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def feed(self, t):
        """The 50 Hz camera: a measurement stamped ``t`` every other step, on the odd 10 ms
        (between the node's ticks)."""
        if self.clock.steps % 2 == 1 and self.camera_on:
            t_ns = self.clock.t_ns
            self._t0 = t if self._t0 is None else self._t0
            msg = PoseStamped()
            msg.header.stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
            msg.header.frame_id = "map"
            p = self.truth(t)
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
            msg.pose.orientation.w = 1.0
            self.pub.publish(msg)
            self.sent.append(conv.stamp_to_sec(msg.header.stamp))

    def truth(self, t):
        return P0 + V * (t - self._t0)

    def run(self, seconds, until=None, camera=True):
        """Step for ``seconds`` [s] of sim time or until ``until()``."""
        return self.clock.run(seconds, DT, before=self.feed if camera else None, until=until)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()


def test_constant_velocity_platform_gives_its_velocity():
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            rig.run(2.0)
            assert len(rig.sent) == 100 and rig.node.estimator.accepted == len(rig.sent)
            assert rig.node.counts["published"] == 2.0 / 0.02 + 1     # every tick, t0 too
            assert rig.node.estimator.rejected_gate == 0
            # The last half second: velocity within 2 cm/s, position (predicted to the
            # tick) within 1 cm, acceleration near zero.
            recent = [m for m in rig.twist
                      if conv.stamp_to_sec(m.header.stamp) > rig.sent[-1] - 0.5]
            assert len(recent) >= 20
            for m in recent:
                np.testing.assert_allclose(conv.twist_from_msg(m).linear, V, atol=0.02)
            for m in rig.pose[-20:]:
                s = conv.pose_from_msg(m)
                np.testing.assert_allclose(s.position, rig.truth(s.t), atol=0.01)
                assert m.header.frame_id == "map"
            assert np.linalg.norm(conv.accel_from_msg(rig.accel[-1])) < 0.1
            assert [d for _, d in rig.detected[-20:]] == [True] * 20
            # The measurement time for the age: the same stamp as the pose, time_ref a
            # measurement that was sent, less than two camera periods before the tick.
            last = rig.last[-1]
            assert last.source == "platform/pose"
            t_ref, t_est = conv.stamp_to_sec(last.time_ref), conv.stamp_to_sec(last.header.stamp)
            assert min(abs(t_ref - t) for t in rig.sent) < 1e-6
            assert 0.0 <= t_est - t_ref < 0.04
            assert any(m.header.stamp == last.header.stamp for m in rig.pose)
        finally:
            rig.close()


def test_detected_goes_false_after_lost_timeout():
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            lost_timeout = rig.node.cfg.lost_timeout
            assert lost_timeout == 0.5
            assert rig.run(2.0, until=lambda: len(rig.detected) > 30 and rig.detected[-1][1])
            rig.run(0.3)
            rig.camera_on = False
            t_last = rig.sent[-1]
            n = len(rig.detected)
            assert rig.run(2.0, until=lambda: not rig.detected[-1][1])
            t_false = next(t for t, d in rig.detected[n:] if not d)
            # Still detected until lost_timeout has passed, false within a tick or two after.
            assert lost_timeout < t_false - t_last < lost_timeout + 0.1
            assert all(d for t, d in rig.detected[n:] if t < t_last + lost_timeout)
            # The measurement time stays the last measurement's; the age grows with the ticks.
            gap = [m for m in rig.last if conv.stamp_to_sec(m.header.stamp) > t_last + 0.05]
            assert len(gap) >= 20
            assert all(abs(conv.stamp_to_sec(m.time_ref) - t_last) < 1e-6 for m in gap)
            assert rig.node.estimator.accepted == len(rig.sent)
        finally:
            rig.close()


def test_nan_measurement_is_rejected_and_counted():
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            msg = PoseStamped()
            msg.header.stamp = conv.ns_to_stamp(rig.clock.t_ns)
            msg.pose.position.x = math.nan
            msg.pose.orientation.w = 1.0
            rig.pub.publish(msg)
            rejected = rig.node.guard.rejected
            assert spin_until(rig.ex, lambda: rejected["platform_pose.non_finite"] == 1)
            assert rig.run(1.0, until=lambda: len(rig.detected) >= 5, camera=False)
            assert rig.node.estimator.accepted == 0
            assert not any(d for _, d in rig.detected) and rig.last == []   # no track, no age
        finally:
            rig.close()


def _bad_params(tmp_path, edit):
    data = yaml.safe_load(pathlib.Path(PARAMS).read_text())
    edit(data["/**/target_estimator"]["ros__parameters"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("edit,message", [
    (lambda p: p["estimator"].__setitem__("method", "magic"), "estimator.method"),
    (lambda p: p["estimator"].__setitem__("lost_timeout", -0.5), "estimator.lost_timeout"),
    (lambda p: p.__setitem__("rate_hz", 0.0), "rate_hz"),
])
def test_bad_params_fail_at_startup_naming_the_parameter(tmp_path, edit, message):
    with private_context(["--ros-args", "--params-file", _bad_params(tmp_path, edit)]) as ctx:
        with pytest.raises(StartupError, match=message):
            TargetEstimatorNode(context=ctx)


def test_ros2_run_executable_is_installed_and_refuses_bad_params(tmp_path):
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / "target_estimator"
    assert exe.exists(), "package not installed into this environment (scripts/setup_env.sh)"
    bad = _bad_params(tmp_path, lambda p: p["estimator"].__setitem__("gate", 0.5))
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", bad], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "estimator.gate" in proc.stderr + proc.stdout
