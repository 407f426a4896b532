"""sih_bridge: PX4 SITL's SIH ground truth -> mocap, the simulated pad, ODOMETRY for EKF2.

A thin wrapper over :class:`mpc_landing.core.sim.sih.SihStandIn` (geodesy, frames, noise,
pad path and touchdown judgement live there). It stands in for the mocap system and the
ground robot when the graph flies PX4 SITL with SIH (``mpc-landing run --profile px4_sitl``,
docs/px4_sitl.md); it is a simulation tool, not flight code.

Link: UDP bound on 127.0.0.1:19410+``instance`` (where PX4 sends the SIH display link), sends
to 127.0.0.1:19450+``instance`` (PX4's end of that link; never 14580, px4_bridge's port). It
asks PX4 for HIL_STATE_QUATERNION at ``truth_rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL, once a
second until the rate is reached) and, with ``forward_odometry``, sends each mocap pose back
as ODOMETRY (LOCAL_NED / BODY_FRD, VISION) so EKF2 fuses it.

Topics (relative names). Stamps: SIH's truth has no time of its own; it is stamped with
PX4's time of the HIL_ACTUATOR_CONTROLS sent in the same MAVLink loop, mapped onto the node
clock by :class:`core.sim.sih.SampleClock` (arrival times jitter by tens of ms under load).

- pub ``<mocap_prefix>/uav/pose``, ``<mocap_prefix>/platform/pose`` (PoseStamped,
  ``frame_id``): the mocap's measurement, one per HIL_STATE_QUATERNION, with noise.
- pub ``sim/uav/pose``, ``sim/uav/twist``, ``sim/platform/pose``, ``sim/platform/twist``: the
  truth (evaluation only; as sim_plant publishes them).
- pub ``sim/touchdown`` (String, latched): one JSON object per touchdown
  (:func:`conversions.touchdown_to_msg`) plus ``t_takeoff`` [s], ``time_to_land_s`` [s] and
  ``max_tilt_deg`` [deg] of the flight so far.
- pub ``/diagnostics`` ("sih_bridge: link"): messages received, truth samples, bad samples,
  odometry sent; ERROR while no truth arrives.

Parameters: :class:`core.sim.sih_params.SihBridgeParams` (config/sih_bridge.yaml).
"""

from __future__ import annotations

import collections
import json
import math
import os
import socket

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from std_msgs.msg import String

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.health import Health, Report
from mpc_landing.core.flight.types import PoseSample, TwistSample
from mpc_landing.core.sim import sih
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.sih_params import SihBridgeParams
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node

#: Poll the socket this often [s]: well above the truth rate, bounded work per call.
POLL_PERIOD_S = 0.002
#: Own MAVLink ids on the display link (a simulator-side component).
SOURCE_SYSTEM, SOURCE_COMPONENT = 1, 154


class _Out:
    """pymavlink's output: datagrams to PX4's end of the display link."""

    def __init__(self, sock: socket.socket, dest: tuple[str, int]):
        self.sock, self.dest, self.failed = sock, dest, 0

    def write(self, buf) -> None:
        try:
            self.sock.sendto(bytes(buf), self.dest)
        except OSError:
            self.failed += 1


def dds_port_hint(port: int) -> str:
    """A note when ``port`` lies in the UDP range of this process's ROS domain: Fast DDS
    takes 7400 + 250 d .. + 249 for ROS_DOMAIN_ID d (d = 48 covers PX4 SIH's 19410)."""
    try:
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        return ""
    lo = 7400 + 250 * domain
    if lo <= port < lo + 250:
        return (f" (ROS_DOMAIN_ID {domain}: the middleware uses UDP {lo}-{lo + 249}, this "
                f"port among them; pick another ROS_DOMAIN_ID)")
    return ""


