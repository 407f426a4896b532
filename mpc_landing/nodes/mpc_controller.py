"""mpc_controller: the 50 Hz MPC position loop as an rclpy node (thin wrapper over the core).

Subscribes ``uav/pose``, ``uav/twist`` (the vehicle, ``map``), ``guidance/reference/pose``,
``guidance/reference/twist`` (r(k); yaw from the pose orientation), the optional
``guidance/reference/accel`` (feed-forward for the horizon preview) and ``guidance/arm``.
Publishes ``mpc/attitude_setpoint`` (QuaternionStamped, FLU -> map) and
``mpc/thrust_setpoint`` (Vector3Stamped, z = normalised collective thrust 0..1) with the
same stamp, and ``mpc/diagnostics``.

Setpoints are published only while armed. The MPC runs inside its onboard failsafe layer
(:class:`mpc_landing.core.flight.safe_controller.SafeController`, ``mpc.failsafe.*``): the
UAV state is judged every period (stale, frozen, jumped, diverged: see
:mod:`mpc_landing.core.flight.state_monitor`) and, when it is not trusted, the node flies
level and descends at a set rate on its own instead of stopping (PX4 would hold the last
setpoint until COM_OF_LOSS_T); a reference older than ``stale_timeout_s`` means the guidance
is silent: hold, then descend in place. Only after ``mpc.failsafe.blind_handover_s`` without
a trusted state does the stream stop, so that PX4's own offboard-loss Land takes over.
On sim time (lockstep) a stale state first means the pipeline has not caught up with the
plant: up to ``sim_wait_ticks`` ticks pass without a setpoint (the plant waits for its
watchdog) before the failsafe flies. The verdict is published on ``mpc/state_trust`` (std_msgs/String, JSON, latched, on
change) for the guidance. No exception leaves the timer callback: a solver failure is a
fallback step, counted in the diagnostics.
"""

from __future__ import annotations

import collections

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    AccelStamped,
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.node import Node
from std_msgs.msg import Bool, String

from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.input_guards import InputGuard
from mpc_landing.core.flight.mpc import MPCSettings, PositionMPC, Status
from mpc_landing.core.flight.safe_controller import SafeController
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.params import ParamSpec, StartupError, declare, nested
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.vehicle_inputs import VehicleStateInputs

_D = MPCSettings()
_O = _D.observer
_F = _D.failsafe

