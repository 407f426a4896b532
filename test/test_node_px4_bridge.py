"""px4_bridge in a private context against the PX4-like peer on real UDP (free ports), on sim
time: the test owns /clock, calls the bridge's 50 Hz tick once per 20 ms sim step and polls
the peer at the same sim time, so every decision happens at a known time. Paired setpoints
and an arm request end with PX4 in OFFBOARD, armed, receiving the FRD -> NED attitude, the
mode request only after 1 s of streaming; the graph reads the autopilot (px4/state,
px4/battery); the kill service is the only forced disarm; bad parameters refuse to start
naming the parameter."""

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import (
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import (
    SIM_TIME,
    SimClock,
    free_udp_port,
    private_context,
    spin_ready,
    take_over_timer,
)
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.offboard import Px4Status
from mpc_landing.core.flight.types import (
    AttitudeThrustSetpoint,
    PoseSample,
    TwistSample,
)
from mpc_landing.core.sim.px4_peer import Px4Peer
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.px4_bridge import Px4Bridge
from mpc_landing.nodes.qos import latched_qos, pipeline_qos

DT = 0.02                      # sim time per step [s] = one bridge tick (rate_hz 50)


def test_bridge_gets_peer_to_offboard_and_armed():
    px4_port, comp_port = free_udp_port(), free_udp_port()
    peer = Px4Peer(px4_port, comp_port)
    q = frames.quat_from_euler(0.1, 0.0, 0.5)
    # The link read at the test's ticks only (poll mode, its timer taken over): deterministic.
    args = ["--ros-args", "-p", f"url:=udpin:127.0.0.1:{comp_port}", "-p", "receive_mode:=poll"]
    with private_context(args) as ctx:
        node = Px4Bridge(context=ctx, parameter_overrides=SIM_TIME)
        tick = take_over_timer(node, node._on_tick)     # the 50 Hz steady tick
        take_over_timer(node, node._on_receive)         # the link is read at the tick only
        helper = rclpy.create_node("test_helper", context=ctx)
        pub_att = helper.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", pipeline_qos())
        pub_thr = helper.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", pipeline_qos())
        pub_arm = helper.create_publisher(Bool, "guidance/arm", latched_qos())
        pub_pose = helper.create_publisher(PoseStamped, "uav/pose", pipeline_qos())
        pub_twist = helper.create_publisher(TwistStamped, "uav/twist", pipeline_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(helper)
        clock = SimClock(ex, helper, [node])
        first_sp = []

        def setpoint(t):
            att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, q, 0.6), "map")
            pub_att.publish(att)
            pub_thr.publish(thr)

        def step():
            """One sim step: a setpoint stamped at the new time, /clock, the bridge's tick,
            then PX4 handles what arrived (its answers reach the bridge at the next tick)."""
            clock.step(DT, before=setpoint)
            tick()
            spin_ready(ex)
            peer.poll(clock.t)
            if peer.counts["SET_ATTITUDE_TARGET"] and not first_sp:
                first_sp.append(clock.t)

        def step_until(condition, sim_s: float) -> bool:
            for _ in range(round(sim_s / DT)):
                if condition():
                    return True
                step()
            return condition()

        states, batteries = [], []
        helper.create_subscription(String, "px4/state", lambda m: states.append(
            Px4Status.from_json(m.data)), latched_qos())
        helper.create_subscription(BatteryState, "px4/battery", batteries.append, latched_qos())
        kill = helper.create_client(Trigger, "px4_bridge/kill")
        try:
            peer.poll(clock.t)          # PX4 is up first: its heartbeat tells udpin where to send
            pub_arm.publish(Bool(data=True))
            spin_ready(ex)
            for _ in range(round(10.0 / DT)):              # at most 10 s of sim time
                step()
                if peer.armed:
                    break
            assert peer.armed, (peer.events, node.session.counts)
            assert peer.mode == "OFFBOARD"
            step()
            assert peer.setpoint is not None
            assert np.allclose(peer.setpoint[1], frames.quat_map_flu_to_ned_frd(q), atol=1e-6)
            assert abs(peer.setpoint[2] - 0.6) < 1e-6
            # The mode request came after 1 s of streaming by the node clock (sim time), at
            # the first tick that had it, seen by PX4 in the same step.
            t_mode = [t for t, e in peer.events if e == "mode OFFBOARD"][0]
            assert 1.0 - 1e-9 <= t_mode - first_sp[0] <= 1.0 + DT + 1e-9
            # Armed at the first tick that knew OFFBOARD: after PX4's next 1 Hz heartbeat.
            t_armed = [t for t, e in peer.events if e == "armed"][0]
            assert t_mode < t_armed <= t_mode + 1.0 + 2 * DT + 1e-9
            # The graph reads the autopilot: armed in OFFBOARD, in the air, the battery.
            assert step_until(lambda: states and states[-1].armed
                              and states[-1].mode == "OFFBOARD", 3.0), states[-3:]
            assert states[-1].authority == "companion" and not states[-1].joined_in_flight
            assert step_until(lambda: batteries, 3.0)
            assert 14.0 <= batteries[-1].voltage <= 16.8 and batteries[-1].percentage <= 1.0
            assert peer.counts["COMMAND_LONG"] and not any("forced" in e for _, e in peer.events)
            # Mocap into PX4: uav/pose + uav/twist of one stamp -> one ODOMETRY (NED/FRD,
            # VISION, the stamp in us); PX4's TIMESYNC requests were answered.
            pose_t = clock.t
            pose = PoseSample(pose_t, np.array([1.0, 2.0, 3.0]), q)
            pub_pose.publish(conv.pose_to_msg(pose, "map"))
            pub_twist.publish(conv.twist_to_msg(TwistSample(pose_t, np.array([0.0, 0.0, -0.5]),
                                                            np.zeros(3)), "map"))
            assert step_until(lambda: peer.odometry is not None, 1.0)
            odo = peer.odometry[1]
            assert odo.time_usec == round(pose_t * 1e6)
            assert (odo.x, odo.y, odo.z) == pytest.approx((2.0, 1.0, -3.0))
            assert np.allclose(odo.q, frames.quat_map_flu_to_ned_frd(q), atol=1e-6)
            assert (odo.frame_id, odo.child_frame_id, odo.estimator_type) == (1, 12, 2)
            v_frd = frames.rotmat_from_quat(np.array(odo.q)).T @ np.array([0.0, 0.0, 0.5])
            assert np.allclose([odo.vx, odo.vy, odo.vz], v_frd, atol=1e-6)
            assert node.link.counts["timesync_answered"] > 0
            # The explicit kill: a forced disarm in flight.
            assert kill.wait_for_service(timeout_sec=10.0)      # discovery: a hang guard only
            fut = kill.call_async(Trigger.Request())
            assert step_until(lambda: not peer.armed, 3.0)
            assert step_until(fut.done, 1.0) and fut.result().success
            assert "disarmed (forced)" in [e for _, e in peer.events]
            assert step_until(lambda: states[-1].failsafe == "kill" and not states[-1].armed,
                              3.0), states[-3:]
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
    # A free port, not the default 14540 (PX4 SITL's), in case the refusal came after the
    # connection was opened; the override comes last and wins.
    url = f"url:=udpin:127.0.0.1:{free_udp_port()}"
    with private_context(["--ros-args", "-p", url, "-p", override]) as ctx:
        with pytest.raises(StartupError, match=name):
            Px4Bridge(context=ctx)


