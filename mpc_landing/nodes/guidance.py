"""guidance: the mission state machine of the paper's §IV as an rclpy node.

A thin wrapper over :class:`core.guidance.Guidance`, called once per tick exactly as
``core.mission.MissionRunner`` calls it: ``update(now, uav_pose, uav_twist, target)``.

Topics (names relative):

| | topic | type | QoS | frame / meaning |
|---|---|---|---|---|
| sub | ``uav/pose`` | geometry_msgs/PoseStamped | pipeline | [m; map], body FLU |
| sub | ``uav/twist`` | geometry_msgs/TwistStamped | pipeline | linear [m/s; map] |
| sub | ``target/pose``, ``target/twist``, ``target/accel`` | PoseStamped, TwistStamped, AccelStamped | pipeline | platform estimate [m, m/s, m/s^2; map], one stamp |
| sub | ``target/last_measurement`` | sensor_msgs/TimeReference | pipeline | ``time_ref`` = last accepted camera measurement (the estimate's age) |
| sub | ``target/detected`` | std_msgs/Bool | pipeline | |
| pub | ``guidance/reference/pose`` | PoseStamped | pipeline | r(k) position [m; ``frame_id``]; orientation = yaw setpoint (roll = pitch = 0) |
| pub | ``guidance/reference/twist`` | TwistStamped | pipeline | r(k) velocity [m/s; ``frame_id``] |
| pub | ``guidance/reference/accel`` | AccelStamped | pipeline | feed-forward [m/s^2; ``frame_id``] |
| pub | ``guidance/reference/tilt_max`` | std_msgs/Float64 | pipeline | the step's tilt bound [rad] that keeps the pad in a body camera's view; 0 = none (the controller's own) |
| pub | ``guidance/mode`` | std_msgs/String | latched | IDLE, TAKEOFF, PATROL, TRACKING, LANDING, LANDED, ABORT, FAILSAFE_HOLD, FAILSAFE_DESCEND; on change |
| pub | ``guidance/arm`` | std_msgs/Bool | latched | motors on/off; on change |
| pub | ``guidance/status`` | std_msgs/String | latched | the core's reason text of the tick; on change |
| sub | ``mpc/thrust_setpoint`` | geometry_msgs/Vector3Stamped | pipeline | the commanded thrust (z, 0..1) for the land detector; also the controller's liveness |
| sub | ``mpc/state_trust`` | std_msgs/String | latched | the controller's verdict on the UAV state (JSON, see ``conversions.trust_to_msg``) |
| sub | ``px4/state`` | std_msgs/String | latched | px4_bridge's PX4 state (JSON ``mode``, ``armed``): the autopilot input |
| pub | ``/diagnostics`` | diagnostic_msgs/DiagnosticArray | diagnostics | "guidance: state machine": counts, rejected inputs by reason |
| srv | ``guidance/start`` | std_srvs/Trigger | | take-off request when ``autostart`` is false |
| srv | ``guidance/land`` | std_srvs/Trigger | | land now where the vehicle is (ABORT: hold, descend in place, motors off on the land detector's confirmation); cancels a pending take-off |

The three references share the stamp of the tick (node clock). The core's ``yaw = None``
("hold the heading") cannot be said by a quaternion, so the pose then carries the UAV's
heading latched when the mission left IDLE (before that, the current heading; the
controller ignores references while disarmed).

The target estimate: pose, twist and accel are used only as a set with one stamp (the
newest complete set), with the ``target/detected`` value current when the set completed;
its age is ``now - time_ref`` of ``target/last_measurement`` (see
``nodes/target_estimator.py``). A set older than ``target_timeout_s`` counts as not
detected, so the core falls back to its own prediction and loss handling.

Parameters: :class:`core.flight.node_params.GuidanceParams` (node level: ``rate_hz``,
``frame_id``, ``autostart`` (once the UAV state has been fresh for ``autostart_steady_s``,
the target estimator streams and ``guidance/arm`` and the reference have subscribers: a
graph still starting stalls, and discovery between processes can take seconds), the live
``stale_timeout_s`` and ``target_timeout_s``, ``sim_wait_ticks`` (on sim time, ticks to
wait on a stale UAV state before FAILSAFE_DESCEND: the lockstep pacing),
``diagnostics_period_s``) and ``guidance.*``,
the core's ``GuidanceConfig`` (read-only); units and ranges in ``docs/parameters.md``
and ``config/guidance.yaml``.

Safety: a rejected input (non-finite, zero quaternion, time going back, future stamp) is
counted and never replaces the last good sample. Staleness is judged by *arrival* on the
node clock (:class:`core.flight.input_guards.Freshness`): with the UAV pose or twist last
arrived more than ``stale_timeout_s`` ago, or older than ``max_latency_s`` when it arrived
(on sim time: older than ``stale_timeout_s`` by its stamp), no reference is published and,
in flight, the core switches to
FAILSAFE_DESCEND (:meth:`Guidance.state_lost`; the controller flies its own failsafe
descent); arm stays on. The controller's thrust (fresh within ``stale_timeout_s``) feeds
the land detector, and with it the controller's latest ``mpc/state_trust`` verdict (a
verdict of a silent controller is not used). Mode and arm are first published after the
first tick with a UAV state, never before: a guidance restarted in flight joins it
(FAILSAFE_HOLD, armed) when PX4 reports armed, the controller is streaming setpoints, or
the vehicle is airborne and moving, and never sends a disarm first.
"""

