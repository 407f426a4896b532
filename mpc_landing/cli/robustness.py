"""``mpc-landing robustness`` (the inner-loop sweep) and ``mpc-landing identify BAG``."""

from __future__ import annotations

import json
import math
import os
import sys


def _write_json(path: str, data) -> None:
    with open(path, "w") as f:
        json.dump(data, f, indent=1)


# --- robustness ---------------------------------------------------------------------------

def robustness_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.core.evaluation import robustness as rb
    from mpc_landing.core.sim.scenarios import list_scenarios, load_scenario

    scenarios = [load_scenario(s) for s in (args.scenario or list_scenarios())]
    settings = None
    if args.mpc_config:
        from mpc_landing.core.flight.mpc import load_settings
        settings = load_settings(args.mpc_config)
    cells = None
    if args.cell:
        try:
            cells = [_cell(c) for c in args.cell]
        except ValueError as exc:
            print(f"mpc-landing robustness: error: {exc}", file=sys.stderr)
            return 2
    taus = tuple(args.tau) if args.tau else rb.DEFAULT_TAUS_S
    delays = tuple(args.delay) if args.delay else rb.DEFAULT_DELAYS_S
    n_cells = len(cells) if cells else len(taus) * len(delays)
    total = n_cells * len(scenarios) * args.seeds
    try:
        with tqdm(total=total, desc="robustness", unit="mission") as bar:
            runs = rb.run_sweep(scenarios, taus, delays, args.seeds, args.controller, settings,
                                jobs=args.jobs or os.cpu_count() or 1,
                                progress=lambda r: bar.update(1), cells=cells)
    except ValueError as exc:
        print(f"mpc-landing robustness: error: {exc}", file=sys.stderr)
        return 2
    summary = rb.summarize(runs)
    print(rb.format_table(summary))
    m = rb.margin(summary)
    print(f"every mission landed in {sum(c['landed'] == c['runs'] for c in summary)}/"
          f"{len(summary)} cells" + ("" if m["all_landed"] else
                                      f"; cells with a failure: {m['failed_cells']}"))
    if args.json:
        _write_json(args.json, {"controller": args.controller, "seeds": args.seeds,
                                "scenarios": [s.name for s in scenarios], "cells": summary,
                                "margin": m, "missions": [r.to_json() for r in runs]})
    if args.plot:
        plot_heatmap(summary, args.plot)
        print(f"plot: {args.plot}")
    return 0 if m["all_landed"] else 1


def _cell(text: str) -> tuple[float, float]:
    try:
        tau, delay = (float(x) for x in text.split("/"))
    except ValueError:
        raise ValueError(f"--cell {text!r}: expected TAU/DELAY in seconds, e.g. 0.15/0.15") \
            from None
    return tau, delay


def plot_heatmap(summary: list[dict], path: str) -> None:
    """Success rate (colour) with max tilt and oscillation (text) over the (tau, delay) grid;
    cells not on a full grid are left blank."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    taus = sorted({c["tau_s"] for c in summary})
    delays = sorted({c["delay_s"] for c in summary})
    succ = np.full((len(delays), len(taus)), np.nan)
    osc = np.full_like(succ, np.nan)
    text = {}
    for c in summary:
        i, j = delays.index(c["delay_s"]), taus.index(c["tau_s"])
        succ[i, j] = 100.0 * c["success_rate"]
        osc[i, j] = c["oscillation_deg"]
        text[i, j] = (f"{c['landed']}/{c['runs']}\ntilt {c['max_tilt_deg']:.0f}°\n"
                      f"osc {c['oscillation_deg']:.1f}°")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, data, title, cmap, vmin, vmax in (
            (axes[0], succ, "landed [%]", "RdYlGn", 0, 100),
            (axes[1], osc, "tilt oscillation p95 [deg]", "magma_r", 0, max(15.0, np.nanmax(osc)))):
        im = ax.imshow(data, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
        ax.set_xticks(range(len(taus)), [f"{t:.3f}" for t in taus])
        ax.set_yticks(range(len(delays)), [f"{d:.3f}" for d in delays])
        ax.set_xlabel("inner-loop lag tau [s]")
        ax.set_ylabel("command-to-attitude delay [s]")
        ax.set_title(title)
        for (i, j), s in text.items():
            ax.text(j, i, s, ha="center", va="center", fontsize=7)
        fig.colorbar(im, ax=ax)
    fig.suptitle("MPC flight default against the simulator's inner loop varied")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- identify -----------------------------------------------------------------------------

#: Measured-attitude topics tried in this order when --attitude-topic is not given.
ATTITUDE_TOPICS = ("px4/attitude", "uav/pose")


def _quat(msg) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a message carrying an orientation."""
    for path in ("quaternion", "pose.orientation", "pose.pose.orientation", "orientation"):
        obj = msg
        try:
            for part in path.split("."):
                obj = getattr(obj, part)
        except AttributeError:
            continue
        return (obj.w, obj.x, obj.y, obj.z)
    raise ValueError(f"{type(msg).__name__}: no orientation (expected QuaternionStamped, "
                     f"PoseStamped, Odometry or Imu)")


