"""Waypoint sequence of the paper's section VI-A comparison, ROS-free.

Frames: ``map``. The next waypoint becomes the reference once the vehicle has stayed within
``tolerance_m`` of the current one, slower than ``speed_tolerance_mps``, for ``hold_s``
("the guidance function switches to the next way-point in function of the steady state
error value"), so a controller that settles sooner finishes sooner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.config import check_positive
from mpc_landing.core.flight.types import Reference

#: The paper-style sequence [m; map]: steps in x, y and z, and a diagonal.
PAPER_WAYPOINTS = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0), (1.0, 1.0, 1.5),
                   (0.0, 0.0, 1.5), (0.0, 0.0, 1.0))


@dataclass
class WaypointSequencer:
    """Yields the reference for a vehicle state; ``done`` once the last one is held."""

    waypoints: tuple = PAPER_WAYPOINTS
    tolerance_m: float = 0.05
    speed_tolerance_mps: float = 0.1
    hold_s: float = 0.5

    def __post_init__(self):
        check_positive("tolerance_m", self.tolerance_m)
        check_positive("speed_tolerance_mps", self.speed_tolerance_mps)
        check_positive("hold_s", self.hold_s)
        if len(self.waypoints) < 1:
            raise ValueError("waypoints: need at least one")
        self.index = 0
        self.done = False
        self.switch_times: list[float] = []
        self._inside_since: float | None = None

    @property
    def target(self) -> np.ndarray:
        return np.asarray(self.waypoints[self.index], dtype=float)

    def reference(self, t: float, position: np.ndarray, velocity: np.ndarray) -> Reference:
        """Reference at time ``t`` [s] for the vehicle at ``position`` / ``velocity``."""
        near = (np.linalg.norm(position - self.target) < self.tolerance_m
                and np.linalg.norm(velocity) < self.speed_tolerance_mps)
        if not near:
            self._inside_since = None
        elif self._inside_since is None:
            self._inside_since = t
        elif t - self._inside_since >= self.hold_s and not self.done:
            self.switch_times.append(t)
            if self.index + 1 < len(self.waypoints):
                self.index += 1
                self._inside_since = None
            else:
                self.done = True
        return Reference(t, self.target, yaw=0.0)
