"""target_estimator: the platform's position, velocity and acceleration from the camera.

A thin wrapper over :class:`core.estimator.TargetEstimator`, fed as
``core.mission.MissionRunner`` feeds it: once per tick, ``update(now, m)`` with the camera
measurement received since the previous tick, or None when the camera saw nothing (when
timer jitter puts two measurements into one tick, both go in, oldest first).

Topics (names relative):

| | topic | type | frame / meaning |
|---|---|---|---|
| sub | ``platform/pose`` | geometry_msgs/PoseStamped | pad centre [m; map], only while the camera sees it |
| pub | ``target/pose`` | geometry_msgs/PoseStamped | estimated pad position [m; ``frame_id``] at the tick, orientation identity |
| pub | ``target/twist`` | geometry_msgs/TwistStamped | estimated velocity [m/s; ``frame_id``], angular 0 |
| pub | ``target/accel`` | geometry_msgs/AccelStamped | estimated acceleration [m/s^2; ``frame_id``] (zero for ``cv``/``paper``); an addition to docs/design.md, "Topics": the guidance's acceleration feed-forward |
| pub | ``target/last_measurement`` | sensor_msgs/TimeReference | ``time_ref`` = stamp of the last accepted measurement; an addition to docs/design.md, "Topics": carries the estimate's age |
| pub | ``target/detected`` | std_msgs/Bool | false once no measurement for ``estimator.lost_timeout`` |
| pub | ``/diagnostics`` | diagnostic_msgs/DiagnosticArray, "target_estimator: estimator" | accepted, gated, out-of-order, rejected inputs by reason, the imm's manoeuvre probability |

The target topics are published together every tick (``rate_hz``; ``last_measurement``
from the first measurement on); the stamped ones carry one stamp, the estimate time t =
the tick on the node clock (between measurements the state is predicted to it).

**How the estimate's age is carried.** ``TargetEstimate.age`` (time since the last
accepted measurement) is not sent as a number: ``target/last_measurement`` sends the
*time* of that measurement (``time_ref``; header stamp = t, like the pose), and the
consumer computes ``age = its own now - time_ref`` (``conversions.target_from_msgs``). The
age then keeps growing correctly even if this node falls silent. Before the first
measurement there is no track and ``target/last_measurement`` is not published (age
infinite).

Parameters: :class:`core.flight.node_params.TargetEstimatorParams` (``rate_hz``,
``frame_id``, ``diagnostics_period_s``) and ``estimator.*``, the core's
``EstimatorConfig`` (read-only); units and ranges in ``docs/parameters.md`` and
``config/target_estimator.yaml``.

Input: a measurement that is non-finite, has a zero quaternion, goes back in time or is
stamped in the future is rejected and counted (``core.inputs.InputGuard``); the core
itself counts measurements not newer than its state (``rejected_stale``) and Mahalanobis
outliers (``rejected_gate``).
"""

from __future__ import annotations

import collections

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool

from mpc_landing.core.flight.estimator import TargetEstimator
from mpc_landing.core.flight.health import Health, Report, prefixed, since_note
from mpc_landing.core.flight.input_guards import InputGuard
from mpc_landing.core.flight.node_params import TargetEstimatorParams
from mpc_landing.core.flight.types import PoseSample, TargetEstimate
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.intra import IntraNode
from mpc_landing.nodes.params import declare
from mpc_landing.nodes.qos import pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled

#: Measurements kept between two ticks at most (a stalled timer must not grow a backlog).
MAX_PENDING = 10

