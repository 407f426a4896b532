"""``mpc-landing plot BAG``: the mission figure from any recorded bag (sim, SITL or hardware).

What a bag of the graph holds (``mpc-landing run --record``, the ``recorder`` node): the
UAV and the platform as the controller saw them (``uav/pose``, ``platform/pose`` from the
mocap bridge), the guidance reference (``guidance/reference/pose``), the mode switches
(``guidance/mode``), the attitude setpoints and, from a simulation, the truth (``sim/uav/pose``,
``sim/platform/pose``) and the plant's touchdown events (``sim/touchdown``). The figure uses
the truth when the bag has it and says which source it drew. Time: the message stamps (the
measurement's time; sim time in a simulation), shown from the first one.

Touchdown (marker, error, relative speed): the plant's first touchdown event when the bag
has one; otherwise the moment guidance switched to LANDED, judged from the poses at that
moment — horizontal distance UAV-platform, and the relative velocity from the poses'
finite differences over ``REL_SPEED_WINDOW_S`` before it (mocap-grade, not truth).

Topics are looked up under a namespace: ``--namespace``, or the one of the bag's
``guidance/mode`` when not given (a graph run with ``--namespace /veh1``).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from mpc_landing.cli.plots import MODE_ORDER, _plt

#: Window of the finite-difference relative velocity before LANDED, without truth [s].
REL_SPEED_WINDOW_S = 0.2


@dataclasses.dataclass
class Series:
    """Stamped samples: t [s; stamp], values (N, k)."""

    t: np.ndarray
    v: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.t) == 0

    def at(self, t: float) -> np.ndarray:
        """The value interpolated at ``t`` (clamped to the ends)."""
        return np.array([np.interp(t, self.t, self.v[:, i]) for i in range(self.v.shape[1])])


@dataclasses.dataclass
class Touchdown:
    t: float                      # [s; the figure's time axis]
    position: np.ndarray          # [m; map]
    error_m: float                # horizontal distance to the pad centre [m]
    relative_speed_mps: float     # |v_uav - v_pad| [m/s]
    source: str                   # "sim truth" | "poses at LANDED"
    surface: str = "pad"


@dataclasses.dataclass
class Flight:
    """What the figure needs, read from a bag; every series on one time axis [s]."""

    uav: Series
    platform: Series
    reference: Series
    uav_quat: Series              # x, y, z, w (map <- FLU)
    setpoint_quat: Series
    modes: list                   # [(t, mode)]
    touchdown: Touchdown | None
    uav_source: str
    platform_source: str
    t0_s: float
    namespace: str

    def tilt_deg(self, quats: Series) -> np.ndarray:
        """Tilt of each attitude [deg]: angle between the body z axis and the map's."""
        x, y = quats.v[:, 0], quats.v[:, 1]
        # body z in map: third column of R; its z component = 1 - 2 (x^2 + y^2).
        cz = np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)
        return np.degrees(np.arccos(cz))


def _stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _namespace(topics: set[str], given: str | None) -> str:
    if given is not None:
        return "/" + given.strip("/") if given.strip("/") else ""
    for name in sorted(topics):
        if name.endswith("/guidance/mode"):
            return name[: -len("/guidance/mode")]
    return ""