def test_a_setpoint_is_sent_in_its_own_callback_and_the_timer_does_not_repeat_it():
    """send_on_setpoint: the pair's callback sends the SET_ATTITUDE_TARGET (no timer tick
    between the controller and PX4); a timer tick within 0.9 period adds nothing; without
    setpoints the timer ticks again (the failsafe stream)."""
    px4_port, comp_port = free_udp_port(), free_udp_port()
    peer = Px4Peer(px4_port, comp_port)
    # The link read at the test's ticks only (poll mode, its timer taken over): deterministic.
    args = ["--ros-args", "-p", f"url:=udpin:127.0.0.1:{comp_port}", "-p", "receive_mode:=poll"]
    with private_context(args) as ctx:
        node = Px4Bridge(context=ctx, parameter_overrides=SIM_TIME)
        tick = take_over_timer(node, node._on_tick)
        take_over_timer(node, node._on_receive)
        helper = rclpy.create_node("test_helper_event", context=ctx)
        pub_att = helper.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", pipeline_qos())
        pub_thr = helper.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", pipeline_qos())
        pub_arm = helper.create_publisher(Bool, "guidance/arm", latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(helper)
        clock = SimClock(ex, helper, [node])
        roll = [0.1]

        def setpoint(t):
            q = frames.quat_from_euler(roll[0], 0.0, 0.5)
            att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(t, q, 0.6), "map")
            pub_att.publish(att)
            pub_thr.publish(thr)

        try:
            peer.poll(clock.t)
            pub_arm.publish(Bool(data=True))
            spin_ready(ex)
            for _ in range(round(10.0 / DT)):
                clock.step(DT, before=setpoint)
                tick()
                spin_ready(ex)
                peer.poll(clock.t)
                if peer.armed and peer.mode == "OFFBOARD":
                    break
            assert peer.armed and peer.mode == "OFFBOARD"
            sent, on_sp = peer.counts["SET_ATTITUDE_TARGET"], node.counts["ticks_on_setpoint"]
            roll[0] = 0.2
            clock.step(DT, before=setpoint)          # a new setpoint; no tick() called
            spin_ready(ex)
            peer.poll(clock.t)
            assert node.counts["ticks_on_setpoint"] == on_sp + 1
            assert peer.counts["SET_ATTITUDE_TARGET"] == sent + 1
            want = frames.quat_map_flu_to_ned_frd(frames.quat_from_euler(0.2, 0.0, 0.5))
            assert np.allclose(peer.setpoint[1], want, atol=1e-6)
            timer_ticks = node.counts["ticks_on_timer"]
            tick()                                   # same instant: skipped
            spin_ready(ex)
            peer.poll(clock.t)
            assert node.counts["ticks_on_timer"] == timer_ticks
            assert peer.counts["SET_ATTITUDE_TARGET"] == sent + 1
            clock.step(DT)                           # no setpoint for a period: the timer
            tick()
            spin_ready(ex)
            peer.poll(clock.t)
            assert node.counts["ticks_on_timer"] == timer_ticks + 1
            assert peer.counts["SET_ATTITUDE_TARGET"] == sent + 2
        finally:
            ex.shutdown()
            node.destroy_node()
            helper.destroy_node()
            peer.close()


