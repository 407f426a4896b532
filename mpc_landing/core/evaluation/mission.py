"""The ROS-free mission runner: the six nodes' cores composed at 50 Hz around the simulator.

Frames: everything in ``map``; the simulator's truth is read only by :func:`evaluate`.

One component per future node, each exchanging exactly what its topics carry (DESIGN §2):

- mocap_bridge: :class:`MocapProcessor` per body (``uav/pose``, ``uav/twist``) and the
  :class:`CameraModel` (``platform/pose`` only while the pad is in view);
- target_estimator: :class:`TargetEstimator` (``target/pose``, ``target/twist``,
  ``target/detected``);
- guidance: :class:`Guidance` (``guidance/reference/*``, ``guidance/mode``, ``guidance/arm``);
- mpc_controller: the position controller (``mpc/attitude_setpoint`` + ``mpc/thrust_setpoint``);
- sim_plant: :class:`Simulator` (setpoints in through the link delay, mocap out).

No component sees another's internals or the ground truth; the runner only moves the data
between them, in the order the topics would.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from mpc_landing.core.evaluation.backstepping import BacksteppingController, BacksteppingSettings
from mpc_landing.core.evaluation.baselines import (
    LQRController,
    LQRSettings,
    PIDController,
    PIDSettings,
)
from mpc_landing.core.flight.config import ConfigError, config_dir
from mpc_landing.core.flight.estimator import EstimatorConfig, TargetEstimator
from mpc_landing.core.flight.guidance import Guidance
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.mocap import CameraConfig, CameraModel, MocapConfig, MocapProcessor
from mpc_landing.core.flight.mpc import PositionMPC, load_settings
from mpc_landing.core.flight.params_file import load_node_params
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, Mode, VehicleState
from mpc_landing.core.sim.scenarios import Scenario, load_scenario
from mpc_landing.core.sim.simulator import Simulator

#: Position controllers that can fly the mission (``--controller``).
CONTROLLERS = ("mpc", "mpc_paper", "pid", "lqr", "backstepping")

#: Tilt beyond which a run counts as lost control [deg].
TILT_LIMIT_DEG = 60.0

#: Simulated time after the guidance finished before the run is judged [s].
SETTLE_S = 1.0


def make_controller(name: str, settings=None):
    """A fresh position controller by name: the MPC flight default, the paper's MPC, PID, LQR,
    backstepping.

    ``settings`` overrides the shipped settings of that controller (an MPCSettings for the
    MPCs, PIDSettings, LQRSettings, BacksteppingSettings), e.g. a tuning under test.
    """
    if settings is not None:
        if name in ("mpc", "mpc_paper"):
            return PositionMPC(settings)
        return {"pid": PIDController, "lqr": LQRController,
                "backstepping": BacksteppingController}[name](settings)
    if name == "mpc":
        return PositionMPC(load_settings("default"))
    if name == "mpc_paper":
        return PositionMPC(load_settings("paper"))
    if name == "pid":
        return PIDController(PIDSettings())
    if name == "lqr":
        return LQRController(LQRSettings())
    if name == "backstepping":
        return BacksteppingController(BacksteppingSettings())
    raise ConfigError(f"controller: {name!r} is not one of {', '.join(CONTROLLERS)}")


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
    block: cone, range, dropout); the rest (axis, offset, marker size) stays the vehicle's.
    A simulated graph passes these to the node; :func:`camera_config` applies the same."""
    det = scenario.detection
    return {"camera.half_angle_deg": float(det.fov_half_angle_deg),
            "camera.max_range": float(det.range_m),
            "camera.dropout_probability": float(det.dropout_prob)}


def camera_config(scenario: Scenario, base: CameraConfig | None = None) -> CameraConfig:
    """The ROS-free runner's camera: ``base`` (the mocap_bridge's camera block) with
    :func:`camera_params` applied."""
    changes = {k.split(".", 1)[1]: v for k, v in camera_params(scenario).items()}
    return dataclasses.replace(base or CameraConfig(), **changes)


