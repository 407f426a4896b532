"""What a simulated mission takes from the shipped params files and its scenario (ROS-free).

:class:`MissionConfig`: the nodes' parameter blocks (guidance, target estimator, mocap
bridge and its camera) as the nodes read them; :func:`guidance_params` /
:func:`camera_params`: the node parameters that make the simulated arena and camera the
scenario's (`mpc-landing run` passes them to the nodes), and :func:`guidance_config` /
:func:`camera_config`: the same applied to the ROS-free runner's cores.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from mpc_landing.core.flight.config import ConfigError, config_dir
from mpc_landing.core.flight.estimator import EstimatorConfig
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.mocap import CameraConfig, MocapConfig
from mpc_landing.core.flight.params_file import load_node_params
from mpc_landing.core.sim.scenarios import Scenario


def load_node_block(filename: str, block: str, cls):
    """Section ``block`` (a ``cls``) of the shipped ``config/<filename>``, whose node has the
    file's name; the whole file is checked against that node's parameters."""
    from mpc_landing.core.flight import node_params

    node = filename.split(".")[0]
    roots = {"guidance": node_params.GuidanceParams,
             "target_estimator": node_params.TargetEstimatorParams,
             "mocap_bridge": node_params.MocapBridgeParams}
    section = getattr(load_node_params(config_dir() / filename, roots[node], node), block)
    if not isinstance(section, cls):
        raise ConfigError(f"{filename}: {block} is not a {cls.__name__}")
    return section


@dataclass(frozen=True)
class MissionConfig:
    """The non-scenario configuration of a mission: the nodes' parameter blocks."""

    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    @classmethod
    def shipped(cls) -> "MissionConfig":
        """The blocks of the shipped params files (guidance.yaml, target_estimator.yaml,
        mocap_bridge.yaml), which the nodes read too."""
        return cls(guidance=load_node_block("guidance.yaml", "guidance", GuidanceConfig),
                   estimator=load_node_block("target_estimator.yaml", "estimator", EstimatorConfig),
                   mocap=load_node_block("mocap_bridge.yaml", "mocap", MocapConfig),
                   camera=load_node_block("mocap_bridge.yaml", "camera", CameraConfig))


def camera_params(scenario: Scenario) -> dict:
    """The mocap_bridge parameters that make its camera the scenario's (``detection``
    block: cone, axis, range, minimum range, dropout); the rest (offset, marker size) stays
    the vehicle's. A simulated graph passes these to the node; :func:`camera_config`
    applies the same."""
    det = scenario.detection
    return {"camera.half_angle_deg": float(det.fov_half_angle_deg),
            "camera.axis": str(det.axis),
            "camera.max_range": float(det.range_m),
            "camera.min_range": float(det.min_range_m),
            "camera.dropout_probability": float(det.dropout_prob)}


#: The guidance's fence is the arena shrunk by this on each horizontal side [m] (the
#: fence's breach margin and the vehicle's size must fit between it and the walls).
ARENA_FENCE_INSET_M = 1.0

#: The patrol spiral's largest radius stays this far inside the fence [m].
PATROL_FENCE_INSET_M = 0.5


def guidance_params(scenario: Scenario) -> dict:
    """The guidance parameters that make the simulated arena and camera the scenario's:
    the geofence is the arena (``arena`` block) shrunk by :data:`ARENA_FENCE_INSET_M`
    (its ceiling as the top), the patrol spiral is centred in it and reaches
    :data:`PATROL_FENCE_INSET_M` short of the fence; the camera cone, its axis and the pad
    height are the scenario's. A hardware config sets these itself (guidance.yaml)."""
    a, det = scenario.arena, scenario.detection
    hx = max(a.half_x_m - ARENA_FENCE_INSET_M, 0.5)
    hy = max(a.half_y_m - ARENA_FENCE_INSET_M, 0.5)
    return {"guidance.geofence_min": [-hx, -hy, -0.2],
            "guidance.geofence_max": [hx, hy, float(a.ceiling_m)],
            "guidance.patrol_center": [0.0, 0.0],
            "guidance.patrol_radius_max": max(min(hx, hy) - PATROL_FENCE_INSET_M, 0.5),
            "guidance.camera_half_angle_deg": float(det.fov_half_angle_deg),
            "guidance.camera_axis": str(det.axis),
            "guidance.pad_top_height": float(scenario.platform.height_m)}


def guidance_config(scenario: Scenario, base: GuidanceConfig | None = None) -> GuidanceConfig:
    """The ROS-free runner's guidance: ``base`` (the guidance node's block) with
    :func:`guidance_params` applied (validated again)."""
    base = base or GuidanceConfig()
    changes = {}
    for k, v in guidance_params(scenario).items():
        key = k.split(".", 1)[1]
        changes[key] = tuple(v) if isinstance(v, list) else v
    if base.patrol_radius_min > changes["patrol_radius_max"]:
        changes["patrol_radius_min"] = changes["patrol_radius_max"]
    return dataclasses.replace(base, **changes)


def camera_config(scenario: Scenario, base: CameraConfig | None = None) -> CameraConfig:
    """The ROS-free runner's camera: ``base`` (the mocap_bridge's camera block) with
    :func:`camera_params` applied."""
    changes = {k.split(".", 1)[1]: v for k, v in camera_params(scenario).items()}
    return dataclasses.replace(base or CameraConfig(), **changes)