def read_flight(path: str, namespace: str | None = None) -> Flight:
    """A :class:`Flight` from the bag at ``path``; BagError/ValueError naming what is missing."""
    from rclpy.serialization import deserialize_message

    from mpc_landing.io import bag as bagio
    from mpc_landing.nodes.recorder import message_class

    b = bagio.open_bag(path)
    topics = {t.name: t.type for t in b.metadata.topics}
    ns = _namespace(set(topics), namespace)

    def name(rel: str) -> str:
        return f"{ns}/{rel}"

    wanted = [name(r) for r in ("uav/pose", "platform/pose", "sim/uav/pose", "sim/platform/pose",
                                "guidance/reference/pose", "guidance/mode",
                                "mpc/attitude_setpoint", "sim/touchdown")]
    present = [w for w in wanted if w in topics]
    if name("uav/pose") not in topics and name("sim/uav/pose") not in topics:
        raise ValueError(f"{path}: no {name('uav/pose')} (nor {name('sim/uav/pose')}) in the "
                         f"bag: nothing to plot (topics: {', '.join(sorted(topics)) or 'none'})")
    classes = {w: message_class(topics[w]) for w in present}
    pos: dict[str, list] = {w: [] for w in present}
    quat: dict[str, list] = {w: [] for w in present}
    modes, touchdowns = [], []
    for m in bagio.iter_messages(b, present):
        msg = deserialize_message(m.data, classes[m.topic])
        if m.topic == name("guidance/mode"):
            modes.append((m.log_time_ns * 1e-9, msg.data))
        elif m.topic == name("sim/touchdown"):
            touchdowns.append(json.loads(msg.data))
        elif m.topic == name("mpc/attitude_setpoint"):
            q = msg.quaternion
            quat[m.topic].append((_stamp_s(msg.header), q.x, q.y, q.z, q.w))
        else:
            p, q = msg.pose.position, msg.pose.orientation
            pos[m.topic].append((_stamp_s(msg.header), p.x, p.y, p.z))
            quat[m.topic].append((_stamp_s(msg.header), q.x, q.y, q.z, q.w))

    def series(rows) -> Series:
        if not rows:
            return Series(np.zeros(0), np.zeros((0, 3)))
        a = np.array(sorted(rows))
        return Series(a[:, 0], a[:, 1:])

    truth_uav = bool(pos.get(name("sim/uav/pose")))
    truth_pad = bool(pos.get(name("sim/platform/pose")))
    uav_topic = name("sim/uav/pose") if truth_uav else name("uav/pose")
    pad_topic = name("sim/platform/pose") if truth_pad else name("platform/pose")
    uav = series(pos.get(uav_topic, []))
    pad = series(pos.get(pad_topic, []))
    if uav.empty:
        raise ValueError(f"{path}: {uav_topic} has no message: nothing to plot")
    t0 = float(uav.t[0])
    shift = [uav, pad]
    ref = series(pos.get(name("guidance/reference/pose"), []))
    uq = series(quat.get(uav_topic, []))
    sq = series(quat.get(name("mpc/attitude_setpoint"), []))
    for s in shift + [ref, uq, sq]:
        s.t = s.t - t0
    modes = [(t - t0, mode) for t, mode in sorted(modes)]
    flight = Flight(uav, pad, ref, uq, sq, modes, None,
                    "sim truth" if truth_uav else "uav/pose (mocap)",
                    "sim truth" if truth_pad else "platform/pose (mocap)", t0, ns)
    flight.touchdown = _touchdown(flight, touchdowns, t0)
    return flight


def _touchdown(f: Flight, events: list, t0: float) -> Touchdown | None:
    if events:
        e = sorted(events, key=lambda d: d["index"])[0]
        off = e["horizontal_offset"]
        return Touchdown(float(e["t"]) - t0, np.array(e["position"], dtype=float),
                         math.hypot(off[0], off[1]), float(e["relative_speed"]), "sim truth",
                         e.get("surface", "pad"))
    landed = [t for t, m in f.modes if m == "LANDED"]
    if not landed or f.platform.empty:
        return None
    t = landed[0]
    p_uav, p_pad = f.uav.at(t), f.platform.at(t)
    dt = REL_SPEED_WINDOW_S
    v_rel = ((f.uav.at(t) - f.uav.at(t - dt)) - (f.platform.at(t) - f.platform.at(t - dt))) / dt
    return Touchdown(t, p_uav, float(np.hypot(*(p_uav - p_pad)[:2])),
                     float(np.linalg.norm(v_rel)), "poses at LANDED")