@dataclass
class MissionLog:
    """50 Hz rows for plots: t [s]; uav/platform truth positions [m; map]; reference [m;
    map]; mode names; tilt [deg]; detected flags; thrust [0..1]; target: the estimator's
    platform position [m; map] (what the guidance believes)."""

    t: list = field(default_factory=list)
    uav: list = field(default_factory=list)
    platform: list = field(default_factory=list)
    reference: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    detected: list = field(default_factory=list)
    thrust: list = field(default_factory=list)
    target: list = field(default_factory=list)


@dataclass(frozen=True)
class MissionResult:
    """Outcome of one mission (see :func:`evaluate` for the success definition)."""

    scenario: str
    controller: str
    seed: int
    landed: bool
    failure: str
    touchdown_error_m: float | None
    relative_touchdown_speed_mps: float | None
    mission_time_s: float | None
    time_to_land_after_detection_s: float | None
    max_tilt_deg: float
    modes: tuple
    transitions: tuple
    sim_time_s: float

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["modes"] = [[round(t, 3), m] for t, m in self.modes]
        d["transitions"] = [[round(t, 3), a, b, why] for t, a, b, why in self.transitions]
        for k, v in list(d.items()):
            if isinstance(v, float):
                d[k] = round(v, 4)
        return d


class MissionRunner:
    """Flies one scenario with one controller, ROS-free, faster than real time."""

    def __init__(self, scenario: Scenario, controller: str = "mpc",
                 config: MissionConfig | None = None, log: bool = False,
                 controller_settings=None):
        self.scenario = scenario
        self.controller_name = controller
        self.config = config or MissionConfig.shipped()
        self.sim = Simulator(scenario)
        self.controller = make_controller(controller, controller_settings)
        self.ts = self.controller.settings.ts_s
        mc = dataclasses.replace(self.config.mocap, y_up=scenario.mocap.y_up)
        self.uav_proc = MocapProcessor(mc, "uav")
        self.pad_proc = MocapProcessor(mc, "platform")
        self.camera = CameraModel(camera_config(scenario, self.config.camera),
                                  rng=self.sim.rng_detection)
        self.estimator = TargetEstimator(self.config.estimator)
        self.guidance = Guidance(self.config.guidance)
        self.log = MissionLog() if log else None
        self._armed = False
        self._uav = self._twist = self._pad = None

    def run(self, progress=None) -> MissionResult:
        """Run until the guidance finishes (motors off) or the time limit; ``progress(t)``
        is called once per simulated second."""
        sc = self.scenario
        g = self.guidance
        g.start(0.0)
        n = int(math.ceil(sc.time_limit_s / self.ts))
        max_tilt = 0.0
        first_detection = None
        for k in range(n + 1):
            t = k * self.ts
            self._read_mocap(t)
            measurement = None
            if self._uav is not None and self._pad is not None:
                if self.camera.detect(self._uav, self._pad.position).detected:
                    measurement = self._pad
            est = self.estimator.update(t, measurement)
            if est.detected and first_detection is None:
                first_detection = t
            if self._uav is None:
                self.sim.advance(self.ts)
                continue
            out = g.update(t, self._uav, self._twist, est)
            if out.armed != self._armed:
                self.sim.set_armed(out.armed, t)
                self._armed = out.armed
                self.controller.reset()
            cmd = None
            if out.armed:
                state = VehicleState(self._uav.t, self._uav.position, self._twist.linear,
                                     self._uav.orientation)
                cmd = self.controller.step(t, state, out.reference)
                if cmd.status.value != "INVALID_INPUT":
                    self.sim.send_setpoint(t, AttitudeThrustSetpoint(t, cmd.orientation, cmd.thrust))
            truth = self.sim.truth()
            tilt = math.degrees(truth.uav.tilt)
            max_tilt = max(max_tilt, tilt) if truth.contact is None else max_tilt
            if self.log is not None:
                lg = self.log
                lg.t.append(t)
                lg.uav.append(truth.uav.position.tolist())
                lg.platform.append(truth.platform.position.tolist())
                lg.reference.append(out.reference.position.tolist())
                lg.mode.append(out.mode.value)
                lg.tilt_deg.append(tilt)
                lg.detected.append(bool(est.detected))
                lg.thrust.append(cmd.thrust if cmd is not None else 0.0)
                lg.target.append(est.position.tolist())
            if progress is not None and k % int(round(1.0 / self.ts)) == 0:
                progress(t)
            if g.finished or tilt > TILT_LIMIT_DEG:
                break
            self.sim.advance(self.ts)
        # Let the last commands through the link and the vehicle come to rest, so "resting
        # on the pad with motors off" is judged on settled physics.
        self.sim.advance(SETTLE_S)
        return evaluate(self, max_tilt, first_detection)

    def _read_mocap(self, t: float) -> None:
        for body, pose in self.sim.mocap_samples():
            proc = self.uav_proc if body == "uav" else self.pad_proc
            res = proc.push(pose.t, pose.position, pose.orientation, t_now=t)
            if res.output is None:
                continue
            if body == "uav":
                self._uav, self._twist = res.output.pose, res.output.twist
            else:
                self._pad = res.output.pose


