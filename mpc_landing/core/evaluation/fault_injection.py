"""A small declarative fault spec and the injector the mission runner consults (ROS-free).

Frames: ``map`` for position offsets [m] and forces [N]; times [s] of sim time.

A :class:`Fault` names what goes wrong (``kind``), where (``target``), when (``start_s``
after the run starts, or after the guidance first enters ``mode``), for how long
(``duration_s``, ``inf`` = for good) and how much (``magnitude``). The
:class:`FaultInjector` answers the runner's questions at each point where the nodes'
topics would carry the data:

============================  =========================  ===============================
kind                          target                     effect while active
============================  =========================  ===============================
``nan``                       ``mocap_uav`` /            position NaN
                              ``mocap_platform`` /
                              ``uav_state``
``frozen``                    same                       the last pose repeated, bit-
                                                         identical, with fresh stamps
``drop``                      same                       samples lost (stale downstream)
``jump``                      same                       position + ``magnitude`` (3,) [m],
                                                         then back
``offset``                    same                       position + ``magnitude`` (3,) [m]
                                                         (use ``duration_s = inf``)
``stamp``                     same                       stamp + ``magnitude`` [s]
``receipt``                   ``mocap_uav`` /            stamped on receipt, the delivery
                              ``mocap_platform``         ``magnitude`` [s] of jitter late
``backlog``                   same                       nothing received, then all of it
                                                         at the end, in one bunch
``stall``                     ``companion``              no onboard code runs (a busy
                                                         CPU); the mocap in a backlog
``restart``                   ``guidance`` /             the node dead for ``duration_s``,
                              ``controller``             then a new core object
``drop``                      ``setpoints``              setpoints lost (offboard loss)
``delay``                     ``setpoints``              setpoints ``magnitude`` [s] late
``starve``                    ``controller``             the controller runs only every
                                                         ``magnitude``-th period
``raise``                     ``qp``                     the QP backend raises
``force``                     ``plant``                  external force ``magnitude`` (3,)
                                                         [N; map] (downwash, a push)
============================  =========================  ===============================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.types import PoseSample, TwistSample

STREAM_TARGETS = ("mocap_uav", "mocap_platform", "uav_state")
KINDS = {
    "nan": STREAM_TARGETS, "frozen": STREAM_TARGETS, "drop": STREAM_TARGETS + ("setpoints",),
    "jump": STREAM_TARGETS, "offset": STREAM_TARGETS, "stamp": STREAM_TARGETS,
    "receipt": STREAM_TARGETS[:2], "backlog": STREAM_TARGETS[:2], "stall": ("companion",),
    "restart": ("guidance", "controller"), "delay": ("setpoints",), "starve": ("controller",),
    "raise": ("qp",), "force": ("plant",),
}


@dataclass(frozen=True)
class Fault:
    """One injected fault (see the module docstring for kinds and targets).

    name: label in tables; start_s: [s] after the run start, or after ``mode`` is first
    entered when given; duration_s: [s] (inf = permanent); magnitude: a number or a
    3-vector, as the kind needs.
    """

    name: str
    kind: str
    target: str
    start_s: float = 0.0
    duration_s: float = 1.0
    magnitude: float | tuple = 0.0
    mode: str | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"fault {self.name!r}: kind {self.kind!r} is not one of "
                             f"{', '.join(KINDS)}")
        if self.target not in KINDS[self.kind]:
            raise ValueError(f"fault {self.name!r}: kind {self.kind!r} applies to "
                             f"{', '.join(KINDS[self.kind])}, not {self.target!r}")
        if not (self.duration_s > 0.0) or not math.isfinite(self.start_s) or self.start_s < 0:
            raise ValueError(f"fault {self.name!r}: start_s >= 0 and duration_s > 0 required")

    def vector(self) -> np.ndarray:
        m = np.asarray(self.magnitude, dtype=float).reshape(-1)
        return m if m.size == 3 else np.full(3, float(m[0]))


class FaultInjector:
    """Answers "is this fault active now, and what does it do" for the runner."""

    def __init__(self, faults=()):
        self.faults = tuple(faults)
        self._t0: dict[int, float] = {}
        for i, f in enumerate(self.faults):
            if f.mode is None:
                self._t0[i] = f.start_s
        self._frozen: dict[str, tuple] = {}
        self._restarted: set[int] = set()
        #: (t, text) of each fault's start and end, for the report.
        self.events: list[tuple[float, str]] = []
        self._announced: set[tuple[int, str]] = set()

    # --- timing ----------------------------------------------------------------------

    def update_mode(self, t: float, mode: str) -> None:
        """Arm the mode triggers: called every tick with the guidance's current mode."""
        for i, f in enumerate(self.faults):
            if i not in self._t0 and f.mode == mode:
                self._t0[i] = t + f.start_s

    def _active(self, i: int, t: float) -> bool:
        t0 = self._t0.get(i)
        if t0 is None:
            return False
        f = self.faults[i]
        on = t0 <= t < t0 + f.duration_s
        if on and (i, "start") not in self._announced:
            self._announced.add((i, "start"))
            self.events.append((t, f"fault {f.name}: {f.kind} on {f.target} starts"))
        if not on and t >= t0 + f.duration_s and (i, "end") not in self._announced \
                and math.isfinite(f.duration_s):
            self._announced.add((i, "end"))
            self.events.append((t, f"fault {f.name}: ends"))
        return on

    def _matching(self, target: str, t: float):
        for i, f in enumerate(self.faults):
            if f.target == target and self._active(i, t):
                yield i, f

    def started(self) -> float | None:
        """Earliest start time of any triggered fault [s] (None if none triggered yet)."""
        return min(self._t0.values()) if self._t0 else None

    # --- streams ---------------------------------------------------------------------

    def pose(self, target: str, pose: PoseSample, t: float) -> PoseSample | None:
        """The sample as the fault leaves it (None: lost)."""
        out = pose
        hit = False
        for _, f in self._matching(target, t):
            hit = True
            if f.kind == "drop":
                return None
            if f.kind == "nan":
                out = PoseSample(out.t, np.full(3, np.nan), out.orientation)
            elif f.kind == "frozen":
                frozen = self._frozen.setdefault(target, (out.position.copy(),
                                                          out.orientation.copy()))
                out = PoseSample(out.t, frozen[0].copy(), frozen[1].copy())
            elif f.kind in ("jump", "offset"):
                out = PoseSample(out.t, out.position + f.vector(), out.orientation)
            elif f.kind == "stamp":
                out = PoseSample(out.t + float(f.magnitude), out.position, out.orientation)
        if not hit:
            self._frozen.pop(target, None)
        return out

    def twist(self, target: str, twist: TwistSample, pose: PoseSample, t: float):
        """The bridge's twist under a ``uav_state`` fault (frozen: zero; stamp: shifted)."""
        out = twist
        for _, f in self._matching(target, t):
            if f.kind == "drop":
                return None
            if f.kind == "nan":
                out = TwistSample(out.t, np.full(3, np.nan), out.angular)
            elif f.kind == "frozen":
                out = TwistSample(out.t, np.zeros(3), out.angular)
            elif f.kind == "stamp":
                out = TwistSample(out.t + float(f.magnitude), out.linear, out.angular)
        return out

    # --- timing (core.sim.timing) ------------------------------------------------------

    def _window(self, i: int) -> tuple[float, float]:
        t0 = self._t0[i]
        return t0, t0 + self.faults[i].duration_s

    def stamp_jitter(self, target: str, t: float) -> float:
        """Extra delivery jitter [s] of a ``receipt`` fault on ``target`` at ``t``."""
        return sum(float(f.magnitude) for _, f in self._matching(target, t)
                   if f.kind == "receipt")

    def receipt_stamps(self, target: str, t: float) -> bool:
        """A ``receipt`` fault stamps ``target``'s samples on arrival at ``t``."""
        return any(f.kind == "receipt" for _, f in self._matching(target, t))

    def backlog_end(self, target: str, t: float) -> float | None:
        """Until when [s] ``target``'s samples taken at ``t`` are held back (a ``backlog``
        on it, or a companion ``stall``), None: not held."""
        ends = [self._window(i)[1] for i, f in self._matching(target, t) if f.kind == "backlog"]
        ends += [b for _, b in self.stalls(t)]
        return max(ends) if ends else None

    def stalls(self, t: float) -> list[tuple[float, float]]:
        """The (start, end) [s] of each companion ``stall`` active at ``t``."""
        return [self._window(i) for i, f in self._matching("companion", t) if f.kind == "stall"]

    # --- nodes -----------------------------------------------------------------------

    def alive(self, node: str, t: float) -> bool:
        """False while ``node`` (guidance, controller) is dead."""
        return not any(f.kind == "restart" for _, f in self._matching(node, t))

    def restart_due(self, node: str, t: float) -> bool:
        """True once, at the first tick after ``node``'s death ended: build a new core."""
        for i, f in enumerate(self.faults):
            if f.target != node or f.kind != "restart" or i in self._restarted:
                continue
            t0 = self._t0.get(i)
            if t0 is not None and t >= t0 + f.duration_s:
                self._active(i, t)
                self._restarted.add(i)
                self.events.append((t, f"fault {f.name}: {node} restarted (new core object)"))
                return True
        return False

    def skip_controller(self, t: float, k: int) -> bool:
        """The starved controller misses this period."""
        for _, f in self._matching("controller", t):
            if f.kind == "starve" and k % max(1, int(round(float(f.magnitude)))) != 0:
                return True
        return False

    def setpoint(self, t: float) -> tuple[bool, float]:
        """(sent, extra delay [s]) of the setpoint issued at ``t``."""
        delay = 0.0
        for _, f in self._matching("setpoints", t):
            if f.kind == "drop":
                return False, 0.0
            delay += float(f.magnitude)
        return True, delay

    def qp_raises(self, t: float) -> bool:
        return any(True for _ in self._matching("qp", t))

    def plant_force(self, t: float):
        total = None
        for _, f in self._matching("plant", t):
            total = f.vector() if total is None else total + f.vector()
        return None if total is None else tuple(float(x) for x in total)


class RaisingBackend:
    """A QP backend stand-in that raises, as a broken solver would."""

    def __init__(self, inner):
        self.inner = inner
        self.name = getattr(inner, "name", "qp")

    def solve(self, *args, **kwargs):
        raise RuntimeError("injected QP backend failure")
