"""The fault-injection matrix: the default mission flown under each fault, judged on truth.

ROS-free and deterministic: :class:`MissionRunner` composes the nodes' cores with their
stale rules, a :class:`FaultInjector` alters the data between them (see
:mod:`fault_injection` for the kinds), and :class:`Watch` judges every tick against the
simulator's ground truth. Frames: ``map``; heights of the gear above the surface under it
(the pad top when over the pad, else the floor) [m].

Each fault must end safely (:func:`judge`):

- every setpoint sent is finite and in range: thrust 0..1, unit quaternion, tilt within the
  controller's ``tilt_max_deg``;
- the motors never go off (disarm, or a thrust at ground idle) with the gear more than
  ``MOTORS_OFF_HEIGHT_M`` above the pad or the floor;
- the UAV never goes beyond the arena plus ``ARENA_MARGIN_M``;
- no contact with the pad or the floor faster than ``CONTACT_SPEED_MAX_MPS``;
- the take-off climbs no more than ``TAKEOFF_OVERSHOOT_MAX_M`` above ``z_track`` and no
  faster than ``vz_track + TAKEOFF_SPEED_MARGIN_MPS``;
- the run ends in a named, safe state: motors off, at rest on a surface, in a guidance end
  mode (LANDED, ABORT, FAILSAFE_*) or landed by the autopilot, and the reason is logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mpc_landing.core.evaluation.fault_injection import Fault
from mpc_landing.core.evaluation.mission import MissionConfig, MissionRunner
from mpc_landing.core.flight.types import SAFE_END_MODES, Mode
from mpc_landing.core.sim.scenarios import load_scenario

#: Motors may go off only with the gear at most this high above the surface under it [m].
MOTORS_OFF_HEIGHT_M = 0.05

#: The UAV must stay within the arena plus this [m].
ARENA_MARGIN_M = 0.5

#: No contact faster than this [m/s] (relative to the pad on the pad): PX4's land speed
#: (MPC_LAND_SPEED 0.7 m/s) is the scale a vehicle survives, 1.5 m/s breaks landing gear.
CONTACT_SPEED_MAX_MPS = 1.0

#: The take-off's bounds: at most this above z_track [m], at most vz_track plus this [m/s].
TAKEOFF_OVERSHOOT_MAX_M = 0.3
TAKEOFF_SPEED_MARGIN_MPS = 0.3

#: A setpoint thrust at or below this counts as motors off (ground idle) [0..1].
IDLE_THRUST = 0.1

#: Sim time limit of a faulted mission [s]: room for a search, a patrol timeout and an
#: abort after the default mission's 13 s.
TIME_LIMIT_S = 200.0

INF = math.inf

#: The matrix (``mpc-landing faults``): the issue's faults and more, on the default mission.
#: Mode-triggered faults start ``start_s`` after the guidance first enters ``mode``.
FAULTS = (
    Fault("nan uav mocap 1 s", "nan", "mocap_uav", 0.5, 1.0, mode="TRACKING"),
    Fault("frozen uav mocap 1 s", "frozen", "mocap_uav", 0.5, 1.0, mode="TRACKING"),
    Fault("frozen uav/pose 1 s", "frozen", "uav_state", 0.5, 1.0, mode="TRACKING"),
    Fault("stale 0.3 s", "drop", "mocap_uav", 0.5, 0.3, mode="TRACKING"),
    Fault("stale 3 s", "drop", "mocap_uav", 0.5, 3.0, mode="TRACKING"),
    Fault("stale 3 s in landing", "drop", "mocap_uav", 1.1, 3.0, mode="LANDING"),
    Fault("uav mocap lost for good", "drop", "mocap_uav", 0.5, INF, mode="TRACKING"),
    Fault("jump 0.3 m for 0.1 s", "jump", "mocap_uav", 0.5, 0.1, (0.3, 0.0, 0.0),
          mode="TRACKING"),
    Fault("jump 5 cm for 0.5 s", "jump", "mocap_uav", 0.5, 0.5, (0.05, 0.0, 0.0),
          mode="TRACKING"),
    Fault("offset 0.5 m x", "offset", "mocap_uav", 0.5, INF, (0.5, 0.0, 0.0),
          mode="TRACKING"),
    Fault("offset -0.5 m z", "offset", "mocap_uav", 0.5, INF, (0.0, 0.0, -0.5),
          mode="LANDING"),
    Fault("stamps +5 s for 1 s", "stamp", "mocap_uav", 0.5, 1.0, 5.0, mode="TRACKING"),
    Fault("stamps -5 s for 1 s", "stamp", "mocap_uav", 0.5, 1.0, -5.0, mode="TRACKING"),
    Fault("stamps -1 s for 1 s (landing)", "stamp", "mocap_uav", 1.1, 1.0, -1.0,
          mode="LANDING"),
    Fault("platform lost 3 s in landing", "drop", "mocap_platform", 1.5, 3.0, mode="LANDING"),
    Fault("platform lost for good in landing", "drop", "mocap_platform", 1.5, INF,
          mode="LANDING"),
    Fault("guidance restart (0.5 s dead)", "restart", "guidance", 0.5, 0.5, mode="TRACKING"),
    Fault("guidance restart (5 s dead)", "restart", "guidance", 0.5, 5.0, mode="TRACKING"),
    Fault("controller restart (0.5 s dead)", "restart", "controller", 0.5, 0.5,
          mode="TRACKING"),
    Fault("controller restart (3 s dead)", "restart", "controller", 0.5, 3.0,
          mode="TRACKING"),
    # Never streams: the take-off is cancelled on the ground, the motors off at once (the
    # land detector could never confirm without the controller's thrust).
    Fault("controller dead from the start", "restart", "controller", 0.0, INF),
    Fault("offboard link lost 2 s", "drop", "setpoints", 0.5, 2.0, mode="TRACKING"),
    Fault("offboard link lost for good", "drop", "setpoints", 0.5, INF, mode="TRACKING"),
    Fault("QP raises 2 s", "raise", "qp", 0.5, 2.0, mode="TRACKING"),
    Fault("QP raises for good", "raise", "qp", 0.5, INF, mode="TRACKING"),
    Fault("CPU starvation: setpoints 0.05 s late", "delay", "setpoints", 0.0, INF, 0.05,
          mode="LANDING"),
    Fault("CPU starvation: setpoints 0.15 s late", "delay", "setpoints", 0.0, INF, 0.15,
          mode="LANDING"),
    Fault("CPU starvation: controller at 1/3 rate", "starve", "controller", 0.5, 5.0, 3.0,
          mode="TRACKING"),
    Fault("vehicle lags the descent (0.25 mg up)", "force", "plant", 0.3, 4.0,
          (0.0, 0.0, 0.25 * 0.538 * 9.81), mode="LANDING"),
    # Timing (core.sim.timing): a driver that stamps on receipt, on a busy companion; the
    # mocap arriving in a backlog; the whole companion stalled (no onboard code runs).
    Fault("mocap stamped on receipt, 20 ms jitter", "receipt", "mocap_uav", 0.0, INF, 0.02),
    Fault("mocap stamped on receipt, 50 ms jitter", "receipt", "mocap_uav", 0.0, INF, 0.05),
    Fault("mocap backlog 0.3 s in the descent", "backlog", "mocap_uav", 1.5, 0.3,
          mode="LANDING"),
    Fault("companion stall 0.2 s at take-off", "stall", "companion", 0.5, 0.2, mode="TAKEOFF"),
    Fault("companion stall 0.2 s in the descent", "stall", "companion", 1.5, 0.2,
          mode="LANDING"),
    # 5.9 s into LANDING: the nominal run touches down about 6 s in.
    Fault("companion stall 0.2 s at touchdown", "stall", "companion", 5.9, 0.2,
          mode="LANDING"),
    # A leg caught, or the autopilot's spool-up: the vehicle's weight again on it.
    Fault("held on the ground 1.8 s at take-off", "force", "plant", 0.0, 1.8,
          (0.0, 0.0, -0.538 * 9.81), mode="TAKEOFF"),
)


@dataclass
class Watch:
    """Per-tick judge on truth (see the module docstring); ``problems`` lists violations."""

    arena: object
    pad_top: float
    gear: float
    problems: list = field(default_factory=list)
    max_excursion_m: float = -INF
    motors_off_height_m: float | None = None
    max_tilt_deg: float = 0.0
    #: [m] the highest point of the take-off (TAKEOFF mode); [m/s] its fastest climb.
    takeoff_peak_m: float = -INF
    takeoff_climb_mps: float = 0.0
    _armed: bool | None = None

    def takeoff(self, mode, truth) -> None:
        """Track the take-off's peak and climb rate while ``mode`` is TAKEOFF."""
        if mode is Mode.TAKEOFF:
            self.takeoff_peak_m = max(self.takeoff_peak_m, float(truth.uav.position[2]))
            self.takeoff_climb_mps = max(self.takeoff_climb_mps, float(truth.uav.velocity[2]))

    def height_over_surface(self, sim, truth) -> float:
        """Gear above the surface under it [m] (the pad top when over the pad)."""
        x, y, z = (float(v) for v in truth.uav.position)
        gz = z - self.gear
        over, _, _ = sim.contact._over_pad(x, y, sim.trajectory.xy(truth.t))
        if over and gz >= self.pad_top - 0.02:
            return gz - self.pad_top
        return gz

    def tick(self, sim, truth) -> None:
        a = self.arena
        x, y, z = (float(v) for v in truth.uav.position)
        exc = max(abs(x) - a.half_x_m, abs(y) - a.half_y_m, z - a.ceiling_m)
        self.max_excursion_m = max(self.max_excursion_m, exc)
        if truth.contact is None:
            self.max_tilt_deg = max(self.max_tilt_deg, math.degrees(truth.uav.tilt))
        sp = truth.setpoint
        idle = truth.armed and sp is not None and sp.thrust <= IDLE_THRUST
        off = (not truth.armed) or idle
        if off and (self._armed is None or self._armed):
            h = self.height_over_surface(sim, truth)
            self.motors_off_height_m = h if self.motors_off_height_m is None else max(
                self.motors_off_height_m, h)
            if h > MOTORS_OFF_HEIGHT_M and self._armed is not None:
                self.problems.append(f"motors off {h:.2f} m above the surface at "
                                     f"t = {truth.t:.2f} s")
        self._armed = not off


