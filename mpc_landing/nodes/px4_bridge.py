"""px4_bridge: the MAVLink offboard link to PX4 as an rclpy node (thin wrapper over
:mod:`mpc_landing.core.flight.offboard` and :mod:`mpc_landing.io.mavlink`).

Topics and services (names relative; design in ``docs/px4_link.md``):

| | name | type | QoS | meaning |
|---|---|---|---|---|
| sub | ``mpc/attitude_setpoint`` + ``mpc/thrust_setpoint`` | QuaternionStamped, Vector3Stamped | pipeline | paired by equal stamp; attitude FLU -> ``map`` |
| sub | ``guidance/arm`` | std_msgs/Bool | latched | True: OFFBOARD + arm; True -> False: touchdown confirmed |
| sub | ``uav/twist`` | TwistStamped | pipeline | vertical velocity [m/s; map] for the failsafe setpoint's descent; the ODOMETRY velocity |
| sub | ``uav/pose`` | PoseStamped | pipeline | forwarded to PX4 as ODOMETRY (``odometry.*``), and its age in the diagnostics |
| pub | ``px4/state`` | std_msgs/String | latched, on change | JSON of :class:`offboard.Px4Status`: known, armed, mode, landed_state, authority, left_offboard, joined_in_flight, phase, failsafe |
| pub | ``px4/battery`` | sensor_msgs/BatteryState | latched, on every SYS_STATUS / BATTERY_STATUS | voltage [V], current [A], percentage [0..1] |
| pub | ``px4_bridge/setpoint_sent`` | sensor_msgs/TimeReference | pipeline, only while someone listens | per setpoint sent at once (``send_on_setpoint``): header = the setpoint's stamp, ``time_ref`` = when its SET_ATTITUDE_TARGET left (node clock); with ``mpc/setpoint_origin`` the mocap-to-wire latency (``mpc-landing bench graph``) |
| pub | ``/diagnostics`` | DiagnosticArray, "px4_bridge: link" | diagnostics | link, lock, ignored messages by reason, session counts |
| srv | ``px4_bridge/kill`` | std_srvs/Trigger | | forced disarm (param2 21196), a motor kill, until PX4 reports disarmed |

Sends ODOMETRY of every new ``uav/pose`` (LOCAL_NED / BODY_FRD, estimator VISION, the
covariance of ``odometry.*``; :mod:`mpc_landing.core.flight.external_vision`) so EKF2 fuses
the mocap, answers PX4's TIMESYNC on receipt (the link is read at ``receive_rate_hz``) so
PX4 maps the ODOMETRY stamps onto its clock, and sends
SET_ATTITUDE_TARGET (FRD -> NED, converted in :mod:`mpc_landing.core.flight.frames`),
the mode and arm commands the session decides, and a 1 Hz HEARTBEAT as
MAV_TYPE_ONBOARD_CONTROLLER. It never arms or switches mode on its own initiative, only on
an arm request; on stale setpoints in flight it streams a level failsafe setpoint for
``failsafe_stream_s``, then stops so PX4's own failsafe takes over; it disarms only after a
touchdown confirmation and PX4's landed state; started while PX4 is armed in the air it joins
without any command. The kill is a service, never a latched topic: a restarted bridge must
not find an old kill waiting.

Parameters (:data:`PARAMS`, shipped in ``config/px4_bridge.yaml``, all read-only): the link
(``url``, ids, ``rate_hz``, ``heartbeat_period_s``), the session's settings
(:class:`offboard.SessionSettings`), ``signing_key_file`` (empty: no signing) and
``signing_link_id``, ``diagnostics_period_s``.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import select
import threading

from geometry_msgs.msg import (
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import BatteryState, TimeReference
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from mpc_landing.core.flight.external_vision import VisionForwarder
from mpc_landing.core.flight.health import Health, Report, pick, prefixed, since_note
from mpc_landing.core.flight.node_params import Px4BridgeParams
from mpc_landing.core.flight.offboard import OffboardSession, load_signing_key
from mpc_landing.core.flight.pairing import SetpointPairer
from mpc_landing.io.mavlink import MavlinkSender, open_link, setup_link_signing
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.intra import IntraNode
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled

_PAIR_DEPTH = 10


def battery_msg(voltage_v: float, current_a: float, remaining: float) -> BatteryState:
    """sensor_msgs/BatteryState of PX4's battery report (NaN where unknown)."""
    m = BatteryState()
    m.voltage, m.current, m.percentage = float(voltage_v), float(current_a), float(remaining)
    m.charge = m.capacity = m.design_capacity = m.temperature = math.nan
    m.present = math.isfinite(voltage_v)
    m.power_supply_status = (BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
                             if math.isfinite(current_a) and current_a > 0.0
                             else BatteryState.POWER_SUPPLY_STATUS_UNKNOWN)
    m.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LIPO
    return m


