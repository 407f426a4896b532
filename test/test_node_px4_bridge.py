"""px4_bridge in a private context against the PX4-like peer on real UDP: paired setpoints
and an arm request end with PX4 in OFFBOARD, armed, receiving the FRD -> NED attitude; the
graph reads the autopilot (px4/state, px4/battery); the kill service is the only forced
disarm; bad parameters refuse to start naming the parameter."""

import socket
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import private_context, spin_until
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.offboard import Px4Status
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.sim.px4_peer import Px4Peer
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.px4_bridge import Px4Bridge
from mpc_landing.nodes.qos import latched_qos, pipeline_qos


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def test_bridge_gets_peer_to_offboard_and_armed():
    px4_port, comp_port = _free_port(), _free_port()
    peer = Px4Peer(px4_port, comp_port)
    q = frames.quat_from_euler(0.1, 0.0, 0.5)
    args = ["--ros-args", "-p", f"url:=udpin:127.0.0.1:{comp_port}"]
    with private_context(args) as ctx:
        node = Px4Bridge(context=ctx)
        helper = rclpy.create_node("test_helper", context=ctx)
        pub_att = helper.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", pipeline_qos())
        pub_thr = helper.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", pipeline_qos())
        pub_arm = helper.create_publisher(Bool, "guidance/arm", latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(helper)
        last = [0.0]
        first_sp = []

        def between():
            peer.poll(time.monotonic())
            if peer.counts["SET_ATTITUDE_TARGET"] and not first_sp:
                first_sp.append(time.monotonic())
            if time.monotonic() - last[0] >= 0.02:
                last[0] = time.monotonic()
                t = helper.get_clock().now().nanoseconds * 1e-9
                att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, q, 0.6), "map")
                pub_att.publish(att)
                pub_thr.publish(thr)

        states, batteries = [], []
        helper.create_subscription(String, "px4/state", lambda m: states.append(
            Px4Status.from_json(m.data)), latched_qos())
        helper.create_subscription(BatteryState, "px4/battery", batteries.append, latched_qos())
        kill = helper.create_client(Trigger, "px4_bridge/kill")
        try:
            pub_arm.publish(Bool(data=True))
            assert spin_until(ex, lambda: peer.armed, 10.0, step_s=0.005, between=between), \
                (peer.events, node.session.counts)
            assert peer.mode == "OFFBOARD"
            assert spin_until(ex, lambda: peer.setpoint is not None, 2.0, step_s=0.005,
                              between=between)
            assert np.allclose(peer.setpoint[1], frames.quat_map_flu_to_ned_frd(q), atol=1e-6)
            assert abs(peer.setpoint[2] - 0.6) < 1e-6
            # The mode request came only after >= 1 s of streaming.
            t_mode = [t for t, e in peer.events if e == "mode OFFBOARD"][0]
            assert t_mode - first_sp[0] >= 0.9  # 1 s by the node clock, seen at the peer
            # The graph reads the autopilot: armed in OFFBOARD, in the air, the battery.
            assert spin_until(ex, lambda: states and states[-1].armed
                              and states[-1].mode == "OFFBOARD", 3.0, step_s=0.005,
                              between=between), states[-3:]
            assert states[-1].authority == "companion" and not states[-1].joined_in_flight
            assert spin_until(ex, lambda: batteries, 3.0, step_s=0.005, between=between)
            assert 14.0 <= batteries[-1].voltage <= 16.8 and batteries[-1].percentage <= 1.0
            assert peer.counts["COMMAND_LONG"] and not any("forced" in e for _, e in peer.events)
            # The explicit kill: a forced disarm in flight.
            assert kill.wait_for_service(timeout_sec=2.0)
            fut = kill.call_async(Trigger.Request())
            assert spin_until(ex, lambda: not peer.armed, 3.0, step_s=0.005, between=between)
            assert fut.done() and fut.result().success
            assert ("disarmed (forced)" in [e for _, e in peer.events])
            assert spin_until(ex, lambda: states[-1].failsafe == "kill" and not states[-1].armed,
                              3.0, step_s=0.005, between=between), states[-3:]
        finally:
            ex.shutdown()
            node.destroy_node()
            helper.destroy_node()
            peer.close()


@pytest.mark.parametrize("override,name", [
    ("target_system:=0", "target_system"),
    ("url:=bogus", "url"),
    ("low_thrust:=0.2", "low_thrust"),
    ("hover_thrust:=0.99", "hover_thrust"),
    ("signing_key_file:=/nonexistent/key", "signing_key_file"),
])
def test_bad_parameter_refuses_to_start(override, name):
    with private_context(["--ros-args", "-p", override]) as ctx:
        with pytest.raises(StartupError, match=name):
            Px4Bridge(context=ctx)
