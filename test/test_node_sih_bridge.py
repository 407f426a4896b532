"""sih_bridge in a private context against a fake PX4 on the SIH display link (UDP loopback,
instance 7: ports 19417/19457, away from a real SITL's 19410/19450): it asks for the truth
rate, turns HIL_STATE_QUATERNION into mocap and truth poses in map/FLU, forwards ODOMETRY to
PX4's end of the link (never the offboard port), and refuses bad parameters."""

import math
import socket

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from pymavlink.dialects.v20 import common as mav
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import private_context, settle

from mpc_landing.core.flight import frames
from mpc_landing.core.sim import sih
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import pipeline_qos
from mpc_landing.nodes.sih_bridge import SihBridge

INSTANCE = 7


class FakePx4:
    """PX4's end of the SIH display link: sends from 19450+i to 19410+i, reads what comes back."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", sih.SIH_PX4_PORT + INSTANCE))
        self.sock.setblocking(False)
        self.mav = mav.MAVLink(self, srcSystem=1, srcComponent=1)
        self.rx = mav.MAVLink(None)
        self.got = []

    def write(self, buf):
        self.sock.sendto(bytes(buf), ("127.0.0.1", sih.SIH_DISPLAY_PORT + INSTANCE))

    def hil(self, origin, n, e, d, q=(1.0, 0.0, 0.0, 0.0)):
        lat, lon = origin.reproject(n, e)
        self.mav.hil_state_quaternion_send(
            0, list(q), 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round((origin._ref()[2] - d) * 1e3)), 0, 0, 0, 0, 0, 0, 0, 0)

    def poll(self):
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            self.got += self.rx.parse_buffer(data) or []

    def close(self):
        self.sock.close()


@pytest.fixture
def px4():
    p = FakePx4()
    yield p
    p.close()


def test_truth_becomes_mocap_and_odometry(px4):
    with private_context() as ctx:
        node = SihBridge(context=ctx, parameter_overrides=[
            Parameter("instance", value=INSTANCE), Parameter("pos_noise_std_m", value=0.0),
            Parameter("att_noise_std_deg", value=0.0), Parameter("scenario", value="default")])
        probe = rclpy.create_node("probe", context=ctx)
        got = {"uav": [], "platform": [], "truth": []}
        qos = pipeline_qos()
        probe.create_subscription(PoseStamped, "mocap/uav/pose", got["uav"].append, qos)
        probe.create_subscription(PoseStamped, "mocap/platform/pose", got["platform"].append, qos)
        probe.create_subscription(PoseStamped, "sim/uav/pose", got["truth"].append, qos)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        try:
            o = node.standin.origin
            # nose east (NED yaw 90 deg), 1 m up, 2 m north and 1 m east of the spawn point
            q_ned = frames.quat_from_euler(0.0, 0.0, math.radians(90))
            settle(ex, lambda: (px4.hil(o, 2.0, 1.0, -1.0, q_ned), px4.poll(),
                                len(got["uav"]) >= 3 and len(got["platform"]) >= 3)[-1],
                   "mocap poses from HIL_STATE_QUATERNION")
            m = got["uav"][-1]
            assert m.header.frame_id == "map"
            # spawn = the default scenario's UAV start (0.5, 0.5) in map; ENU = (east, north)
            assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == pytest.approx(
                (1.5, 2.5, 1.0), abs=0.012)
            q = [m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y,
                 m.pose.orientation.z]
            assert frames.yaw_from_quat(q) == pytest.approx(0.0, abs=1e-5)    # east = map +x
            pad = got["platform"][-1].pose.position
            assert (pad.x, pad.y, pad.z) == pytest.approx((-1.5, -1.0, 0.0), abs=0.05)
            assert got["truth"]
            settle(ex, lambda: (px4.poll(), any(g.get_type() == "ODOMETRY" for g in px4.got)
                                and any(g.get_type() == "COMMAND_LONG" for g in px4.got))[-1],
                   "ODOMETRY and SET_MESSAGE_INTERVAL at PX4's end of the display link")
            odo = [g for g in px4.got if g.get_type() == "ODOMETRY"][-1]
            assert odo.frame_id == mav.MAV_FRAME_LOCAL_NED
            assert odo.estimator_type == mav.MAV_ESTIMATOR_TYPE_VISION
            # map (1.5, 2.5, 1.0) -> NED (2.5, 1.5, -1.0)
            assert (odo.x, odo.y, odo.z) == pytest.approx((2.5, 1.5, -1.0), abs=0.012)
            cmd = [g for g in px4.got if g.get_type() == "COMMAND_LONG"][0]
            assert cmd.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL
            assert cmd.param1 == mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
            assert cmd.param2 == pytest.approx(1e4)          # 100 Hz
        finally:
            ex.shutdown()
            probe.destroy_node()
            node.destroy_node()


def test_bad_parameters_refuse_to_start():
    with private_context() as ctx:
        with pytest.raises(StartupError, match="platform_speed"):
            SihBridge(context=ctx, parameter_overrides=[
                Parameter("instance", value=INSTANCE), Parameter("platform_speed", value=-0.5)])
        with pytest.raises(StartupError, match="scenario"):
            SihBridge(context=ctx, parameter_overrides=[
                Parameter("instance", value=INSTANCE), Parameter("scenario", value="nope")])


def test_a_display_port_taken_by_the_ros_domain_is_named(monkeypatch):
    """ROS_DOMAIN_ID 48 puts Fast DDS on UDP 19400-19649, PX4 SIH's 19410 among them: the
    start-up error says so instead of a bare 'address in use'."""
    from mpc_landing.nodes.sih_bridge import dds_port_hint

    monkeypatch.setenv("ROS_DOMAIN_ID", "48")
    assert "ROS_DOMAIN_ID 48" in dds_port_hint(19410) and "19400-19649" in dds_port_hint(19410)
    monkeypatch.setenv("ROS_DOMAIN_ID", "5")
    assert dds_port_hint(19410) == ""
