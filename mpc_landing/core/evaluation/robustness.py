"""Robustness sweep: the missions flown against inner loops slower and later than modelled.

ROS-free. The MPC predicts the roll/pitch response as a first-order lag ``tau_attitude_s``
behind a dead time ``input_delay_s`` (the flight default: 0.165 s and 0.08 s). A real
autopilot differs (PX4 SIH: 0.15 s and 0.15 s, ``docs/px4_facts.md``). The sweep makes the
simulator's inner loop *be* a loop with a given (tau, delay), as identified by
:mod:`mpc_landing.core.evaluation.identify`, and flies the shipped scenarios against it:

- tau: the attitude P gain of the PX4-like loop (``plant.att_p`` roll/pitch), found by
  bisection so that the step test of the plant alone fits to ``tau``;
- delay: the plant's own dead time (rate loop, motors, ~60 ms) plus the link delay
  (``link.delay_s``, plus half the link jitter), the link delay chosen so the sum is
  ``delay``.

The emulation is checked by identifying the emulated vehicle through the link
(``test_robustness.py``). Per mission: landed, failure, max tilt, the tilt oscillation
amplitude (:func:`tilt_oscillation_deg`), touchdown error and relative speed.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import multiprocessing
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.evaluation.identify import fit_fopdt, step_test_trace
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams
from mpc_landing.core.sim.scenarios import Scenario

#: Default grid [s]: from the flight default's model (0.165 s, 0.08 s) to twice as slow and
#: twice as late, with PX4 SIH's 0.15 s / 0.15 s on it.
DEFAULT_TAUS_S = (0.15, 0.165, 0.25, 0.33)
DEFAULT_DELAYS_S = (0.08, 0.12, 0.15, 0.16)
#: Roll/pitch attitude P gains the calibration searches [1/s].
ATT_P_RANGE = (1.0, 12.0)
#: Window of the moving average the oscillation is measured against [s].
OSCILLATION_WINDOW_S = 1.0


def _plant_fit(params: QuadrotorParams):
    tr = step_test_trace(params)
    return fit_fopdt(tr.t_sp, tr.roll_sp, tr.t, tr.roll)


@functools.lru_cache(maxsize=64)
def _att_p_for_tau(tau_s: float, base: QuadrotorParams) -> tuple[float, float]:
    """(roll/pitch att_p [1/s], own dead time [s]) of ``base`` whose fitted lag is ``tau_s``."""
    lo, hi = ATT_P_RANGE

    def with_p(k):
        return dataclasses.replace(base, att_p=(k, k, base.att_p[2]))

    f_lo, f_hi = _plant_fit(with_p(lo)), _plant_fit(with_p(hi))
    if not f_hi.tau_s <= tau_s <= f_lo.tau_s:
        raise ValueError(f"tau_s: {tau_s:g} s cannot be emulated by the simulator's attitude "
                         f"loop (att_p {lo:g}..{hi:g} gives {f_hi.tau_s:.3f}..{f_lo.tau_s:.3f} s)")
    # tau falls with the gain: bisection in 1/att_p, where it is nearly linear.
    a, b = 1.0 / hi, 1.0 / lo
    fit = f_hi
    for _ in range(14):
        mid = 0.5 * (a + b)
        fit = _plant_fit(with_p(1.0 / mid))
        if fit.tau_s < tau_s:
            a = mid
        else:
            b = mid
        if abs(fit.tau_s - tau_s) < 5e-4:
            break
    return 1.0 / mid, fit.delay_s


@dataclass(frozen=True)
class InnerLoop:
    """A simulated inner loop: target tau_s, delay_s [s] and how the plant realises them
    (att_p [1/s] roll/pitch gain, link_delay_s [s])."""

    tau_s: float
    delay_s: float
    att_p: float
    link_delay_s: float

    @property
    def label(self) -> str:
        return f"tau {self.tau_s:.3f} / delay {self.delay_s:.3f}"


def emulate(tau_s: float, delay_s: float, scenario: Scenario) -> InnerLoop:
    """The plant gain and link delay that make ``scenario``'s vehicle a (tau, delay) loop.

    Raises ValueError when the delay is below what the plant and the link jitter take by
    themselves, or tau is beyond the gains searched.
    """
    if not (math.isfinite(tau_s) and math.isfinite(delay_s)):
        raise ValueError(f"inner loop: tau {tau_s!r} / delay {delay_s!r} must be finite")
    base = dataclasses.replace(scenario.plant, thrust_scale=1.0, tilt_bias_deg=(0.0, 0.0))
    att_p, own = _att_p_for_tau(round(float(tau_s), 5), base)
    link = delay_s - own - 0.5 * scenario.link.jitter_s
    if link < -1e-9:
        raise ValueError(f"delay_s: {delay_s:g} s is below the simulated vehicle's own dead "
                         f"time {own + 0.5 * scenario.link.jitter_s:.3f} s (plant "
                         f"{own:.3f} s + half the link jitter) at tau {tau_s:g} s")
    return InnerLoop(float(tau_s), float(delay_s), att_p, max(0.0, link))


def apply_inner_loop(scenario: Scenario, loop: InnerLoop) -> Scenario:
    """``scenario`` with its vehicle's attitude loop and link set to ``loop``."""
    yaw_p = scenario.plant.att_p[2]
    return scenario.with_overrides({"plant.att_p": [loop.att_p, loop.att_p, yaw_p],
                                    "link.delay_s": loop.link_delay_s})