class SihBridge(Node):
    """Polls the SIH display link; publishes mocap and truth; forwards ODOMETRY."""

    NODE_NAME = "sih_bridge"

    def __init__(self, **kwargs):
        from pymavlink.dialects.v20 import common as mavlink2

        super().__init__(self.NODE_NAME, **kwargs)
        self.params, _ = declare(self, SihBridgeParams)
        p = self.params
        try:
            scenario = load_scenario(p["scenario"])
            origin = sih.GeoOrigin(p["sih_lat0_deg"], p["sih_lon0_deg"], p["sih_h0_m"])
            self.standin = sih.SihStandIn(
                scenario, origin,
                platform_speed=None if p["platform_speed"] < 0 else p["platform_speed"],
                wait_for_takeoff=p["wait_for_takeoff"], takeoff_alt_m=p["takeoff_alt_m"],
                contact_alt_m=p["contact_alt_m"],
                noise=(p["pos_noise_std_m"], p["att_noise_std_deg"]),
                rng=np.random.default_rng(p["seed"]), hard_ground=p["hard_ground"])
        except (ConfigError, ValueError) as exc:
            raise StartupError(f"sih_bridge: {exc}") from None
        self.frame_id = p["frame_id"]
        qos = pipeline_qos()
        prefix = p["mocap_prefix"].strip("/")
        try:
            if not prefix:
                raise ValueError("empty")
            self.pub_mocap = {b: self.create_publisher(PoseStamped, f"{prefix}/{b}/pose", qos)
                              for b in ("uav", "platform")}
        except (InvalidTopicNameException, ValueError):
            raise StartupError(f"parameter 'mocap_prefix': {p['mocap_prefix']!r} does not "
                               f"make valid topic names (<prefix>/uav/pose)") from None
        self.pub_uav_pose = self.create_publisher(PoseStamped, "sim/uav/pose", qos)
        self.pub_uav_twist = self.create_publisher(TwistStamped, "sim/uav/twist", qos)
        self.pub_pad_pose = self.create_publisher(PoseStamped, "sim/platform/pose", qos)
        self.pub_pad_twist = self.create_publisher(TwistStamped, "sim/platform/twist", qos)
        self.pub_touchdown = self.create_publisher(String, "sim/touchdown", latched_qos())
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self.counts: collections.Counter = collections.Counter()

        i = p["instance"]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            self.sock.bind(("127.0.0.1", sih.SIH_DISPLAY_PORT + i))
        except OSError as exc:
            raise StartupError(f"sih_bridge: cannot bind UDP {sih.SIH_DISPLAY_PORT + i} "
                               f"(instance {i}): {exc}{dds_port_hint(sih.SIH_DISPLAY_PORT + i)}"
                               ) from None
        self.out = _Out(self.sock, ("127.0.0.1", sih.SIH_PX4_PORT + i))
        self.mav = mavlink2.MAVLink(self.out, srcSystem=SOURCE_SYSTEM,
                                    srcComponent=SOURCE_COMPONENT)
        self.mav.robust_parsing = True
        self.target_system = p["target_system"]
        self.rate_hz = p["truth_rate_hz"]
        self.forward = p["forward_odometry"]
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._rate_window: collections.deque = collections.deque(maxlen=1000)
        self._touchdowns_sent = 0
        self.clock = sih.SampleClock()
        self._px4_time: tuple[float, float] | None = None   # (PX4 time, steady arrival) [s]
        self._last_source: float | None = None
        self.create_timer(POLL_PERIOD_S, self._poll, clock=self._steady)
        self.create_timer(1.0, self._ask_rate, clock=self._steady)
        self.create_timer(p["diagnostics_period_s"], self._report, clock=self._steady)
        self.get_logger().info(
            f"SIH display link: listening on {sih.SIH_DISPLAY_PORT + i}, PX4 at "
            f"{sih.SIH_PX4_PORT + i}; pad: scenario '{p['scenario']}' "
            f"({self.standin.platform.trajectory.type}), UAV spawn at "
            f"{self.standin.map_offset[:2].tolist()} [m; map]")

    # --- link ---------------------------------------------------------------------------
    def _measured_rate_hz(self) -> float:
        """Truth samples in the last second of steady time [Hz]."""
        now = self._steady.now().nanoseconds * 1e-9
        w = self._rate_window
        while w and now - w[0] > 1.0:
            w.popleft()
        return float(len(w))

    def _ask_rate(self) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION until it comes at ~rate."""
        if self._measured_rate_hz() >= 0.8 * self.rate_hz:
            return
        params = sih.message_interval_params(sih.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                                             self.rate_hz)
        self.mav.command_long_send(self.target_system, 1, sih.MAV_CMD_SET_MESSAGE_INTERVAL,
                                   0, *params)
        self.counts["rate_requests"] += 1

    def _poll(self) -> None:
        for _ in range(200):
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.counts["recv_errors"] += 1
                return
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:                   # pymavlink raises its own MAVError
                self.counts["bad_data"] += 1
                continue
            for msg in msgs:
                self.counts["received"] += 1
                mid = msg.get_msgId()
                if mid == sih.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    self._px4_time = (msg.time_usec * 1e-6, self._steady_s())
                elif mid == sih.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                    self._on_truth(msg)

    def _steady_s(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _stamp(self, now: float) -> float:
        """The sample's time on the node clock: PX4's time of the newest
        HIL_ACTUATOR_CONTROLS (same MAVLink loop) through :class:`sih.SampleClock`; the
        arrival time when none came within the last 0.1 s."""
        if self._px4_time is None or self._steady_s() - self._px4_time[1] > 0.1:
            self.counts["stamped_on_arrival"] += 1
            return now
        # HIL_ACTUATOR_CONTROLS comes at ~120 Hz, the truth at 100 Hz: when no newer one
        # came since the previous sample (a backlog read at once), step the source time by
        # half the requested period rather than give two samples one time.
        source = self._px4_time[0]
        if self._last_source is not None and source < self._last_source + 0.5 / self.rate_hz:
            source = self._last_source + 0.5 / self.rate_hz
            self.counts["source_time_stepped"] += 1
        self._last_source = source
        return self.clock.stamp(source, now)

    # --- truth -> topics ----------------------------------------------------------------
    def _on_truth(self, msg) -> None:
        t = self._stamp(self.get_clock().now().nanoseconds * 1e-9)
        self._rate_window.append(self._steady_s())
        try:
            truth = self.standin.truth(msg, t)
        except ValueError as exc:
            self.counts["bad_truth"] += 1
            if self.counts["bad_truth"] <= 3:
                self.get_logger().warning(f"HIL_STATE_QUATERNION refused: {exc}")
            return
        self.counts["truth"] += 1
        p_mocap, q_mocap = self.standin.mocap(truth)
        pad = self.standin.pad(t)
        fid = self.frame_id
        self.pub_mocap["uav"].publish(conv.pose_to_msg(PoseSample(t, p_mocap, q_mocap), fid))
        self.pub_mocap["platform"].publish(conv.pose_to_msg(
            PoseSample(t, *self.standin.mocap(pad)), fid))
        self.pub_uav_pose.publish(conv.pose_to_msg(
            PoseSample(t, truth.position, truth.q_map_flu), fid))
        self.pub_uav_twist.publish(conv.twist_to_msg(
            TwistSample(t, truth.velocity, truth.rates_flu), fid))
        self.pub_pad_pose.publish(conv.pose_to_msg(
            PoseSample(t, pad.position, pad.q_map_pad), fid))
        self.pub_pad_twist.publish(conv.twist_to_msg(TwistSample(t, pad.velocity), fid))
        if self.forward:
            fields = sih.odometry_fields(p_mocap, q_mocap,
                                         self._steady.now().nanoseconds // 1000)
            self.mav.odometry_send(**fields)
            self.counts["odometry_sent"] += 1
        self._publish_touchdowns()

    def _publish_touchdowns(self) -> None:
        s = self.standin
        while self._touchdowns_sent < len(s.touchdowns):
            ev = s.touchdowns[self._touchdowns_sent]
            self._touchdowns_sent += 1
            payload = json.loads(conv.touchdown_to_msg(ev, self._touchdowns_sent).data)
            payload["t_takeoff"] = s.t_takeoff
            payload["time_to_land_s"] = (ev.t - s.t_takeoff) if s.t_takeoff is not None else None
            payload["max_tilt_deg"] = math.degrees(s.max_tilt_rad)
            self.pub_touchdown.publish(String(data=json.dumps(payload)))
            self.get_logger().info(
                f"touchdown {self._touchdowns_sent} on the {ev.surface}: offset "
                f"{np.linalg.norm(ev.horizontal_offset):.3f} m, relative speed "
                f"{ev.relative_speed:.2f} m/s, max tilt {payload['max_tilt_deg']:.1f} deg")

    def _report(self) -> None:
        watched = {k: self.counts[k] for k in ("bad_truth", "bad_data", "recv_errors")}
        level, grown = self._health.level(watched, failed=self.counts["truth"] == 0)
        rate = self._measured_rate_hz()
        msg = ("no HIL_STATE_QUATERNION from PX4 yet" if self.counts["truth"] == 0
               else f"truth at {rate:.0f} Hz")
        self.diag.publish([Report("link", level, msg, {**dict(self.counts),
                                                         "rate_hz": round(rate, 1),
                                                         "stamp_resets": self.clock.resets,
                                                         "below_ground": self.standin.below_ground})])

    def destroy_node(self):
        self.sock.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(SihBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
