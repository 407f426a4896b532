"""Lockstep pacing for a plant that runs on its own sim time (ROS-free).

- :class:`LockstepPacer`: sim time as an integer number of steps (nanoseconds, so stamps
  compare exactly and never drift), and the decision when to take the next step: as soon
  as a complete setpoint stamped at (or after) the current sim time has been applied, or
  when a wall-time watchdog expires without one (before arming nobody sends setpoints);
  with *followers* (topics of the other nodes on sim time, e.g. the guidance's reference
  and the target estimate), a setpoint steps only once every live follower has published
  a message stamped no more than ``follower_lag_steps`` steps before the current sim time.
  Without them only the controller paces the plant, and a node starved of CPU (a busy
  machine) falls behind in sim time: its timer skips ticks and its consumers see it stale
  (a take-off aborted in CI after the guidance fell more than a second behind). A follower
  whose last message arrived more than ``follower_timeout_s`` of wall time ago is not live
  (a node that stopped or died): the plant waits for it that long once, then steps
  without it until it publishes again, so that the graph's own failsafes see the silence.

Times: stamps and sim time in integer nanoseconds of sim time; the watchdog's wall time is
passed in by the caller (seconds of any monotonic clock), never read here.
"""

from __future__ import annotations

import collections


class LockstepPacer:
    """When a lockstep plant takes its next step.

    step_ns: sim time per step [ns] (> 0); watchdog_s: wall time [s] after which the plant
    steps without a setpoint (> 0).

    The plant sits at ``t_ns = k * step_ns``. :meth:`setpoint` reports a complete, applied
    setpoint's stamp; :meth:`due` says whether to step now and why ("setpoint" or
    "watchdog"), :meth:`stepped` records the step. ``steps`` counts the steps
    taken by reason (a real-time caller steps for its own reason, e.g. "timer").

    followers: names the caller reports with :meth:`follower`; follower_lag_steps: how many
    steps a follower's newest stamp may trail the current sim time (>= 0);
    follower_timeout_s: wall time [s] after its last message at which a follower stops
    being waited for (> 0). ``waits`` counts, per follower, the steps it held back;
    ``given_up`` the times the plant stopped waiting for it (it fell silent).
    """

    def __init__(self, step_ns: int, watchdog_s: float, followers: tuple[str, ...] = (),
                 follower_lag_steps: int = 1, follower_timeout_s: float = 1.0) -> None:
        if int(step_ns) <= 0:
            raise ValueError(f"step_ns: expected > 0, got {step_ns}")
        if not watchdog_s > 0.0:
            raise ValueError(f"watchdog_s: expected > 0, got {watchdog_s}")
        if int(follower_lag_steps) < 0:
            raise ValueError(f"follower_lag_steps: expected >= 0, got {follower_lag_steps}")
        if not follower_timeout_s > 0.0:
            raise ValueError(f"follower_timeout_s: expected > 0, got {follower_timeout_s}")
        if len(set(followers)) != len(followers):
            raise ValueError(f"followers: names repeated in {list(followers)}")
        self.step_ns = int(step_ns)
        self.watchdog_s = float(watchdog_s)
        self.lag_ns = int(follower_lag_steps) * self.step_ns
        self.follower_timeout_s = float(follower_timeout_s)
        self.k = 0
        self.steps: collections.Counter = collections.Counter()
        self.waits: collections.Counter = collections.Counter()
        self.given_up: collections.Counter = collections.Counter()
        self._ready = False
        self._since: float | None = None
        # name -> [newest stamp (ns), wall time it came (s), shortest stamp interval (ns) or
        # None]; None: never heard.
        self._followers: dict[str, list | None] = {name: None for name in followers}
        self._held: set[str] = set()     # followers the pending step is waiting for
        self._silent: set[str] = set()   # given up on, until their stamps advance again
        self._wait_since: float | None = None   # wall time the pending step began to wait
        self._newly_given_up: list[str] = []     # since the last take_given_up()

    @property
    def t_ns(self) -> int:
        """Current sim time [ns]."""
        return self.k * self.step_ns

    def start(self, wall_s: float) -> None:
        """The watchdog starts counting at ``wall_s`` [s]."""
        self._since = wall_s

    def setpoint(self, stamp_ns: int) -> None:
        """A complete setpoint stamped ``stamp_ns`` was applied; current or newer -> ready."""
        if stamp_ns >= self.t_ns:
            self._ready = True

    def follower(self, name: str, stamp_ns: int, wall_s: float) -> None:
        """A message of follower ``name`` stamped ``stamp_ns`` arrived at wall time ``wall_s``.
        Only a newer stamp counts as progress (a node repeating a stamp is not keeping up)."""
        if name not in self._followers:
            raise KeyError(f"follower '{name}' is not one of {sorted(self._followers)}")
        stamp_ns = int(stamp_ns)
        entry = self._followers[name]
        if entry is None:
            self._followers[name] = [stamp_ns, wall_s, None]
        elif stamp_ns > entry[0]:
            # Its period: the shortest interval seen (a skipped tick gives a multiple).
            gap = stamp_ns - entry[0]
            entry[2] = gap if entry[2] is None else min(entry[2], gap)
            entry[0], entry[1] = stamp_ns, wall_s
            self._silent.discard(name)

    def take_given_up(self) -> list[str]:
        """The followers given up on since the last call (for the caller to log once)."""
        names, self._newly_given_up = self._newly_given_up, []
        return names

    def newest(self, name: str) -> int | None:
        """Follower ``name``'s newest stamp [ns], None before its first message."""
        entry = self._followers[name]
        return None if entry is None else entry[0]

    def _lagging(self, wall_s: float) -> list[str]:
        """The live followers behind the current sim time by more than the allowed lag (at
        least the follower's own period less a step, so that a slower node is not waited
        for between its ticks; not waited for until two stamps gave that period); one that made no progress for ``follower_timeout_s`` is given up on
        here (counted once) until its stamps advance again."""
        behind = []
        for name, entry in self._followers.items():
            if entry is None or entry[2] is None or name in self._silent:
                continue            # unheard, its period unknown (one stamp), or given up
            # A follower with period P can have ticked at the latest P - 1 step ago.
            if entry[0] >= self.t_ns - max(self.lag_ns, entry[2] - self.step_ns):
                continue
            # Silent since its last progress, or since this step began to wait (the plant
            # itself may have stood still before: that is not the follower's silence).
            since = entry[1] if self._wait_since is None else max(entry[1], self._wait_since)
            if wall_s - since >= self.follower_timeout_s:
                self._silent.add(name)
                self.given_up[name] += 1
                self._newly_given_up.append(name)
                continue
            behind.append(name)
        return behind

    def due(self, wall_s: float) -> str | None:
        """"setpoint", "watchdog" or None (keep waiting) at wall time ``wall_s`` [s]."""
        if self._ready:
            if not self._followers:
                return "setpoint"
            if self._wait_since is None:
                self._wait_since = wall_s
            behind = self._lagging(wall_s)
            if not behind:
                return "setpoint"
            for name in behind:
                if name not in self._held:
                    self._held.add(name)
                    self.waits[name] += 1
            return None
        if self._since is None:
            self._since = wall_s
        if wall_s - self._since >= self.watchdog_s:
            return "watchdog"
        return None

    def stepped(self, reason: str, wall_s: float) -> int:
        """Record one step taken for ``reason`` at ``wall_s``; return the new ``t_ns``."""
        self.steps[reason] += 1
        self.k += 1
        self._ready = False
        self._held.clear()
        self._wait_since = None
        self._since = wall_s
        return self.t_ns
