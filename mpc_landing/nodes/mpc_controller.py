"""mpc_controller: the 50 Hz MPC position loop as an rclpy node (thin wrapper over the core).

Subscribes ``uav/pose``, ``uav/twist`` (the vehicle, ``map``), ``guidance/reference/pose``,
``guidance/reference/twist`` (r(k); yaw from the pose orientation), the optional
``guidance/reference/accel`` (feed-forward for the horizon preview) and ``guidance/arm``.
Publishes ``mpc/attitude_setpoint`` (QuaternionStamped, FLU -> map) and
``mpc/thrust_setpoint`` (Vector3Stamped, z = normalised collective thrust 0..1) with the
same stamp, and its status on ``/diagnostics`` ("mpc_controller: mpc"). Parameters:
:class:`core.flight.node_params.MpcControllerParams` (node level) and ``mpc.*``, the core's
``MPCSettings`` (read-only); units and ranges in ``docs/parameters.md``.

Setpoints are published only while armed and while pose, twist and reference are fresh
(``stale_timeout_s`` by the node clock): a stale input stops the stream so that the PX4
bridge, and then PX4's own offboard-loss failsafe, take over.
"""

from __future__ import annotations

import collections

import numpy as np
from geometry_msgs.msg import (
    AccelStamped,
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.node import Node
from std_msgs.msg import Bool

from mpc_landing.core.flight.health import Health, Report, pick, prefixed, since_note
from mpc_landing.core.flight.input_guards import InputGuard
from mpc_landing.core.flight.mpc import PositionMPC, Status
from mpc_landing.core.flight.node_params import MpcControllerParams
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.params import declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.vehicle_inputs import VehicleStateInputs


class MpcController(VehicleStateInputs, Node):
    """Wires topics and a 50 Hz timer to :class:`PositionMPC`."""

    NODE_NAME = "mpc_controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, MpcControllerParams)
        self.settings = root.mpc
        self.mpc = PositionMPC(self.settings)
        self.guard = InputGuard()
        self.frame_id = self.params["frame_id"]
        self._ref_pose = self._ref_twist = None
        self._ref_accel: tuple[float, np.ndarray] | None = None
        self._armed = False
        self.counts: collections.Counter = collections.Counter()
        self._solve_us: collections.deque = collections.deque(maxlen=500)
        self._last_status = "none"
        self._published_at_report = 0
        qos = pipeline_qos()
        self._subscribe_vehicle_state(qos)
        self.create_subscription(PoseStamped, "guidance/reference/pose", self._on_ref_pose, qos)
        self.create_subscription(TwistStamped, "guidance/reference/twist", self._on_ref_twist, qos)
        self.create_subscription(AccelStamped, "guidance/reference/accel", self._on_ref_accel, qos)
        self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.pub_att = self.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", qos)
        self.pub_thr = self.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", qos)
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self.create_timer(1.0 / self.params["rate_hz"], self._on_timer)
        self.create_timer(self.params["diagnostics_period_s"], self._publish_diagnostics)
        self.get_logger().info(
            f"MPC '{self.settings.name}': model {self.settings.model}, n_p={self.settings.n_p}, "
            f"n_c={self.settings.n_c}, solver {self.settings.solver}")


    # --- inputs: rejected samples never replace the last good one --------------------



    def _on_ref_pose(self, msg: PoseStamped) -> None:
        if self.guard.accept("reference_pose", conv.pose_from_msg(msg), self._now()):
            self._ref_pose = msg

    def _on_ref_twist(self, msg: TwistStamped) -> None:
        if self.guard.accept("reference_twist", conv.twist_from_msg(msg), self._now()):
            self._ref_twist = msg

    def _on_ref_accel(self, msg: AccelStamped) -> None:
        a = conv.accel_from_msg(msg)
        if np.all(np.isfinite(a)):
            self._ref_accel = (conv.stamp_to_sec(msg.header.stamp), a)
        else:
            self.guard.rejected["reference_accel.non_finite"] += 1

    def _on_arm(self, msg: Bool) -> None:
        if msg.data != self._armed:
            self.get_logger().info(f"arm request: {msg.data}")
            self.mpc.reset()
        self._armed = bool(msg.data)

    # --- the loop ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        if not self._armed:
            return
        now = self._now()
        timeout = self.params["stale_timeout_s"]
        fresh = InputGuard.fresh
        missing = [name for name, t in (
            ("uav/pose", None if self._pose is None else self._pose.t),
            ("uav/twist", None if self._twist is None else self._twist.t),
            ("reference/pose", None if self._ref_pose is None else conv.stamp_to_sec(self._ref_pose.header.stamp)),
            ("reference/twist", None if self._ref_twist is None else conv.stamp_to_sec(self._ref_twist.header.stamp)),
        ) if not fresh(t, now, timeout)]
        if missing:
            self.counts["skipped_stale"] += 1
            self.get_logger().warn(f"no setpoint: stale or missing {', '.join(missing)}",
                                   throttle_duration_sec=1.0)
            return
        accel = None
        if self._ref_accel is not None and fresh(self._ref_accel[0], now, timeout):
            accel = self._ref_accel[1]
        ref = conv.reference_from_msgs(self._ref_pose, self._ref_twist, accel)
        cmd = self.mpc.step(now, conv.vehicle_state(self._pose, self._twist), ref)
        self._last_status = cmd.status.value
        if cmd.status is Status.INVALID_INPUT:
            self.counts["invalid_input"] += 1
            self.get_logger().error(f"no setpoint: {cmd.detail}", throttle_duration_sec=1.0)
            return
        if cmd.status is Status.FALLBACK_QP_FAILED:
            self.counts["qp_fallback"] += 1
            self.get_logger().warn(f"QP failed ({cmd.detail}), bounded fallback sent",
                                   throttle_duration_sec=1.0)
        self._solve_us.append(cmd.step_time_s * 1e6)
        att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(now, cmd.orientation, cmd.thrust),
                                         self.frame_id)
        self.pub_att.publish(att)
        self.pub_thr.publish(thr)
        self.counts["published"] += 1

    def _publish_diagnostics(self) -> None:
        # ERROR: armed and nothing to control from (an input never came, or every tick
        # since the last report was skipped); WARN: skips, fallbacks, rejections since then.
        never = any(x is None for x in (self._pose, self._twist, self._ref_pose,
                                        self._ref_twist))
        published = self.counts["published"]
        idle = published == self._published_at_report
        self._published_at_report = published
        level, grown = self._health.level(
            {**pick(self.counts, ("skipped_stale", "qp_fallback", "invalid_input")),
             **prefixed("rejected", self.guard.rejected)},
            failed=self._armed and (never or idle))
        message = f"last status {self._last_status}" + since_note(grown)
        times = np.array(self._solve_us) if self._solve_us else np.zeros(1)
        values = {
            "armed": self._armed,
            "step_us_median": f"{np.median(times):.1f}",
            "step_us_max": f"{times.max():.1f}",
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"rejected.{k}": v for k, v in sorted(self.guard.rejected.items())},
        }
        self.diag.publish([Report("mpc", level, message, values)])


def main(args=None) -> int:
    return run_node(MpcController, args)


if __name__ == "__main__":
    raise SystemExit(main())
