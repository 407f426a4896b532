"""mpc_controller in a private context on sim time (the test's /clock, one 20 ms step per
tick): paired setpoints equal the core's, stale input gives the level failsafe descent,
bad parameters refuse to start naming the parameter."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import (
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import SIM_TIME, SimClock, private_context, spin_ready, spin_until
from std_msgs.msg import Bool, String

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.flight.mpc import PositionMPC, load_settings
from mpc_landing.core.flight.types import (
    PoseSample,
    Reference,
    TwistSample,
    VehicleState,
)
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.mpc_controller import MpcController
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import diagnostics_qos, latched_qos, pipeline_qos

PARAMS = str(config_dir() / "mpc_controller.yaml")
POS, REF = np.array([0.2, -0.1, 0.8]), np.array([0.5, 0.3, 1.0])
YAW = 0.4
DT = 0.02                      # sim time per test step [s] = one controller tick (50 Hz)


class Rig:
    """The controller on sim time plus a helper node that feeds it, records its output and
    owns the /clock."""

    def __init__(self, ctx):
        self.node = MpcController(context=ctx, parameter_overrides=SIM_TIME)
        self.helper = rclpy.create_node("test_helper", context=ctx)
        qos = pipeline_qos()
        h = self.helper
        self.pub_pose = h.create_publisher(PoseStamped, "uav/pose", qos)
        self.pub_twist = h.create_publisher(TwistStamped, "uav/twist", qos)
        self.pub_rpose = h.create_publisher(PoseStamped, "guidance/reference/pose", qos)
        self.pub_rtwist = h.create_publisher(TwistStamped, "guidance/reference/twist", qos)
        self.pub_arm = h.create_publisher(Bool, "guidance/arm", latched_qos())
        self.att, self.thr = [], []
        h.create_subscription(QuaternionStamped, "mpc/attitude_setpoint", self.att.append, qos)
        h.create_subscription(Vector3Stamped, "mpc/thrust_setpoint", self.thr.append, qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.send_pose = True
        self.clock = SimClock(self.ex, h, [self.node])
        self.ref = REF
        # Mocap noise [m] after the first pose: a real stream never repeats a pose in flight.
        self.noise = 0.0
        self._rng = np.random.default_rng(0)
        self._k = 0
        self.trust = []
        h.create_subscription(String, "mpc/state_trust", lambda m: self.trust.append(
            conv.trust_from_msg(m)), latched_qos())

    def now(self):
        return self.clock.t

    def feed(self, t):
        """Each step, before the tick at ``t``: reference and state stamped ``t``, the
        reference first (the controller steps when the state is complete: trigger state)."""
        q = frames.quat_from_euler(0.0, 0.0, YAW)
        self.pub_rpose.publish(conv.pose_to_msg(PoseSample(t, self.ref, q), "map"))
        self.pub_rtwist.publish(conv.twist_to_msg(TwistSample(t, np.zeros(3)), "map"))
        spin_ready(self.ex)
        if self.send_pose:
            p = POS + (self._rng.normal(0.0, self.noise, 3) if self._k and self.noise else 0.0)
            self._k += 1
            self.pub_pose.publish(conv.pose_to_msg(PoseSample(t, p, q), "map"))
        self.pub_twist.publish(conv.twist_to_msg(TwistSample(t, np.zeros(3)), "map"))

    def run(self, seconds, until=None):
        """Step for ``seconds`` [s] of sim time or until ``until()``."""
        return self.clock.run(seconds, DT, before=self.feed, until=until)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()


def test_paired_setpoints_equal_the_core():
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            rig.pub_arm.publish(Bool(data=True))
            assert rig.run(1.0, until=lambda: len(rig.att) >= 3 and len(rig.thr) >= 3)
            assert len(rig.att) == len(rig.thr) == rig.clock.steps      # one per tick
            for a, b in zip(rig.att, rig.thr):
                assert a.header.stamp == b.header.stamp
            # The first command after arming, recomputed by the core from the same inputs.
            core = PositionMPC(load_settings("default"))
            t = conv.stamp_to_sec(rig.att[0].header.stamp)
            q = frames.quat_from_euler(0.0, 0.0, YAW)
            cmd = core.step(t, VehicleState(t, POS, np.zeros(3), q), Reference(t, REF, yaw=YAW))
            np.testing.assert_allclose(conv.quat_from_msg(rig.att[0].quaternion), cmd.orientation,
                                       atol=1e-9)
            assert rig.thr[0].vector.z == pytest.approx(cmd.thrust, abs=1e-9)
            assert rig.att[0].header.frame_id == "map"
        finally:
            rig.close()


def test_stale_pose_flies_the_level_failsafe_descent_and_disarm_silences():
    """Stale UAV state: the stream goes on, level at the held yaw (the old tilt is not
    flown on), mpc/state_trust says why; the state back and consistent: the MPC again."""
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        rig.ref, rig.noise = POS, 2e-4           # hovering where it is, with mocap noise
        try:
            rig.pub_arm.publish(Bool(data=True))
            assert rig.run(1.0, until=lambda: len(rig.att) >= 5)
            assert rig.node.safe.action.value == "NOMINAL"
            rig.send_pose = False
            assert rig.run(2.0, until=lambda: rig.node.safe.action.value == "BLIND_DESCENT")
            n = len(rig.att)
            rig.run(0.3)
            assert len(rig.att) == n + round(0.3 / DT)   # setpoints go on, every tick
            q = conv.quat_from_msg(rig.att[-1].quaternion)
            roll, pitch, yaw = frames.euler_from_quat(q)
            assert abs(roll) < 1e-6 and abs(pitch) < 1e-6 and yaw == pytest.approx(YAW, abs=1e-6)
            assert 0.25 <= rig.thr[-1].vector.z <= 1.0
            assert rig.trust[-1].level.value == "NONE" and "stale" in rig.trust[-1].reason
            rig.send_pose = True
            assert rig.run(5.0, until=lambda: rig.node.safe.action.value == "NOMINAL")
            assert rig.run(2.0, until=lambda: rig.trust[-1].level.value == "TRUSTED")
            assert "consistent again" in rig.trust[-1].reason
            rig.pub_arm.publish(Bool(data=False))
            assert spin_until(rig.ex, lambda: not rig.node._armed)      # no time needed
            n = len(rig.att)
            rig.run(0.3)
            assert len(rig.att) == n
        finally:
            rig.close()


def test_nan_pose_is_rejected_and_counted():
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            msg = conv.pose_to_msg(PoseSample(rig.now(), np.array([np.nan, 0.0, 1.0])), "map")
            rig.pub_pose.publish(msg)
            assert spin_until(rig.ex, lambda: rig.node.guard.rejected["uav_pose.non_finite"] == 1)
            assert rig.node._pose is None
        finally:
            rig.close()


def _bad_params(tmp_path, edit):
    data = yaml.safe_load(pathlib.Path(PARAMS).read_text())
    edit(data["/**/mpc_controller"]["ros__parameters"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("edit,message", [
    (lambda p: p["mpc"].__setitem__("w_du", [0.8, -30.0, 30.0, 0.1]), r"mpc.w_du\[1\]"),
    (lambda p: p.__setitem__("stale_timeout_s", 99.0), "stale_timeout_s"),
    (lambda p: p["mpc"].__setitem__("n_p", 5), "mpc.n_p"),
    (lambda p: p["mpc"].__setitem__("hover_thrust", 2.0), "mpc.hover_thrust"),
])
def test_bad_params_file_fails_at_startup_naming_the_parameter(tmp_path, edit, message):
    with private_context(["--ros-args", "--params-file", _bad_params(tmp_path, edit)]) as ctx:
        with pytest.raises(StartupError, match=message):
            MpcController(context=ctx)


def test_ros2_run_executable_refuses_bad_params(tmp_path):
    """The installed `lib/mpc_landing/mpc_controller` (what ros2 run executes) exits 2."""
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / "mpc_controller"
    assert exe.exists(), "package not installed into this environment (pip install .)"
    bad = _bad_params(tmp_path, lambda p: p["mpc"].__setitem__("w_y", [8.0, 8.0, -1.0, 2.0, 2.0, 2.0]))
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", bad], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "mpc.w_y[2]" in proc.stderr + proc.stdout


def test_diagnostics_levels_on_the_global_topic():
    """OK while it controls; ERROR when armed and every tick since the last report was
    skipped; WARN for the report that saw skips among published ticks; OK again after."""
    with private_context(["--ros-args", "--params-file", PARAMS,
                          "-p", "diagnostics_period_s:=0.2"]) as ctx:
        rig = Rig(ctx)
        # Hovering where it is, with mocap noise: a noise-free repeated pose in flight is a
        # frozen stream for the state monitor (an untrusted state is ERROR too).
        rig.ref, rig.noise = POS, 2e-4
        diag = []
        rig.helper.create_subscription(DiagnosticArray, "/diagnostics", diag.append,
                                       diagnostics_qos())
        try:
            def levels():
                return [st.level for m in diag for st in m.status
                        if st.name == "mpc_controller: mpc"]
            rig.pub_arm.publish(Bool(data=True))
            rig.run(0.6)
            assert levels() and levels()[-1] == DiagnosticStatus.OK
            assert all(st.hardware_id == "mpc_landing" for m in diag for st in m.status)
            n = len(levels())
            rig.send_pose = False
            rig.run(0.6)                      # stale after 0.1 s: >= 2 reports all skipped
            assert DiagnosticStatus.ERROR in levels()[n:]
            assert levels()[-1] == DiagnosticStatus.ERROR
            rig.send_pose = True
            rig.run(0.6)
            assert levels()[-1] == DiagnosticStatus.OK
        finally:
            rig.close()


def test_state_trigger_steps_once_per_new_state_and_the_timer_covers_a_stall():
    """trigger state: the setpoint leaves in the callback that completes the state (no tick
    needed), stamped with it; on sim time a state stamped ahead of the clock (the lockstep
    plant publishes its samples before its /clock) waits for the clock, then steps at once;
    a repeated stamp or one closer than 0.8 period is not a new step; when states stop, the
    timer's ticks carry the failsafe."""
    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        try:
            rig.pub_arm.publish(Bool(data=True))
            assert rig.run(0.2, until=lambda: len(rig.att) >= 3)
            n, steps = len(rig.att), dict(rig.node.counts)
            t = rig.clock.t + DT             # the next sample, before the clock moves
            rig.feed(t)
            spin_ready(rig.ex)
            assert len(rig.att) == n                 # it waits for its time
            assert rig.node.counts["state_waited_for_clock"] == \
                steps.get("state_waited_for_clock", 0) + 1
            rig.clock.step(DT)                       # /clock reaches the sample: no tick due
            assert len(rig.att) == n + 1
            origin = rig.att[-1].header.stamp
            assert conv.stamp_to_sec(origin) == pytest.approx(t, abs=1e-9)
            assert rig.node.counts["steps_state"] == steps["steps_state"] + 1
            assert rig.node.counts["steps_timer"] == steps.get("steps_timer", 0)
            assert rig.node._timer.is_canceled()     # no timer wake-ups while states flow
            rig.feed(t + 0.01)                       # 0.5 period later: decimated
            spin_ready(rig.ex)
            assert len(rig.att) == n + 1 and rig.node.counts["state_decimated"] >= 1
            rig.send_pose = False                    # the state stops: the timer steps
            assert rig.run(2.0, until=lambda: rig.node.safe.action.value == "BLIND_DESCENT")
            timer0, n2 = rig.node.counts["steps_timer"], len(rig.att)
            rig.run(0.2)
            assert rig.node.counts["steps_timer"] - timer0 == 10   # every tick
            assert rig.node.counts["state_watchdog"] == 1 and not rig.node._timer.is_canceled()
            assert len(rig.att) == n2 + 10           # the failsafe streams on the timer
        finally:
            rig.close()