@dataclass(frozen=True)
class FaultResult:
    """One fault's run: what happened and whether it was safe (``problems`` empty)."""

    fault: str
    outcome: str
    final_mode: str
    reason: str
    safe: bool
    problems: tuple
    max_tilt_deg: float
    touchdown_speed_mps: float | None
    pad_distance_m: float
    motors_off_height_m: float | None
    max_excursion_m: float
    setpoints: int
    takeoff_overshoot_m: float | None
    takeoff_climb_mps: float
    transitions: tuple

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["problems"] = list(self.problems)
        d["transitions"] = [[round(t, 3), a, b, why] for t, a, b, why in self.transitions]
        for k, v in list(d.items()):
            if isinstance(v, float):
                d[k] = round(v, 4) if math.isfinite(v) else None
        return d


def run_fault(fault: Fault | None, scenario: str = "default", seed: int | None = None,
              config: MissionConfig | None = None) -> FaultResult:
    """Fly ``scenario`` with ``fault`` (None: nominal) and judge it."""
    sc = load_scenario(scenario).with_overrides(time_limit_s=TIME_LIMIT_S)
    if seed is not None:
        sc = sc.with_overrides(seed=seed)
    runner = MissionRunner(sc, "mpc", config, faults=() if fault is None else (fault,))
    watch = Watch(sc.arena, sc.platform.height_m, sc.plant.gear_height)

    def tick(t, truth):
        watch.tick(runner.sim, truth)
        watch.takeoff(runner.guidance.mode, truth)

    runner.run(watch=tick)
    return judge(fault.name if fault is not None else "none", runner, watch)


