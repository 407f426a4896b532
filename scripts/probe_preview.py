"""What knowing the platform's motion ahead would buy (a probe, not flight code).

Flies ROS-free missions (the same core as `mpc-landing eval`, the same seeds and draws) in
which, whenever the shipped target estimator has a detection, its estimate is replaced by
the simulator's truth: the pad's position and velocity now and its acceleration ``--lead``
seconds ahead. Lead 0 is a perfect estimator of the pad's present state; a lead of some
tenths of a second is a ground robot that tells the UAV what it is about to do (its planned
acceleration, as a local planner has it). ``--lead none`` flies the shipped estimator, so
the figures compare on the same seeds. Everything else is the shipped configuration but the
guidance keys given with ``--guidance``.

This information is not in the package's topic contract (DESIGN.md: the platform is known
only through what the camera sees, ``platform/pose``): the probe measures what adding it
would be worth (README, "Twelfth session"). Prints one JSON line per mission and eval's table
with each p95's distribution-free 95 % interval, then the mean over the runs of each run's
rms horizontal distance to the pad in LANDING below 0.5 m (truth); asserts nothing.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/probe_preview.py \\
        --scenario twisty_random --seeds 30 --lead 0.3 --guidance touchdown_gate_error=0.02
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np

from mpc_landing.core.evaluation.batch import format_table, summarize
from mpc_landing.core.evaluation.mission import MissionRunner
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.guidance import Guidance
from mpc_landing.core.flight.types import Mode
from mpc_landing.core.sim.scenarios import load_scenario

#: Height of the UAV's body origin above the pad top [m] below which LANDING's distances count.
LOW_M = 0.5


def lead_value(text: str) -> float | None:
    """``none`` (the shipped estimator) or a lead in [0, 2] s."""
    if text == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither 'none' nor a number")
    if not 0.0 <= value <= 2.0:
        raise argparse.ArgumentTypeError(f"{value} s is outside [0, 2] s")
    return value


def guidance_setting(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=VALUE")
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: {value!r} is not a number")


def make_runner(scenario: str, seed: int, lead: float | None, settings: dict):
    """The mission of ``scenario`` and ``seed`` (eval's draws), its guidance with
    ``settings``, its estimate replaced by the truth with the acceleration ``lead`` s ahead
    (None: the shipped estimator's own). Returns (runner, distances): every estimator tick
    in LANDING with the UAV's body origin less than 0.5 m above the pad top appends its
    horizontal distance to the pad centre [m] (truth) to ``distances``."""
    sc, _ = load_scenario(scenario).with_overrides(seed=seed).realize()
    runner = MissionRunner(sc)
    if settings:
        try:
            cfg = dataclasses.replace(runner.guidance_config, **settings)
        except (TypeError, ConfigError) as exc:
            sys.exit(f"--guidance: {exc}")
        runner.guidance_config = cfg
        runner.guidance = Guidance(cfg)
        runner.guidances = [runner.guidance]
    estimate = runner.estimator.update
    distances: list[float] = []

    def update(t, measurement):
        est = estimate(t, measurement)
        now = runner.sim.truth()
        uav, pad = now.uav.position, now.platform.position
        if runner.guidance.mode is Mode.LANDING and uav[2] - pad[2] < LOW_M:
            distances.append(math.hypot(uav[0] - pad[0], uav[1] - pad[1]))
        if lead is None or not est.detected:
            return est
        ahead = runner.sim.platform_state(now.t + lead)
        return dataclasses.replace(
            est, position=np.array(pad, dtype=float),
            velocity=np.array(now.platform.velocity, dtype=float),
            acceleration=np.array(ahead.acceleration, dtype=float))

    runner.estimator.update = update
    return runner, distances


def fly(scenario: str, seed: int, lead: float | None, settings: dict):
    """One mission (:func:`make_runner`): its MissionResult and the rms of the distances
    [m] (None: the UAV never got that low in LANDING)."""
    runner, distances = make_runner(scenario, seed, lead, settings)
    res = runner.run()
    rms = math.sqrt(float(np.mean(np.square(distances)))) if distances else None
    return res, rms


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="twisty_random")
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--seed-offset", type=int, default=0)
    ap.add_argument("--lead", type=lead_value, default=0.3,
                    help="seconds of the pad's acceleration known ahead; 'none' = shipped")
    ap.add_argument("--guidance", type=guidance_setting, action="append", default=[],
                    metavar="KEY=VALUE", help="a guidance key (config/guidance.yaml)")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error(f"--seeds: {args.seeds} is not a positive count")
    results, rms = [], []
    for seed in range(args.seed_offset, args.seed_offset + args.seeds):
        res, r = fly(args.scenario, seed, args.lead, dict(args.guidance))
        results.append(res)
        if r is not None:
            rms.append(r)
        print(json.dumps(dict(seed=seed, landed=res.landed, failure=res.failure,
                              error_m=res.touchdown_error_m,
                              speed_mps=res.relative_touchdown_speed_mps,
                              mission_time_s=res.mission_time_s, rms_low_m=r)), flush=True)
    lead = "the shipped estimator" if args.lead is None else f"lead {args.lead:g} s"
    print(f"{args.scenario}, seeds {args.seed_offset}-{args.seed_offset + args.seeds - 1}, "
          f"{lead}, guidance {dict(args.guidance) or 'as shipped'}:")
    print(format_table(summarize(results)))
    if rms:
        print(f"rms horizontal distance to the pad in LANDING below {LOW_M} m, mean over "
              f"{len(rms)} runs: {100 * float(np.mean(rms)):.1f} cm")

if __name__ == "__main__":
    main()
