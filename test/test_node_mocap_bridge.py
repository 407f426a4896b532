"""mocap_bridge in a private context on sim time (the test's /clock, one 10 ms step per mocap
sample): 100 Hz mocap -> 50 Hz uav/pose equal to the core's, rejection counted and reported,
platform/pose only inside the camera cone, Y-up input."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import SIM_TIME, SimClock, private_context

from mpc_landing.core.evaluation.mission import load_node_block
from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.flight.mocap import MocapConfig, MocapProcessor
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.mocap_bridge import MocapBridge
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import pipeline_qos

PARAMS = str(config_dir() / "mocap_bridge.yaml")
DT = 0.01                       # sim time per test step [s] = the mocap's 100 Hz
FAST_DIAG = ["-p", "diagnostics_period_s:=0.2"]


def _args(*extra):
    return ["--ros-args", "--params-file", PARAMS, *extra]


def _pose_msg(t_ns: int, p, q) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    msg.header.frame_id = "mocap"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in q)
    return msg


class Rig:
    """The bridge on sim time plus a helper node that plays 100 Hz mocap, records the outputs
    and owns the /clock.

    Mocap stamps sit on a 10 ms grid shifted by 5 ms, so no sample falls on a 50 Hz output
    tick (a tie would be decided by float rounding).
    """

    def __init__(self, ctx):
        self.node = MocapBridge(context=ctx, parameter_overrides=SIM_TIME)
        self.helper = h = rclpy.create_node("test_helper", context=ctx)
        qos = pipeline_qos()
        self.pub_uav = h.create_publisher(PoseStamped, "mocap/uav/pose", qos)
        self.pub_pad = h.create_publisher(PoseStamped, "mocap/platform/pose", qos)
        self.poses, self.twists, self.platform, self.diag = [], [], [], []
        h.create_subscription(PoseStamped, "uav/pose", self.poses.append, qos)
        h.create_subscription(TwistStamped, "uav/twist", self.twists.append, qos)
        h.create_subscription(PoseStamped, "platform/pose", self.platform.append, qos)
        h.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(h)
        self.uav = None            # t [s] -> (position, quaternion) in the mocap frame
        self.pad = None
        self.sent_uav: list[PoseStamped] = []
        self.sent_pad: list[PoseStamped] = []
        self.clock = SimClock(self.ex, h, [self.node])

    def feed(self, t):
        """Each step to sim time ``t``: the sample of each body taken 5 ms before."""
        t_ns = self.clock.t_ns - 5_000_000
        for body, pub, sent in ((self.uav, self.pub_uav, self.sent_uav),
                                (self.pad, self.pub_pad, self.sent_pad)):
            if body is not None:
                msg = _pose_msg(t_ns, *body(t_ns * 1e-9))
                pub.publish(msg)
                sent.append(msg)

    def run(self, seconds):
        """Step for ``seconds`` [s] of sim time, every output received when it returns."""
        self.clock.run(seconds, DT, before=self.feed)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()


def _moving(p0, v, q=(1.0, 0.0, 0.0, 0.0), t0=None):
    """Constant-velocity body (a static one would be rejected as frozen tracking)."""
    state = {"t0": t0}

    def at(t):
        if state["t0"] is None:
            state["t0"] = t
        return np.asarray(p0) + np.asarray(v) * (t - state["t0"]), np.asarray(q)
    return at


def test_100hz_input_gives_50hz_output_equal_to_the_core():
    v = np.array([0.3, -0.2, 0.1])
    with private_context(_args()) as ctx:
        rig = Rig(ctx)
        try:
            rig.uav = _moving([0.5, 0.2, 1.0], v, frames.quat_from_euler(0.0, 0.0, 0.3))
            rig.run(1.0)
            proc = rig.node.uav_proc
            assert proc.rejected_total == 0 and proc.accepted == len(rig.sent_uav) == 100
            # The same samples through the core alone.
            core = MocapProcessor(load_node_block("mocap_bridge.yaml", "mocap", MocapConfig))
            expected = []
            for msg in rig.sent_uav:
                s = conv.pose_from_msg(msg)
                out = core.push(s.t, s.position, s.orientation).output
                if out is not None:
                    expected.append(out)
            assert len(rig.poses) == len(rig.twists) == len(expected)
            assert abs(len(expected) - len(rig.sent_uav) / 2) <= 1           # 50 Hz
            stamps = np.array([conv.stamp_to_sec(m.header.stamp) for m in rig.poses])
            np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-6)
            for pm, tm, e in zip(rig.poses, rig.twists, expected):
                got, tw = conv.pose_from_msg(pm), conv.twist_from_msg(tm)
                assert pm.header.stamp == tm.header.stamp
                assert pm.header.frame_id == "map" and tm.header.frame_id == "map"
                # Float seconds at epoch times resolve ~0.2 us; the message keeps ns.
                assert got.t == pytest.approx(e.pose.t, abs=1e-6)
                np.testing.assert_array_equal(got.position, e.pose.position)
                np.testing.assert_array_equal(got.orientation, e.pose.orientation)
                np.testing.assert_array_equal(tw.linear, e.twist.linear)
            # The filtered difference has settled on the true velocity.
            np.testing.assert_allclose(conv.twist_from_msg(rig.twists[-1]).linear, v, atol=1e-3)
        finally:
            rig.close()


def test_nan_sample_is_rejected_counted_and_reported():
    with private_context(_args(*FAST_DIAG)) as ctx:
        rig = Rig(ctx)
        try:
            good = _moving([0.0, 0.0, 1.0], [0.1, 0.0, 0.0])
            rig.uav = good
            rig.run(0.2)
            rig.uav = lambda t: (np.array([np.nan, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]))
            rig.clock.step(DT, rig.feed)
            assert math.isnan(rig.sent_uav[-1].pose.position.x)
            rig.uav = good                                       # exactly one NaN sample
            n_diag = len(rig.diag)
            rig.run(0.7)
            proc = rig.node.uav_proc
            assert proc.rejected["non_finite"] == 1 and proc.rejected_total == 1
            assert proc.accepted == len(rig.sent_uav) - 1
            assert all(math.isfinite(m.pose.position.x) for m in rig.poses)
            assert len(rig.poses) >= 0.6 * 50                                # kept flowing
            report = {kv.key: kv.value for st in rig.diag[-1].status if st.name.endswith(": uav")
                      for kv in st.values}
            assert len(rig.diag) > n_diag
            assert report["rejected.non_finite"] == "1" and report["rejected_total"] == "1"
            # On /diagnostics: WARN in the report that saw the rejection, OK in the next ones.
            uav = [st for msg in rig.diag[n_diag:] for st in msg.status
                   if st.name == "mocap_bridge: uav"]
            assert all(st.hardware_id == "mpc_landing" for st in uav)
            levels = [(st.level, {kv.key: kv.value for kv in st.values}["rejected_total"])
                      for st in uav]
            first = next(i for i, (_, n) in enumerate(levels) if n == "1")
            assert levels[first][0] == DiagnosticStatus.WARN
            assert len(levels) > first + 1
            assert all(lv == DiagnosticStatus.OK for lv, _ in levels[first + 1:])
            # The platform never came: WARN (not tracked) in every report.
            pad = [st for msg in rig.diag for st in msg.status
                   if st.name == "mocap_bridge: platform"]
            assert pad and all(st.level == DiagnosticStatus.WARN for st in pad)
        finally:
            rig.close()


def test_platform_pose_only_inside_the_camera_cone():
    with private_context(_args()) as ctx:
        rig = Rig(ctx)
        try:
            rig.uav = _moving([0.0, 0.0, 2.0], [0.02, 0.0, 0.0])
            rig.pad = _moving([0.0, 0.0, 0.3], [0.02, 0.0, 0.0])              # under the UAV
            rig.run(0.6)
            seen = list(rig.platform)
            assert len(seen) >= 20
            pad_out = [conv.pose_from_msg(m) for m in seen]
            sent = [conv.pose_from_msg(m) for m in rig.sent_pad]
            sent_t = np.array([m.t for m in sent])
            for s in pad_out:                                   # the pad's own samples
                k = int(np.argmin(np.abs(sent_t - s.t)))
                assert abs(sent_t[k] - s.t) < 1e-6
                np.testing.assert_allclose(s.position, sent[k].position, atol=1e-12)
            assert rig.node.camera_counts["detected"] == len(seen)
            # 3 m aside at the same height: 60 deg off the axis of a 30 deg cone.
            rig.pad = _moving([3.0, 0.0, 0.3], [0.02, 0.0, 0.0])
            outputs_before = rig.node.pad_proc.outputs
            n_uav = len(rig.poses)
            rig.run(1.0)
            assert len(rig.platform) == len(seen)                              # none more
            assert len(rig.poses) - n_uav >= 40                                # UAV still flows
            # The jump is first rejected, then re-acquired; its outputs are all outside.
            assert rig.node.pad_proc.rejected["jump"] >= 1
            assert rig.node.pad_proc.outputs - outputs_before >= 20
            assert rig.node.camera_counts["detected"] == len(seen)
            assert rig.node.camera_counts["outside_cone"] >= 20
        finally:
            rig.close()


def test_y_up_input_is_converted_to_map():
    # Y-up (x, y, z) -> map (x, -z, y); a turn of 0.5 rad about Y-up's vertical y is a yaw.
    q_yup = np.array([math.cos(0.25), 0.0, math.sin(0.25), 0.0])
    with private_context(_args("-p", "mocap.y_up:=true")) as ctx:
        rig = Rig(ctx)
        try:
            assert rig.node.mocap_cfg.y_up
            rig.uav = _moving([1.0, 2.0, 3.0], [0.1, 0.0, 0.0], q_yup)
            rig.run(0.6)
            assert len(rig.poses) >= 20
            for m in rig.poses:
                s = conv.pose_from_msg(m)
                x_yup = 1.0 + 0.1 * (s.t - conv.stamp_to_sec(rig.sent_uav[0].header.stamp))
                np.testing.assert_allclose(s.position, [x_yup, -3.0, 2.0], atol=1e-9)
                assert frames.yaw_from_quat(s.orientation) == pytest.approx(0.5, abs=1e-9)
                roll, pitch, _ = frames.euler_from_quat(s.orientation)
                assert abs(roll) < 1e-9 and abs(pitch) < 1e-9
            np.testing.assert_allclose(conv.twist_from_msg(rig.twists[-1]).linear,
                                       [0.1, 0.0, 0.0], atol=1e-3)
        finally:
            rig.close()


def _bad_params(tmp_path, edit):
    data = yaml.safe_load(pathlib.Path(PARAMS).read_text())
    edit(data["/**/mocap_bridge"]["ros__parameters"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("edit,message", [
    (lambda p: p["camera"].__setitem__("half_angle_deg", 95.0), "camera.half_angle_deg"),
    (lambda p: p["mocap"].__setitem__("velocity_cutoff_hz", 80.0), "mocap.velocity_cutoff_hz"),
    (lambda p: p.__setitem__("platform_body", "uav"), "platform_body"),
    (lambda p: p.__setitem__("uav_body", "bad name!"), "uav_body"),
])
def test_bad_params_fail_at_startup_naming_the_parameter(tmp_path, edit, message):
    with private_context(["--ros-args", "--params-file", _bad_params(tmp_path, edit)]) as ctx:
        with pytest.raises(StartupError, match=message):
            MocapBridge(context=ctx)


def test_ros2_run_executable_is_installed_and_refuses_bad_params(tmp_path):
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / "mocap_bridge"
    assert exe.exists(), "package not installed into this environment (scripts/setup_env.sh)"
    bad = _bad_params(tmp_path, lambda p: p["camera"].__setitem__("max_range", -1.0))
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", bad], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "camera.max_range" in proc.stderr + proc.stdout


def test_mocap_sources_topic_names_and_the_best_effort_default():
    """The drivers' layouts (core.flight.mocap_sources) and the node's subscriptions: the
    default subscription is best effort (it receives from reliable publishers too: the
    100 Hz tests above publish reliable)."""
    from mpc_landing.core.flight.mocap_sources import mocap_source, topic_for
    assert topic_for(mocap_source("topics"), "uav") == "mocap/uav/pose"
    assert topic_for(mocap_source("vrpn_mocap"), "cf1") == "/vrpn_mocap/cf1/pose"
    assert topic_for(mocap_source("mocap4r2"), "cf1") == "/rigid_bodies"
    assert topic_for(mocap_source("motion_capture_tracking"), "cf1") == "/poses"
    assert topic_for(mocap_source("topics"), "cf1", "/optitrack/{body}") == "/optitrack/cf1"
    with pytest.raises(ValueError, match="vrpn_mocap"):
        mocap_source("natnet")
    with private_context(_args("-p", "mocap_source:=vrpn_mocap", "-p", "uav_body:=drone",
                               "-p", "platform_body:=pad")) as ctx:
        node = MocapBridge(context=ctx)
        try:
            subs = {s.topic_name: s for s in node.subscriptions}
            assert {"/vrpn_mocap/drone/pose", "/vrpn_mocap/pad/pose"} <= set(subs)
            from rclpy.qos import ReliabilityPolicy
            assert subs["/vrpn_mocap/drone/pose"].qos_profile.reliability == \
                ReliabilityPolicy.BEST_EFFORT
        finally:
            node.destroy_node()


def test_array_source_without_its_package_refuses_to_start_naming_it():
    with private_context(_args("-p", "mocap_source:=mocap4r2")) as ctx:
        with pytest.raises(StartupError, match="mocap4r2_msgs"):
            MocapBridge(context=ctx)


def test_array_source_dispatches_bodies_by_name_with_the_frame_counter(monkeypatch):
    """mocap4r2's RigidBodies (a stand-in with its fields: the package is not installed
    here): each body by rigid_body_name, frame_number as the frame counter, so a vehicle at
    rest (identical poses, advancing frames) is published and a repeated frame is frozen."""
    import types

    from geometry_msgs.msg import Pose
    from std_msgs.msg import Header

    fake = types.ModuleType("mocap4r2_msgs.msg")
    fake.RigidBodies = PoseStamped          # any registered type: the subscription is unused
    monkeypatch.setitem(sys.modules, "mocap4r2_msgs", types.ModuleType("mocap4r2_msgs"))
    monkeypatch.setitem(sys.modules, "mocap4r2_msgs.msg", fake)
    with private_context(_args("-p", "mocap_source:=mocap4r2")) as ctx:
        node = MocapBridge(context=ctx)
        out = []
        node.pub_pose.publish = out.append
        try:
            assert node.mocap_topics == ["/rigid_bodies"]
            now = node._now()

            def msg(k, frame):
                h = Header()
                h.stamp = conv.sec_to_stamp(now - 0.05 + 0.01 * k)
                uav = types.SimpleNamespace(rigid_body_name="uav", pose=Pose())
                uav.pose.position.z = 0.0              # at rest on the ground: identical
                uav.pose.orientation.w = 1.0
                other = types.SimpleNamespace(rigid_body_name="wand", pose=Pose())
                return types.SimpleNamespace(header=h, frame_number=frame,
                                             rigidbodies=[other, uav])
            for k in range(5):
                node._on_array(msg(k, 100 + k))
            assert node.uav_proc.accepted == 5 and node.uav_proc.rejected["frozen"] == 0
            assert len(out) >= 2                        # 50 Hz of the 100 Hz, at rest
            node._on_array(msg(5, 104))                 # the frame counter did not advance
            assert node.uav_proc.rejected["frozen"] == 1
            assert node.counts_missing["platform_body"] == 6
        finally:
            node.destroy_node()
