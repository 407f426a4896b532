"""Vehicle files: everything vehicle-specific in one place (``config/vehicles/<name>.yaml``).

A vehicle file names the vehicle's hover thrust, its identified inner loop (roll/pitch lag
and command-to-attitude dead time, ``mpc-landing identify``), its landing-gear height, its
camera cone and the flight volume (arena box in ``map``). :func:`load_vehicle` reads one by
shipped name or path, checked like every config (an unknown key or a value out of range is
one ConfigError naming the key). :meth:`VehicleSpec.node_overrides` turns it into the
nodes' parameter overrides (``mpc-landing run --vehicle``), :meth:`VehicleSpec.mpc_settings`
and :meth:`VehicleSpec.guidance_config` into the ROS-free runner's settings; the simulated
vehicle side (plant, link, camera) is
:func:`mpc_landing.core.evaluation.robustness.simulated_vehicle`.

Frames: ``map`` (Z up) for the arena corners [m]; angles in degrees in the file only.
"""

from __future__ import annotations

import dataclasses
import pathlib
from dataclasses import dataclass, field

from mpc_landing.core.flight.config import (
    ConfigError,
    config_dir,
    from_mapping,
    load_yaml,
)
from mpc_landing.core.flight.schema import param, validate

#: Land-detector thrust thresholds as fractions of the hover thrust (the shipped
#: guidance.yaml values 0.4 and 0.3 at hover 0.5).
LAND_THRUST_RATIO = 0.8
UNKNOWN_SURFACE_THRUST_RATIO = 0.6


@dataclass(frozen=True)
class CameraSpec:
    """The downward camera that sees the pad."""

    half_angle_deg: float = param(35.0, "deg", "half-angle of the field-of-view cone",
                                  "(0, 90)")
    max_range_m: float = param(3.0, "m", "farthest camera-to-pad distance at which the pad "
                               "is recognised", "(0, 100]")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class ArenaSpec:
    """The flight volume (the guidance's geofence box)."""

    min: tuple[float, ...] = param((-4.0, -4.0, -0.2), "m; map", "(x, y, z) low corner, "
                                   "below max on every axis", "[-1000, 1000]", sizes=3)
    max: tuple[float, ...] = param((4.0, 4.0, 3.0), "m; map", "(x, y, z) high corner",
                                   "[-1000, 1000]", sizes=3)

    def __post_init__(self):
        validate(self)
        for i, axis in enumerate("xyz"):
            if not self.min[i] < self.max[i]:
                raise ConfigError(f"min: {axis} = {self.min[i]:g} m is not below max "
                                  f"{self.max[i]:g} m")


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle (see the module docstring and ``config/vehicles/template.yaml``)."""

    name: str = param("unnamed", "", "vehicle label (reports, logs)")
    description: str = param("", "", "free text: frame, autopilot, where the numbers come from")
    hover_thrust: float = param(0.5, "-", "normalised collective thrust (0..1) that hovers "
                                "(PX4 MPC_THR_HOVER)", "[0.05, 0.95]")
    attitude_tau_s: float = param(0.165, "s", "roll/pitch first-order lag from the attitude "
                                  "setpoint (mpc-landing identify)", "[0.005, 1]")
    attitude_delay_s: float = param(0.08, "s", "dead time from the companion's attitude "
                                    "setpoint to the attitude (link + autopilot; mpc-landing "
                                    "identify)", "[0, 0.5]")
    gear_height_m: float = param(0.05, "m", "body origin (the mocap body's origin) to the "
                                 "bottom of the landing gear", "[0, 0.5]")
    camera: CameraSpec = field(default_factory=CameraSpec)
    arena: ArenaSpec = field(default_factory=ArenaSpec)

    def __post_init__(self):
        validate(self)

    # --- the flight side ------------------------------------------------------------------

    def node_overrides(self) -> dict[str, dict[str, object]]:
        """node -> {dotted parameter: value} that make the flight nodes fly this vehicle."""
        loop = {"tau_attitude_s": self.attitude_tau_s, "input_delay_s": self.attitude_delay_s}
        return {
            "mpc_controller": {"mpc.hover_thrust": self.hover_thrust,
                               **{f"mpc.{k}": v for k, v in loop.items()},
                               **{f"mpc.failsafe.{k}": v for k, v in loop.items()}},
            "px4_bridge": {"hover_thrust": self.hover_thrust},
            "guidance": {f"guidance.{k}": v for k, v in self._guidance_changes().items()},
            "mocap_bridge": {"camera.half_angle_deg": self.camera.half_angle_deg,
                             "camera.max_range": self.camera.max_range_m},
        }

    def _guidance_changes(self) -> dict[str, object]:
        return {"gear_height": self.gear_height_m,
                "geofence_min": list(self.arena.min), "geofence_max": list(self.arena.max),
                # Braking starts after the command has gone through the whole inner loop.
                "geofence_reaction_time": round(self.attitude_delay_s + self.attitude_tau_s, 4),
                "land_thrust_max": round(LAND_THRUST_RATIO * self.hover_thrust, 4),
                "unknown_surface_thrust_max": round(
                    UNKNOWN_SURFACE_THRUST_RATIO * self.hover_thrust, 4)}

    def mpc_settings(self, base):
        """``base`` (an MPCSettings) with this vehicle's hover thrust and inner loop."""
        loop = {"tau_attitude_s": self.attitude_tau_s, "input_delay_s": self.attitude_delay_s}
        return dataclasses.replace(base, hover_thrust=self.hover_thrust, **loop,
                                   failsafe=dataclasses.replace(base.failsafe, **loop))

    def guidance_config(self, base):
        """``base`` (a GuidanceConfig) with this vehicle's gear, arena and thresholds."""
        changes = self._guidance_changes()
        changes["geofence_min"] = tuple(changes["geofence_min"])
        changes["geofence_max"] = tuple(changes["geofence_max"])
        return dataclasses.replace(base, **changes)


def vehicle_dir() -> pathlib.Path:
    """Folder of the shipped vehicle files (``config/vehicles``)."""
    return config_dir() / "vehicles"


def list_vehicles() -> list[str]:
    """Names of the shipped vehicles (the template is not one)."""
    return sorted(p.stem for p in vehicle_dir().glob("*.yaml") if p.stem != "template")


def load_vehicle(name_or_path: str | pathlib.Path) -> VehicleSpec:
    """A shipped vehicle by name (``px4_sih``) or any vehicle YAML file by path."""
    text = str(name_or_path)
    path = pathlib.Path(text)
    if not (text.endswith((".yaml", ".yml")) or "/" in text or path.is_file()):
        path = vehicle_dir() / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(f"vehicle {text!r}: no such shipped vehicle (available: "
                              f"{', '.join(list_vehicles())}, or a path to a vehicle file)")
    data = load_yaml(path)
    if not data:
        raise ConfigError(f"{path}: empty vehicle file (expected the keys of "
                          f"config/vehicles/template.yaml)")
    try:
        return from_mapping(VehicleSpec, data)
    except ConfigError as exc:
        raise ConfigError(f"{path.name}: {exc}") from None
