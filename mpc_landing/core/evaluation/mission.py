"""The ROS-free mission runner: the six nodes' cores composed at 50 Hz around the simulator.

Frames: everything in ``map``; the simulator's truth is read only by :func:`evaluate`.

One component per future node, each exchanging exactly what its topics carry (docs/design.md, "Topics"):

- mocap_bridge: :class:`MocapProcessor` per body (``uav/pose``, ``uav/twist``) and the
  :class:`CameraModel` (``platform/pose`` only while the pad is in view);
- target_estimator: :class:`TargetEstimator` (``target/pose``, ``target/twist``,
  ``target/detected``);
- guidance: :class:`Guidance` (``guidance/reference/*``, ``guidance/mode``, ``guidance/arm``),
  with the node's stale rule (UAV state older than ``NODE_STALE_TIMEOUT_S``:
  :meth:`Guidance.state_lost`, no reference) and its inputs from the controller (the
  commanded thrust of ``mpc/thrust_setpoint``, the verdict of ``mpc/state_trust``) and
  the autopilot (armed, OFFBOARD);
- mpc_controller: the position controller inside its failsafe layer
  (:class:`SafeController`: ``mpc/attitude_setpoint`` + ``mpc/thrust_setpoint``,
  ``mpc/state_trust``), a reference older than ``NODE_STALE_TIMEOUT_S`` counting as none;
- sim_plant: :class:`Simulator` (setpoints in through the link delay, mocap out), with the
  autopilot's offboard-loss failsafe emulated (:mod:`mpc_landing.core.sim.autopilot`).

No component sees another's internals or the ground truth; the runner only moves the data
between them, in the order the topics would. A :class:`FaultInjector` may alter the data
on its way (fault injection, :mod:`mpc_landing.core.evaluation.faults`); without one the
runner is the nominal mission.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from mpc_landing.core.evaluation.backstepping import (
    BacksteppingController,
    BacksteppingSettings,
)
from mpc_landing.core.evaluation.baselines import (
    LQRController,
    LQRSettings,
    PIDController,
    PIDSettings,
)
from mpc_landing.core.evaluation.fault_injection import FaultInjector, RaisingBackend
from mpc_landing.core.evaluation.mission_config import (  # noqa: F401 (the runner's API)
    ARENA_FENCE_INSET_M,
    PATROL_FENCE_INSET_M,
    MissionConfig,
    camera_config,
    camera_params,
    guidance_config,
    guidance_params,
    load_node_block,
)
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.estimator import TargetEstimator
from mpc_landing.core.flight.guidance import Guidance
from mpc_landing.core.flight.input_guards import Freshness
from mpc_landing.core.flight.mocap import (
    CameraModel,
    MocapProcessor,
)
from mpc_landing.core.flight.mpc import PositionMPC, Status, load_settings
from mpc_landing.core.flight.safe_controller import SafeController
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, Mode, VehicleState
from mpc_landing.core.sim.scenarios import Scenario, load_scenario
from mpc_landing.core.sim.simulator import Simulator
from mpc_landing.core.sim.timing import Delivery, stall_windows

#: Position controllers that can fly the mission (``--controller``).
CONTROLLERS = ("mpc", "mpc_paper", "pid", "lqr", "backstepping")

#: Tilt beyond which a run counts as lost control [deg].
TILT_LIMIT_DEG = 60.0

#: Simulated time after the guidance finished before the run is judged [s].
SETTLE_S = 1.0

#: The nodes' ``stale_timeout_s`` (guidance and mpc_controller defaults): an input older
#: than this is not used [s].
NODE_STALE_TIMEOUT_S = 0.1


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


@dataclass(frozen=True)
class SetpointRecord:
    """One setpoint as sent to the plant: t [s], thrust [0..1], |q| [-], tilt [deg]."""

    t: float
    thrust: float
    quat_norm: float
    tilt_deg: float


class MissionRunner:
    """Flies one scenario with one controller, ROS-free, faster than real time.

    faults: :class:`Fault` specs injected on the way (see :mod:`fault_injection`).
    """

    def __init__(self, scenario: Scenario, controller: str = "mpc",
                 config: MissionConfig | None = None, log: bool = False,
                 controller_settings=None, faults=()):
        self.scenario = scenario
        self.controller_name = controller
        self._controller_settings = controller_settings
        self.config = config or MissionConfig.shipped()
        self.sim = Simulator(scenario, offboard_failsafe=True)
        self.safe = SafeController(make_controller(controller, controller_settings))
        self.ts = self.controller.settings.ts_s
        mc = dataclasses.replace(self.config.mocap, y_up=scenario.mocap.y_up)
        self.uav_proc = MocapProcessor(mc, "uav")
        self.pad_proc = MocapProcessor(mc, "platform")
        self.camera = CameraModel(camera_config(scenario, self.config.camera),
                                  rng=self.sim.rng_detection)
        self.estimator = TargetEstimator(self.config.estimator)
        #: The guidance's configuration: the node's block with the scenario's arena and camera.
        self.guidance_config = guidance_config(scenario, self.config.guidance)
        self.guidance = Guidance(self.guidance_config)
        #: Every guidance core of the run (a restart builds a new one).
        self.guidances = [self.guidance]
        self.faults = FaultInjector(faults)
        rng = np.random.default_rng([scenario.seed, 8])
        #: The companion's receive queue and stalls (the scenario's ``timing:``).
        self.delivery = Delivery(scenario.timing,
                                 stall_windows(scenario.timing, scenario.time_limit_s, rng), rng)
        self.log = MissionLog() if log else None
        #: Every setpoint sent to the plant (checked by the fault suite).
        self.setpoints: list[SetpointRecord] = []
        self._armed = False                   # guidance/arm as last published (latched)
        self._uav = self._twist = self._pad = None
        # The guidance's and the controller's stale rule on uav/pose (sim time: the stamp's,
        # with the grace after their own stall), as the nodes' Freshness.
        self._fresh_g = Freshness(NODE_STALE_TIMEOUT_S, 0.0, stall_grace=True)
        self._fresh_c = Freshness(NODE_STALE_TIMEOUT_S, 0.0, stall_grace=True)
        self._bridge_uav = None                # the bridge's own UAV pose (its camera)
        self._ref = None                       # last published reference and its time
        self._ref_t: float | None = None
        self._thrust: float | None = None      # last published thrust and its time
        self._thrust_t: float | None = None
        self._trust = None                     # last mpc/state_trust verdict
        self._restarted_guidance = False

    @property
    def controller(self):
        """The position controller inside the failsafe layer."""
        return self.safe.controller

    def run(self, progress=None, watch=None) -> MissionResult:
        """Run until the guidance finishes (motors off) or the time limit; ``progress(t)``
        is called once per simulated second, ``watch(t, truth)`` every period (judges)."""
        sc = self.scenario
        self.guidance.start(0.0)
        n = int(math.ceil(sc.time_limit_s / self.ts))
        max_tilt = 0.0
        first_detection = None
        inj = self.faults
        est = None
        for k in range(n + 1):
            t = k * self.ts
            inj.update_mode(t, self.guidance.mode.value)
            self._receive(t)
            out = None
            if not self.delivery.stalled(t, inj.stalls(t)):
                self._read_mocap(t)
                measurement = None
                if self._bridge_uav is not None and self._pad is not None:
                    if self.camera.detect(self._bridge_uav, self._pad.position).detected:
                        measurement = self._pad
                est = self.estimator.update(t, measurement)
                if est.detected and first_detection is None:
                    first_detection = t
                if self._uav is None:
                    self.sim.advance(self.ts)
                    continue
                out = self._guidance_tick(t, est)
                self._controller_tick(t, k)
            elif self._uav is None or est is None:
                self.sim.advance(self.ts)
                continue
            truth = self.sim.truth()
            tilt = math.degrees(truth.uav.tilt)
            max_tilt = max(max_tilt, tilt) if truth.contact is None else max_tilt
            if self.log is not None:
                lg = self.log
                lg.t.append(t)
                lg.uav.append(truth.uav.position.tolist())
                lg.platform.append(truth.platform.position.tolist())
                ref = out.reference if out is not None else self._ref
                lg.reference.append(ref.position.tolist() if ref is not None else [math.nan] * 3)
                lg.mode.append(self.guidance.mode.value)
                lg.tilt_deg.append(tilt)
                lg.detected.append(bool(est.detected))
                lg.thrust.append(self._thrust if self._thrust_t == t else 0.0)
                lg.target.append(est.position.tolist())
            if progress is not None and k % int(round(1.0 / self.ts)) == 0:
                progress(t)
            if watch is not None:
                watch(t, truth)
            if self._over(truth) or tilt > TILT_LIMIT_DEG:
                break
            self.sim.external_force = inj.plant_force(t)
            self.sim.advance(self.ts)
        # Let the last commands through the link and the vehicle come to rest, so "resting
        # on the pad with motors off" is judged on settled physics.
        self.sim.advance(SETTLE_S)
        return evaluate(self, max_tilt, first_detection)

    def _over(self, truth) -> bool:
        """The mission has ended: the guidance finished, or the autopilot landed and
        disarmed on its own after the guidance's end of authority."""
        if self.guidance.finished:
            return True
        return (not truth.armed and self._armed and truth.contact is not None
                and any("disarmed" in e for _, e in truth.autopilot_events))

    # --- the guidance node ---------------------------------------------------------------

    def _guidance_tick(self, t: float, est):
        inj = self.faults
        if not inj.alive("guidance", t):
            return None                        # dead: nothing published, arm stays latched
        if inj.restart_due("guidance", t):
            self.guidance = Guidance(self.guidance_config)
            self.guidances.append(self.guidance)
            self.guidance.start(t)             # autostart
            self._restarted_guidance = True
        g = self.guidance
        fresh = NODE_STALE_TIMEOUT_S
        if self._fresh_g.age(t) > fresh:         # uav/twist comes with uav/pose, same stamp
            out = g.state_lost(t, f"uav/pose {t - self._uav.t:.2f} s old (node stale rule)")
        else:
            thrust = (self._thrust if self._thrust_t is not None and t - self._thrust_t <= fresh
                      else None)
            trust = self._trust if self._trust is not None and t - self._trust.t <= fresh else None
            # The autopilot's report: once this guidance flies (or when it starts late).
            ap = (self.sim.autopilot_state()
                  if g.mode is not Mode.IDLE or self._restarted_guidance else None)
            out = g.update(t, self._uav, self._twist, est, thrust=thrust, trust=trust,
                           autopilot=ap)
            self._ref, self._ref_t = out.reference, t
        if out.armed != self._armed:
            self.sim.set_armed(out.armed, t)
            self._armed = out.armed
            self.safe.reset()                  # the controller node resets on arm changes
        return out

    # --- the controller node -------------------------------------------------------------

    def _controller_tick(self, t: float, k: int) -> None:
        inj = self.faults
        if not inj.alive("controller", t):
            return
        if inj.restart_due("controller", t):
            self.safe = SafeController(make_controller(self.controller_name,
                                                       self._controller_settings))
        if not self._armed or inj.skip_controller(t, k):
            return
        ctrl = self.controller
        backend = getattr(ctrl, "backend", None)
        if backend is not None:
            broken = inj.qp_raises(t)
            if broken and not isinstance(backend, RaisingBackend):
                ctrl.backend = RaisingBackend(backend)
            elif not broken and isinstance(backend, RaisingBackend):
                ctrl.backend = backend.inner
        state = VehicleState(self._uav.t, self._uav.position, self._twist.linear,
                             self._uav.orientation)
        ref = (self._ref if self._ref_t is not None and t - self._ref_t <= NODE_STALE_TIMEOUT_S
               else None)
        co = self.safe.step(t, state, ref, state_age_s=self._fresh_c.age(t))
        self._trust = co.trust
        cmd = co.command
        if cmd is None or cmd.status is Status.INVALID_INPUT:
            return
        self._thrust, self._thrust_t = float(cmd.thrust), t
        q = np.asarray(cmd.orientation, dtype=float)
        qn = float(np.sqrt(q @ q)) if np.all(np.isfinite(q)) else math.nan
        tilt = (math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
                                                      / (qn * qn)))))
                if math.isfinite(qn) and qn > 0 else math.nan)
        self.setpoints.append(SetpointRecord(t, float(cmd.thrust), qn, tilt))
        send, delay = inj.setpoint(t)
        if send:
            self.sim.send_setpoint(t + delay, AttitudeThrustSetpoint(t, cmd.orientation,
                                                                     cmd.thrust))

    def _receive(self, t: float) -> None:
        """The cameras' new samples into the companion's receive queue (they keep coming
        while the companion stalls)."""
        inj = self.faults
        for body, pose in self.sim.mocap_samples():
            target = "mocap_uav" if body == "uav" else "mocap_platform"
            self.delivery.push(body, pose, inj.stamp_jitter(target, t),
                               inj.backlog_end(target, t))

    def _read_mocap(self, t: float) -> None:
        inj = self.faults
        for body, pose in self.delivery.pop(t, receipt=inj.receipt_stamps("mocap_uav", t)):
            pose = inj.pose("mocap_uav" if body == "uav" else "mocap_platform", pose, t)
            if pose is None:
                continue
            proc = self.uav_proc if body == "uav" else self.pad_proc
            res = proc.push(pose.t, pose.position, pose.orientation, t_now=t)
            if res.output is None:
                continue
            if body == "uav":
                self._bridge_uav = res.output.pose
                p = inj.pose("uav_state", res.output.pose, t)
                tw = inj.twist("uav_state", res.output.twist, res.output.pose, t)
                if p is None or tw is None or not (np.all(np.isfinite(p.position))
                                                   and np.all(np.isfinite(tw.linear))):
                    continue                   # the nodes' input guards reject it
                if self._uav is not None and (p.t < self._uav.t or p.t > t + 0.05):
                    continue                   # time going back / future stamp: rejected
                self._uav, self._twist = p, tw
                self._fresh_g.arrived(p.t, t)
                self._fresh_c.arrived(p.t, t)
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
    every = [tr for gi in runner.guidances for tr in gi.transitions]
    modes = tuple([(0.0, Mode.IDLE.value)] + [(tr.t, tr.to_mode.value) for tr in every])
    transitions = tuple((tr.t, tr.from_mode.value, tr.to_mode.value, tr.reason) for tr in every)
    landed_mode = any(m == Mode.LANDED.value for _, m in modes)
    failure = failure_cause(max_tilt_deg, td, truth.contact, landed_mode, g.finished,
                            first_detection, transitions)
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


