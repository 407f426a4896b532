"""``mpc-landing mission|eval|compare|faults``: the ROS-free evaluations behind the CLI."""

from __future__ import annotations

import json
import os
import sys


def mission_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.cli.plots import plot_mission
    from mpc_landing.core.sim.scenarios import load_scenario

    sc = load_scenario(args.scenario)
    if args.seed is not None:
        sc = sc.with_overrides(seed=args.seed)
    settings = None
    if args.mpc_config:
        from mpc_landing.core.flight.mpc import load_settings
        settings = load_settings(args.mpc_config)
    config = None
    if args.vehicle:
        from mpc_landing.core.evaluation.robustness import vehicle_mission
        from mpc_landing.core.flight.vehicle import load_vehicle
        vehicle = load_vehicle(args.vehicle)
        sc, config, settings = vehicle_mission(sc, vehicle, args.controller, settings)
        print(f"vehicle '{vehicle.name}': hover thrust {vehicle.hover_thrust:g}, inner loop "
              f"tau {vehicle.attitude_tau_s:g} s / delay {vehicle.attitude_delay_s:g} s, gear "
              f"{vehicle.gear_height_m:g} m")
    with tqdm(total=int(sc.time_limit_s), desc=f"mission {sc.name}", unit="sim s",
              disable=not sys.stderr.isatty(), leave=False) as bar:
        from mpc_landing.core.evaluation.mission import MissionRunner
        runner = MissionRunner(sc, args.controller, config=config, log=bool(args.plot),
                               controller_settings=settings)
        res = runner.run(progress=lambda t: bar.update(1))
    for t, a, b, why in res.transitions:
        print(f"  t = {t:6.2f} s  {a:>8} -> {b:<8} {why}")
    status = "LANDED" if res.landed else f"FAILED ({res.failure})"
    print(f"{status}: scenario '{res.scenario}', controller '{res.controller}', seed {res.seed}")
    if res.touchdown_error_m is not None:
        print(f"  touchdown error {100 * res.touchdown_error_m:.1f} cm, relative touchdown speed "
              f"{res.relative_touchdown_speed_mps:.2f} m/s")
    if res.mission_time_s is not None:
        print(f"  mission time {res.mission_time_s:.1f} s (take-off to motors off)"
              + (f", {res.time_to_land_after_detection_s:.1f} s after first detection"
                 if res.time_to_land_after_detection_s is not None else ""))
    print(f"  max tilt {res.max_tilt_deg:.1f} deg")
    if args.json:
        _write_json(args.json, res.to_json())
    if args.plot:
        plot_mission(runner.log, res, args.plot)
        print(f"  plot: {args.plot}")
    return 0 if res.landed else 1


def eval_main(args) -> int:
    """Ctrl-C: the missions finished so far are summarised and written (``"partial": true``),
    exit code 130."""
    from tqdm import tqdm

    from mpc_landing.core.evaluation.batch import (
        BatchInterrupted,
        format_table,
        run_batch,
        summarize,
    )
    from mpc_landing.core.sim.scenarios import list_scenarios, load_scenario

    # Loaded before the progress bar starts, so a bad file is the only line printed.
    scenarios = [load_scenario(s) for s in (args.scenario or list_scenarios())]
    jobs = args.jobs or os.cpu_count() or 1
    config = None
    if args.estimator:
        import dataclasses

        from mpc_landing.core.evaluation.mission import MissionConfig
        method, _, model = args.estimator.partition("-")
        shipped = MissionConfig.shipped()
        est = dataclasses.replace(shipped.estimator, method=method,
                                  **({"model": model} if model else {}))
        config = dataclasses.replace(shipped, estimator=est)
    settings = None
    if args.vehicle:
        from mpc_landing.core.evaluation.robustness import vehicle_mission
        from mpc_landing.core.flight.vehicle import load_vehicle
        vehicle = load_vehicle(args.vehicle)
        flown = [vehicle_mission(sc, vehicle, args.controller, config=config) for sc in scenarios]
        scenarios = [f[0] for f in flown]
        config, settings = flown[0][1], flown[0][2]
    cells = len(scenarios) * (len(args.speed) if args.speed else 1)
    planned, partial = cells * args.seeds, False
    try:
        with tqdm(total=planned, desc="eval", unit="mission") as bar:
            results = run_batch(scenarios, args.seeds, args.controller, jobs=jobs, config=config,
                                progress=lambda r: bar.update(1), speeds=args.speed,
                                controller_settings=settings)
    except BatchInterrupted as exc:
        results, partial = exc.results, True
    summary = summarize(results)
    if partial:
        print(f"PARTIAL (interrupted): {len(results)} of {planned} missions finished")
    print(format_table(summary))
    if args.json:
        _write_json(args.json, {"controller": args.controller, "seeds": args.seeds,
                                "speeds": args.speed, "vehicle": args.vehicle, "partial": partial,
                                "missions_planned": planned, "missions_finished": len(results),
                                "scenarios": summary,
                                "missions": [r.to_json() | {"modes": None} for r in results]})
        if partial:
            print(f"wrote the finished missions to {args.json}")
    return 130 if partial else 0


def _write_json(path: str, data) -> None:
    with open(path, "w") as f:
        json.dump(data, f, indent=1)


def compare_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.cli.plots import plot_compare
    from mpc_landing.core.evaluation.compare import COMPARED, format_table, run_compare

    with tqdm(total=len(COMPARED), desc="compare", unit="controller") as bar:
        res, traces = run_compare(progress=lambda _n: bar.update(1))
    print(format_table(res))
    if args.json:
        _write_json(args.json, res)
    if args.plot:
        plot_compare(traces, res, args.plot)
        print(f"plot: {args.plot}")
    return 0


def faults_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.core.evaluation.faults import FAULTS, format_table, run_matrix

    faults = [f for f in FAULTS if not args.fault or any(k in f.name for k in args.fault)]
    if not faults:
        print(f"mpc-landing faults: error: no fault matches {args.fault}", file=sys.stderr)
        return 2
    jobs = args.jobs or os.cpu_count() or 1
    with tqdm(total=len(faults), desc="faults", unit="fault") as bar:
        results = run_matrix(faults, args.scenario, args.seed, jobs=jobs,
                             progress=lambda r: bar.update(1))
    print(format_table(results))
    unsafe = [r.fault for r in results if not r.safe]
    print(f"{len(results) - len(unsafe)}/{len(results)} faults ended safely"
          + (f"; NOT safe: {', '.join(unsafe)}" if unsafe else ""))
    if args.json:
        _write_json(args.json, {"scenario": args.scenario, "seed": args.seed,
                                "faults": [r.to_json() for r in results]})
    return 0 if not unsafe else 1