#: Node parameters (names relative to the node). Units in each description.
PARAMS = (
    ParamSpec("rate_hz", 50.0, "control rate [Hz]; must equal 1/mpc.ts_s", 1.0, 1000.0, read_only=True),
    ParamSpec("stale_timeout_s", 0.1, "max age of the reference [s]; older: the guidance is "
              "silent (hold, then descend in place); the UAV state's age is judged by "
              "mpc.failsafe.stale_timeout_s", 0.005, 5.0, read_only=True),
    ParamSpec("diagnostics_period_s", 1.0, "diagnostics publishing period [s]", 0.1, 60.0,
              read_only=True),
    ParamSpec("sim_wait_ticks", 5, "on sim time (lockstep) a stale UAV state first means the "
              "graph has not caught up: skip up to this many ticks (no setpoint: the plant "
              "waits for its watchdog) before the failsafe flies [-]; 0 = never wait", 0, 100,
              read_only=True),
    ParamSpec("frame_id", "map", "frame of the attitude setpoint", read_only=True),
    ParamSpec("mpc.name", _D.name, "configuration label"),
    ParamSpec("mpc.model", _D.model, "prediction model: paper | attitude_lag", read_only=True),
    ParamSpec("mpc.mass_kg", _D.mass_kg, "vehicle mass [kg]", 0.01, 100.0, read_only=True),
    ParamSpec("mpc.gravity", _D.gravity, "gravity [m/s^2]", 0.1, 100.0, read_only=True),
    ParamSpec("mpc.ts_s", _D.ts_s, "sampling time [s]", 0.001, 1.0, read_only=True),
    ParamSpec("mpc.tau_attitude_s", _D.tau_attitude_s, "roll/pitch lag of the inner loop [s]",
              0.005, 5.0, read_only=True),
    ParamSpec("mpc.drag_per_s", _D.drag_per_s, "linear drag per axis in the model [1/s], each "
              ">= 0", read_only=True),
    ParamSpec("mpc.n_p", _D.n_p, "prediction horizon [steps]", 1, 400, read_only=True),
    ParamSpec("mpc.n_c", _D.n_c, "control horizon [steps]", 1, 200, read_only=True),
    ParamSpec("mpc.w_y", _D.w_y, "weights of [x, y, z, vx, vy, vz] errors [-], each >= 0",
              read_only=True),
    ParamSpec("mpc.w_du", _D.w_du, "weights of [u, phi, theta, psi] moves [-], each > 0",
              read_only=True),
    ParamSpec("mpc.u_max", _D.u_max, "upper input bounds [m*g, deg, deg, deg]", read_only=True),
    ParamSpec("mpc.u_min", _D.u_min, "lower input bounds [m*g, deg, deg, deg]", read_only=True),
    ParamSpec("mpc.solver", _D.solver, "proxsuite | daqp | unconstrained", read_only=True),
    ParamSpec("mpc.preview", _D.preview, "reference over the horizon: constant | velocity | "
              "acceleration", read_only=True),
    ParamSpec("mpc.hover_thrust", _D.hover_thrust, "normalised hover thrust [0..1]", 0.05, 0.95,
              read_only=True),
    ParamSpec("mpc.tilt_max_deg", _D.tilt_max_deg, "combined tilt bound [deg]", 1.0, 89.0,
              read_only=True),
    ParamSpec("mpc.compensate_delay", _D.compensate_delay, "predict the state over the "
              "measurement age and the input delay", read_only=True),
    ParamSpec("mpc.input_delay_s", _D.input_delay_s, "command path delay to compensate [s]",
              0.0, 1.0, read_only=True),
    ParamSpec("mpc.observer.enabled", _O.enabled, "disturbance observer on/off", read_only=True),
    ParamSpec("mpc.observer.q_state", _O.q_state, "observer state noise [-]", 1e-15, 1e3,
              read_only=True),
    ParamSpec("mpc.observer.q_disturbance", _O.q_disturbance, "observer disturbance noise [-]",
              1e-15, 1e3, read_only=True),
    ParamSpec("mpc.observer.r_measurement", _O.r_measurement, "observer measurement noise [-]",
              1e-15, 1e3, read_only=True),
    ParamSpec("mpc.failsafe.enabled", _F.enabled, "onboard failsafe (state monitor, failsafe "
              "descents) on/off", read_only=True),
    ParamSpec("mpc.failsafe.stale_timeout_s", _F.stale_timeout_s, "UAV state older than this "
              "is not trusted [s]", 0.005, 5.0, read_only=True),
    ParamSpec("mpc.failsafe.frozen_samples", _F.frozen_samples, "bit-identical poses in a row "
              "while flying that mean a frozen stream [-]", 2, 1000, read_only=True),
    ParamSpec("mpc.failsafe.airborne_thrust_ratio", _F.airborne_thrust_ratio, "thrust / hover "
              "at or above which a repeated pose is frozen data [-]", 0.0, 2.0, read_only=True),
    ParamSpec("mpc.failsafe.accel_noise", _F.accel_noise, "std of the commanded-acceleration "
              "error in the predictor [m/s^2]", 1e-6, 1e3, read_only=True),
    ParamSpec("mpc.failsafe.position_noise_m", _F.position_noise_m, "std of the position "
              "measurement [m]", 1e-9, 10.0, read_only=True),
    ParamSpec("mpc.failsafe.gate_sigmas", _F.gate_sigmas, "innovation gate [sigmas]", 1.0,
              100.0, read_only=True),
    ParamSpec("mpc.failsafe.gate_min_m", _F.gate_min_m, "innovation gate lower bound [m]", 0.0,
              10.0, read_only=True),
    ParamSpec("mpc.failsafe.step_gate_m", _F.step_gate_m, "sample-to-sample move beyond the "
              "predicted one that is a jump [m]", 0.001, 10.0, read_only=True),
    ParamSpec("mpc.failsafe.recovery_samples", _F.recovery_samples, "smooth samples before "
              "the trust comes back [-]", 1, 10000, read_only=True),
    ParamSpec("mpc.failsafe.input_delay_s", _F.input_delay_s, "command path delay of the "
              "predictor [s]", 0.0, 1.0, read_only=True),
    ParamSpec("mpc.failsafe.tau_attitude_s", _F.tau_attitude_s, "roll/pitch lag of the "
              "predictor [s]", 0.005, 5.0, read_only=True),
    ParamSpec("mpc.failsafe.drag_per_s", _F.drag_per_s, "horizontal linear drag of the "
              "predictor and the failsafe descent [1/s]", 0.0, 10.0, read_only=True),
    ParamSpec("mpc.failsafe.descent_speed", _F.descent_speed, "failsafe descent rate [m/s]",
              0.05, 3.0, read_only=True),
    ParamSpec("mpc.failsafe.brake_accel", _F.brake_accel, "horizontal braking bound of the "
              "failsafe descent [m/s^2]", 0.1, 10.0, read_only=True),
    ParamSpec("mpc.failsafe.brake_time_s", _F.brake_time_s, "time constant of that braking "
              "[s]", 0.05, 10.0, read_only=True),
    ParamSpec("mpc.failsafe.blind_handover_s", _F.blind_handover_s, "without a trusted state "
              "this long: stop the setpoints, PX4's Land takes over [s]", 0.1, 600.0,
              read_only=True),
    ParamSpec("mpc.failsafe.reference_hold_s", _F.reference_hold_s, "guidance silent, state "
              "trusted: hold this long, then descend in place [s]", 0.0, 600.0, read_only=True),
    ParamSpec("mpc.failsafe.descent_lead_m", _F.descent_lead_m, "failsafe height command lead "
              "[m]", 0.01, 5.0, read_only=True),
    ParamSpec("mpc.failsafe.land_thrust_ratio", _F.land_thrust_ratio, "own land detection: "
              "thrust at or below this x hover is low [-]", 0.05, 1.0, read_only=True),
    ParamSpec("mpc.failsafe.land_time_s", _F.land_time_s, "vertical standstill at low thrust "
              "this long -> ground idle [s]", 0.0, 60.0, read_only=True),
    ParamSpec("mpc.failsafe.land_speed_max", _F.land_speed_max, "vertical standstill below "
              "this [m/s]", 0.001, 5.0, read_only=True),
    ParamSpec("mpc.failsafe.idle_thrust", _F.idle_thrust, "ground idle thrust after the own "
              "confirmed landing [0..1]", 0.0, 0.2, read_only=True),
)


