"""``uav/pose`` + ``uav/twist`` intake shared by the nodes that consume the vehicle state.

A mixin for a ``Node`` with an :class:`InputGuard` at ``self.guard``: rejected samples (see
:mod:`mpc_landing.core.flight.input_guards`) are counted there and never replace the last good one.
Frames: ``map``, body FLU, as published by mocap_bridge.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, TwistStamped

from mpc_landing.nodes import conversions as conv


class VehicleStateInputs:
    """Subscribes ``uav/pose`` and ``uav/twist``; keeps ``self._pose`` / ``self._twist``."""

    def _subscribe_vehicle_state(self, qos) -> None:
        self._pose = self._twist = None
        self.create_subscription(PoseStamped, "uav/pose", self._on_pose, qos)
        self.create_subscription(TwistStamped, "uav/twist", self._on_twist, qos)

    def _now(self) -> float:
        """Node clock [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, msg: PoseStamped) -> None:
        sample = conv.pose_from_msg(msg)
        if self.guard.accept("uav_pose", sample, self._now()):
            self._pose = sample

    def _on_twist(self, msg: TwistStamped) -> None:
        sample = conv.twist_from_msg(msg)
        if self.guard.accept("uav_twist", sample, self._now()):
            self._twist = sample
