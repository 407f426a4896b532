"""``uav/pose`` + ``uav/twist`` intake shared by the nodes that consume the vehicle state.

A mixin for a ``Node`` with an :class:`InputGuard` at ``self.guard``: rejected samples (see
:mod:`mpc_landing.core.flight.input_guards`) are counted there and never replace the last good one.
Each accepted sample's arrival on the node clock goes to a :class:`Freshness`
(``pose_fresh``, ``twist_fresh``): staleness is judged by arrival, with a bound on the
stamp-to-arrival latency (none on sim time: the lockstep plant waits for the pipeline).
Frames: ``map``, body FLU, as published by mocap_bridge.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, TwistStamped

from mpc_landing.core.flight.input_guards import Freshness
from mpc_landing.nodes import conversions as conv


class VehicleStateInputs:
    """Subscribes ``uav/pose`` and ``uav/twist``; keeps ``self._pose`` / ``self._twist``."""

    def _subscribe_vehicle_state(self, qos, timeout_s: float, max_latency_s: float) -> None:
        """``timeout_s`` [s] since the arrival, ``max_latency_s`` [s] stamp-to-arrival (0 is
        used on sim time)."""
        self._pose = self._twist = None
        if self.get_parameter("use_sim_time").value:
            max_latency_s = 0.0
        # The state is asked for at every tick: a stall of the node's own is excused.
        self.pose_fresh = Freshness(timeout_s, max_latency_s, stall_grace=True)
        self.twist_fresh = Freshness(timeout_s, max_latency_s, stall_grace=True)
        self.create_subscription(PoseStamped, "uav/pose", self._on_pose, qos)
        self.create_subscription(TwistStamped, "uav/twist", self._on_twist, qos)

    def _now(self) -> float:
        """Node clock [s] (sim time when ``use_sim_time``)."""
        return self.now_s()

    def _on_pose(self, msg: PoseStamped) -> None:
        sample = conv.pose_from_msg(msg)
        now = self._now()
        if self.guard.accept("uav_pose", sample, now):
            self._pose = sample
            self.pose_fresh.arrived(sample.t, now)

    def _on_twist(self, msg: TwistStamped) -> None:
        sample = conv.twist_from_msg(msg)
        now = self._now()
        if self.guard.accept("uav_twist", sample, now):
            self._twist = sample
            self.twist_fresh.arrived(sample.t, now)