def settings_from_params(values: dict) -> MPCSettings:
    """The core settings from the declared parameters; StartupError naming the parameter."""
    try:
        settings = from_mapping(MPCSettings, nested(values, "mpc."), "mpc.")
    except ConfigError as exc:
        raise StartupError(f"parameter {exc}") from None
    if abs(values["rate_hz"] * settings.ts_s - 1.0) > 1e-6:
        raise StartupError(f"parameter 'rate_hz': {values['rate_hz']} Hz does not match "
                           f"mpc.ts_s = {settings.ts_s} s")
    return settings


class MpcController(VehicleStateInputs, Node):
    """Wires topics and a 50 Hz timer to :class:`PositionMPC`."""

    NODE_NAME = "mpc_controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params = declare(self, PARAMS)
        self.settings = settings_from_params(self.params)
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
        qos = pipeline_qos()
        self._subscribe_vehicle_state(qos)
        self.create_subscription(PoseStamped, "guidance/reference/pose", self._on_ref_pose, qos)
        self.create_subscription(TwistStamped, "guidance/reference/twist", self._on_ref_twist, qos)
        self.create_subscription(AccelStamped, "guidance/reference/accel", self._on_ref_accel, qos)
        self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.pub_att = self.create_publisher(QuaternionStamped, "mpc/attitude_setpoint", qos)
        self.pub_thr = self.create_publisher(Vector3Stamped, "mpc/thrust_setpoint", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "mpc/diagnostics", qos)
        self.pub_trust = self.create_publisher(String, "mpc/state_trust", latched_qos())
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
            self.safe.reset()
        self._armed = bool(msg.data)

    # --- the loop ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        try:
            self._tick()
        except Exception as exc:  # noqa: BLE001 - a flight node must not die of it
            self.counts["callback_error"] += 1
            self.get_logger().error(f"control step failed: {type(exc).__name__}: {exc}",
                                    throttle_duration_sec=1.0)

    def _tick(self) -> None:
        if not self._armed:
            return
        now = self._now()
        timeout = self.params["stale_timeout_s"]
        fresh = InputGuard.fresh
        state = None
        if self._pose is not None and self._twist is not None:
            # The pose's stamp (a sample is judged once, by it); a twist that stopped
            # while the pose goes on counts as no state at all.
            if self._pose.t - self._twist.t <= self.settings.failsafe.stale_timeout_s:
                state = conv.vehicle_state(self._pose, self._twist)
            else:
                self.counts["twist_stale"] += 1
        if state is not None and self._lockstep_wait(now - state.t):
            return
        ref = None
        if (self._ref_pose is not None and self._ref_twist is not None
                and fresh(conv.stamp_to_sec(self._ref_pose.header.stamp), now, timeout)
                and fresh(conv.stamp_to_sec(self._ref_twist.header.stamp), now, timeout)):
            accel = None
            if self._ref_accel is not None and fresh(self._ref_accel[0], now, timeout):
                accel = self._ref_accel[1]
            ref = conv.reference_from_msgs(self._ref_pose, self._ref_twist, accel)
        out = self.safe.step(now, state, ref)
        self._publish_trust(out.trust)
        if out.action.value != "NOMINAL":
            self.get_logger().warn(f"{out.action.value}: {out.detail}", throttle_duration_sec=1.0)
        cmd = out.command
        if cmd is None:
            self.counts["no_setpoint"] += 1
            return
        self._last_status = cmd.status.value
        if cmd.status is Status.INVALID_INPUT:
            self.counts["invalid_input"] += 1
            self.get_logger().error(f"no setpoint: {cmd.detail}", throttle_duration_sec=1.0)
            return
        if cmd.status in (Status.FALLBACK_QP_FAILED, Status.FALLBACK_SOLVER_ERROR):
            self.counts["qp_fallback" if cmd.status is Status.FALLBACK_QP_FAILED
                        else "solver_error"] += 1
            self.get_logger().warn(f"QP failed ({cmd.detail}), bounded fallback sent",
                                   throttle_duration_sec=1.0)
        self._solve_us.append(cmd.step_time_s * 1e6)
        att, thr = conv.setpoint_to_msgs(AttitudeThrustSetpoint(now, cmd.orientation, cmd.thrust),
                                         self.frame_id)
        self.pub_att.publish(att)
        self.pub_thr.publish(thr)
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
        st = DiagnosticStatus(name="mpc_controller: mpc", hardware_id="mpc_landing")
        bad = (self.counts["qp_fallback"] + self.counts["invalid_input"]
               + self.counts["solver_error"] + self.counts["callback_error"])
        trust = self.safe.monitor.verdict
        failsafe = self.safe.action.value not in ("NOMINAL",)
        st.level = (DiagnosticStatus.ERROR if failsafe or not trust.trusted else
                    DiagnosticStatus.WARN if bad else DiagnosticStatus.OK)
        st.message = (f"last status {self._last_status}, {self.safe.action.value}, UAV state "
                      f"{trust.level.value}" + (f" ({trust.reason})" if trust.reason else ""))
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
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args=None) -> int:
    return run_node(MpcController, args)


if __name__ == "__main__":
    raise SystemExit(main())
