"""The parameters of the ``sim_plant`` node, whole (see ``core/flight/node_params.py``).

The plant itself (physics, link, noise, platform path) is the scenario file's business
(``config/scenarios``, ``docs/scenarios.md``); these say how the node runs it.
"""

from __future__ import annotations

from dataclasses import dataclass

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.schema import param, validate

MODES = ("lockstep", "realtime")
LINKS = ("topics", "mavlink")


@dataclass(frozen=True)
class SimPlantParams:
    """``sim_plant``: the simulated quadrotor, pad and mocap, and the graph's /clock."""

    scenario: str = param("default", "", "shipped scenario name (config/scenarios/<name>.yaml) "
                          "or a path to a scenario YAML")
    seed: int = param(-1, "-", "random seed of the run; -1 = the scenario's own seed",
                      "[-1, 9223372036854775807]")
    mode: str = param("lockstep", "", "lockstep (waits for each step's setpoint; "
                      "deterministic, faster than real time) or realtime (steps on the wall "
                      "clock)", choices=MODES)
    step_s: float = param(0.02, "s", "sim time per step = the control period (paper Ts = "
                          "0.02 s, 50 Hz)", "[0.001, 1]")
    watchdog_s: float = param(0.2, "s, wall", "lockstep: step anyway after this long without "
                              "a setpoint (before arming nobody sends one)", "[0.001, 10]")
    lockstep_followers: tuple[str, ...] = param(
        ("uav/pose", "guidance/reference/pose", "target/pose"), "", "lockstep: PoseStamped "
        "topics of the nodes on sim time (mocap_bridge, guidance, target_estimator) "
        "that the plant waits for as well as for the setpoint (each stamped at its node's "
        "tick or sample): a step is taken once each has a stamp at most "
        "follower_lag_steps steps (a slower node: its own period less a step) before the "
        "plant's time, so that no node falls behind on a busy machine; empty = the setpoint "
        "alone paces")
    follower_lag_steps: int = param(1, "-", "lockstep: how many steps a follower's newest "
                                    "stamp may trail the plant's sim time", "[0, 100]")
    follower_timeout_s: float = param(1.0, "s, wall", "lockstep: a follower whose stamps "
                                      "have not advanced for this long is not waited for "
                                      "(a stopped or dead node; the graph's failsafes then "
                                      "see its silence) until they advance again",
                                      "[0.01, 60]")
    publish_clock: bool = param(True, "", "publish /clock after every step (required in "
                                "lockstep; false only with mode realtime)")
    frame_id: str = param("map", "", "world frame of the ground truth and of the attitude "
                          "setpoints (REP-103, Z up)")
    mocap_prefix: str = param("mocap", "", "mocap topics are <mocap_prefix>/uav/pose and "
                              "<mocap_prefix>/platform/pose")
    mocap_frame_id: str = param("mocap", "", "frame_id of the mocap poses (the mocap system's "
                                "own frame; = map unless the scenario's mocap is Y-up)")
    truth_rate_hz: float = param(50.0, "Hz of sim time", "rate of the sim/ ground-truth topics "
                                 "(evaluation only), at most once per step", "[0.1, 1000]")
    max_setpoint_age_s: float = param(0.1, "s", "a setpoint stamped this long before the "
                                      "plant's sim time is stale and rejected (5 control "
                                      "periods)", "[0.001, 10]")
    diagnostics_period_s: float = param(1.0, "s, wall", "period of its /diagnostics status",
                                        "[0.1, 60]")
    link: str = param("topics", "", "where the setpoints come from: topics (mpc/* setpoints + "
                      "guidance/arm) or mavlink (a PX4-like MAVLink peer on UDP loopback that "
                      "px4_bridge connects to)", choices=LINKS)
    mavlink_listen_port: int = param(14580, "-", "mavlink: UDP port the peer listens on (PX4 "
                                     "SITL instance 0: 14580)", "[1, 65535]")
    mavlink_send_port: int = param(14540, "-", "mavlink: UDP port the peer sends to (the "
                                   "companion's udpin; PX4 SITL: 14540), not "
                                   "mavlink_listen_port", "[1, 65535]")

    def __post_init__(self) -> None:
        validate(self)
        if self.mode == "lockstep" and not self.publish_clock:
            raise ConfigError("publish_clock: lockstep needs /clock (the other nodes stamp "
                              "their setpoints with it); false is allowed with mode realtime "
                              "only")
        if len(set(self.lockstep_followers)) != len(self.lockstep_followers):
            raise ConfigError(f"lockstep_followers: a topic is listed twice in "
                              f"{list(self.lockstep_followers)}")
        if self.link == "mavlink" and self.mavlink_listen_port == self.mavlink_send_port:
            raise ConfigError("mavlink_send_port: must differ from mavlink_listen_port")