class ArrivalReader:
    """Waits on the link's socket in its own thread and wakes the executor when datagrams
    are in, at most once per ``min_interval_s``; the executor reads them (the session and
    the link stay single-threaded) and calls :meth:`drained`. Instead of a receive_rate_hz
    timer: a timer tick costs 124-133 us of CPU here (``mpc-landing bench plumbing``), and
    the PX4-like peer streams 22 messages a second (its periods in px4_peer.py); real PX4
    streams ATTITUDE and friends as well, which the bridge does not read, and then the
    wakes reach the cap."""

    def __init__(self, sock, wake_timer, min_interval_s: float):
        self._sock = sock
        self._wake = wake_timer
        self._min = float(min_interval_s)
        self._drained = threading.Event()
        self._drained.set()
        self._stop = threading.Event()
        self.wakes = 0
        self._thread = threading.Thread(target=self._run, name="px4_bridge_rx", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._sock], [], [], 0.2)
            except (OSError, ValueError):
                return                              # the socket was closed
            if not ready:
                continue
            self._drained.clear()
            self.wakes += 1
            try:
                self._wake.reset()
            except Exception:  # noqa: BLE001 - the timer is gone: the node is shutting down
                return
            while not self._drained.wait(0.2):      # until the executor has read them
                if self._stop.is_set():
                    return
            self._stop.wait(self._min)

    def drained(self) -> None:
        self._drained.set()

    def stop(self) -> None:
        self._stop.set()
        self._drained.set()
        self._thread.join(timeout=1.0)


