"""Scenarios: YAML files that fully determine a simulated run.

A scenario fixes the arena, the ground robot's trajectory, the UAV's start, the plant
parameters and imperfections, the mocap and link models, the detection model, the
disturbances and the seed. It is parsed into frozen dataclasses with
:func:`config.from_mapping`, so an unknown key, a wrong type or an out-of-range value is
refused with the full key path in the message (``platform.trajectory.speed: -1 is
outside ...``). The schema, with units and defaults, is in ``docs/scenarios.md``.

Frames touched: ``map`` only (Z up). Every position in a scenario file is in ``map``
[m]; headings are ``*_deg`` keys in degrees about map +z (0 = +x, counter-clockwise).

Shipped scenarios live in ``config/scenarios/<name>.yaml`` and load by name with
:func:`load_scenario`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Union

from mpc_landing.core.flight.config import (
    ConfigError,
    check_int,
    check_positive,
    check_range,
    check_vector,
    config_dir,
    from_mapping,
    load_yaml,
)
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams
from mpc_landing.core.sim.randomize import draw_values, parse_block, set_path
from mpc_landing.core.sim.timing import TimingConfig

#: Plant imperfections of a real lab, applied under whatever a scenario's ``plant`` says:
#: a 2 % weaker vehicle than the controller believes and a 0.5 deg mis-levelled IMU.
LAB_PLANT = {"thrust_scale": 0.98, "tilt_bias_deg": (0.5, 0.5)}

TRAJECTORY_TYPES = ("static", "line", "circle", "figure8", "polyline", "random")
UAV_STARTS = ("ground", "pad", "air")


def _check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{name}: expected true or false, got {value!r}")
    return value


def _check_str(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{name}: expected a string, got {value!r}")
    return value


def _check_xy(obj, name: str) -> None:
    object.__setattr__(obj, name, check_vector(name, getattr(obj, name), 2))


def _check_schedule(obj) -> None:
    """``speed_schedule``: [[t_s, speed], ...] with t_s [s] increasing (after the start
    delay) and each speed in [0, 3] m/s; stored as a tuple of pairs."""
    sched = obj.speed_schedule
    if isinstance(sched, (str, bytes)) or not hasattr(sched, "__iter__"):
        raise ConfigError(f"speed_schedule: expected a list of [t_s, speed], got {sched!r}")
    pairs = tuple(check_vector(f"speed_schedule[{i}]", p, 2) for i, p in enumerate(sched))
    last = 0.0
    for i, (t, v) in enumerate(pairs):
        if not t > last:
            raise ConfigError(f"speed_schedule[{i}]: time {t:g} s must be after "
                              f"{last:g} s (increasing, after the start)")
        check_range(f"speed_schedule[{i}] speed", v, 0.0, 3.0)
        last = t
    object.__setattr__(obj, "speed_schedule", pairs)


def _check_type(obj, expected: str) -> None:
    if obj.type != expected:
        raise ConfigError(f"type: expected {expected!r}, got {obj.type!r}")


# --- platform trajectories ----------------------------------------------------------------

@dataclass(frozen=True)
class StaticConfig:
    """A pad that stays put: position (x, y) [m; map], heading_deg [deg]."""

    type: str = "static"
    position: tuple = (0.0, 0.0)
    heading_deg: float = 0.0

    def __post_init__(self) -> None:
        _check_type(self, "static")
        _check_xy(self, "position")
        check_range("heading_deg", self.heading_deg, -360.0, 360.0)


@dataclass(frozen=True)
class LineConfig:
    """Straight line from ``start`` along ``heading_deg`` at ``speed`` [m/s].

    length_m: shuttle back and forth over this length [m] (null = drive on forever);
    pause_s: stop at each end, turning on the spot [s].
    """

    type: str = "line"
    start: tuple = (0.0, 0.0)
    heading_deg: float = 0.0
    speed: float = 0.5
    length_m: Optional[float] = 4.0
    pause_s: float = 1.0

    def __post_init__(self) -> None:
        _check_type(self, "line")
        _check_xy(self, "start")
        check_range("heading_deg", self.heading_deg, -360.0, 360.0)
        check_range("speed", self.speed, 0.0, 3.0, lo_open=True)
        if self.length_m is not None:
            check_range("length_m", self.length_m, 0.0, 100.0, lo_open=True)
        check_range("pause_s", self.pause_s, 0.0, 60.0)


@dataclass(frozen=True)
class CircleConfig:
    """Circle about ``centre`` [m; map] of ``radius_m`` at ``speed`` [m/s].

    clockwise: direction seen from above; start_angle_deg: polar angle of the start point;
    speed_schedule: [[t_s, speed], ...] later speed changes (t_s [s] after the start), each
    at the platform's accel_max, without stopping.
    """

    type: str = "circle"
    centre: tuple = (0.0, 0.0)
    radius_m: float = 2.0
    speed: float = 0.5
    clockwise: bool = False
    start_angle_deg: float = 0.0
    speed_schedule: tuple = ()

    def __post_init__(self) -> None:
        _check_type(self, "circle")
        _check_schedule(self)
        _check_xy(self, "centre")
        check_range("radius_m", self.radius_m, 0.1, 50.0)
        check_range("speed", self.speed, 0.0, 3.0, lo_open=True)
        _check_bool("clockwise", self.clockwise)
        check_range("start_angle_deg", self.start_angle_deg, -360.0, 360.0)


@dataclass(frozen=True)
class Figure8Config:
    """Figure-eight about ``centre``: 2*size_m long along heading_deg, size_m wide; speed [m/s];
    speed_schedule: as for the circle."""

    type: str = "figure8"
    centre: tuple = (0.0, 0.0)
    size_m: float = 3.0
    speed: float = 0.8
    heading_deg: float = 0.0
    speed_schedule: tuple = ()

    def __post_init__(self) -> None:
        _check_type(self, "figure8")
        _check_schedule(self)
        _check_xy(self, "centre")
        check_range("size_m", self.size_m, 0.2, 50.0)
        check_range("speed", self.speed, 0.0, 3.0, lo_open=True)
        check_range("heading_deg", self.heading_deg, -360.0, 360.0)


@dataclass(frozen=True)
class PolylineConfig:
    """Waypoints [[x, y], ...] [m; map] visited in order, each leg from rest to rest.

    speeds: per leg [m/s] (one value = all legs); stops_s: wait at each waypoint after
    arriving [s] (one value = all); loop: drive back to the first waypoint and repeat.
    """

    type: str = "polyline"
    waypoints: tuple = ((0.0, 0.0), (1.0, 0.0))
    speeds: tuple = (0.5,)
    stops_s: tuple = (0.0,)
    loop: bool = False

    def __post_init__(self) -> None:
        _check_type(self, "polyline")
        if isinstance(self.waypoints, (str, bytes)) or not hasattr(self.waypoints, "__iter__"):
            raise ConfigError(f"waypoints: expected a list of [x, y], got {self.waypoints!r}")
        wps = tuple(check_vector(f"waypoints[{i}]", w, 2) for i, w in enumerate(self.waypoints))
        if len(wps) < 2:
            raise ConfigError(f"waypoints: need at least 2, got {len(wps)}")
        for i in range(len(wps)):
            j = i + 1 if i + 1 < len(wps) else (0 if self.loop else None)
            if j is not None and math.dist(wps[i], wps[j]) < 1e-3:
                raise ConfigError(f"waypoints[{j}]: coincides with waypoints[{i}] "
                                  f"(zero-length leg)")
        object.__setattr__(self, "waypoints", wps)
        _check_bool("loop", self.loop)
        legs = len(wps) if self.loop else len(wps) - 1
        speeds = self.speeds if isinstance(self.speeds, (list, tuple)) else (self.speeds,)
        speeds = check_vector("speeds", speeds)
        if len(speeds) not in (1, legs):
            raise ConfigError(f"speeds: expected 1 or {legs} values (one per leg), "
                              f"got {len(speeds)}")
        for i, v in enumerate(speeds):
            check_range(f"speeds[{i}]", v, 0.0, 3.0, lo_open=True)
        object.__setattr__(self, "speeds", speeds)
        stops = self.stops_s if isinstance(self.stops_s, (list, tuple)) else (self.stops_s,)
        stops = check_vector("stops_s", stops)
        if len(stops) not in (1, len(wps)):
            raise ConfigError(f"stops_s: expected 1 or {len(wps)} values (one per waypoint), "
                              f"got {len(stops)}")
        for i, v in enumerate(stops):
            check_range(f"stops_s[{i}]", v, 0.0, 600.0)
        object.__setattr__(self, "stops_s", stops)


@dataclass(frozen=True)
class RandomConfig:
    """Seeded random walk kept inside ``centre`` +- ``half_extent_m`` [m; map].

    speed_min/speed_max: range of the target speeds drawn per segment [m/s];
    turn_rate_max_deg_s: range of the turn rates drawn [deg/s]; segment_s: segment length
    [s]; start: start point (null = centre); heading_deg: initial heading;
    seed: path seed (null = the scenario seed).
    """

    type: str = "random"
    centre: tuple = (0.0, 0.0)
    half_extent_m: tuple = (3.0, 3.0)
    speed_min: float = 0.2
    speed_max: float = 0.8
    turn_rate_max_deg_s: float = 30.0
    segment_s: float = 2.0
    start: Optional[tuple] = None
    heading_deg: float = 0.0
    seed: Optional[int] = None

    def __post_init__(self) -> None:
        _check_type(self, "random")
        _check_xy(self, "centre")
        _check_xy(self, "half_extent_m")
        for i, v in enumerate(self.half_extent_m):
            check_positive(f"half_extent_m[{i}]", v)
        check_range("speed_min", self.speed_min, 0.0, 3.0)
        check_range("speed_max", self.speed_max, 0.0, 3.0, lo_open=True)
        if self.speed_min > self.speed_max:
            raise ConfigError(f"speed_min: {self.speed_min:g} is above "
                              f"speed_max {self.speed_max:g}")
        check_range("turn_rate_max_deg_s", self.turn_rate_max_deg_s, 0.0, 360.0)
        check_range("segment_s", self.segment_s, 0.1, 60.0)
        if self.start is not None:
            _check_xy(self, "start")
        check_range("heading_deg", self.heading_deg, -360.0, 360.0)
        if self.seed is not None:
            check_int("seed", self.seed, 0)


TrajectoryConfig = Union[StaticConfig, LineConfig, CircleConfig, Figure8Config, PolylineConfig,
                         RandomConfig]
_TRAJECTORY_CLASSES = {"static": StaticConfig, "line": LineConfig, "circle": CircleConfig,
                       "figure8": Figure8Config, "polyline": PolylineConfig,
                       "random": RandomConfig}


def trajectory_from_mapping(data: Any, where: str = "trajectory.") -> TrajectoryConfig:
    """Parse a ``trajectory`` mapping, choosing the dataclass by its ``type`` key."""
    if dataclasses.is_dataclass(data) and type(data) in _TRAJECTORY_CLASSES.values():
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where.rstrip('.')}: expected a mapping with a 'type' key, "
                          f"got {data!r}")
    kind = data.get("type")
    if kind not in _TRAJECTORY_CLASSES:
        raise ConfigError(f"{where}type: expected one of {', '.join(TRAJECTORY_TYPES)}, "
                          f"got {kind!r}")
    return from_mapping(_TRAJECTORY_CLASSES[kind], data, where)


# --- the other sections -------------------------------------------------------------------

@dataclass(frozen=True)
class ArenaConfig:
    """Flying arena about the ``map`` origin [m].

    |x| <= half_x_m, |y| <= half_y_m, 0 <= z <= ceiling_m.
    """

    half_x_m: float = 5.0
    half_y_m: float = 5.0
    ceiling_m: float = 3.0

    def __post_init__(self) -> None:
        check_range("half_x_m", self.half_x_m, 0.5, 100.0)
        check_range("half_y_m", self.half_y_m, 0.5, 100.0)
        check_range("ceiling_m", self.ceiling_m, 0.5, 100.0)


@dataclass(frozen=True)
class PlatformConfig:
    """The ground robot and its pad.

    size_m: side of the square pad [m]; height_m: pad top above the ground [m];
    accel_max: the robot's acceleration limit for every speed change [m/s^2];
    start_delay_s: the robot waits this long before moving [s]; start_phase_s: the robot's
    clock at mission start, i.e. the path as if it had started this long before t = 0 [s]
    (a phase below start_delay_s shortens the wait); trajectory: see the types.
    """

    size_m: float = 0.5
    height_m: float = 0.3
    accel_max: float = 0.5
    start_delay_s: float = 0.0
    start_phase_s: float = 0.0
    trajectory: Union[StaticConfig, LineConfig, CircleConfig, Figure8Config, PolylineConfig,
                      RandomConfig] = field(default_factory=StaticConfig)

    def __post_init__(self) -> None:
        check_range("size_m", self.size_m, 0.1, 5.0)
        check_range("height_m", self.height_m, 0.0, 2.0)
        check_range("accel_max", self.accel_max, 0.01, 10.0)
        check_range("start_delay_s", self.start_delay_s, 0.0, 3600.0)
        check_range("start_phase_s", self.start_phase_s, 0.0, 3600.0)
        object.__setattr__(self, "trajectory", trajectory_from_mapping(self.trajectory))


@dataclass(frozen=True)
class UavConfig:
    """Where the UAV starts.

    start: "ground" (at rest, motors off), "pad" (at rest on the pad centre), or "air"
    (hovering, armed, at ``start_position`` as its CoG); start_position: (x, y, z) [m; map]
    (z only used for "air"); start_yaw_deg: initial heading [deg].
    """

    start: str = "ground"
    start_position: tuple = (0.0, 0.0, 0.0)
    start_yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.start not in UAV_STARTS:
            raise ConfigError(f"start: expected one of {', '.join(UAV_STARTS)}, "
                              f"got {self.start!r}")
        object.__setattr__(self, "start_position",
                           check_vector("start_position", self.start_position, 3))
        check_range("start_yaw_deg", self.start_yaw_deg, -360.0, 360.0)


@dataclass(frozen=True)
class MocapConfig:
    """Motion capture: rate_hz [Hz]; pos_noise_std_m [m]; att_noise_std_deg [deg] per axis;
    dropout_prob: per sample and body; y_up: publish in a Y-up mocap frame (Motive style)."""

    rate_hz: float = 100.0
    pos_noise_std_m: float = 0.0015
    att_noise_std_deg: float = 0.1
    dropout_prob: float = 0.0
    y_up: bool = False

    def __post_init__(self) -> None:
        check_range("rate_hz", self.rate_hz, 1.0, 1000.0)
        check_range("pos_noise_std_m", self.pos_noise_std_m, 0.0, 0.5)
        check_range("att_noise_std_deg", self.att_noise_std_deg, 0.0, 10.0)
        check_range("dropout_prob", self.dropout_prob, 0.0, 1.0, hi_open=True)
        _check_bool("y_up", self.y_up)


@dataclass(frozen=True)
class LinkConfig:
    """Companion -> autopilot link: delay_s [s]; jitter_s: extra uniform [0, jitter] [s];
    dropout_prob: per setpoint."""

    delay_s: float = 0.025
    jitter_s: float = 0.005
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        check_range("delay_s", self.delay_s, 0.0, 1.0)
        check_range("jitter_s", self.jitter_s, 0.0, 1.0)
        check_range("dropout_prob", self.dropout_prob, 0.0, 1.0, hi_open=True)


@dataclass(frozen=True)
class DetectionConfig:
    """The downward camera: the pad is visible within fov_half_angle_deg of the camera axis
    [deg] and between min_range_m and range_m [m]; axis: "body" (along body -z, tilts with
    the UAV) or "world" (along map -z, gimballed); dropout_prob: per frame while visible."""

    fov_half_angle_deg: float = 35.0
    range_m: float = 3.0
    min_range_m: float = 0.0
    axis: str = "body"
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        check_range("fov_half_angle_deg", self.fov_half_angle_deg, 1.0, 89.0)
        check_positive("range_m", self.range_m)
        check_range("min_range_m", self.min_range_m, 0.0, self.range_m, hi_open=True)
        if self.axis not in ("body", "world"):
            raise ConfigError(f"axis: expected 'body' or 'world', got {self.axis!r}")
        check_range("dropout_prob", self.dropout_prob, 0.0, 1.0, hi_open=True)

    def camera_config(self):
        """The same model as a :class:`mpc_landing.core.flight.mocap.CameraConfig`."""
        from mpc_landing.core.flight.mocap import CameraConfig

        return CameraConfig(half_angle_deg=self.fov_half_angle_deg, axis=self.axis,
                            max_range=self.range_m, min_range=self.min_range_m,
                            dropout_probability=self.dropout_prob)


@dataclass(frozen=True)
class DisturbanceConfig:
    """External forces on the UAV, as accelerations: accel (3,) constant [m/s^2; map];
    gust_std [m/s^2] and gust_tau_s [s] of a first-order Gauss-Markov gust per axis."""

    accel: tuple = (0.0, 0.0, 0.0)
    gust_std: float = 0.0
    gust_tau_s: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "accel", check_vector("accel", self.accel, 3))
        for i, v in enumerate(self.accel):
            check_range(f"accel[{i}]", v, -5.0, 5.0)
        check_range("gust_std", self.gust_std, 0.0, 5.0)
        check_range("gust_tau_s", self.gust_tau_s, 0.01, 100.0)


def _lab_plant() -> QuadrotorParams:
    return QuadrotorParams(**LAB_PLANT)


@functools.lru_cache(maxsize=256)
def _pad_leaves_arena(platform: "PlatformConfig", seed: int, half_x: float, half_y: float,
                      time_limit: float, step: float) -> str:
    """The message naming where the pad leaves the arena, or "" if it never does (cached:
    the configs are frozen, hashable dataclasses)."""
    from mpc_landing.core.sim.simulator import (
        build_trajectory,  # world imports this module
    )

    traj = build_trajectory(platform, seed)
    half = 0.5 * platform.size_m
    lim_x, lim_y = half_x - half, half_y - half
    n = int(math.ceil(time_limit / step))
    for k in range(n + 1):
        t = k * step
        x, y = traj.xy(t)[:2]
        if abs(x) > lim_x or abs(y) > lim_y:
            return (f"platform.trajectory: the pad leaves the arena at t = {t:.2f} s "
                    f"(centre at ({x:.2f}, {y:.2f}) m; arena +-{half_x:g} x "
                    f"+-{half_y:g} m, pad {platform.size_m:g} m)")
    return ""


@dataclass(frozen=True)
class Scenario:
    """One fully determined simulated run (see ``docs/scenarios.md``)."""

    name: str = "unnamed"
    description: str = ""
    seed: int = 0
    time_limit_s: float = 120.0
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    platform: PlatformConfig = field(default_factory=PlatformConfig)
    uav: UavConfig = field(default_factory=UavConfig)
    plant: QuadrotorParams = field(default_factory=_lab_plant)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    #: Per-seed distributions of some keys (:mod:`mpc_landing.core.sim.randomize`): a sorted
    #: tuple of (key, Distribution), given as a mapping; applied by :meth:`realize` only.
    randomize: tuple = ()

    def __post_init__(self) -> None:
        _check_str("name", self.name)
        _check_str("description", self.description)
        check_int("seed", self.seed, 0, 2**63 - 1)
        check_range("time_limit_s", self.time_limit_s, 1.0, 3600.0)
        self._check_uav_start()
        self._check_platform_in_arena()
        object.__setattr__(self, "randomize", parse_block(self.randomize))
        self._check_randomize()

    def _check_randomize(self) -> None:
        """Every randomized key exists and accepts every value its distribution can give
        (both bounds, every choice), each with the other keys at their file values."""
        for key, dist in self.randomize:
            try:
                set_path(self.to_dict(), key, None)
            except ConfigError as exc:
                raise ConfigError(f"randomize.{exc}") from None
            for value in dist.extremes():
                try:
                    self._with_values({key: value})
                except ConfigError as exc:
                    raise ConfigError(f"randomize.{key}: the value {value!r} it can draw is "
                                      f"refused: {exc}") from None

    def _with_values(self, values: Mapping[str, Any], keep: tuple = ()) -> "Scenario":
        data = self.to_dict()
        data["randomize"] = {k: d.to_spec() for k, d in keep}
        for key, value in values.items():
            set_path(data, key, value)
        return scenario_from_mapping(data)

    def draws(self) -> dict:
        """``{key: value}`` this scenario's seed draws for its randomized keys."""
        return draw_values(self.randomize, self.seed)

    def realize(self) -> tuple["Scenario", dict]:
        """(the scenario with this seed's draws applied and no ``randomize`` left, the
        draws); without a ``randomize`` block, (self, {})."""
        if not self.randomize:
            return self, {}
        values = self.draws()
        try:
            return self._with_values(values), values
        except ConfigError as exc:
            raise ConfigError(f"randomize (seed {self.seed}, draws {values}): {exc}") from None

    def nominal(self) -> "Scenario":
        """The file's fixed values: the same scenario without its ``randomize`` block."""
        return dataclasses.replace(self, randomize=()) if self.randomize else self

    def fixing(self, values: Mapping[str, Any]) -> "Scenario":
        """A copy with ``values`` ({dotted key (or key[i]): value}) set and those keys
        (and, for a vector key, its elements) no longer randomized: a sweep's cell."""
        def swept(k: str) -> bool:
            return any(k == v or k.startswith(v + "[") for v in values)

        keep = tuple((k, d) for k, d in self.randomize if not swept(k))
        return self._with_values(values, keep)

    def _check_uav_start(self) -> None:
        a = self.arena
        x, y, z = self.uav.start_position
        if abs(x) > a.half_x_m or abs(y) > a.half_y_m:
            raise ConfigError(f"uav.start_position: ({x:g}, {y:g}) is outside the arena "
                              f"(+-{a.half_x_m:g} x +-{a.half_y_m:g} m)")
        if self.uav.start == "air" and not (self.plant.gear_height < z < a.ceiling_m):
            raise ConfigError(f"uav.start_position: z = {z:g} m must be between the gear height "
                              f"{self.plant.gear_height:g} m and the ceiling {a.ceiling_m:g} m")

    def _check_platform_in_arena(self, step: float = 0.05) -> None:
        """The whole pad stays inside the arena for the time limit (sampled every ``step``).
        The check depends on the platform, the seed, the arena and the time limit only, and
        a randomize block's validation builds a scenario per bound: it runs once per key."""
        a = self.arena
        error = _pad_leaves_arena(self.platform, self.seed, a.half_x_m,
                                  a.half_y_m, self.time_limit_s, step)
        if error:
            raise ConfigError(error)

    def to_dict(self) -> dict:
        """Plain nested dict (lists, not tuples) that :func:`scenario_from_mapping` reads back."""
        data = _plain(dataclasses.asdict(dataclasses.replace(self, randomize=())))
        data["randomize"] = {k: d.to_spec() for k, d in self.randomize}
        return data

    def with_overrides(self, changes: Mapping[str, Any] | None = None,
                       **kwargs: Any) -> "Scenario":
        """A copy with some keys changed, fully re-validated.

        Keys are paths, dotted in ``changes`` (``{"platform.trajectory.speed": 1.2}``) or
        with ``__`` in keyword form (``platform__trajectory__speed=1.2``); a mapping value
        replaces the whole section (e.g. a new ``platform__trajectory={...}``).
        """
        data = self.to_dict()
        items = dict(changes or {})
        items.update({k.replace("__", "."): v for k, v in kwargs.items()})
        for path, value in items.items():
            node = data
            keys = path.split(".")
            for i, key in enumerate(keys[:-1]):
                sub = node.get(key)
                if not isinstance(sub, dict):
                    raise ConfigError(f"{'.'.join(keys[:i + 1])}: not a section, "
                                      f"cannot set {path}")
                node = sub
            if keys[-1] not in node:
                raise ConfigError(f"{path}: unknown key")
            node[keys[-1]] = _plain(value)
        return scenario_from_mapping(data)


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def scenario_from_mapping(data: Mapping[str, Any], name: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from a mapping (a parsed YAML file).

    The lab imperfections :data:`LAB_PLANT` are the defaults under the ``plant`` section;
    ``name`` is used when the mapping has none.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"scenario: expected a mapping, got {data!r}")
    data = dict(data)
    plant = data.get("plant", {})
    if plant is None:
        plant = {}
    if isinstance(plant, Mapping):
        data["plant"] = {**{k: v for k, v in LAB_PLANT.items()}, **plant}
    if name is not None and "name" not in data:
        data["name"] = name
    return from_mapping(Scenario, data)


def scenario_dir():
    """Folder of the shipped scenario files (``config/scenarios``)."""
    return config_dir() / "scenarios"


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name_or_path: str | pathlib.Path) -> Scenario:
    """Load a shipped scenario by name (``"default"``) or any YAML file by path."""
    text = str(name_or_path)
    path = pathlib.Path(text)
    if not (text.endswith((".yaml", ".yml")) or "/" in text or path.is_file()):
        path = scenario_dir() / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(f"scenario {text!r}: no such shipped scenario "
                              f"(available: {', '.join(list_scenarios())})")
    data = load_yaml(path)
    if not data:
        # An empty file would silently be the default scenario under another name.
        raise ConfigError(f"{path}: empty scenario file (expected a mapping of sections, "
                          f"see docs/scenarios.md)")
    try:
        return scenario_from_mapping(data, name=path.stem)
    except ConfigError as exc:
        raise ConfigError(f"{path.name}: {exc}") from None
