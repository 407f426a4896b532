"""The parameters of the ``sih_bridge`` node, whole (see ``core/flight/node_params.py``).

sih_bridge is the SIH stand-in (:mod:`mpc_landing.core.sim.sih`): it turns PX4 SITL's SIH
ground truth into mocap, simulates the pad and feeds EKF2; not flight code.
"""

from __future__ import annotations

from dataclasses import dataclass

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.schema import param, validate
from mpc_landing.core.sim import sih


@dataclass(frozen=True)
class SihBridgeParams:
    """``sih_bridge``: SIH's truth -> mocap poses, the pad, ODOMETRY for EKF2."""

    scenario: str = param("default", "", "scenario whose platform path the pad follows and "
                          "whose UAV start position is SIH's spawn point in map (shipped "
                          "name or YAML path); the pad height is taken as 0 (SIH has no pad)")
    platform_speed: float = param(-1.0, "m/s", "pad speed along its path; -1 = the "
                                  "scenario's", "[-1, 5]")
    wait_for_takeoff: bool = param(True, "", "the pad waits until the UAV first climbs above "
                                   "takeoff_alt_m (the scenario's geometry at take-off)")
    takeoff_alt_m: float = param(0.1, "m", "UAV height that counts as airborne", "[0.01, 2]")
    contact_alt_m: float = param(0.02, "m", "UAV height at or below which it touches the "
                                 "ground (SIH's body origin is at ground contact)", "[0, 0.5]")
    hard_ground: bool = param(True, "", "never report the UAV below z = 0 (SIH's fake ground "
                              "is soft: the body sinks up to ~0.18 m after a touchdown, which a "
                              "real floor and mocap never show)")
    instance: int = param(0, "-", "PX4 SITL instance: display link PX4 19450+i -> here "
                          "19410+i", "[0, 9]")
    target_system: int = param(1, "-", "PX4's MAV_SYS_ID (SITL: instance + 1)", "[1, 255]")
    truth_rate_hz: float = param(100.0, "Hz", "HIL_STATE_QUATERNION rate asked of PX4 "
                                 "(MAV_CMD_SET_MESSAGE_INTERVAL; its default is 25 Hz)",
                                 "[10, 250]")
    forward_odometry: bool = param(True, "", "send the mocap pose to PX4 as ODOMETRY "
                                   "(VISION, LOCAL_NED/BODY_FRD) over the display link for "
                                   "EKF2")
    pos_noise_std_m: float = param(0.0005, "m", "mocap position noise per axis (a real "
                                   "system's; SIH's truth at rest is bit-identical)",
                                   "[0, 0.1]")
    att_noise_std_deg: float = param(0.05, "deg", "mocap attitude noise per axis", "[0, 5]")
    seed: int = param(0, "-", "seed of the mocap noise", "[0, 4294967295]")
    sih_lat0_deg: float = param(sih.SIH_LAT0_DEG, "deg", "SIH_LOC_LAT0 of the PX4 run",
                                "[-89.9, 89.9]")
    sih_lon0_deg: float = param(sih.SIH_LON0_DEG, "deg", "SIH_LOC_LON0 of the PX4 run",
                                "[-180, 180]")
    sih_h0_m: float = param(sih.SIH_H0_M, "m", "SIH_LOC_H0 of the PX4 run (AMSL)",
                            "[-500, 9000]")
    mocap_prefix: str = param("mocap", "", "mocap topics: <mocap_prefix>/uav/pose and "
                              "<mocap_prefix>/platform/pose")
    frame_id: str = param("map", "", "frame of every pose published (REP-103 map, Z up)")
    diagnostics_period_s: float = param(1.0, "s", "diagnostics publishing period", "[0.1, 60]")

    def __post_init__(self) -> None:
        validate(self)
        if self.platform_speed != -1.0 and self.platform_speed < 0.0:
            raise ConfigError(f"platform_speed: expected -1 (the scenario's) or in [0, 5] m/s, "
                              f"got {self.platform_speed}")
