"""The parameters of the onboard nodes, whole: node-level keys and the core's sections.

One root config class per node; its fields are the node's parameters (names relative to
the node), its nested config classes the sections (``guidance.*``, ``mpc.*`` ...). The node
declares exactly these (``nodes/params.py``), the ROS-free loaders read params files
against them (:func:`params_file.load_node_params`), and ``mpc-landing params`` writes the
shipped ``config/<node>.yaml`` and ``docs/parameters.md`` from them. Adding a parameter is
adding one ``param(...)`` field here (node level) or in the section's class.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.estimator import EstimatorConfig
from mpc_landing.core.flight.external_vision import OdometrySettings
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.input_guards import MAX_LATENCY_S
from mpc_landing.core.flight.mocap import CameraConfig, MocapConfig
from mpc_landing.core.flight.mocap_sources import SOURCES
from mpc_landing.core.flight.mpc import MPCSettings
from mpc_landing.core.flight.offboard import SessionSettings
from mpc_landing.core.flight.schema import param, validate


def _diagnostics_period() -> float:
    return param(1.0, "s", "diagnostics publishing period", "[0.1, 60]")


def _max_latency() -> float:
    return param(MAX_LATENCY_S, "s", "an input older than this when it arrived is stale "
                 "although it just came (a backlog after a stall); staleness is otherwise "
                 "judged by the time since the arrival [measured pipeline ~30 ms, README]; "
                 "ignored on sim time (the stamp rule)", "[0, 2]")


def _frame_id(what: str) -> str:
    return param("map", "", f"frame of {what} (REP-103 map, Z up)")


@dataclass(frozen=True)
class MocapBridgeParams:
    """``mocap_bridge``: mocap processing and the virtual downward camera."""

    uav_body: str = param("uav", "", "mocap rigid-body name of the UAV (e.g. "
                          "mocap/<uav_body>/pose, see mocap_source)")
    platform_body: str = param("platform", "", "mocap rigid-body name of the landing platform, "
                               "not uav_body")
    mocap_source: str = param("topics", "", "the mocap driver's topic layout: 'topics' = "
                              "mocap/<body>/pose (PoseStamped, sim_plant), 'vrpn_mocap' = "
                              "/vrpn_mocap/<body>/pose (PoseStamped), 'mocap4r2' = "
                              "/rigid_bodies (mocap4r2_msgs/RigidBodies, by rigid_body_name, "
                              "frame_number as the frame counter), 'motion_capture_tracking' "
                              "= /poses (NamedPoseArray, by name); docs/mocap.md",
                              choices=SOURCES)
    mocap_topic: str = param("", "", "topic override, '{body}' replaced by the body name for "
                             "the per-body sources; empty: the source's default")
    frame_id: str = _frame_id("uav/pose, uav/twist and platform/pose")
    mocap_best_effort: bool = param(True, "", "subscribe the mocap topics best effort: a "
                                    "best-effort subscriber receives from reliable and "
                                    "best-effort publishers, a reliable one only from reliable "
                                    "ones; false: reliable")
    detection_seed: int = param(0, "-", "seed of the camera's dropout generator "
                                "(camera.dropout_probability), so a run is reproducible",
                                "[0, 2147483647]")
    diagnostics_period_s: float = _diagnostics_period()
    mocap: MocapConfig = field(default_factory=MocapConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        validate(self)
        if self.uav_body == self.platform_body:
            raise ConfigError(f"platform_body: '{self.platform_body}' is the same rigid body "
                              f"as uav_body")


@dataclass(frozen=True)
class TargetEstimatorParams:
    """``target_estimator``: the landing platform's position, velocity and acceleration."""

    rate_hz: float = param(50.0, "Hz", "estimate update and publishing rate", "[1, 1000]")
    frame_id: str = _frame_id("the target topics")
    diagnostics_period_s: float = _diagnostics_period()
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class GuidanceParams:
    """``guidance``: the mission state machine (take-off, patrol, tracking, landing)."""

    rate_hz: float = param(50.0, "Hz", "guidance update and reference rate", "[1, 1000]")
    frame_id: str = _frame_id("the published reference")
    autostart: bool = param(True, "", "take off once the UAV state has been fresh for "
                            "autostart_steady_s and the target estimator streams; false: "
                            "wait for the guidance/start service")
    autostart_steady_s: float = param(1.0, "s", "autostart on the wall clock: the UAV state "
                                      "fresh at every tick for this long first (a graph still "
                                      "starting stalls; on sim time 0: the lockstep plant "
                                      "waits)", "[0, 60]")
    stale_timeout_s: float = param(0.1, "s", "max time since uav/pose and uav/twist arrived "
                                   "(node clock; 0.1 s = 5 periods at 50 Hz); older: no "
                                   "reference is published", "[0.005, 5]", read_only=False)
    target_timeout_s: float = param(0.1, "s", "max time since the target estimate arrived; "
                                    "older: not detected", "[0.005, 5]", read_only=False)
    max_latency_s: float = _max_latency()
    sim_wait_ticks: int = param(5, "-", "on sim time (lockstep) a stale UAV state first means "
                                "the graph has not caught up: skip up to this many ticks "
                                "before FAILSAFE_DESCEND; 0 = never wait", "[0, 100]")
    diagnostics_period_s: float = _diagnostics_period()
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class MpcControllerParams:
    """``mpc_controller``: the 50 Hz MPC position loop."""

    rate_hz: float = param(50.0, "Hz", "control rate; must equal 1/mpc.ts_s", "[1, 1000]")
    trigger: str = param("state", "", "'state': one control step per new UAV state (the "
                         "uav/twist completing the uav/pose of the same stamp, stamps at "
                         "least 0.8/rate_hz apart), so a setpoint leaves as soon as its mocap "
                         "sample is in, and the rate_hz timer runs only when no state came "
                         "for 1.5 periods (the failsafe; stopped while states step, no idle "
                         "wake-ups); 'timer': one step per rate_hz tick "
                         "from the newest state (latency up to a period more)",
                         choices=("state", "timer"))
    stale_timeout_s: float = param(0.1, "s", "reference arrived longer ago than this: the "
                                   "guidance is silent (hold, then descend in place); the UAV "
                                   "state's age since its arrival is judged by "
                                   "mpc.failsafe.stale_timeout_s", "[0.005, 5]")
    max_latency_s: float = _max_latency()
    diagnostics_period_s: float = _diagnostics_period()
    sim_wait_ticks: int = param(5, "-", "on sim time (lockstep) a stale UAV state first means "
                                "the graph has not caught up: skip up to this many ticks "
                                "before the failsafe; 0 = never wait", "[0, 100]")
    frame_id: str = _frame_id("the attitude setpoint")
    mpc: MPCSettings = field(default_factory=MPCSettings)

    def __post_init__(self) -> None:
        validate(self)
        if abs(self.rate_hz * self.mpc.ts_s - 1.0) > 1e-6:
            raise ConfigError(f"rate_hz: {self.rate_hz:g} Hz does not match mpc.ts_s = "
                              f"{self.mpc.ts_s:g} s")