#: The named causes of a failed run (:func:`failure_cause`), in the order they are judged.
FAILURE_CAUSES = ("tilt", "never_detected", "search_exhausted", "geofence", "time_limit",
                  "failsafe", "ground_contact", "off_pad")


def failure_cause(max_tilt_deg: float, touchdown, contact, landed_mode: bool, finished: bool,
                  first_detection: float | None, transitions) -> str:
    """One named cause for a failed run ('' for a success), from :data:`FAILURE_CAUSES`:

    tilt beyond ``TILT_LIMIT_DEG``; the guidance gave up (ABORT) because the pad was never
    detected, its search attempts were exhausted, the geofence, or a time-out (patrol,
    take-off); a failsafe mode ended it; the time limit with no touchdown; a first touchdown
    on the floor; touchdown on the pad without a landing, or off it after motors off.
    transitions: (t, from, to, reason) of every guidance.
    """
    if max_tilt_deg > TILT_LIMIT_DEG:
        return "tilt"
    abort = next((why for _, _, to, why in transitions if to == Mode.ABORT.value), None)
    if abort is not None and not landed_mode:
        if first_detection is None:
            return "never_detected"
        if "search cap" in abort:
            return "search_exhausted"
        if "geofence" in abort:
            return "geofence"
        return "time_limit"
    if not landed_mode and any(to in (Mode.FAILSAFE_HOLD.value, Mode.FAILSAFE_DESCEND.value)
                               for _, _, to, _ in transitions):
        return "failsafe"
    if touchdown is None:
        if first_detection is None:
            return "never_detected"
        return "time_limit"
    if touchdown.surface != "pad":
        return "ground_contact"
    if not landed_mode:
        return "time_limit"
    if contact != "pad":
        return "off_pad"
    return ""


def run_mission(scenario: str | Scenario, controller: str = "mpc", seed: int | None = None,
                log: bool = False, config: MissionConfig | None = None, controller_settings=None):
    """Convenience: load, optionally reseed, run; returns (result, runner)."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if seed is not None:
        sc = sc.with_overrides(seed=seed)
    runner = MissionRunner(sc, controller, config, log=log, controller_settings=controller_settings)
    return runner.run(), runner
