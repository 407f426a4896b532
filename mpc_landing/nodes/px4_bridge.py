"""px4_bridge: the MAVLink offboard link to PX4 as an rclpy node (thin wrapper over
:mod:`mpc_landing.core.flight.offboard`).

Subscribes ``mpc/attitude_setpoint`` + ``mpc/thrust_setpoint`` (paired by equal stamp;
attitude FLU -> ``map``), ``guidance/arm`` (latched), ``px4_bridge/kill`` (std_msgs/Bool,
true = forced disarm, a motor kill) and, for diagnostics only, ``uav/pose``. Sends
SET_ATTITUDE_TARGET (FRD -> NED, converted in :mod:`mpc_landing.core.flight.frames`), the mode and
arm commands the session decides, and a 1 Hz HEARTBEAT as MAV_TYPE_ONBOARD_CONTROLLER.
Publishes ``px4/state`` (std_msgs/String, JSON ``{"mode", "armed", "phase"}``, latched, on
change) and ``px4_bridge/diagnostics``.

It never arms or switches mode on its own initiative, only on an arm request, and stops
streaming when the setpoints go stale so that PX4's offboard-loss failsafe takes over.
"""

from __future__ import annotations

import collections
import json

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, QuaternionStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool, String

from mpc_landing.core.flight.node_params import Px4BridgeParams
from mpc_landing.core.flight.offboard import OffboardSession
from mpc_landing.core.flight.pairing import SetpointPairer
from mpc_landing.io.mavlink import MavlinkSender
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node

_PAIR_DEPTH = 10


class Px4Bridge(Node):
    """Wires the setpoint topics, arm request and a MAVLink connection to OffboardSession."""

    NODE_NAME = "px4_bridge"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, Px4BridgeParams)
        p = self.params
        url = root.url
        self.session = OffboardSession(root.session())
        from pymavlink import mavutil

        try:
            self.conn = mavutil.mavlink_connection(url, source_system=p["source_system"],
                                                   source_component=p["source_component"])
        except (OSError, ValueError) as exc:
            raise StartupError(f"parameter 'url': cannot open '{url}': {exc}") from None
        self.link = MavlinkSender(self.conn, p["target_system"], p["target_component"])
        self.counts: collections.Counter = collections.Counter()
        self.pairer = SetpointPairer(max_pending=_PAIR_DEPTH)
        self._pose_t: float | None = None
        self._state_text = ""
        self._phase = "idle"
        qos = pipeline_qos()
        self.create_subscription(QuaternionStamped, "mpc/attitude_setpoint", self._on_att, qos)
        self.create_subscription(Vector3Stamped, "mpc/thrust_setpoint", self._on_thr, qos)
        self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.create_subscription(Bool, "px4_bridge/kill", self._on_kill, latched_qos())
        self.create_subscription(PoseStamped, "uav/pose", self._on_pose, qos)
        self.pub_state = self.create_publisher(String, "px4/state", latched_qos())
        self.pub_diag = self.create_publisher(DiagnosticArray, "px4_bridge/diagnostics", qos)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p["rate_hz"], self._on_tick, clock=steady)
        self.create_timer(p["heartbeat_period_s"], self._on_heartbeat, clock=steady)
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics, clock=steady)
        self.get_logger().info(f"MAVLink {url}: target {p['target_system']}/"
                               f"{p['target_component']}, own {p['source_system']}/"
                               f"{p['source_component']}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- inputs --------------------------------------------------------------------------

    def _offer(self, kind: str, msg) -> None:
        pair = self.pairer.offer(kind, conv.stamp_to_ns(msg.header.stamp), msg)
        if pair is None:
            return
        try:
            sp = conv.setpoint_from_msgs(pair[1], pair[2])
            self.session.setpoint(sp.t, sp.orientation, sp.thrust)
            self.counts["setpoints_paired"] += 1
        except ValueError as exc:
            self.counts["setpoints_rejected"] += 1
            self.get_logger().warn(f"setpoint rejected: {exc}", throttle_duration_sec=1.0)

    def _on_att(self, msg: QuaternionStamped) -> None:
        self._offer("attitude", msg)

    def _on_thr(self, msg: Vector3Stamped) -> None:
        self._offer("thrust", msg)

    def _on_arm(self, msg: Bool) -> None:
        self.get_logger().info(f"arm request: {msg.data}")
        self.session.arm_request(self._now(), bool(msg.data))

    def _on_kill(self, msg: Bool) -> None:
        if msg.data:
            self.get_logger().error("kill requested: forced disarm")
            self.session.kill(self._now())

    def _on_pose(self, msg: PoseStamped) -> None:
        self._pose_t = conv.stamp_to_sec(msg.header.stamp)

    # --- the loop ------------------------------------------------------------------------

    def _on_tick(self) -> None:
        now = self._now()
        try:
            self.link.receive(self.session, now)
        except OSError as exc:
            self.counts["receive_errors"] += 1
            self.get_logger().warn(f"MAVLink receive: {exc}", throttle_duration_sec=1.0)
        tick = self.session.tick(now)
        self._phase = tick.phase
        try:
            self.link.send(tick, now)
        except OSError as exc:
            self.counts["send_errors"] += 1
            self.get_logger().warn(f"MAVLink send: {exc}", throttle_duration_sec=1.0)
        if tick.command is not None:
            self.get_logger().info(f"command {tick.command.value} ({tick.phase})",
                                   throttle_duration_sec=1.0)
        text = json.dumps({"mode": self.session.px4_mode(now),
                           "armed": self.session.px4_armed(now), "phase": tick.phase})
        if text != self._state_text:
            self._state_text = text
            self.pub_state.publish(String(data=text))

    def _on_heartbeat(self) -> None:
        try:
            self.link.heartbeat()
        except OSError:
            self.counts["send_errors"] += 1

    def _publish_diagnostics(self) -> None:
        now = self._now()
        st = DiagnosticStatus(name="px4_bridge: link", hardware_id=self.params["url"])
        known = self.session.px4_known(now)
        st.level = DiagnosticStatus.OK if known else DiagnosticStatus.WARN
        st.message = f"{self.session.px4_mode(now)}, phase {self._phase}"
        values = {
            "px4_heartbeat": known,
            "armed": self.session.px4_armed(now),
            "setpoint_fresh": self.session.fresh(now),
            "uav_pose_age_s": "none" if self._pose_t is None else f"{now - self._pose_t:.3f}",
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"session.{k}": v for k, v in sorted(self.session.counts.items())},
            **{f"discarded_halves.{k}": v for k, v in sorted(self.pairer.discarded.items())},
        }
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)

    def destroy_node(self):
        try:
            self.conn.close()
        except (AttributeError, OSError):
            pass
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Px4Bridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