def tilt_oscillation_deg(t, roll, pitch, window_s: float = OSCILLATION_WINDOW_S) -> float:
    """Limit-cycle amplitude [deg]: the 95th percentile of |roll, pitch - their centred
    ``window_s`` moving average| over the samples (t [s] uniform, angles [rad]).

    A manoeuvre's tilt changes slowly against the window and leaves a few degrees; a
    limit cycle of period <= the window leaves nearly its whole amplitude.
    """
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return 0.0
    dt = float(np.median(np.diff(t)))
    n = max(3, int(round(window_s / dt)) | 1)
    if t.size <= n:
        return 0.0
    out = []
    kernel = np.ones(n) / n
    for a in (roll, pitch):
        a = np.degrees(np.asarray(a, dtype=float))
        smooth = np.convolve(a, kernel, mode="valid")
        half = n // 2
        out.append(np.abs(a[half:half + smooth.size] - smooth))
    return float(np.percentile(np.concatenate(out), 95))


@dataclass(frozen=True)
class SweepRun:
    """One mission of the sweep (angles [deg], distances [m], speeds [m/s])."""

    tau_s: float
    delay_s: float
    scenario: str
    seed: int
    landed: bool
    failure: str
    max_tilt_deg: float
    oscillation_deg: float
    touchdown_error_m: float | None
    relative_speed_mps: float | None

    def to_json(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v)
                for k, v in dataclasses.asdict(self).items()}


def fly(scenario: Scenario, loop: InnerLoop, seed: int, controller: str = "mpc",
        controller_settings=None) -> SweepRun:
    """One mission of ``scenario`` (reseeded) against ``loop``."""
    from mpc_landing.core.evaluation.mission import MissionRunner

    sc = apply_inner_loop(scenario.with_overrides(seed=seed), loop)
    runner = MissionRunner(sc, controller, controller_settings=controller_settings)
    rows = []

    def watch(t, truth):
        if truth.contact is None and truth.armed:
            r, p, _ = truth.uav.euler
            rows.append((t, r, p))

    res = runner.run(watch=watch)
    osc = tilt_oscillation_deg(*zip(*rows)) if len(rows) > 2 else 0.0
    return SweepRun(loop.tau_s, loop.delay_s, scenario.name, seed, res.landed, res.failure,
                    float(res.max_tilt_deg), osc, res.touchdown_error_m,
                    res.relative_touchdown_speed_mps)


def _fly_job(job):
    return fly(*job)


def run_sweep(scenarios, taus=DEFAULT_TAUS_S, delays=DEFAULT_DELAYS_S, seeds: int = 2,
              controller: str = "mpc", controller_settings=None, jobs: int = 1,
              progress=None, cells=None) -> list[SweepRun]:
    """Fly every scenario ``seeds`` times (seeds 0..seeds-1) in every (tau, delay) cell.

    ``cells``: explicit (tau, delay) pairs instead of the grid. Cells the simulator cannot
    emulate raise ValueError before anything flies.
    """
    pairs = list(cells) if cells else [(t, d) for t in taus for d in delays]
    loops = {pair: emulate(pair[0], pair[1], scenarios[0]) for pair in pairs}
    work = [(sc, loops[pair], seed, controller, controller_settings)
            for pair in pairs for sc in scenarios for seed in range(seeds)]
    out = []
    if jobs <= 1:
        for job in work:
            out.append(_fly_job(job))
            if progress:
                progress(out[-1])
        return out
    with multiprocessing.get_context().Pool(jobs) as pool:
        for res in pool.imap(_fly_job, work, chunksize=1):
            out.append(res)
            if progress:
                progress(res)
    return out