def read_attitudes(bag_path: str, topic: str):
    """(t [s], roll, pitch [rad]) of ``topic`` in ``bag_path``: header stamps (the setpoint's
    issue time, the sample's capture time), the log time where a message has none."""
    import numpy as np
    from rclpy.serialization import deserialize_message

    from mpc_landing.core.flight import frames
    from mpc_landing.io import bag

    b = bag.open_bag(bag_path)
    names = {t.name.lstrip("/"): t.name for t in b.metadata.topics}
    if topic.lstrip("/") not in names:
        raise ValueError(f"{bag_path}: no topic {topic!r} (the bag has: "
                         f"{', '.join(sorted(names)) or 'none'})")
    full = names[topic.lstrip("/")]
    out = []
    cls = None
    for m in bag.iter_messages(b, [full]):
        cls = cls or _message_class(m.type)
        msg = deserialize_message(m.data, cls)
        stamp = getattr(getattr(msg, "header", None), "stamp", None)
        t = (stamp.sec + 1e-9 * stamp.nanosec if stamp is not None
             and (stamp.sec or stamp.nanosec) else 1e-9 * m.log_time_ns)
        w, x, y, z = _quat(msg)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(n) and n > 1e-6):
            continue
        roll, pitch, _ = frames.euler_from_quat(np.array([w, x, y, z]) / n)
        out.append((t, roll, pitch))
    if not out:
        raise ValueError(f"{bag_path}: topic {topic!r} has no usable message")
    arr = np.array(sorted(out))
    return arr[:, 0], arr[:, 1], arr[:, 2]


