"""Figures: the mission (the paper's Fig. 8) and the controller comparison (Fig. 7)."""

from __future__ import annotations

import numpy as np

#: Every guidance mode, in the order of the mission plot's mode axis (a mode missing here
#: crashed the plot of a mission that went through FAILSAFE_DESCEND).
MODE_ORDER = ("IDLE", "TAKEOFF", "PATROL", "TRACKING", "LANDING", "LANDED", "ABORT",
              "FAILSAFE_HOLD", "FAILSAFE_DESCEND")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_mission(log, result, path: str) -> None:
    """x, y, z of the UAV, platform and reference over time, and the mode timeline."""
    plt = _plt()
    t = np.array(log.t)
    uav, pad, ref = np.array(log.uav), np.array(log.platform), np.array(log.reference)
    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 3, 1.5, 2]})
    labels = ("x [m]", "y [m]", "z [m]")
    for i, ax in enumerate(axes[:3]):
        ax.plot(t, pad[:, i], color="purple", lw=1.5, label="platform (truth)")
        ax.plot(t, ref[:, i], color="C0", lw=1, ls="--", label="reference (guidance)")
        ax.plot(t, uav[:, i], color="C3", lw=1.5, label="UAV (truth)")
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    status = "landed" if result.landed else f"FAILED: {result.failure}"
    err = "" if result.touchdown_error_m is None else f", touchdown error {100 * result.touchdown_error_m:.1f} cm"
    axes[0].set_title(f"mission '{result.scenario}', controller '{result.controller}', seed "
                      f"{result.seed}: {status}{err}")
    axes[3].plot(t, log.tilt_deg, color="C2", lw=1)
    axes[3].set_ylabel("tilt [deg]")
    axes[3].grid(alpha=0.3)
    if t.size > 2:
        # The platform's ground speed (truth, differentiated) beside the tilt: a landing
        # that waits for a fast platform shows here.
        speed = np.hypot(np.gradient(pad[:, 0], t), np.gradient(pad[:, 1], t))
        ax_v = axes[3].twinx()
        ax_v.plot(t, speed, color="purple", lw=1, alpha=0.7)
        ax_v.set_ylabel("platform [m/s]", color="purple")
    codes = [MODE_ORDER.index(m) for m in log.mode]
    axes[4].step(t, codes, where="post", color="k")
    det = np.array(log.detected, dtype=float)
    axes[4].fill_between(t, -0.5, -0.5 + 0.4 * det, step="post", color="C1", alpha=0.5,
                         label="target detected")
    axes[4].set_yticks(range(len(MODE_ORDER)))
    axes[4].set_yticklabels(MODE_ORDER, fontsize=8)
    axes[4].set_ylim(-0.6, len(MODE_ORDER) - 0.5)
    axes[4].legend(loc="upper left", fontsize=8)
    axes[4].set_xlabel("t [s]")
    axes[4].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_compare(traces: dict, metrics: dict, path: str) -> None:
    """Waypoint responses of every controller (x, y, z) and their tilt."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    first = True
    for name, tr in traces.items():
        t = np.array(tr["t"])
        pos = np.array(tr["position"])
        if first:
            ref = np.array(tr["reference"])
            for i in range(3):
                axes[i].plot(t, ref[:, i], "k--", lw=1, label="waypoints (timing of the first controller)")
            first = False
        m = metrics[name]
        label = f"{name} ({m['completion_time_s']} s)" if m["completion_time_s"] else f"{name} (not done)"
        for i in range(3):
            axes[i].plot(t, pos[:, i], lw=1.3, label=label if i == 0 else None)
        axes[3].plot(t, tr["tilt_deg"], lw=1)
    for i, lab in enumerate(("x [m]", "y [m]", "z [m]", "tilt [deg]")):
        axes[i].set_ylabel(lab)
        axes[i].grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[0].set_title("controller comparison on the waypoint sequence (simulator, PX4-like inner loop)")
    axes[3].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --- batch figures (rows of core.evaluation.batch.mission_row) -------------------------------

def sweep_grid(rows, key_x: str, key_y: str):
    """Success over a two-key sweep: (x values, y values, success [0..1] (ny, nx), runs
    (ny, nx)) from the rows' ``set:<key>`` columns; NaN where a cell has no run."""
    cx, cy = f"set:{key_x}", f"set:{key_y}"
    if not rows or any(cx not in r or cy not in r for r in rows):
        raise ValueError(f"sweep_grid: every row needs the swept keys {key_x!r} and {key_y!r}")
    xs = sorted({r[cx] for r in rows})
    ys = sorted({r[cy] for r in rows})
    ok = np.zeros((len(ys), len(xs)))
    n = np.zeros((len(ys), len(xs)))
    for r in rows:
        i, j = ys.index(r[cy]), xs.index(r[cx])
        n[i, j] += 1
        ok[i, j] += bool(r["landed"])
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n > 0, ok / np.maximum(n, 1), np.nan)
    return xs, ys, rate, n


def _key_label(key: str) -> str:
    return "platform top speed [m/s]" if key == "speed" else key