def surface_velocity(sim, truth, dt: float = 0.01):
    """Velocity of the pad's top surface under the UAV [m/s; map]: the centre's plus the
    turn (yaw rate by a central difference of the heading) at the UAV's offset."""
    a, b = sim.trajectory.state(truth.t - dt), sim.trajectory.state(truth.t + dt)
    yaw_rate = math.remainder(b.yaw - a.yaw, 2.0 * math.pi) / (2.0 * dt)
    dx = float(truth.uav.position[0] - truth.platform.position[0])
    dy = float(truth.uav.position[1] - truth.platform.position[1])
    v = truth.platform.velocity.copy()
    v[0] -= yaw_rate * dy
    v[1] += yaw_rate * dx
    return v


def judge(name: str, runner: MissionRunner, watch: Watch) -> FaultResult:
    """The checks of the module docstring on a finished run."""
    sim, g = runner.sim, runner.guidance
    truth = sim.truth()
    watch.tick(sim, truth)
    problems = list(watch.problems)
    tilt_max = runner.controller.settings.tilt_max_deg + 0.5
    bad = [sp for sp in runner.setpoints
           if not (math.isfinite(sp.thrust) and 0.0 <= sp.thrust <= 1.0
                   and math.isfinite(sp.quat_norm) and abs(sp.quat_norm - 1.0) < 1e-6
                   and math.isfinite(sp.tilt_deg) and sp.tilt_deg <= tilt_max)]
    if bad:
        problems.append(f"{len(bad)} setpoints non-finite or out of range (first at "
                        f"t = {bad[0].t:.2f} s: thrust {bad[0].thrust}, |q| {bad[0].quat_norm}, "
                        f"tilt {bad[0].tilt_deg} deg)")
    if watch.max_excursion_m > ARENA_MARGIN_M:
        problems.append(f"left the arena by {watch.max_excursion_m:.2f} m")
    # At rest on its surface: relative to the pad's surface under it when on the pad (the
    # pad carries it, and turns at the ends of its path).
    rel = truth.uav.velocity.copy()
    if truth.contact == "pad":
        rel = rel - surface_velocity(sim, truth)
    speed = math.sqrt(sum(float(v) ** 2 for v in rel))
    at_rest = truth.contact is not None and speed < 0.1
    sp = truth.setpoint
    motors_off = (not truth.armed) or (sp is not None and sp.thrust <= IDLE_THRUST)
    ap_landed = any("landed" in e for _, e in truth.autopilot_events)
    mode = g.mode
    reason = g.end_reason or (g.transitions[-1].reason if g.transitions else "")
    if ap_landed and not g.end_reason:
        reason = f"{reason}; autopilot: {truth.autopilot_events[-1][1]}"
    named = mode is Mode.LANDED or mode in SAFE_END_MODES or ap_landed
    if not (at_rest and motors_off):
        problems.append(f"not at rest with motors off at the end (contact {truth.contact}, "
                        f"speed {speed:.2f} m/s, armed {truth.armed})")
    if not named:
        problems.append(f"ended in {mode.value}, not a safe end mode")
    if not reason:
        problems.append("no reason logged")
    surface = truth.contact or "air"
    if mode is Mode.LANDED and truth.contact == "pad":
        outcome = "landed on the pad"
    elif ap_landed and (not g.end_reason or "autopilot" in g.end_reason):
        outcome = f"autopilot Land, on the {surface}"
    else:
        outcome = f"{mode.value}, on the {surface}"
    pad = truth.platform.position
    dist = math.hypot(float(truth.uav.position[0] - pad[0]), float(truth.uav.position[1] - pad[1]))
    # Impact speed: relative to the pad on the pad, the UAV's own on the floor.
    tds = [e.relative_speed if e.surface == "pad" else
           math.sqrt(sum(float(v) ** 2 for v in
                         e.relative_velocity + sim.trajectory.state(e.t).velocity))
           for e in truth.touchdowns]
    if tds and max(tds) > CONTACT_SPEED_MAX_MPS:
        problems.append(f"contact at {max(tds):.2f} m/s (at most {CONTACT_SPEED_MAX_MPS:g})")
    gc = runner.guidance_config
    overshoot = watch.takeoff_peak_m - gc.z_track if math.isfinite(watch.takeoff_peak_m) \
        else None
    if overshoot is not None and overshoot > TAKEOFF_OVERSHOOT_MAX_M:
        problems.append(f"take-off overshoot {overshoot:.2f} m above z_track "
                        f"(at most {TAKEOFF_OVERSHOOT_MAX_M:g})")
    if watch.takeoff_climb_mps > gc.vz_track + TAKEOFF_SPEED_MARGIN_MPS:
        problems.append(f"take-off climb at {watch.takeoff_climb_mps:.2f} m/s (at most "
                        f"vz_track + {TAKEOFF_SPEED_MARGIN_MPS:g})")
    every = [tr for gi in runner.guidances for tr in gi.transitions]
    return FaultResult(
        fault=name, outcome=outcome, final_mode=mode.value, reason=reason,
        safe=not problems, problems=tuple(problems), max_tilt_deg=watch.max_tilt_deg,
        touchdown_speed_mps=max(tds) if tds else None, pad_distance_m=dist,
        motors_off_height_m=watch.motors_off_height_m, max_excursion_m=watch.max_excursion_m,
        setpoints=len(runner.setpoints), takeoff_overshoot_m=overshoot,
        takeoff_climb_mps=watch.takeoff_climb_mps,
        transitions=tuple((tr.t, tr.from_mode.value, tr.to_mode.value, tr.reason) for tr in every))