def plot_flight(f: Flight, path: str, title: str = "") -> None:
    """x, y, z (UAV, platform, reference), tilt (measured and commanded), the modes, and a
    top-down XY view with the touchdown marked, its error and relative speed printed."""
    plt = _plt()
    fig = plt.figure(figsize=(14, 10))
    gs = fig.add_gridspec(5, 2, width_ratios=[2.2, 1], height_ratios=[3, 3, 3, 1.6, 2])
    axes = [fig.add_subplot(gs[0, 0])]
    for i in range(1, 5):
        axes.append(fig.add_subplot(gs[i, 0], sharex=axes[0]))
    for i, ax in enumerate(axes[:3]):
        if not f.platform.empty:
            ax.plot(f.platform.t, f.platform.v[:, i], color="purple", lw=1.5,
                    label=f"platform ({f.platform_source})")
        if not f.reference.empty:
            ax.plot(f.reference.t, f.reference.v[:, i], color="C0", lw=1, ls="--",
                    label="reference (guidance)")
        ax.plot(f.uav.t, f.uav.v[:, i], color="C3", lw=1.5, label=f"UAV ({f.uav_source})")
        ax.set_ylabel(("x", "y", "z")[i] + " [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    if not f.uav_quat.empty:
        axes[3].plot(f.uav_quat.t, f.tilt_deg(f.uav_quat), color="C2", lw=1, label="measured")
    if not f.setpoint_quat.empty:
        axes[3].plot(f.setpoint_quat.t, f.tilt_deg(f.setpoint_quat), color="k", lw=0.8,
                     alpha=0.6, label="setpoint")
    axes[3].set_ylabel("tilt [deg]")
    axes[3].legend(loc="upper right", fontsize=8)
    axes[3].grid(alpha=0.3)
    names = list(MODE_ORDER) + sorted({m for _, m in f.modes} - set(MODE_ORDER))
    if f.modes:
        t_end = max(f.uav.t[-1], f.modes[-1][0])
        ts = [t for t, _ in f.modes] + [t_end]
        codes = [names.index(m) for _, m in f.modes]
        axes[4].step(ts, codes + codes[-1:], where="post", color="k")
    axes[4].set_yticks(range(len(names)))
    axes[4].set_yticklabels(names, fontsize=7)
    axes[4].set_xlabel("t [s]")
    axes[4].grid(alpha=0.3)
    top = fig.add_subplot(gs[0:3, 1])
    if not f.platform.empty:
        top.plot(f.platform.v[:, 0], f.platform.v[:, 1], color="purple", lw=1.5,
                 label="platform")
    top.plot(f.uav.v[:, 0], f.uav.v[:, 1], color="C3", lw=1.2, label="UAV")
    top.plot(*f.uav.v[0, :2], "o", color="C3", ms=5)
    td = f.touchdown
    if td is not None:
        top.plot(td.position[0], td.position[1], "x", color="k", ms=12, mew=2.5,
                 label="touchdown")
        text = (f"touchdown on the {td.surface}\nerror {100 * td.error_m:.1f} cm\n"
                f"relative speed {td.relative_speed_mps:.2f} m/s\n({td.source})")
        top.text(0.03, 0.03, text, transform=top.transAxes, fontsize=9, va="bottom",
                 bbox=dict(boxstyle="round", fc="w", alpha=0.85))
        for ax in axes[:4]:
            ax.axvline(td.t, color="k", lw=0.8, ls=":")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    top.set_title("top-down (map)")
    last = f.modes[-1][1] if f.modes else "no guidance/mode"
    axes[0].set_title(title or f"mission from the bag: last mode {last}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def cli_main(args) -> int:
    """``mpc-landing plot BAG [-o PNG] [--namespace NS]``."""
    from mpc_landing.io.bag import BagError

    try:
        flight = read_flight(args.bag, args.namespace)
    except (BagError, ValueError, ImportError) as exc:
        print(f"mpc-landing plot: error: {exc}", file=__import__("sys").stderr)
        return 2
    out = args.out or (str(args.bag).rstrip("/") + ".png")
    plot_flight(flight, out)
    td = flight.touchdown
    last = flight.modes[-1][1] if flight.modes else "none"
    print(f"{args.bag}: {flight.uav.t[-1]:.1f} s of flight, last mode {last}, UAV from "
          f"{flight.uav_source}")
    if td is not None:
        print(f"  touchdown at t = {td.t:.2f} s on the {td.surface}: error "
              f"{100 * td.error_m:.1f} cm, relative speed {td.relative_speed_mps:.2f} m/s "
              f"({td.source})")
    else:
        print("  no touchdown in the bag")
    print(f"wrote {out}")
    return 0