def plot_success_heatmap(rows, key_x: str, key_y: str, path: str, title: str = "") -> None:
    """Success rate [%] over a two-key sweep, one cell per (x, y), with runs per cell."""
    plt = _plt()
    xs, ys, rate, n = sweep_grid(rows, key_x, key_y)
    fig, ax = plt.subplots(figsize=(1.2 * len(xs) + 3, 0.8 * len(ys) + 2.5))
    im = ax.imshow(100 * rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            if n[i, j]:
                ax.text(j, i, f"{100 * rate[i, j]:.0f}%\n({int(n[i, j])})", ha="center",
                        va="center", fontsize=8)
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
    ax.set_xlabel(_key_label(key_x))
    ax.set_ylabel(_key_label(key_y))
    fig.colorbar(im, ax=ax, label="success [%]")
    ax.set_title(title or f"success over {key_x} x {key_y} (runs per cell)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _by(rows, key: str = "scenario") -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def plot_error_cdfs(rows, path: str) -> None:
    """Empirical CDF of the touchdown error [cm] per scenario cell, over landed runs (the
    curve ends below 1 by the share that did not land)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    for name, rs in _by(rows).items():
        e = np.sort([100 * r["touchdown_error_m"] for r in rs if r["landed"]])
        if e.size:
            ax.step(np.r_[0.0, e], np.arange(e.size + 1) / len(rs), where="post",
                    label=f"{name} ({e.size}/{len(rs)} landed)")
    ax.set_xlabel("touchdown error [cm] (landed runs)")
    ax.set_ylabel("fraction of all runs")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("touchdown error, empirical CDF per scenario")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_speed_boxes(rows, path: str) -> None:
    """Box plots of the relative touchdown speed [m/s] per scenario cell (every run that
    touched down)."""
    plt = _plt()
    groups = {name: [r["relative_touchdown_speed_mps"] for r in rs
                     if r["relative_touchdown_speed_mps"] is not None]
              for name, rs in _by(rows).items()}
    groups = {k: v for k, v in groups.items() if v}
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(groups) + 2), 5))
    if groups:
        ax.boxplot(list(groups.values()), whis=(0, 100))
        ax.set_xticks(range(1, len(groups) + 1), list(groups), rotation=30, ha="right",
                      fontsize=8)
    ax.set_ylabel("relative touchdown speed [m/s]")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title("relative touchdown speed per scenario (whiskers: min, max)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_budget(res: dict, path: str) -> None:
    """``bench graph`` results: each deployment's onboard CPU [% of one core] stacked by
    process (left), and its latency from the mocap sample's publication to the setpoint's
    step and to the SET_ATTITUDE_TARGET, p50 and p99 [ms] (right)."""
    plt = _plt()
    runs = res["runs"]
    names = [f"{r['config']}\n({r['end_mode']})" for r in runs]
    fig, (ax_cpu, ax_lat) = plt.subplots(1, 2, figsize=(12, 0.6 * len(runs) + 3.2),
                                         sharey=True)
    labels = sorted({k for r in runs for k in r["nodes"] if k != "sim_plant"})
    left = [0.0] * len(runs)
    for label in labels:
        vals = [r["nodes"].get(label, {}).get("cpu_percent", 0.0) for r in runs]
        ax_cpu.barh(names, vals, left=left, label=label)
        left = [a + b for a, b in zip(left, vals)]
    base = 100.0 * res["ros_free"]["cpu_s_per_sim_s"]
    ax_cpu.axvline(base, color="k", ls="--", lw=1, label=f"ROS-free runner ({base:.1f} %)")
    ax_cpu.axvline(3 * base, color="r", ls=":", lw=1, label="3x the ROS-free runner")
    ax_cpu.set_xlabel("onboard nodes, % of one core (take-off to end)")
    ax_cpu.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    y = range(len(runs))
    for key, marker, what in (("sent_to_published", "o", "mocap -> setpoint"),
                              ("sent_to_wire", "s", "mocap -> SET_ATTITUDE_TARGET")):
        for q, fill in (("p50", True), ("p99", False)):
            xs = [r["latency_ms"].get(key, {}).get(q) for r in runs]
            pts = [(x, yy) for x, yy in zip(xs, y) if x is not None]
            if pts:
                ax_lat.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker,
                               facecolors=None if fill else "none",
                               edgecolors="C3" if key == "sent_to_wire" else "C0",
                               color="C3" if key == "sent_to_wire" else "C0",
                               label=f"{what} {q}")
    for goal, what in ((1.0, "goal p99 composed"), (3.0, "goal p99 processes")):
        ax_lat.axvline(goal, color="k", ls=":", lw=1)
        ax_lat.text(goal, len(runs) - 0.45, f" {what}", fontsize=7, va="top")
    ax_lat.set_xscale("log")
    ax_lat.set_xlabel("latency from the mocap sample's publication [ms]")
    ax_lat.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    ax_lat.grid(True, which="both", axis="x", alpha=0.3)
    fig.suptitle("mpc-landing bench graph: the onboard graph in real time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