def test_the_guidance_tilt_bound_reaches_the_setpoint():
    """guidance/reference/tilt_max (the pad kept in view) bounds the setpoint's tilt; 0 lifts
    the bound; an out-of-range value is rejected and counted."""
    from std_msgs.msg import Float64

    with private_context(["--ros-args", "--params-file", PARAMS]) as ctx:
        rig = Rig(ctx)
        rig.ref = POS + np.array([3.0, 0.0, 0.0])          # far: the MPC wants a big tilt
        pub_tilt = rig.helper.create_publisher(Float64, "guidance/reference/tilt_max",
                                               pipeline_qos())
        bound = [0.1]
        feed = rig.feed

        def feed_with_tilt(t):
            pub_tilt.publish(Float64(data=bound[0]))
            feed(t)

        rig.feed = feed_with_tilt
        try:
            rig.pub_arm.publish(Bool(data=True))
            assert rig.run(1.0, until=lambda: len(rig.att) >= 10)

            def tilt(msg):
                r, p, _ = frames.euler_from_quat(conv.quat_from_msg(msg.quaternion))
                return math.acos(math.cos(r) * math.cos(p))

            assert max(tilt(m) for m in rig.att[2:]) <= 0.1 + 1e-6
            bound[0] = 0.0
            n = len(rig.att)
            rig.run(0.4)
            assert max(tilt(m) for m in rig.att[n + 2:]) > 0.2
            bound[0] = 2.0                                  # > pi/2: refused
            rig.run(0.1)
            assert rig.node.guard.rejected["reference_tilt_max.out_of_range"] >= 1
        finally:
            rig.close()