class TargetEstimatorNode(IntraNode):
    """Wires ``platform/pose`` and a ``rate_hz`` timer to :class:`TargetEstimator`."""

    NODE_NAME = "target_estimator"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, TargetEstimatorParams)
        self.cfg = root.estimator
        self.estimator = TargetEstimator(self.cfg)
        self.guard = InputGuard()
        self.frame_id = self.params["frame_id"]
        self._pending: list[PoseSample] = []       # measurements since the last tick
        self._last: TargetEstimate | None = None
        self.counts: collections.Counter = collections.Counter()
        qos = pipeline_qos()
        self.create_subscription(PoseStamped, "platform/pose", self._on_measurement, qos)
        self.pub_pose = self.create_publisher(PoseStamped, "target/pose", qos)
        self.pub_twist = self.create_publisher(TwistStamped, "target/twist", qos)
        self.pub_accel = self.create_publisher(AccelStamped, "target/accel", qos)
        self.pub_last = self.create_publisher(TimeReference, "target/last_measurement", qos)
        self.pub_detected = self.create_publisher(Bool, "target/detected", qos)
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self.tick_timer = self.create_timer(1.0 / self.params["rate_hz"], self._on_timer)
        self.create_timer(self.params["diagnostics_period_s"], self._publish_diagnostics)
        extra = f", model {self.cfg.model}" if self.cfg.method == "kalman" else ""
        self.get_logger().info(f"estimator '{self.cfg.method}'{extra}, lost after "
                               f"{self.cfg.lost_timeout:g} s, {self.params['rate_hz']:g} Hz")

    def _now(self) -> float:
        return self.now_s()

    def _on_measurement(self, msg: PoseStamped) -> None:
        sample = conv.pose_from_msg(msg)
        if not self.guard.accept("platform_pose", sample, self._now()):
            throttled(self).warn("platform/pose rejected (non-finite, zero quaternion, "
                                 "time going back or future stamp)", 1.0)
            return
        if len(self._pending) >= MAX_PENDING:
            self.counts["dropped_backlog"] += 1
            self._pending.pop(0)
        self._pending.append(sample)

    def _on_timer(self) -> None:
        now = self._now()
        pending, self._pending = self._pending, []
        if len(pending) > 1:
            # Camera and timer at the same rate but not in phase: two frames sometimes fall
            # into one tick. Each goes in (in arrival = stamp order: the guard rejects a
            # stamp going back) rather than the older being lost; with at most one per tick
            # this is exactly the ROS-free runner's feed.
            self.counts["ticks_with_several"] += 1
        try:
            for m in pending[:-1]:
                self.estimator.update(now, m)
            est = self.estimator.update(now, pending[-1] if pending else None)
        except ValueError as exc:
            # The node clock went back (e.g. a restarted simulation on sim time).
            self.counts["update_error"] += 1
            throttled(self).error(f"no estimate: {exc}", 1.0)
            return
        if self._last is not None and est.detected != self._last.detected:
            if est.detected:
                self.get_logger().info("platform detected")
            else:
                self.get_logger().info(f"platform lost: no measurement for {est.age:.2f} s")
        self._last = est
        pose, twist, accel, detected, last = conv.target_to_msgs(est, self.frame_id)
        # The unstamped flag and the measurement time first, the stamped triple last: the
        # guidance takes the flag current when the triple completes (see guidance.py).
        self.pub_detected.publish(detected)
        if last is not None:
            self.pub_last.publish(last)
        self.pub_pose.publish(pose)
        self.pub_twist.publish(twist)
        self.pub_accel.publish(accel)
        self.counts["published"] += 1

    def _publish_diagnostics(self) -> None:
        est = self._last
        detected = est is not None and est.detected
        e = self.estimator
        # WARN while the platform is not tracked or measurements were gated / rejected since
        # the last report (a lost target is guidance's business, not a failure here).
        level, grown = self._health.level(
            {"rejected_gate": e.rejected_gate, "rejected_stale": e.rejected_stale,
             **prefixed("rejected", self.guard.rejected)}, degraded=not detected)
        message = ("tracking" if detected else
                      "no measurement yet" if est is None or est.age == float("inf") else
                      f"lost, last measurement {est.age:.2f} s ago") + since_note(grown)
        values = {
            "detected": detected,
            "accepted": e.accepted,
            "rejected_gate": e.rejected_gate,
            "rejected_stale": e.rejected_stale,
            "resets": e.resets,
            "last_mahalanobis": f"{e.last_mahalanobis:.2f}",
            # model 'imm': the manoeuvring filter's probability (nan for the other models).
            "manoeuvre_probability": f"{e.manoeuvre_probability:.2f}",
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"rejected.{k}": v for k, v in sorted(self.guard.rejected.items())},
        }
        self.diag.publish([Report("estimator", level, message, values)])


def main(args=None) -> int:
    return run_node(TargetEstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