def evaluate(runner: MissionRunner, max_tilt_deg: float, first_detection: float | None) -> MissionResult:
    """Judge a finished run against the truth.

    Success: motors off while resting on the pad (guidance LANDED), the first touchdown on
    the pad (no ground contact first), no tilt beyond ``TILT_LIMIT_DEG`` in flight, within
    the scenario's time limit.
    """
    g, sim = runner.guidance, runner.sim
    truth = sim.truth()
    td = truth.first_touchdown
    modes = tuple([(0.0, Mode.IDLE.value)] + [(tr.t, tr.to_mode.value) for tr in g.transitions])
    transitions = tuple((tr.t, tr.from_mode.value, tr.to_mode.value, tr.reason) for tr in g.transitions)
    landed_mode = any(m == Mode.LANDED.value for _, m in modes)
    failure = ""
    if max_tilt_deg > TILT_LIMIT_DEG:
        failure = "tilt_limit"
    elif td is None:
        failure = "timeout" if not g.finished else "no_touchdown"
    elif td.surface != "pad":
        failure = "ground_contact"
    elif not landed_mode:
        failure = "abort" if any(m == Mode.ABORT.value for _, m in modes) else "timeout"
    elif truth.contact != "pad":
        failure = "fell_off_pad"
    landed = failure == ""
    t_off = g.disarmed_at
    takeoff = next((t for t, m in modes if m == Mode.TAKEOFF.value), None)
    return MissionResult(
        scenario=runner.scenario.name, controller=runner.controller_name, seed=runner.scenario.seed,
        landed=landed, failure=failure,
        touchdown_error_m=None if td is None or td.surface != "pad" else float(np.linalg.norm(td.horizontal_offset)),
        relative_touchdown_speed_mps=None if td is None else td.relative_speed,
        mission_time_s=None if (t_off is None or takeoff is None) else t_off - takeoff,
        time_to_land_after_detection_s=None if (t_off is None or first_detection is None or not landed)
        else t_off - first_detection,
        max_tilt_deg=max_tilt_deg, modes=modes, transitions=transitions, sim_time_s=truth.t)


def run_mission(scenario: str | Scenario, controller: str = "mpc", seed: int | None = None,
                log: bool = False, config: MissionConfig | None = None, controller_settings=None):
    """Convenience: load, optionally reseed, run; returns (result, runner)."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if seed is not None:
        sc = sc.with_overrides(seed=seed)
    runner = MissionRunner(sc, controller, config, log=log, controller_settings=controller_settings)
    return runner.run(), runner
