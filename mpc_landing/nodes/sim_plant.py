"""sim_plant: the simulated quadrotor, pad and mocap as an rclpy node, and the graph's clock.

A thin wrapper over :class:`mpc_landing.core.sim.simulator.Simulator` (all physics, link delay,
mocap noise and contact live there); this node only moves messages and decides *when* the
plant takes its next step (:mod:`mpc_landing.core.sim.lockstep`).

Topics (names relative, so a namespace holds a whole vehicle; ``/clock`` is global):

- pub ``/clock`` (rosgraph_msgs/Clock): sim time, after every step (``publish_clock``).
- pub ``<mocap_prefix>/uav/pose``, ``<mocap_prefix>/platform/pose`` (PoseStamped): every
  mocap sample the simulator took during the step (scenario ``mocap.rate_hz`` of sim time,
  noise, dropouts), stamped with the sample's sim time; frame ``mocap_frame_id``, the mocap
  system's own frame (= ``map`` unless the scenario's mocap is Y-up).
- pub ``sim/uav/pose``, ``sim/uav/twist`` (PoseStamped, TwistStamped): ground truth at
  ``truth_rate_hz`` of sim time; CoG [m; map], attitude FLU -> map, linear velocity
  [m/s; map], angular velocity [rad/s; FLU].
- pub ``sim/platform/pose``, ``sim/platform/twist``: the pad centre on its top surface
  [m; map] with the robot heading as yaw; linear velocity [m/s; map], angular left zero.
- pub ``sim/touchdown`` (std_msgs/String, latched): one JSON object per touchdown
  (:func:`conversions.touchdown_to_msg`: index, t, surface, position, relative velocity
  and speed, offset from the pad centre in ``map`` and in the pad frame, tilt).
- pub ``sim/mocap_sent`` (sensor_msgs/TimeReference; ``realtime`` without ``/clock`` only,
  only while someone listens): per mocap sample, header = the sample's, ``source`` the body,
  ``time_ref`` = when it was published (system clock), so ``mpc-landing bench graph``
  measures the onboard latency without the pacing phase.
- pub ``/diagnostics`` (DiagnosticArray, "sim_plant: plant"): steps by reason, setpoints received /
  applied / rejected by reason, halves discarded, link drops, real-time factor.
- sub ``mpc/attitude_setpoint`` (QuaternionStamped, FLU -> ``frame_id``) and
  ``mpc/thrust_setpoint`` (Vector3Stamped, ``z`` = collective thrust 0..1).
- sub ``guidance/arm`` (std_msgs/Bool, latched): motors on / off, through the link delay.
- sub each of ``lockstep_followers`` (PoseStamped; lockstep only; by default ``uav/pose``,
  ``guidance/reference/pose`` and ``target/pose``): only their stamps are read, see below.

The ``sim/`` topics are for evaluation only; no control node may read them. All stamps are
sim time (plus the wall-clock start time when ``publish_clock`` is false, see below).

Setpoints: the two halves are paired by equal stamp (:class:`SetpointPairer`); only a
complete pair reaches ``Simulator.send_setpoint`` (at the plant's current sim time; the
simulated link adds its delay). Rejected and counted: a pair in another frame than
``frame_id``, stamped ahead of sim time, older than ``max_setpoint_age_s``, or with a
non-finite or zero quaternion / non-finite thrust (the core's check); a half that never
finds its partner is discarded and counted. Thrust outside 0..1 is clamped by the plant, as
PX4 does.

Timing modes (``mode``)

- ``lockstep``: the plant sits at sim time t_k and steps to t_k + ``step_s`` as soon as a
  complete setpoint stamped t_k or later has been applied — right in the subscription
  callback that completes the pair, which is bounded work (one 20 ms plant step, ~0.3 ms)
  and never waits — or, from a short steady-clock timer, when ``watchdog_s`` of wall time
  passed without one (before arming nobody sends setpoints). After each step it publishes
  the step's mocap samples, the truth, then ``/clock`` t_{k+1}; the nodes on sim time react
  to the new time and the controller answers with the setpoint stamped t_{k+1}. Nothing
  blocks, so it runs with every node in one executor and across processes; with a
  responsive graph it is deterministic and faster than real time.
  The setpoint alone would let the other nodes fall behind: on a busy machine the guidance
  of a CI run trailed the plant by over a second of wall time, its timer on sim time skipped
  ticks, the controller held for want of a reference and the take-off timed out. So the
  step also waits for the ``lockstep_followers``: each must have published a stamp no more
  than ``follower_lag_steps`` steps (a slower node: its shortest stamp interval less a
  step) before t_k; their message's arrival takes the waiting step at once. A follower is
  waited for from its second stamp on (its period known); one whose stamps did not
  advance for ``follower_timeout_s`` of wall time (a stopped or dead node, or the guidance
  after landing) is given up on, logged and counted in the diagnostics,
  until its stamps advance again, so that the graph's failsafes see its silence.
- ``realtime``: a steady-clock timer every ``step_s`` steps the plant, as hardware would;
  setpoints are applied whenever they arrive. A step that runs late makes sim time fall
  behind (the real-time factor is in the diagnostics).

Inputs (``link``)

- ``topics`` (default): the setpoint topics and ``guidance/arm`` above. The plant's autopilot
  emulates PX4's offboard-loss failsafe (:class:`mpc_landing.core.sim.autopilot.OffboardFailsafe`):
  no setpoint for 1 s while armed -> AUTO.LAND (a level 0.5 m/s descent, disarm after its
  land detection), setpoints streaming again for 1 s -> OFFBOARD; while it flies alone the
  plant steps in real time.
- ``mavlink``: none of those topics is subscribed. The node owns a PX4-like MAVLink endpoint
  (:class:`mpc_landing.core.sim.px4_peer.Px4Peer`) listening on UDP ``mavlink_listen_port``
  (14580, as PX4 SITL) and sending to ``mavlink_send_port`` (14540, where px4_bridge's
  ``udpin`` waits); it speaks heartbeat, modes, arming, acks, SET_ATTITUDE_TARGET, landed
  state (its land detector is fed the simulator's ground contact), battery, the
  offboard-loss failsafe and PX4's restore of OFFBOARD once setpoints stream again. The
  peer runs on the steady (wall) clock, like PX4, and is polled
  before every plant step and from the lockstep tick. While it is armed in OFFBOARD, each
  new accepted setpoint (q FRD -> NED) is converted to FLU -> ``map``
  (:func:`frames.quat_ned_frd_to_map_flu`) and sent to the simulator at its current sim
  time. The plant's armed state follows the peer's on every change (so a scenario started in
  the air keeps its initial hover until the peer first arms or disarms). After offboard loss
  the peer is in AUTO.LAND and the node flies PX4's descent itself
  (:func:`px4_peer.auto_land_command`: level at the current yaw, 0.5 m/s down); after
  ``px4_peer.LAND_DETECT_S`` of contact at low thrust (:class:`px4_peer.AutoLand`) the peer
  disarms, and the plant with it.
  Lockstep pacing: a step is due when the peer received a new SET_ATTITUDE_TARGET since the
  last step, when the peer flies AUTO.LAND on its own (one step per ``step_s`` of wall time,
  nobody streams then), or on the watchdog. px4_bridge streams at its rate on the steady
  clock, so in this mode lockstep runs at about the bridge's rate, i.e. about real time, not
  faster; it stays free of blocking and the controller still answers each /clock.

This node is the clock source: it refuses ``use_sim_time: true``; its timers run on the
steady clock. With ``publish_clock: false`` (real time only) stamps are the wall time at
start plus sim time, so nodes not on sim time can use them.

Parameters (:class:`core.sim.sim_plant_params.SimPlantParams`, shipped values in
``config/sim_plant.yaml``, units and ranges in ``docs/parameters.md``; all read-only):
``scenario`` (name or YAML path), ``seed`` (-1 = the scenario's), ``mode`` (lockstep |
realtime), ``step_s``, ``watchdog_s``, ``lockstep_followers``, ``follower_lag_steps``,
``follower_timeout_s``, ``publish_clock``, ``frame_id``, ``mocap_prefix``,
``mocap_frame_id``, ``truth_rate_hz``, ``max_setpoint_age_s``, ``diagnostics_period_s``,
``link`` (topics | mavlink), ``mavlink_listen_port``, ``mavlink_send_port``. A bad value
refuses to start the node with a message naming it (exit code 2).
"""

