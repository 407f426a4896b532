"""mpc_controller: the 50 Hz MPC position loop as an rclpy node (thin wrapper over the core).

Subscribes ``uav/pose``, ``uav/twist`` (the vehicle, ``map``), ``guidance/reference/pose``,
``guidance/reference/twist`` (r(k); yaw from the pose orientation), the optional
``guidance/reference/accel`` (feed-forward for the horizon preview) and ``guidance/arm``.
Publishes ``mpc/attitude_setpoint`` (QuaternionStamped, FLU -> map) and
``mpc/thrust_setpoint`` (Vector3Stamped, z = normalised collective thrust 0..1) with the
same stamp, ``mpc/setpoint_origin`` (sensor_msgs/TimeReference: header = the setpoint's,
``time_ref`` = the stamp of the uav/pose, i.e. the mocap sample, it was computed from; the
latency is measured from it by ``mpc-landing bench graph``), and its status on
``/diagnostics`` ("mpc_controller: mpc"). Parameters:
:class:`core.flight.node_params.MpcControllerParams` (node level) and ``mpc.*``, the core's
``MPCSettings`` (read-only); units and ranges in ``docs/parameters.md``.

Setpoints are published only while armed. The MPC runs inside its onboard failsafe layer
(:class:`mpc_landing.core.flight.safe_controller.SafeController`, ``mpc.failsafe.*``): the
UAV state is judged every period (stale, frozen, jumped, diverged: see
:mod:`mpc_landing.core.flight.state_monitor`) and, when it is not trusted, the node flies
level and descends at a set rate on its own instead of stopping (PX4 would hold the last
setpoint until COM_OF_LOSS_T); a reference that last arrived more than ``stale_timeout_s``
ago means the guidance is silent: hold, then descend in place. Every input's staleness is
judged by its arrival on the node clock (:class:`core.flight.input_guards.Freshness`: the
time since it arrived, and an input older than ``max_latency_s`` when it arrived is stale;
on sim time by its stamp, as the lockstep pacing needs), not by the mocap stamp at every
hop. Only after ``mpc.failsafe.blind_handover_s`` without
a trusted state does the stream stop, so that PX4's own offboard-loss Land takes over.
On sim time (lockstep) a stale state first means the pipeline has not caught up with the
plant: up to ``sim_wait_ticks`` ticks pass without a setpoint (the plant waits for its
watchdog) before the failsafe flies; a state stamped ahead of the clock (the plant
publishes a step's samples before its ``/clock``) is stepped on when that ``/clock`` comes
(a clock jump callback), so its setpoint carries the time the plant waits for. The verdict is published on ``mpc/state_trust`` (std_msgs/String, JSON, latched, on
change) for the guidance. No exception leaves the timer callback: a solver failure is a
fallback step, counted in the diagnostics.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from geometry_msgs.msg import (
    AccelStamped,
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64, String

from mpc_landing.core.flight.health import Health, Report, pick, prefixed, since_note
from mpc_landing.core.flight.input_guards import Freshness, InputGuard
from mpc_landing.core.flight.mpc import PositionMPC, Status
from mpc_landing.core.flight.node_params import MpcControllerParams
from mpc_landing.core.flight.safe_controller import SafeController
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.intra import IntraNode
from mpc_landing.nodes.params import declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled
from mpc_landing.nodes.vehicle_inputs import VehicleStateInputs


class MpcController(VehicleStateInputs, IntraNode):
    """Wires topics and a 50 Hz timer to :class:`PositionMPC`."""

    NODE_NAME = "mpc_controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, MpcControllerParams)
        self.settings = root.mpc
        self.mpc = PositionMPC(self.settings)
        self.safe = SafeController(self.mpc)
        self.guard = InputGuard()
        self.frame_id = self.params["frame_id"]
        self._ref_pose = self._ref_twist = None
        self._ref_accel: tuple[float, np.ndarray] | None = None
        self._armed = False
        self.counts: collections.Counter = collections.Counter()
        self._solve_us: collections.deque = collections.deque(maxlen=500)
        self._last_status = "none"
        self._trust_text: str | None = None
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._waited = 0
        self._published_at_report = 0
        qos = pipeline_qos()
        p = self.params
        self._subscribe_vehicle_state(qos, self.settings.failsafe.stale_timeout_s,
                                      p["max_latency_s"])
        lat = self.pose_fresh.max_latency_s        # 0 on sim time
        self._ref_fresh = {k: Freshness(p["stale_timeout_s"], lat)
                           for k in ("pose", "twist", "accel")}
        self.create_subscription(PoseStamped, "guidance/reference/pose", self._on_ref_pose, qos)
        self.create_subscription(TwistStamped, "guidance/reference/twist", self._on_ref_twist, qos)
        self.create_subscription(AccelStamped, "guidance/reference/accel", self._on_ref_accel, qos)
        # The guidance's tilt bound for the step (keeps the pad in view); 0 = none.
        self._ref_tilt: float | None = None
        self._ref_fresh["tilt"] = Freshness(p["stale_timeout_s"], lat)
        self.create_subscription(Float64, "guidance/reference/tilt_max", self._on_ref_tilt, qos)
        self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.pub_att = self.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", qos)
        self.pub_thr = self.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", qos)
        self.pub_trust = self.create_publisher(String, "mpc/state_trust", latched_qos())
        # Which mocap sample each setpoint was computed from: the latency is measured end to
        # end from the sample's stamp (mocap_bridge keeps it on uav/pose), not inferred.
        self.pub_origin = self.create_publisher(TimeReference, "mpc/setpoint_origin", qos)
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self._period = 1.0 / self.params["rate_hz"]
        self._event_trigger = self.params["trigger"] == "state"
        self._last_step_stamp: float | None = None     # stamp of the state last stepped on
        self._last_event_now: float | None = None      # node clock of the last state step
        # trigger state: the period timer runs only while no state steps (before the first,
        # and from 1.5 periods after the last, when the watchdog starts it); the state steps
        # cancel it, so a flowing pipeline costs no timer wake-ups. trigger timer: it runs.
        self._timer = self.create_timer(self._period, self._on_timer)
        #: Composed process (onboard.share_tick): called after each state step (its setpoint
        #: is out), and when the watchdog finds the states stopped; None as a separate process.
        self.after_state_step = None
        self.on_state_watchdog = None
        self._watchdog = None
        if self._event_trigger:
            self._watchdog = self.create_timer(1.5 * self._period, self._on_watchdog)
            self._watchdog.cancel()
        self._state_waits_clock = False
        self._clock_jump = None
        if self._sim_time:
            self._clock_jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                              on_clock_change=False),
                post_callback=self._on_clock_jump)
        self.create_timer(self.params["diagnostics_period_s"], self._publish_diagnostics)
        self.get_logger().info(
            f"MPC '{self.settings.name}': model {self.settings.model}, n_p={self.settings.n_p}, "
            f"n_c={self.settings.n_c}, solver {self.settings.solver}")

    # --- inputs: rejected samples never replace the last good one --------------------

    def _on_ref_pose(self, msg: PoseStamped) -> None:
        s, now = conv.pose_from_msg(msg), self._now()
        if self.guard.accept("reference_pose", s, now):
            self._ref_pose = msg
            self._ref_fresh["pose"].arrived(s.t, now)

    def _on_ref_twist(self, msg: TwistStamped) -> None:
        s, now = conv.twist_from_msg(msg), self._now()
        if self.guard.accept("reference_twist", s, now):
            self._ref_twist = msg
            self._ref_fresh["twist"].arrived(s.t, now)

    def _on_ref_accel(self, msg: AccelStamped) -> None:
        a = conv.accel_from_msg(msg)
        if np.all(np.isfinite(a)):
            self._ref_accel = (conv.stamp_to_sec(msg.header.stamp), a)
            self._ref_fresh["accel"].arrived(self._ref_accel[0], self._now())
        else:
            self.guard.rejected["reference_accel.non_finite"] += 1

    def _on_ref_tilt(self, msg: Float64) -> None:
        v = float(msg.data)
        now = self._now()
        if math.isfinite(v) and 0.0 <= v <= math.pi / 2:
            self._ref_tilt = v if v > 0.0 else None
            self._ref_fresh["tilt"].arrived(now, now)
        else:
            self.guard.rejected["reference_tilt_max.out_of_range"] += 1

    def _on_arm(self, msg: Bool) -> None:
        if msg.data != self._armed:
            self.get_logger().info(f"arm request: {msg.data}")
            self.safe.reset()
        self._armed = bool(msg.data)

    # --- the loop ------------------------------------------------------------------------

    def _on_pose(self, msg: PoseStamped) -> None:
        super()._on_pose(msg)
        self._state_completed()

    def _on_twist(self, msg: TwistStamped) -> None:
        super()._on_twist(msg)
        self._state_completed()

    def _state_completed(self) -> None:
        """The state is complete once the pose and the twist of one stamp are both in,
        whichever came last (between processes the two topics keep no common order): step
        at once (``trigger: state``), at most once per 0.8 period of stamps."""
        if not (self._event_trigger and self._armed and self._pose is not None
                and self._twist is not None and abs(self._pose.t - self._twist.t) < 1e-6):
            return
        if (self._last_step_stamp is not None
                and self._pose.t - self._last_step_stamp < 0.8 * self._period):
            self.counts["state_decimated"] += 1
            return
        if self._sim_time and self._pose.t > self._now() + 1e-9:
            # Lockstep: the plant publishes a step's samples before its /clock. A state that
            # completes before that /clock is taken (in-process delivery hands it over at
            # once; between processes the order is the middleware's) waits for it: a
            # setpoint stamped with the old time would not be the one the plant waits for.
            self._state_waits_clock = True
            self.counts["state_waited_for_clock"] += 1
            return
        self._step("state")

    def _on_clock_jump(self, _jump) -> None:
        """Sim time moved (each /clock): step on a state that waited for this time."""
        if (self._state_waits_clock and self._pose is not None
                and self._pose.t <= self._now() + 1e-9):
            self._state_waits_clock = False
            self._state_completed()

    def _on_timer(self) -> None:
        """``trigger: timer``: every step. ``state``: only when no state-triggered step came
        for 1.5 periods (a stalled pipeline: the failsafe needs its ticks)."""
        if self._event_trigger and self._last_event_now is not None:
            if self._now() - self._last_event_now < 1.5 * self._period:
                return
        self._step("timer")

    def _on_watchdog(self) -> None:
        """``trigger: state``: 1.5 periods without a state step: step now, then on every
        tick of the period timer until states come again."""
        self._watchdog.cancel()
        self._timer.reset()
        self.counts["state_watchdog"] += 1
        if self.on_state_watchdog is not None:
            self.on_state_watchdog()
        self._step("timer")

    def _step(self, source: str) -> None:
        try:
            if source == "state":
                self._last_event_now = self._now()
                self._watchdog.reset()
                if not self._timer.is_canceled():
                    self._timer.cancel()
            if self._pose is not None:
                self._last_step_stamp = self._pose.t
            self.counts[f"steps_{source}"] += 1
            self._tick()
            if source == "state" and self.after_state_step is not None:
                self.after_state_step()
        except Exception as exc:  # noqa: BLE001 - a flight node must not die of it
            self.counts["callback_error"] += 1
            throttled(self).error(f"control step failed: {type(exc).__name__}: {exc}", 1.0)

    def _tick(self) -> None:
        if not self._armed:
            return
        now = self._now()
        fresh = {k: fr.fresh(now) for k, fr in self._ref_fresh.items()}
        state = None
        if self._pose is not None and self._twist is not None:
            # The pose's stamp (a sample is judged once, by it); a twist that stopped
            # while the pose goes on counts as no state at all.
            if self._pose.t - self._twist.t <= self.settings.failsafe.stale_timeout_s:
                state = conv.vehicle_state(self._pose, self._twist)
            else:
                self.counts["twist_stale"] += 1
        # The UAV state's age by its arrival (Freshness; on sim time by its stamp).
        state_age = self.pose_fresh.age(now)
        # On sim time a silent guidance is first a graph that has not caught up either: the
        # reference's age counts for the lockstep wait as the state's does.
        ref_age = self._ref_fresh["pose"].age(now) if self._ref_pose is not None else 0.0
        if state is not None and self._lockstep_wait(max(state_age, ref_age)):
            return
        ref = None
        if (self._ref_pose is not None and self._ref_twist is not None
                and fresh["pose"] and fresh["twist"]):
            accel = None
            if self._ref_accel is not None and fresh["accel"]:
                accel = self._ref_accel[1]
            ref = conv.reference_from_msgs(self._ref_pose, self._ref_twist, accel)
            if self._ref_tilt is not None and fresh["tilt"]:
                ref = dataclasses.replace(ref, tilt_max=self._ref_tilt)
        out = self.safe.step(now, state, ref, state_age_s=state_age if state else None)
        self._publish_trust(out.trust)
        if out.action.value != "NOMINAL":
            throttled(self).warn(f"{out.action.value}: {out.detail}", 1.0)
        cmd = out.command
        if cmd is None:
            self.counts["no_setpoint"] += 1
            return
        self._last_status = cmd.status.value
        if cmd.status is Status.INVALID_INPUT:
            self.counts["invalid_input"] += 1
            throttled(self).error(f"no setpoint: {cmd.detail}", 1.0)
            return
        if cmd.status in (Status.FALLBACK_QP_FAILED, Status.FALLBACK_SOLVER_ERROR):
            self.counts["qp_fallback" if cmd.status is Status.FALLBACK_QP_FAILED
                        else "solver_error"] += 1
            throttled(self).warn(f"QP failed ({cmd.detail}), bounded fallback sent", 1.0)
        self._solve_us.append(cmd.step_time_s * 1e6)
        att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(now, cmd.orientation, cmd.thrust),
                                         self.frame_id)
        self.pub_att.publish(att)
        self.pub_thr.publish(thr)
        if state is not None:
            origin = TimeReference(time_ref=conv.sec_to_stamp(state.t), source="uav/pose")
            origin.header = att.header
            self.pub_origin.publish(origin)
        self.counts["published"] += 1

    def _lockstep_wait(self, age: float) -> bool:
        """On sim time, the lockstep plant steps on each setpoint: a controller that answers
        from a stale state lets sim time outrun the mocap pipeline, one that waits gives it
        the plant's watchdog period to catch up (the pacing lockstep relies on). True: skip
        this tick. In real time (no sim time) never: the failsafe acts at once."""
        if (age <= self.settings.failsafe.stale_timeout_s or not self._sim_time
                or self._waited >= self.params["sim_wait_ticks"]):
            self._waited = 0 if age <= self.settings.failsafe.stale_timeout_s else self._waited
            return False
        self._waited += 1
        self.counts["lockstep_wait"] += 1
        return True

    def _publish_trust(self, trust) -> None:
        """``mpc/state_trust`` when the level or the reason changed."""
        key = f"{trust.level.value}|{trust.reason}"
        if key != self._trust_text:
            self._trust_text = key
            self.pub_trust.publish(conv.trust_to_msg(trust))
            text = f"UAV state {trust.level.value}" + (f": {trust.reason}" if trust.reason else "")
            if trust.trusted:
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)

    def _publish_diagnostics(self) -> None:
        # ERROR: armed and nothing to control from (an input never came, or every tick
        # since the last report was skipped), a failsafe action or an untrusted UAV state;
        # WARN: skips, fallbacks, rejections since the last report.
        never = any(x is None for x in (self._pose, self._twist, self._ref_pose,
                                        self._ref_twist))
        published = self.counts["published"]
        idle = published == self._published_at_report
        self._published_at_report = published
        trust = self.safe.monitor.verdict
        failsafe = self.safe.action.value != "NOMINAL"
        level, grown = self._health.level(
            {**pick(self.counts, ("skipped_stale", "qp_fallback", "invalid_input",
                                  "solver_error", "callback_error")),
             **prefixed("rejected", self.guard.rejected)},
            failed=self._armed and (never or idle or failsafe or not trust.trusted))
        message = (f"last status {self._last_status}, {self.safe.action.value}, UAV state "
                   f"{trust.level.value}" + (f" ({trust.reason})" if trust.reason else "")
                   + since_note(grown))
        times = np.array(self._solve_us) if self._solve_us else np.zeros(1)
        values = {
            "armed": self._armed,
            "action": self.safe.action.value,
            "trust": trust.level.value,
            "trust_reason": trust.reason,
            **{f"monitor.{k}": v for k, v in sorted(self.safe.monitor.counts.items())},
            **{f"action.{k}": v for k, v in sorted(self.safe.counts.items())},
            **{f"mpc_fallback.{k}": v for k, v in sorted(self.mpc.fallbacks.items())},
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