def summarize(runs) -> list[dict]:
    """Per (tau, delay) cell: runs, landed, worst max tilt, worst oscillation, touchdown
    error median/max, relative speed max, failures by reason."""
    by = collections.OrderedDict()
    for r in runs:
        by.setdefault((r.tau_s, r.delay_s), []).append(r)
    out = []
    for (tau, delay), rs in by.items():
        ok = [r for r in rs if r.landed]
        err = [r.touchdown_error_m for r in ok if r.touchdown_error_m is not None]
        vel = [r.relative_speed_mps for r in ok if r.relative_speed_mps is not None]
        out.append({
            "tau_s": tau, "delay_s": delay, "runs": len(rs), "landed": len(ok),
            "success_rate": round(len(ok) / len(rs), 4),
            "max_tilt_deg": round(max(r.max_tilt_deg for r in rs), 2),
            "oscillation_deg": round(max(r.oscillation_deg for r in rs), 2),
            "oscillation_median_deg": round(float(np.median([r.oscillation_deg for r in rs])), 2),
            "touchdown_error_median_m": round(float(np.median(err)), 4) if err else None,
            "touchdown_error_max_m": round(float(max(err)), 4) if err else None,
            "relative_speed_max_mps": round(float(max(vel)), 3) if vel else None,
            "failures": dict(collections.Counter(
                f"{r.scenario}:{r.failure}" for r in rs if not r.landed)),
        })
    return out


def margin(summary: list[dict]) -> dict:
    """The largest tau and delay of the grid at which every mission landed, each along the
    other axis's smallest value, and whether the whole grid landed."""
    ok = {(c["tau_s"], c["delay_s"]) for c in summary if c["landed"] == c["runs"]}
    taus = sorted({c["tau_s"] for c in summary})
    delays = sorted({c["delay_s"] for c in summary})
    tau_ok = [t for t in taus if (t, delays[0]) in ok]
    delay_ok = [d for d in delays if (taus[0], d) in ok]
    return {"all_landed": len(ok) == len(summary),
            "largest_tau_s": max(tau_ok) if tau_ok else None,
            "largest_delay_s": max(delay_ok) if delay_ok else None,
            "failed_cells": sorted(set((c["tau_s"], c["delay_s"]) for c in summary) - ok)}


def format_table(summary: list[dict]) -> str:
    head = (f"{'tau [s]':>7} {'delay [s]':>9} {'landed':>7} {'max tilt':>8} {'osc p95':>8} "
            f"{'err med':>8} {'err max':>8} {'v_rel max':>9}  failures")
    lines = [head, "-" * len(head)]

    def cm(x):
        return "-" if x is None else f"{100 * x:.1f}cm"

    for c in summary:
        fails = ", ".join(f"{k} {n}" for k, n in c["failures"].items()) or "none"
        vrel = "-" if c["relative_speed_max_mps"] is None else f"{c['relative_speed_max_mps']:.2f}"
        lines.append(f"{c['tau_s']:>7.3f} {c['delay_s']:>9.3f} {c['landed']:>3}/{c['runs']:<3} "
                     f"{c['max_tilt_deg']:>7.1f}° {c['oscillation_deg']:>7.1f}° "
                     f"{cm(c['touchdown_error_median_m']):>8} {cm(c['touchdown_error_max_m']):>8} "
                     f"{vrel:>9}  {fails}")
    return "\n".join(lines)


# --- vehicle files in the simulator --------------------------------------------------------

def simulated_vehicle(scenario: Scenario, vehicle) -> Scenario:
    """``scenario`` flown by ``vehicle`` (a :class:`VehicleSpec`): the plant's hover thrust
    and gear height, the camera cone and range, and the inner loop emulated to the
    vehicle's (tau, delay) as in the sweep. The arena of the scenario (the room the
    platform drives in) stays; the vehicle's arena is the guidance's geofence."""
    sc = scenario.with_overrides({
        "plant.hover_thrust": vehicle.hover_thrust,
        "plant.gear_height": vehicle.gear_height_m,
        "detection.fov_half_angle_deg": vehicle.camera.half_angle_deg,
        "detection.range_m": vehicle.camera.max_range_m})
    return apply_inner_loop(sc, emulate(vehicle.attitude_tau_s, vehicle.attitude_delay_s, sc))


def vehicle_mission(scenario: Scenario, vehicle, controller: str = "mpc",
                    controller_settings=None, config=None):
    """(scenario, MissionConfig, controller settings) of a ROS-free mission with
    ``vehicle``: the simulated vehicle, the guidance with its gear, arena and thresholds,
    the MPC (``mpc`` / ``mpc_paper``) with its hover thrust and inner-loop model."""
    from mpc_landing.core.evaluation.mission import MissionConfig
    from mpc_landing.core.flight.mpc import load_settings

    config = config or MissionConfig.shipped()
    config = dataclasses.replace(config, guidance=vehicle.guidance_config(config.guidance))
    if controller in ("mpc", "mpc_paper"):
        base = controller_settings or load_settings("default" if controller == "mpc"
                                                    else "paper")
        controller_settings = vehicle.mpc_settings(base)
    return simulated_vehicle(scenario, vehicle), config, controller_settings