from __future__ import annotations

import collections
import functools
import math

from geometry_msgs.msg import (
    PoseStamped,
    QuaternionStamped,
    TwistStamped,
    Vector3Stamped,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, String

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.health import Health, Report, prefixed, since_note
from mpc_landing.core.flight.offboard import (
    PX4_MAIN_AUTO,
    PX4_SUB_AUTO_LAND,
    decode_custom_mode,
)
from mpc_landing.core.flight.pairing import SetpointPairer
from mpc_landing.core.flight.types import (
    AttitudeThrustSetpoint,
    InvalidSetpoint,
    PoseSample,
    TwistSample,
)
from mpc_landing.core.sim.lockstep import LockstepPacer
from mpc_landing.core.sim.px4_peer import AutoLand, Px4Peer
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.sim_plant_params import SimPlantParams
from mpc_landing.core.sim.simulator import Simulator
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled

#: A setpoint stamp may lead the plant's sim time by this much [ns]: none in lockstep (the
#: senders follow /clock), a little clock skew when the senders are on the wall clock.
FUTURE_TOLERANCE_NS = 50_000_000

#: Real time: the most steps one timer firing may take to catch up with the wall clock.
MAX_CATCH_UP = 5


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


class SimPlant(Node):
    """Steps :class:`Simulator` in lockstep or real time; publishes mocap, truth, /clock."""

    NODE_NAME = "sim_plant"
    #: The SingleThreadedExecutor unless ``--executor events``: on rclpy 7.1.6's
    #: EventsExecutor this node's real-time steady timer stalled for 0.35 s about 2 s after
    #: arming, reproducibly (``mpc-landing bench graph``, separate processes), and the
    #: plant is the clock of the whole simulation. The flight nodes stay on events.
    DEFAULT_EXECUTOR = "single"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        if self.get_parameter("use_sim_time").value:
            raise StartupError("parameter 'use_sim_time': sim_plant is the clock source (it "
                               "publishes /clock from the wall clock); it must be false")
        self.params, _ = declare(self, SimPlantParams)
        p = self.params
        self.mode = p["mode"]
        self.link = p["link"]
        self.scenario = self._load_scenario(p["scenario"], p["seed"])
        # Topic mode: the plant's autopilot emulates PX4's offboard-loss failsafe (the
        # MAVLink mode has the peer's own).
        self.sim = Simulator(self.scenario, offboard_failsafe=self.link == "topics")
        self.frame_id = p["frame_id"]
        self.mocap_frame_id = p["mocap_frame_id"]
        self.step_ns = _ns(p["step_s"])
        followers = tuple(p["lockstep_followers"]) if self.mode == "lockstep" else ()
        self.pacer = LockstepPacer(self.step_ns, p["watchdog_s"], followers,
                                   p["follower_lag_steps"], p["follower_timeout_s"])
        self.pairer = SetpointPairer()
        self.counts: collections.Counter = collections.Counter()
        self.rejected: collections.Counter = collections.Counter()
        # Wall time for the watchdog and the real-time factor: steady, never sim time.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Stamps = offset + sim time: 0 with /clock; the wall clock at start without it.
        self._t0_ns = 0 if p["publish_clock"] else self.get_clock().now().nanoseconds
        self._truth_period_ns = _ns(1.0 / p["truth_rate_hz"])
        self._next_truth_ns = 0
        self._touchdowns_sent = 0
        self._max_age_ns = _ns(p["max_setpoint_age_s"])
        self._arm_request: bool | None = None

        qos = pipeline_qos()
        prefix = p["mocap_prefix"].strip("/")
        try:
            if not prefix:
                raise ValueError("empty")
            self.pub_mocap = {body: self.create_publisher(PoseStamped, f"{prefix}/{body}/pose",
                                                          qos)
                              for body in ("uav", "platform")}
        except (InvalidTopicNameException, ValueError):
            raise StartupError(f"parameter 'mocap_prefix': {p['mocap_prefix']!r} does not make "
                               f"valid topic names (<prefix>/uav/pose)") from None
        self.pub_clock = (self.create_publisher(ClockMsg, "/clock", qos)
                          if p["publish_clock"] else None)
        self.pub_uav_pose = self.create_publisher(PoseStamped, "sim/uav/pose", qos)
        self.pub_uav_twist = self.create_publisher(TwistStamped, "sim/uav/twist", qos)
        self.pub_pad_pose = self.create_publisher(PoseStamped, "sim/platform/pose", qos)
        self.pub_pad_twist = self.create_publisher(TwistStamped, "sim/platform/twist", qos)
        self.pub_touchdown = self.create_publisher(String, "sim/touchdown", latched_qos())
        # Real time on the system clock: when each mocap sample really left (its stamp is the
        # simulated capture time on the pacing grid; the timer's phase adds up to a step).
        self.pub_mocap_sent = (self.create_publisher(TimeReference, "sim/mocap_sent",
                                                     pipeline_qos())
                               if self.mode == "realtime" and not p["publish_clock"] else None)
        self.diag = DiagnosticsPublisher(self)
        self._health = Health()
        self.peer: Px4Peer | None = None
        if self.link == "topics":
            self.create_subscription(QuaternionStamped, "mpc/attitude_setpoint",
                                     self._on_attitude, qos)
            self.create_subscription(Vector3Stamped, "mpc/thrust_setpoint", self._on_thrust, qos)
            self.create_subscription(Bool, "guidance/arm", self._on_arm, latched_qos())
        else:
            try:
                self.peer = Px4Peer(p["mavlink_listen_port"], p["mavlink_send_port"])
            except OSError as exc:
                raise StartupError(f"parameter 'mavlink_listen_port': cannot bind UDP "
                                   f"{p['mavlink_listen_port']}: {exc}") from None
            self._peer_armed = self.peer.armed
            self._peer_sp_seen = 0          # SET_ATTITUDE_TARGETs counted at the last step
            self._peer_sp_fwd: float | None = None  # stamp of the last setpoint forwarded
            self._autoland = AutoLand()
            self._events_logged = 0

        for topic in followers:
            try:
                self.create_subscription(PoseStamped, topic,
                                         functools.partial(self._on_follower, topic), qos)
            except InvalidTopicNameException:
                raise StartupError(f"parameter 'lockstep_followers': {topic!r} is not a valid "
                                   f"topic name") from None
        if self.mode == "lockstep":
            # Only the watchdog needs polling (a complete setpoint steps at once); a tenth
            # of the watchdog keeps its error under 10 % without a busy 1 kHz timer.
            tick = min(max(p["watchdog_s"] / 10.0, 0.001), 0.01)
            self.create_timer(tick, self._on_tick, clock=self._steady)
        else:
            self.create_timer(p["step_s"], self._on_realtime_timer, clock=self._steady)
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics,
                          clock=self._steady)

        self._wall0 = self._wall()
        if not p["publish_clock"]:
            # Stamps on the system clock from this instant, the pacing's start: anchored at
            # construction they lagged by the set-up time (0.34 s seen: every mocap sample
            # rejected as stale by mocap_bridge in real time).
            self._t0_ns = self.get_clock().now().nanoseconds
        self._last_step_wall = self._wall0
        self.pacer.start(self._wall0)
        # The state at t = 0 (the simulator samples the mocap once at start).
        self._publish_step()
        self.get_logger().info(
            f"scenario '{self.scenario.name}' (seed {self.scenario.seed}), {self.mode}, "
            f"step {p['step_s']} s" + (f", watchdog {p['watchdog_s']} s"
                                       if self.mode == "lockstep" else "")
            + (f", MAVLink peer on UDP {p['mavlink_listen_port']} -> {p['mavlink_send_port']}"
               if self.peer is not None else ""))

    @staticmethod
    def _load_scenario(name: str, seed: int):
        try:
            scenario = load_scenario(name)
        except (ConfigError, OSError) as exc:
            raise StartupError(f"parameter 'scenario': {exc}") from None
        if seed >= 0:
            try:
                scenario = scenario.with_overrides(seed=seed)
            except ConfigError as exc:
                raise StartupError(f"parameter 'seed': {exc}") from None
        return scenario

    # --- time ------------------------------------------------------------------------------

    def _wall(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    @property
    def sim_time_ns(self) -> int:
        """Sim time of the plant now [ns] (without the stamp offset)."""
        return self.pacer.t_ns

    def _stamp(self, sim_ns: int):
        return conv.ns_to_stamp(self._t0_ns + sim_ns)

    # --- inputs ----------------------------------------------------------------------------

    def _on_arm(self, msg: Bool) -> None:
        armed = bool(msg.data)
        if armed != self._arm_request:
            self.get_logger().info(f"arm request: {armed}")
        self._arm_request = armed
        self.counts["arm_requests"] += 1
        self.sim.set_armed(armed, self.sim.t)

    def _on_attitude(self, msg: QuaternionStamped) -> None:
        self._on_half("attitude", msg)

    def _on_thrust(self, msg: Vector3Stamped) -> None:
        self._on_half("thrust", msg)

    def _on_half(self, kind: str, msg) -> None:
        pair = self.pairer.offer(kind, conv.stamp_to_ns(msg.header.stamp), msg)
        if pair is None:
            return
        stamp_ns, att, thr = pair
        self.counts["setpoints_received"] += 1
        problem = self._apply(stamp_ns - self._t0_ns, att, thr)
        if problem:
            self.rejected[problem] += 1
            throttled(self).warn(f"setpoint rejected: {problem}", 1.0)
            return
        self.counts["setpoints_applied"] += 1
        if self.mode == "lockstep":
            self.pacer.setpoint(stamp_ns - self._t0_ns)
            self._on_tick()

    def _on_follower(self, topic: str, msg: PoseStamped) -> None:
        """A follower's message: the step it held back may go now."""
        self.pacer.follower(topic, conv.stamp_to_ns(msg.header.stamp) - self._t0_ns,
                            self._wall())
        self._on_tick()

    def _apply(self, sim_ns: int, att: QuaternionStamped, thr: Vector3Stamped) -> str:
        """Hand a complete pair to the simulator's link; '' or the reason it was refused."""
        if att.header.frame_id != self.frame_id:
            return "wrong_frame"
        now = self.pacer.t_ns
        if sim_ns > now + FUTURE_TOLERANCE_NS:
            return "stamp_future"
        if sim_ns < now - self._max_age_ns:
            return "stale"
        sp = conv.setpoint_from_msgs(att, thr)
        try:
            # Sent now: the setpoint reaches the plant at its current sim time, and the
            # simulated link adds its own delay from there.
            self.sim.send_setpoint(self.sim.t, AttitudeThrustSetpoint(sim_ns * 1e-9, sp.orientation,
                                                                      sp.thrust))
        except InvalidSetpoint as exc:
            return f"invalid_{exc.field}"
        return ""

    # --- stepping --------------------------------------------------------------------------

    def _on_tick(self) -> None:
        if self.peer is not None:
            wall = self._wall()
            self.peer.poll(wall)
            if self.peer.counts["SET_ATTITUDE_TARGET"] > self._peer_sp_seen:
                self.pacer.setpoint(self.pacer.t_ns)     # a new one since the last step
            elif self._autopilot_flying() and wall - self._last_step_wall >= self.step_ns * 1e-9:
                # The peer flies on its own (AUTO.LAND): nobody streams, so step in real time.
                self._step("autopilot")
                return
        elif (self.sim.autopilot_flies_alone(self.step_ns * 1e-9)
              and self._wall() - self._last_step_wall >= self.step_ns * 1e-9):
            # Topic mode, nobody streams while armed: the emulated offboard-loss failsafe
            # runs in real time (as PX4 would), not at the watchdog's pace.
            self._step("autopilot")
            return
        reason = self.pacer.due(self._wall())
        for topic in self.pacer.take_given_up():
            # INFO: at the end of a mission the guidance stops its reference for good.
            self.get_logger().info(
                f"lockstep: {topic} has not advanced for {self.pacer.follower_timeout_s} s "
                f"of wall time (newest stamp {self.pacer.newest(topic) * 1e-9:.3f} s, "
                f"plant at {self.pacer.t_ns * 1e-9:.3f} s): stepping without it until it "
                f"does")
        if reason is not None:
            self._step(reason)

    # --- MAVLink mode ----------------------------------------------------------------------

    def _autopilot_flying(self) -> bool:
        return (self.peer.armed
                and decode_custom_mode(self.peer.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND))

    def _mavlink_feed(self) -> None:
        """Before each step: poll the peer, follow its armed state, feed its setpoint (or,
        in AUTO.LAND, the descent it flies on its own) to the plant."""
        peer, wall = self.peer, self._wall()
        truth = self.sim.truth()
        peer.ground_contact(wall, truth.contact is not None)   # for the peer's land detector
        peer.poll(wall)
        self._peer_sp_seen = peer.counts["SET_ATTITUDE_TARGET"]
        t = self.sim.t
        if self._autopilot_flying():
            q, thrust, landed = self._autoland.command(
                wall, frames.yaw_from_quat(truth.uav.orientation), float(truth.uav.velocity[2]),
                truth.contact is not None, self.sim.params.hover_thrust)
            if landed:
                peer.land_complete(wall)
            self.sim.send_setpoint(t, AttitudeThrustSetpoint(t, q, thrust))
            self.counts["autoland_setpoints"] += 1
        elif peer.armed and peer.offboard and peer.setpoint is not None \
                and peer.setpoint[0] != self._peer_sp_fwd:
            self._peer_sp_fwd = peer.setpoint[0]
            self.counts["setpoints_received"] += 1
            try:
                q = frames.quat_ned_frd_to_map_flu(frames.quat_normalize(peer.setpoint[1]))
            except ValueError:                  # a zero or non-finite quaternion
                self.rejected["invalid_orientation"] += 1
            else:
                try:
                    self.sim.send_setpoint(t, AttitudeThrustSetpoint(t, q,
                                                                     float(peer.setpoint[2])))
                    self.counts["setpoints_applied"] += 1
                except InvalidSetpoint as exc:
                    self.rejected[f"invalid_{exc.field}"] += 1
        if peer.armed != self._peer_armed:
            self._peer_armed = peer.armed
            self.get_logger().info(f"MAVLink peer {'armed' if peer.armed else 'disarmed'}")
            self.sim.set_armed(peer.armed, t)
        while self._events_logged < len(peer.events):
            self.get_logger().info(f"MAVLink peer: {peer.events[self._events_logged][1]}")
            self._events_logged += 1

    def _on_realtime_timer(self) -> None:
        """Real time: as many steps as the wall clock asks (a late timer, a busy machine),
        at most ``MAX_CATCH_UP`` per firing; further behind, the pacing restarts from now
        (counted and warned: the vehicle's time then lags the wall clock's by that much)."""
        behind = (self._wall() - self._wall0) - self.pacer.t_ns * 1e-9
        # Whole steps the wall clock is ahead (a sample is never stamped more than a fifth
        # of a step in the future; a timer firing early steps nothing).
        steps = int(math.floor(behind / (self.step_ns * 1e-9) + 0.2))
        if steps <= 0:
            return
        if steps > MAX_CATCH_UP:
            self.counts["realtime_reanchored"] += 1
            throttled(self).warn(f"real time: {behind:.3f} s behind the wall clock, more "
                                 f"than {MAX_CATCH_UP} steps: pacing from now", 1.0)
            jump = behind - self.step_ns * 1e-9
            self._wall0 += jump
            if not self.params["publish_clock"]:
                self._t0_ns += int(round(jump * 1e9))   # stamps stay on the system clock
            steps = 1
        for _ in range(steps):
            self._step("timer")

    def _step(self, reason: str) -> None:
        if self.peer is not None:
            self._mavlink_feed()
        self.sim.advance(self.step_ns * 1e-9)
        self._last_step_wall = self._wall()
        t_ns = self.pacer.stepped(reason, self._last_step_wall)
        # A half that waited a whole step for its partner will not get one.
        self.pairer.expire(t_ns - self.step_ns)
        self._publish_step()

    def _publish_step(self) -> None:
        """Mocap samples of the step, truth, then /clock: data first, so that the nodes on
        sim time find the interval's samples waiting when their timers fire on the new time."""
        # Stamps are set in integer ns: exact on the step grid, and float seconds would lose
        # ~0.2 us to a wall-clock offset (publish_clock false).
        listened = (self.pub_mocap_sent is not None
                    and self.pub_mocap_sent.get_subscription_count() > 0)
        for body, sample in self.sim.mocap_samples():
            msg = conv.pose_to_msg(sample, self.mocap_frame_id)
            msg.header.stamp = self._stamp(_ns(sample.t))
            if listened:
                sent = TimeReference(header=msg.header, source=body,
                                     time_ref=self.get_clock().now().to_msg())
            self.pub_mocap[body].publish(msg)
            if listened:
                self.pub_mocap_sent.publish(sent)
        t_ns = self.pacer.t_ns
        truth = self.sim.truth()
        if t_ns >= self._next_truth_ns:
            self._publish_truth(t_ns, truth)
            while self._next_truth_ns <= t_ns:
                self._next_truth_ns += self._truth_period_ns
        offset_s = self._t0_ns * 1e-9
        while self._touchdowns_sent < len(truth.touchdowns):
            event = truth.touchdowns[self._touchdowns_sent]
            self._touchdowns_sent += 1
            self.pub_touchdown.publish(conv.touchdown_to_msg(event, self._touchdowns_sent,
                                                             offset_s))
            self.get_logger().info(f"touchdown {self._touchdowns_sent} on {event.surface} at "
                                   f"t = {event.t:.2f} s, relative speed "
                                   f"{event.relative_speed:.2f} m/s")
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=self._stamp(t_ns)))

    def _publish_truth(self, t_ns: int, truth) -> None:
        stamp = self._stamp(t_ns)
        uav, pad = truth.uav, truth.platform
        for pub, msg in (
            (self.pub_uav_pose, conv.pose_to_msg(PoseSample(0.0, uav.position, uav.orientation),
                                                 self.frame_id)),
            (self.pub_uav_twist, conv.twist_to_msg(TwistSample(0.0, uav.velocity, uav.body_rates),
                                                   self.frame_id)),
            (self.pub_pad_pose, conv.pose_to_msg(
                PoseSample(0.0, pad.position, frames.quat_from_euler(0.0, 0.0, pad.yaw)),
                self.frame_id)),
            (self.pub_pad_twist, conv.twist_to_msg(TwistSample(0.0, pad.velocity), self.frame_id)),
        ):
            msg.header.stamp = stamp
            pub.publish(msg)

    # --- diagnostics -----------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        truth = self.sim.truth()
        wall = self._wall() - self._wall0
        sim_s = self.pacer.t_ns * 1e-9
        # WARN: setpoints rejected or halves discarded since the last report.
        level, grown = self._health.level({**prefixed("rejected", self.rejected),
                                           **prefixed("half_discarded", self.pairer.discarded)})
        message = f"{self.mode}, sim time {sim_s:.2f} s" + since_note(grown)
        values = {
            "scenario": self.scenario.name,
            "seed": self.scenario.seed,
            "sim_time_s": f"{sim_s:.3f}",
            "real_time_factor": f"{sim_s / wall:.2f}" if wall > 0 else "nan",
            "armed": truth.armed,
            "touchdowns": len(truth.touchdowns),
            **{f"steps.{k}": v for k, v in sorted(self.pacer.steps.items())},
            **{f"follower_waits.{k}": v for k, v in sorted(self.pacer.waits.items())},
            **{f"follower_given_up.{k}": v for k, v in sorted(self.pacer.given_up.items())},
            **{f"count.{k}": v for k, v in sorted(self.counts.items())},
            **{f"rejected.{k}": v for k, v in sorted(self.rejected.items())},
            **{f"half_discarded.{k}": v for k, v in sorted(self.pairer.discarded.items())},
            # What the simulated link did with the applied setpoints.
            "link.dropped": truth.dropped,
            "link.delivered": truth.applied,
            "input": self.link,
        }
        if self.peer is not None:
            values.update({"mavlink.mode": self.peer.mode, "mavlink.armed": self.peer.armed,
                           **{f"mavlink.rx.{k}": v for k, v in sorted(self.peer.counts.items())}})
        self.diag.publish([Report("plant", level, message, values)], self._stamp(self.pacer.t_ns))


    def destroy_node(self):
        if self.peer is not None:
            self.peer.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(SimPlant, args)


if __name__ == "__main__":
    raise SystemExit(main())