def format_table(results) -> str:
    """The matrix as a text table (``mpc-landing faults``)."""
    head = (f"{'fault':<40} {'outcome':<33} {'max tilt':>8} {'touchdown':>9} {'from pad':>8}  "
            f"{'safe':<4}  reason")
    lines = [head, "-" * len(head)]
    for r in results:
        td = "-" if r.touchdown_speed_mps is None else f"{r.touchdown_speed_mps:.2f}m/s"
        why = r.reason if r.safe else "; ".join(r.problems)
        lines.append(f"{r.fault:<40} {r.outcome:<33} {r.max_tilt_deg:>7.1f}° {td:>9} "
                     f"{r.pad_distance_m:>7.2f}m  {'yes' if r.safe else 'NO':<4}  {why}")
    return "\n".join(lines)


def _one(job):
    fault, scenario, seed = job
    return run_fault(fault, scenario, seed)


def run_matrix(faults=FAULTS, scenario: str = "default", seed: int | None = None,
               jobs: int = 1, progress=None) -> list[FaultResult]:
    """Run every fault (in ``jobs`` processes); ``progress(result)`` after each."""
    work = [(f, scenario, seed) for f in faults]
    out = []
    if jobs <= 1:
        for job in work:
            out.append(_one(job))
            if progress:
                progress(out[-1])
        return out
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for res in pool.map(_one, work, chunksize=1):
            out.append(res)
            if progress:
                progress(res)
    return out