class Px4Bridge(IntraNode):
    """Wires the setpoint topics, arm request and a MAVLink link to OffboardSession."""

    NODE_NAME = "px4_bridge"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, Px4BridgeParams)
        p = self.params
        url = root.url
        settings = root.session()
        if self.get_parameter("use_sim_time").value:
            # On sim time the lockstep plant waits for the pipeline: its latency in sim time
            # is the graph not having caught up, judged by the stamp as before.
            settings = dataclasses.replace(settings, max_latency_s=0.0)
        self.session = OffboardSession(settings)
        key = None
        if p["signing_key_file"]:
            try:
                key = load_signing_key(p["signing_key_file"])
            except ValueError as exc:
                raise StartupError(f"parameter 'signing_key_file': {exc}") from None
        try:
            self.mav_link = open_link(url, p["source_system"], p["source_component"])
        except (OSError, ValueError) as exc:
            raise StartupError(f"parameter 'url': cannot open '{url}': {exc}") from None
        if key is not None:
            setup_link_signing(self.mav_link, key, p["signing_link_id"])
        self.link = MavlinkSender(self.mav_link, p["target_system"], p["target_component"])
        self.counts: collections.Counter = collections.Counter()
        self.pairer = SetpointPairer(max_pending=_PAIR_DEPTH)
        self.vision = VisionForwarder(root.odometry)
        self._pose_t: float | None = None
        self._state_text = ""
        self._phase = "idle"
        self._n_events = self._n_link_events = 0
        self._battery_t: float | None = None
        qos = pipeline_qos()
        self.create_subscription(QuaternionStamped, "mpc/attitude_setpoint", self._on_att, qos)
        self.create_subscription(Vector3Stamped, "mpc/thrust_setpoint", self._on_thr, qos)
        self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        self.create_subscription(PoseStamped, "uav/pose", self._on_pose, qos)
        self.create_subscription(TwistStamped, "uav/twist", self._on_twist, qos)
        self.create_service(Trigger, "px4_bridge/kill", self._on_kill)
        self.pub_state = self.create_publisher(String, "px4/state", latched_qos())
        self.pub_battery = self.create_publisher(BatteryState, "px4/battery", latched_qos())
        self.pub_sent = self.create_publisher(TimeReference, "px4_bridge/setpoint_sent",
                                              pipeline_qos())
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_event_tick: float | None = None     # steady time of a setpoint's tick
        self._cmd_logged: tuple | None = None           # (command, time) last logged
        self.create_timer(1.0 / p["rate_hz"], self._on_tick, clock=steady)
        sock = getattr(self.mav_link, "sock", None)
        self._reader: ArrivalReader | None = None
        if p["receive_mode"] == "arrival" and sock is not None:
            # Woken by the reader thread (timer.reset() is the one cross-thread wake-up both
            # executors take: rclpy 7.1's EventsExecutor has no guard conditions).
            self._rx_wake = self.create_timer(1e-4, self._on_arrival, clock=steady)
            self._rx_wake.cancel()
            self._reader = ArrivalReader(sock, self._rx_wake, 1.0 / p["receive_rate_hz"])
            self._reader.start()
        else:
            self.create_timer(1.0 / p["receive_rate_hz"], self._on_receive, clock=steady)
        self.create_timer(p["heartbeat_period_s"], self._on_heartbeat, clock=steady)
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics, clock=steady)
        self.get_logger().info(f"MAVLink {url}: target {p['target_system']}/"
                               f"{p['target_component']}, own {p['source_system']}/"
                               f"{p['source_component']}, signing "
                               f"{'on' if key is not None else 'off'}")

    def _now(self) -> float:
        return self.now_s()

    # --- inputs --------------------------------------------------------------------------

    def _offer(self, kind: str, msg) -> None:
        pair = self.pairer.offer(kind, conv.stamp_to_ns(msg.header.stamp), msg)
        if pair is None:
            return
        try:
            sp = conv.setpoint_from_msgs(pair[1], pair[2])
            self.session.setpoint(sp.t, sp.orientation, sp.thrust, now=self._now())
            self.counts["setpoints_paired"] += 1
        except ValueError as exc:
            self.counts["setpoints_rejected"] += 1
            throttled(self).warn(f"setpoint rejected: {exc}", 1.0)
            return
        if self.params["send_on_setpoint"]:
            sent = self._tick_now(self._now())       # the setpoint leaves at once
            self._last_event_tick = now = self._now()
            self.counts["ticks_on_setpoint"] += 1
            if sent and self.pub_sent.get_subscription_count() > 0:
                out = TimeReference(time_ref=conv.sec_to_stamp(now), source="SET_ATTITUDE_TARGET")
                out.header = pair[1].header
                self.pub_sent.publish(out)

    def _on_att(self, msg: QuaternionStamped) -> None:
        self._offer("attitude", msg)

    def _on_thr(self, msg: Vector3Stamped) -> None:
        self._offer("thrust", msg)

    def _on_arm(self, msg: Bool) -> None:
        self.get_logger().info(f"arm request: {msg.data}")
        self.session.arm_request(self._now(), bool(msg.data))

    def _on_kill(self, request, response):
        self.get_logger().error("kill requested (px4_bridge/kill): forced disarm")
        self.session.kill(self._now())
        response.success = True
        response.message = "forced disarm (21196) sent until PX4 reports disarmed"
        return response

    def _on_pose(self, msg: PoseStamped) -> None:
        pose = conv.pose_from_msg(msg)
        self._pose_t = pose.t
        self._send_odometry(self.vision.pose(pose.t, pose.position, pose.orientation))

    def _on_twist(self, msg: TwistStamped) -> None:
        twist = conv.twist_from_msg(msg)
        self.session.vertical_velocity(twist.t, float(twist.linear[2]), now=self._now())
        self._send_odometry(self.vision.twist(twist.t, twist.linear))

    def _send_odometry(self, messages) -> None:
        for fields in messages:
            try:
                self.link.send_odometry(fields)
            except OSError as exc:
                self.counts["send_errors"] += 1
                throttled(self).warn(f"MAVLink send (ODOMETRY): {exc}", 1.0)

    # --- the loop ------------------------------------------------------------------------

    def _receive(self, now: float) -> None:
        try:
            self.link.receive(self.session, now)
        except OSError as exc:
            self.counts["receive_errors"] += 1
            throttled(self).warn(f"MAVLink receive: {exc}", 1.0)

    def _on_receive(self) -> None:
        self._receive(self._now())

    def _on_arrival(self) -> None:
        """``receive_mode: arrival``: datagrams are waiting (the reader thread said so)."""
        self._rx_wake.cancel()
        self.counts["receive_wakes"] += 1
        try:
            self._receive(self._now())
        finally:
            self._reader.drained()

    def _on_tick(self) -> None:
        """The rate_hz timer: the session's tick, unless a setpoint ticked it within 0.9
        period (``send_on_setpoint``)."""
        now = self._now()
        if (self._last_event_tick is not None
                and now - self._last_event_tick < 0.9 / self.params["rate_hz"]):
            return
        self.counts["ticks_on_timer"] += 1
        self._tick_now(now)

    def _tick_now(self, now: float) -> bool:
        """One session tick; returns whether a SET_ATTITUDE_TARGET was sent."""
        self._receive(now)
        tick = self.session.tick(now)
        self._phase = tick.phase
        sent = False
        try:
            self.link.send(tick, now)
            sent = tick.send_setpoint
        except OSError as exc:
            self.counts["send_errors"] += 1
            throttled(self).warn(f"MAVLink send: {exc}", 1.0)
        if tick.command is not None:
            # Each new command at once, its repeats at most once a second (a throttle on the
            # call site would hide an arm sent right after the mode request).
            last = self._cmd_logged
            if last is None or last[0] != tick.command or now - last[1] >= 1.0:
                self._cmd_logged = (tick.command, now)
                self.get_logger().info(f"command {tick.command.value} ({tick.phase})")
        self._log_events()
        text = self.session.status(now).to_json()
        if text != self._state_text:
            self._state_text = text
            self.pub_state.publish(String(data=text))
        self._publish_battery(now)
        return sent

    def _log_events(self) -> None:
        log = self.get_logger()
        for events, attr in ((self.link.events, "_n_link_events"), (self.session.events, "_n_events")):
            start = getattr(self, attr)
            for _, text in events[start:]:
                if any(w in text for w in ("left OFFBOARD", "failsafe:", "joined", "kill",
                                           "not disarmed")):
                    log.warn(text)
                else:
                    log.info(text)
            setattr(self, attr, len(events))

    def _publish_battery(self, now: float) -> None:
        b = self.session.last_battery
        if b is None or b[0] == self._battery_t:
            return
        self._battery_t = b[0]
        msg = battery_msg(*b[1:])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_battery.publish(msg)

    def _on_heartbeat(self) -> None:
        try:
            self.link.heartbeat()
        except OSError:
            self.counts["send_errors"] += 1

    def _publish_diagnostics(self) -> None:
        now = self._now()
        status = self.session.status(now)
        # ERROR: PX4 in failsafe or out of OFFBOARD; WARN: no PX4 heartbeat yet, or halves
        # discarded / foreign or bad messages since the last report.
        level, grown = self._health.level(
            {**prefixed("discarded_halves", self.pairer.discarded),
             **prefixed("link", pick(self.link.counts,
                                     ("bad_data", "foreign_address", "foreign_system")))},
            failed=bool(status.failsafe or status.left_offboard), degraded=not status.known)
        message = (f"{status.mode}, phase {status.phase}"
                   + (f", failsafe {status.failsafe}" if status.failsafe else "")
                   + (", PX4 left OFFBOARD" if status.left_offboard else "") + since_note(grown))
        addr = self.link.autopilot_address
        values = {
            "url": self.params["url"],
            "px4_heartbeat": status.known,
            "armed": status.armed,
            "landed_state": status.landed_state,
            "authority": status.authority,
            "joined_in_flight": status.joined_in_flight,
            "setpoint_fresh": self.session.fresh(now),
            "setpoint_age_s": f"{min(self.session.setpoint_age(now), 999.0):.3f}",
            "setpoint_latency_s": ("none" if self.session.setpoint_latency_s is None
                                   else f"{self.session.setpoint_latency_s:.3f}"),
            "failsafe_hover_thrust": f"{self.session.hover_estimate:.3f}",
            "autopilot_address": "none" if addr is None else f"{addr[0]}:{addr[1]}",
            "signing_refused": getattr(self.mav_link, "signing_refused", "signing off"),
            "unsent_before_lock": self.mav_link.unsent,
            "uav_pose_age_s": "none" if self._pose_t is None else f"{now - self._pose_t:.3f}",
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"link.{k}": v for k, v in sorted(self.link.counts.items())},
            **{f"session.{k}": v for k, v in sorted(self.session.counts.items())},
            **{f"discarded_halves.{k}": v for k, v in sorted(self.pairer.discarded.items())},
            **{f"odometry.{k}": v for k, v in sorted(self.vision.counts.items())},
        }
        self.diag.publish([Report("link", level, message, values)])

    def destroy_node(self):
        if self._reader is not None:
            self._reader.stop()
        try:
            self.mav_link.close()
        except (AttributeError, OSError):
            pass
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Px4Bridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