def _message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Name``."""
    import importlib

    pkg, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f"message type {type_name!r} is not installed") from None


def _topics(bag_path: str) -> set[str]:
    from mpc_landing.io import bag

    return {t.name.lstrip("/") for t in bag.open_bag(bag_path).metadata.topics}


def identify_main(args) -> int:
    import numpy as np

    from mpc_landing.core.evaluation.identify import identify_attitude
    from mpc_landing.io.bag import BagError

    try:
        present = _topics(args.bag)
        att_topic = args.attitude_topic or next(
            (t for t in ATTITUDE_TOPICS if t in present), ATTITUDE_TOPICS[-1])
        t_sp, r_sp, p_sp = read_attitudes(args.bag, args.setpoint_topic)
        t_m, r_m, p_m = read_attitudes(args.bag, att_topic)
        t0 = max(t_sp[0], t_m[0])
        lo = t0 + (args.start or 0.0)
        hi = t0 + args.end if args.end is not None else math.inf
        ks, km = (t_sp >= lo) & (t_sp <= hi), (t_m >= lo) & (t_m <= hi)
        fit = identify_attitude(t_sp[ks], r_sp[ks], p_sp[ks], t_m[km], r_m[km], p_m[km])
    except (BagError, ValueError) as exc:
        print(f"mpc-landing identify: error: {exc}", file=sys.stderr)
        return 2
    print(f"inner loop of {args.bag}: {args.setpoint_topic} -> {att_topic}, "
          f"{np.count_nonzero(km)} samples over {t_m[km][-1] - t_m[km][0]:.1f} s")
    print(f"{'axis':<6} {'tau [s]':>8} {'delay [s]':>9} {'gain':>6} {'R2':>7} {'NRMSE':>6} "
          f"{'rms [deg]':>9} {'excit. [deg]':>12}")
    for name, f in (("roll", fit.roll), ("pitch", fit.pitch), ("joint", fit.joint)):
        if f is None:
            print(f"{name:<6} {'not excited':>8}")
            continue
        print(f"{name:<6} {f.tau_s:>8.3f} {f.delay_s:>9.3f} {f.gain:>6.2f} {f.r2:>7.4f} "
              f"{f.nrmse:>6.3f} {math.degrees(f.rms_rad):>9.2f} "
              f"{math.degrees(f.excitation_rad):>12.2f}")
    j = fit.joint
    if j.r2 < 0.8:
        print(f"warning: poor fit (R2 {j.r2:.2f} < 0.8): fly cleaner steps (docs/hardware.md) "
              f"before trusting these numbers")
    if args.json:
        _write_json(args.json, {"bag": args.bag, "setpoint_topic": args.setpoint_topic,
                                "attitude_topic": att_topic, **fit.to_json()})
    if args.write_vehicle:
        try:
            write_vehicle(args.write_vehicle, j.tau_s, j.delay_s)
        except ValueError as exc:
            print(f"mpc-landing identify: error: {exc}", file=sys.stderr)
            return 2
        print(f"wrote attitude_tau_s {j.tau_s:.3f} and attitude_delay_s {j.delay_s:.3f} to "
              f"{args.write_vehicle}")
    return 0


def write_vehicle(path: str, tau_s: float, delay_s: float) -> None:
    """Set ``attitude_tau_s`` / ``attitude_delay_s`` in vehicle file ``path`` (created from
    the template when missing), keeping every other line and comment; the result is loaded
    back and checked like any vehicle file."""
    import pathlib
    import re

    from mpc_landing.core.flight.config import ConfigError
    from mpc_landing.core.flight.vehicle import load_vehicle, vehicle_dir

    p = pathlib.Path(path)
    text = p.read_text() if p.is_file() else (vehicle_dir() / "template.yaml").read_text()
    for key, value in (("attitude_tau_s", tau_s), ("attitude_delay_s", delay_s)):
        line = f"{key}: {value:.3f}"
        pattern = re.compile(rf"^{key}:[^\n#]*(\s*#.*)?$", re.M)
        if pattern.search(text):
            text = pattern.sub(lambda m: line + (m.group(1) or ""), text, count=1)
        else:
            text = text.rstrip("\n") + f"\n{line}  # identified\n"
    old = p.read_text() if p.is_file() else None
    p.write_text(text)
    try:
        load_vehicle(p)
    except ConfigError as exc:
        if old is None:
            p.unlink()
        else:
            p.write_text(old)
        raise ValueError(f"{path}: the identified values do not make a valid vehicle file: "
                         f"{exc}") from None


# --- mpc-landing run --vehicle -------------------------------------------------------------

def _ros_value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_ros_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def run_overrides(vehicle_name: str, overrides: dict, profile: str, scenario: str,
                  seed: int | None = None, directory: str | None = None) -> dict:
    """``overrides`` (node -> ["name:=value", ...]) with the vehicle's parameters added
    after the profile's own (so they win); in the simulated profiles the plant also flies
    the vehicle: the scenario with the vehicle applied is written to a YAML file in
    ``directory`` (a temporary one by default) and given to sim_plant."""
    import tempfile

    import yaml

    from mpc_landing.core.flight.vehicle import load_vehicle

    vehicle = load_vehicle(vehicle_name)
    out = {node: list(items) for node, items in overrides.items()}
    for node, params in vehicle.node_overrides().items():
        out.setdefault(node, []).extend(f"{k}:={_ros_value(v)}" for k, v in params.items())
    if profile in ("sim", "sim_mavlink"):
        from mpc_landing.core.evaluation.robustness import simulated_vehicle
        from mpc_landing.core.sim.scenarios import load_scenario

        sc = load_scenario(scenario)
        if seed is not None:
            sc = sc.with_overrides(seed=seed)
        sc = simulated_vehicle(sc, vehicle)
        directory = directory or tempfile.mkdtemp(prefix="mpc_landing_vehicle_")
        path = os.path.join(directory, f"{sc.name}@{vehicle.name}.yaml")
        with open(path, "w") as f:
            yaml.safe_dump(sc.to_dict(), f, sort_keys=False)
        out["sim_plant"] = [i for i in out.get("sim_plant", ()) if not i.startswith("scenario:=")]
        out["sim_plant"].insert(0, f"scenario:={path}")
    return out