#: pymavlink connection strings px4_bridge accepts.
MAVLINK_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):[A-Za-z0-9_.\-]+:\d{1,5}$"
                         r"|^/dev/\S+(,\d+)?$")


@dataclass(frozen=True)
class Px4BridgeParams(SessionSettings):
    """``px4_bridge``: the MAVLink offboard link to PX4 (the session's timing inherited
    from :class:`SessionSettings`, at node level)."""

    url: str = param("udpin:127.0.0.1:14540", "", "pymavlink connection: "
                     "udpin:|udpout:|udp:|tcp:host:port or a serial device /dev/<tty>[,baud]; "
                     "PX4 SITL instance 0 sends its offboard link to udpin:127.0.0.1:14540")
    target_system: int = param(1, "-", "PX4's system id MAV_SYS_ID (SITL: instance + 1)",
                               "[1, 255]")
    target_component: int = param(1, "-", "PX4's autopilot component id", "[1, 255]")
    source_system: int = param(1, "-", "own system id: the autopilot's, as an onboard computer",
                               "[1, 255]")
    source_component: int = param(191, "-", "own component id (191: onboard computer)",
                                  "[1, 255]")
    rate_hz: float = param(50.0, "Hz", "setpoint streaming and session tick rate", "[5, 500]")
    send_on_setpoint: bool = param(True, "", "tick the session and send in the callback that "
                                   "completes a setpoint pair, so a setpoint reaches PX4 as "
                                   "soon as the controller published it; the rate_hz timer then "
                                   "ticks only when none came for 0.9 period (the failsafe "
                                   "stream, the disarm); false: send on the timer only (up to "
                                   "a period more latency)")
    receive_rate_hz: float = param(250.0, "Hz", "how often the link is read at most (PX4's "
                                   "TIMESYNC is answered on receipt: PX4 uses only round trips "
                                   "under 10 ms)", "[50, 2000]")
    receive_mode: str = param("arrival", "", "'arrival': a reader thread waits on the UDP "
                              "socket and wakes the executor when datagrams are in (at most "
                              "receive_rate_hz times a second; no wake-ups while PX4 is "
                              "silent); 'poll': a receive_rate_hz timer reads the link (serial "
                              "links always poll)", choices=("arrival", "poll"))
    heartbeat_period_s: float = param(1.0, "s", "own HEARTBEAT period", "[0.1, 5]")
    signing_key_file: str = param("", "", "MAVLink 2 signing key file (32 raw bytes or 64 hex "
                                  "digits); empty: no signing. When set, every frame sent is "
                                  "signed and unsigned frames are refused (PX4 needs the same "
                                  "key, MAV_SIGN_CFG and MAV_PROTO_VER = 2)")
    signing_link_id: int = param(0, "-", "MAVLink 2 signing link id of this link", "[0, 255]")
    diagnostics_period_s: float = _diagnostics_period()
    odometry: OdometrySettings = field(default_factory=OdometrySettings)

    def __post_init__(self) -> None:
        validate(self)
        if not MAVLINK_URL.match(self.url):
            raise ConfigError(f"url: '{self.url}' is not udpin:|udpout:|udp:|tcp:host:port "
                              f"or /dev/<serial>[,baud]")

    def session(self) -> SessionSettings:
        """The session's own settings (the inherited fields)."""
        return SessionSettings(**{k: getattr(self, k)
                                  for k in SessionSettings.__dataclass_fields__})