def test_arrival_mode_reads_the_link_when_datagrams_come_and_sleeps_otherwise():
    """receive_mode arrival (the default): no receive timer; the reader thread wakes the
    executor when PX4's datagrams are in, the bridge reads them (PX4's HEARTBEAT makes it
    known), and while PX4 is silent nothing wakes. Waits are bounded conditions on what was
    read, never a timing assertion."""
    import time

    px4_port, comp_port = free_udp_port(), free_udp_port()
    peer = Px4Peer(px4_port, comp_port)
    args = ["--ros-args", "-p", f"url:=udpin:127.0.0.1:{comp_port}"]
    with private_context(args) as ctx:
        node = Px4Bridge(context=ctx, parameter_overrides=SIM_TIME)
        assert node._reader is not None
        assert not any(getattr(t.callback, "__name__", "") == "_on_receive"
                       for t in node.timers)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:
            spin_ready(ex)
            assert node.counts["receive_wakes"] == 0          # PX4 has said nothing yet
            peer.poll(0.0)                                    # HEARTBEAT and the rest
            deadline = time.monotonic() + 10.0
            while (not node.session.px4_known(node._now()) and time.monotonic() < deadline):
                ex.spin_once(timeout_sec=0.05)
            assert node.session.px4_known(node._now())
            assert node.counts["receive_wakes"] >= 1
            wakes = node._reader.wakes
            for _ in range(10):                              # silence: no wake-ups
                ex.spin_once(timeout_sec=0.02)
            assert node._reader.wakes == wakes
        finally:
            ex.shutdown()
            node.destroy_node()
            peer.close()
        assert not node._reader._thread.is_alive()           # stopped with the node