from __future__ import annotations

import collections
import math

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, Vector3Stamped
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64, String
from std_srvs.srv import Trigger

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.guidance import Guidance
from mpc_landing.core.flight.health import Health, Report, pick, prefixed, since_note
from mpc_landing.core.flight.input_guards import AutostartGate, Freshness, InputGuard
from mpc_landing.core.flight.node_params import GuidanceParams
from mpc_landing.core.flight.pairing import StampPairer
from mpc_landing.core.flight.types import Mode, TargetEstimate
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.intra import IntraNode
from mpc_landing.nodes.params import declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled
from mpc_landing.nodes.vehicle_inputs import VehicleStateInputs

#: The target estimate's parts: target/pose, target/twist, target/accel (one stamp).
TARGET_PARTS = ("pose", "twist", "accel")


class GuidanceNode(VehicleStateInputs, IntraNode):
    """Wires the state and target topics and a ``rate_hz`` timer to :class:`Guidance`."""

    NODE_NAME = "guidance"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, GuidanceParams)
        self.cfg = root.guidance
        self.guidance = Guidance(self.cfg)
        self.guard = InputGuard()
        self.frame_id = self.params["frame_id"]
        # Target: pose, twist and accel of the last few stamps (they may be taken from
        # their queues interleaved), and the newest set complete under one stamp.
        # The target estimate's parts, joined by equal stamp (a set never half-used).
        self._target_parts = StampPairer(TARGET_PARTS, max_pending=10)
        self._tdetected = False
        self._t_meas: float | None = None
        self._target_set: tuple[PoseStamped, TwistStamped, AccelStamped, bool] | None = None
        self._started = False
        # On sim time the lockstep plant waits for the pipeline: no steady wait there.
        self._autostart = AutostartGate(
            0.0 if self.get_parameter("use_sim_time").value else self.params["autostart_steady_s"],
            self.params["stale_timeout_s"])
        self._estimator_heard: float | None = None   # target/detected last arrived [s]
        self._held_yaw: float | None = None     # UAV heading latched on leaving IDLE [rad]
        self._n_transitions = 0
        self._mode = self._armed = self._status = None   # last published values
        self._thrust: tuple[float, float] | None = None  # (stamp [s], commanded thrust)
        self._trust = None                               # latest mpc/state_trust verdict
        self._autopilot = None                           # latest px4/state, or None
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._waited = 0                                 # lockstep ticks waited (stale)
        self.counts: collections.Counter = collections.Counter()

        qos, latched = pipeline_qos(), latched_qos()
        p = self.params
        self._subscribe_vehicle_state(qos, p["stale_timeout_s"], p["max_latency_s"])
        lat = self.pose_fresh.max_latency_s        # 0 on sim time
        self._thrust_fresh = Freshness(p["stale_timeout_s"], lat)
        self._target_fresh = Freshness(p["target_timeout_s"], lat)
        self.create_subscription(PoseStamped, "target/pose", self._on_target_pose, qos)
        self.create_subscription(TwistStamped, "target/twist", self._on_target_twist, qos)
        self.create_subscription(AccelStamped, "target/accel", self._on_target_accel, qos)
        self.create_subscription(TimeReference, "target/last_measurement",
                                 self._on_last_measurement, qos)
        self.create_subscription(Bool, "target/detected", self._on_detected, qos)
        self.create_subscription(Vector3Stamped, "mpc/thrust_setpoint", self._on_thrust, qos)
        self.create_subscription(String, "mpc/state_trust", self._on_trust, latched)
        self.create_subscription(String, "px4/state", self._on_px4_state, latched)
        self.pub_ref_pose = self.create_publisher(PoseStamped, "guidance/reference/pose", qos)
        self.pub_ref_twist = self.create_publisher(TwistStamped, "guidance/reference/twist", qos)
        self.pub_ref_accel = self.create_publisher(AccelStamped, "guidance/reference/accel", qos)
        self.pub_ref_tilt = self.create_publisher(Float64, "guidance/reference/tilt_max", qos)
        self.pub_mode = self.create_publisher(String, "guidance/mode", latched)
        self.pub_arm = self.create_publisher(Bool, "guidance/arm", latched)
        self.pub_status = self.create_publisher(String, "guidance/status", latched)
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self.create_service(Trigger, "guidance/start", self._on_start)
        self.create_service(Trigger, "guidance/land", self._on_land)
        # The timeouts are live (`ros2 param set`); the descriptors have checked the range.
        self.add_post_set_parameters_callback(self._on_params_set)
        self.tick_timer = self.create_timer(1.0 / self.params["rate_hz"], self._on_timer)
        self.create_timer(self.params["diagnostics_period_s"], self._publish_diagnostics)
        # Mode and arm are latched only once a UAV state has been seen: a guidance that
        # starts while the vehicle flies must never send "disarmed" first.
        self.pub_status.publish(String(data="waiting for the UAV pose"))
        how = (f"once the UAV state is steady for {self._autostart.steady_s:g} s and the "
               f"target estimator streams" if self.params["autostart"] else "on guidance/start")
        self.get_logger().info(f"guidance: z_track {self.cfg.z_track:g} m, take-off {how}")

    def _on_params_set(self, parameters) -> None:
        for param in parameters:
            if param.name in self.params:
                self.params[param.name] = param.value
        for fr in (self.pose_fresh, self.twist_fresh, self._thrust_fresh):
            fr.timeout_s = self.params["stale_timeout_s"]
        self._target_fresh.timeout_s = self.params["target_timeout_s"]


    # --- inputs: rejected samples never replace the last good one --------------------



    def _on_target_pose(self, msg: PoseStamped) -> None:
        if self.guard.accept("target_pose", conv.pose_from_msg(msg), self._now()):
            self._add_target_part("pose", msg)

    def _on_target_twist(self, msg: TwistStamped) -> None:
        if self.guard.accept("target_twist", conv.twist_from_msg(msg), self._now()):
            self._add_target_part("twist", msg)

    def _on_target_accel(self, msg: AccelStamped) -> None:
        if np.all(np.isfinite(conv.accel_from_msg(msg))):
            self._add_target_part("accel", msg)
        else:
            self.guard.rejected["target_accel.non_finite"] += 1

    def _on_last_measurement(self, msg: TimeReference) -> None:
        t_meas = conv.stamp_to_sec(msg.time_ref)
        if t_meas > self._now() + self.guard.future_tolerance_s:
            self.guard.rejected["target_last_measurement.future_stamp"] += 1
            return
        self._t_meas = t_meas

    def _on_detected(self, msg: Bool) -> None:
        self._tdetected = bool(msg.data)
        self._estimator_heard = self._now()

    def _on_thrust(self, msg: Vector3Stamped) -> None:
        z = float(msg.vector.z)
        if math.isfinite(z):
            self._thrust = (conv.stamp_to_sec(msg.header.stamp), z)
            self._thrust_fresh.arrived(self._thrust[0], self._now())
        else:
            self.guard.rejected["thrust_setpoint.non_finite"] += 1

    def _on_trust(self, msg: String) -> None:
        try:
            self._trust = conv.trust_from_msg(msg)
        except ValueError as exc:
            self.guard.rejected["state_trust.malformed"] += 1
            throttled(self).warn(str(exc), 1.0)

    def _on_px4_state(self, msg: String) -> None:
        try:
            self._autopilot = conv.autopilot_from_msg(msg, self._now())
        except ValueError as exc:
            self.guard.rejected["px4_state.malformed"] += 1
            throttled(self).warn(str(exc), 1.0)


    def _add_target_part(self, part: str, msg) -> None:
        """File pose, twist or accel under its stamp; once a stamp has all three and is
        the newest so far, it becomes the current estimate (older parts are dropped)."""
        done = self._target_parts.offer(part, conv.stamp_to_ns(msg.header.stamp), msg)
        if done is not None:
            self._target_set = (*done[1:], self._tdetected)
            self._target_fresh.arrived(conv.stamp_to_sec(msg.header.stamp), self._now())

    def _target(self, now: float) -> TargetEstimate:
        if self._target_set is None:
            return TargetEstimate(now, np.zeros(3), detected=False)
        p, tw, a, detected = self._target_set
        if not self._target_fresh.fresh(now):
            # The estimator fell silent: its last word says nothing about "now".
            if detected:
                self.counts["target_stale"] += 1
                throttled(self).warn("target estimate stale: treated as not detected", 1.0)
            detected = False
        return conv.target_from_msgs(p, tw, a, detected, self._t_meas, now)

    def _on_start(self, request, response):
        if self._started:
            response.success = False
            response.message = f"already started (mode {self.guidance.mode.value})"
            return response
        self._start(self._now(), "guidance/start service")
        response.success = True
        response.message = "take-off requested"
        return response

    def _on_land(self, request, response):
        """``guidance/land``: land now where the vehicle is (the hardware profile's Ctrl-C)."""
        what = self.guidance.request_land(self._now(), "guidance/land")
        self._started = self._started and self.guidance.mode is not Mode.IDLE
        self.get_logger().warn(f"land requested (guidance/land): {what}")
        response.success = True
        response.message = what
        return response

    def _start(self, now: float, why: str) -> None:
        self.guidance.start(now)
        self._started = True
        self.get_logger().info(f"take-off requested ({why})")

    # --- the loop ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        try:
            self._tick()
        except Exception as exc:  # noqa: BLE001 - a flight node must not die of it
            self.counts["callback_error"] += 1
            throttled(self).error(f"guidance tick failed: {type(exc).__name__}: {exc}", 1.0)

    def _tick(self) -> None:
        now = self._now()
        if self._pose is None or self._twist is None:
            self.counts["waiting_for_uav"] += 1
            throttled(self).info("waiting for uav/pose and uav/twist", 5.0)
            return
        # Judged by arrival (Freshness): a hop late by the pipeline's latency is not stale.
        stale = [name for name, fr in (("uav/pose", self.pose_fresh),
                                       ("uav/twist", self.twist_fresh)) if not fr.fresh(now)]
        if stale and self._sim_time and self._waited < self.params["sim_wait_ticks"]:
            # Lockstep: the mocap pipeline has not caught up with sim time yet.
            self._waited += 1
            self.counts["lockstep_wait"] += 1
            return
        if not stale:
            self._waited = 0
        if stale:
            self._autostart.update(now, False, self._estimator_heard)
            # Never a reference from stale state; in flight the core goes FAILSAFE_DESCEND.
            self.counts["skipped_stale"] += 1
            why = f"stale {', '.join(stale)}"
            throttled(self).warn(f"no reference: {why}", 1.0)
            if self._mode is not None:
                out = self.guidance.state_lost(now, why)
                self._log_transitions()
                self._publish_state(out.mode, out.armed, out.reason)
            return
        if self.params["autostart"] and not self._started:
            # The arm request must reach the vehicle side and the reference a controller:
            # a run took off 2.1 s before the plant had matched guidance/arm.
            unheard = ", ".join(name for name, pub in (("guidance/arm", self.pub_arm),
                                                       ("guidance/reference", self.pub_ref_pose))
                                if pub.get_subscription_count() == 0)
            waits = self._autostart.update(now, True, self._estimator_heard, unheard)
            if not waits:
                self._start(now, "autostart: UAV state steady, target estimator streaming")
            else:
                self.counts["autostart_waits"] += 1
                throttled(self).info(f"autostart: waiting for {waits}", 5.0)
        thrust = (self._thrust[1] if self._thrust is not None
                  and self._thrust_fresh.fresh(now) else None)
        # The controller's verdict counts while the controller speaks (its thrust is fresh).
        trust = self._trust if thrust is not None else None
        try:
            out = self.guidance.update(now, self._pose, self._twist, self._target(now),
                                       thrust=thrust, trust=trust, autopilot=self._autopilot)
        except ValueError as exc:
            # Only a clock going back can get here (inputs are guarded): skip the tick.
            self.counts["update_error"] += 1
            throttled(self).error(f"no reference: {exc}", 1.0)
            return
        self._log_transitions()
        heading = frames.yaw_from_quat(frames.quat_normalize(self._pose.orientation))
        if out.mode is Mode.IDLE:
            self._held_yaw = None
        elif self._held_yaw is None:
            self._held_yaw = heading
        hold = heading if self._held_yaw is None else self._held_yaw
        pose, twist, accel = conv.reference_to_msgs(out.reference, self.frame_id, hold)
        self.pub_ref_pose.publish(pose)
        self.pub_ref_twist.publish(twist)
        self.pub_ref_accel.publish(accel)
        tilt = out.reference.tilt_max
        self.pub_ref_tilt.publish(Float64(data=0.0 if tilt is None else float(tilt)))
        self.counts["published"] += 1
        self._publish_state(out.mode, out.armed, out.reason)

    def _log_transitions(self) -> None:
        for tr in self.guidance.transitions[self._n_transitions:]:
            text = f"mode {tr.from_mode.value} -> {tr.to_mode.value}: {tr.reason}"
            if tr.to_mode.value.startswith("FAILSAFE") or tr.to_mode is Mode.ABORT:
                self.get_logger().warn(text)
            else:
                self.get_logger().info(text)
        self._n_transitions = len(self.guidance.transitions)
        if self.guidance.end_reason and self.counts["end_logged"] == 0 and not self.guidance.armed:
            self.counts["end_logged"] += 1
            self.get_logger().info(f"motors off: {self.guidance.end_reason}")

    def _publish_state(self, mode: Mode, armed: bool, status: str) -> None:
        """Mode, arm and status, each only when it changed (all latched)."""
        if mode != self._mode:
            self._mode = mode
            self.pub_mode.publish(String(data=mode.value))
        if armed != self._armed:
            self._armed = armed
            self.pub_arm.publish(Bool(data=bool(armed)))
            self.get_logger().info(f"arm: {bool(armed)}")
        if status != self._status:
            self._status = status
            self.pub_status.publish(String(data=status))

    def _publish_diagnostics(self) -> None:
        g = self.guidance
        # ERROR: aborted, or armed with no UAV state to guide from; WARN: ticks skipped as
        # stale, update errors, a stale target or rejected inputs since the last report.
        no_uav = g.armed and (self._pose is None or self._twist is None)
        level, grown = self._health.level(
            {**pick(self.counts, ("skipped_stale", "update_error", "target_stale")),
             **prefixed("rejected", self.guard.rejected)},
            failed=g.mode in (Mode.ABORT, Mode.FAILSAFE_HOLD, Mode.FAILSAFE_DESCEND)
            or no_uav)
        message = f"{g.mode.value}: {self._status}" + since_note(grown)
        age = math.inf if self._t_meas is None else self._now() - self._t_meas
        values = {
            "mode": g.mode.value,
            "armed": g.armed,
            "started": self._started,
            "search_count": g.search_count,
            "end_reason": g.end_reason,
            "position_lost": g.position_lost,
            "controller_trust": "unknown" if self._trust is None else self._trust.level.value,
            "autopilot": ("unknown" if self._autopilot is None else
                          f"armed={self._autopilot.armed} offboard={self._autopilot.offboard}"),
            "transitions": len(g.transitions),
            "target_age_s": f"{age:.3f}",
            "uav_pose_latency_s": ("none" if self.pose_fresh.latency_s is None
                                   else f"{self.pose_fresh.latency_s:.3f}"),
            "uav_pose_max_latency_s": f"{self.pose_fresh.max_seen_latency_s:.3f}",
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"rejected.{k}": v for k, v in sorted(self.guard.rejected.items())},
            "target_sets": self._target_parts.paired,
            **prefixed("target_parts_discarded", self._target_parts.discarded),
        }
        self.diag.publish([Report("state machine", level, message, values)])


def main(args=None) -> int:
    return run_node(GuidanceNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
