"""Touchdown detection in stages with hysteresis, like PX4's multicopter land detector.

Frames: heights [m] above a surface (the pad top or the floor, gear bottom to surface),
velocities [m/s; map] relative to that surface, thrust normalised 0..1 (the commanded
collective thrust, PX4's convention). Time only from the ``t`` arguments.

PX4 (``MulticopterLandDetector.cpp``) goes ground contact -> maybe landed -> landed, each
stage held for a while, and no single signal decides: contact needs low vertical and
horizontal speed *and* a low thrust setpoint. Here the same three stages:

1. GROUND_CONTACT: the contact conditions (judged by :func:`surface_contact` or
   :func:`unknown_surface_contact`) hold for ``contact_ticks`` consecutive updates;
2. MAYBE_LANDED: ground contact and the commanded thrust has been low (at or below the
   threshold the caller passes) for ``maybe_landed_time`` — a vehicle held up by its
   rotors cannot sit still at a clearly sub-hover thrust, only one held up by a surface;
3. LANDED: maybe landed held for ``landed_time`` more. Latched until :meth:`reset`.

Any condition that fails drops the detector back: contact lost -> AIRBORNE, thrust no
longer low -> GROUND_CONTACT. Only LANDED may switch the motors off.
"""

from __future__ import annotations

import enum
import math

#: Time comparisons tolerate this much float rounding [s] (ticks of 0.02 s add up inexactly).
EPS_S = 1e-9


class LandStage(enum.IntEnum):
    """The detector's stages, in order."""

    AIRBORNE = 0
    GROUND_CONTACT = 1
    MAYBE_LANDED = 2
    LANDED = 3


def surface_contact(h: float, vz_rel: float, vxy_rel: float | None, err_xy: float | None,
                    height_max: float, vz_max: float, vxy_max: float,
                    radius: float | None = None) -> str:
    """'' if the gear touches a known surface, else why not.

    h: gear bottom above the surface top [m] (negative = measured below it); vz_rel,
    vxy_rel: vertical and horizontal speed relative to the surface [m/s] (``vxy_rel`` None
    when the surface's horizontal motion is not known); err_xy: horizontal distance from
    the surface's centre [m] (None for the floor); thresholds in the same units.
    """
    if h >= height_max:
        return f"gear {h:.3f} m above the surface (contact below {height_max:g} m)"
    if abs(vz_rel) >= vz_max:
        return f"relative vz {vz_rel:.2f} m/s (contact below {vz_max:g} m/s)"
    if vxy_rel is not None and vxy_rel >= vxy_max:
        return f"relative horizontal speed {vxy_rel:.2f} m/s (contact below {vxy_max:g} m/s)"
    if radius is not None and err_xy is not None and err_xy >= radius:
        return f"{err_xy:.2f} m from the pad centre (contact within {radius:g} m)"
    return ""


def unknown_surface_contact(velocity, speed_max: float) -> str:
    """'' if the vehicle holds its height (|vz| < ``speed_max`` [m/s; map]), else why not:
    the contact test when the height above the surface is not known (position untrusted, or
    something under the vehicle that is neither floor nor a known pad); the thrust stage
    then decides, with a longer time. Horizontal motion is allowed: a vehicle carried by a
    moving platform moves with it, and no vehicle holds its height in free air at a thrust
    well below hover, whatever its horizontal motion."""
    vz = float(velocity[2])
    if abs(vz) >= speed_max:
        return f"vertical speed {vz:+.2f} m/s (standstill below {speed_max:g} m/s)"
    return ""


class LandDetector:
    """The three-stage detector; ``update`` once per tick.

    contact_ticks: consecutive contact updates for GROUND_CONTACT [-]; maybe_landed_time:
    low thrust held in ground contact for MAYBE_LANDED [s]; landed_time: MAYBE_LANDED held
    for LANDED [s].
    """

    def __init__(self, contact_ticks: int, maybe_landed_time: float, landed_time: float):
        if contact_ticks < 1 or maybe_landed_time < 0.0 or landed_time < 0.0:
            raise ValueError("LandDetector: contact_ticks >= 1 and times >= 0 required, got "
                             f"{contact_ticks}, {maybe_landed_time}, {landed_time}")
        self.contact_ticks = int(contact_ticks)
        self.maybe_landed_time = float(maybe_landed_time)
        self.landed_time = float(landed_time)
        self.reset()

    def reset(self) -> None:
        """Back to AIRBORNE, every timer cleared."""
        self.stage = LandStage.AIRBORNE
        self._contact = 0
        self._low_since: float | None = None
        self._maybe_since: float | None = None
        #: Why the detector is not further (the failing condition), for status texts.
        self.why_not = "not started"

    def update(self, t: float, contact_problem: str, thrust: float | None,
               thrust_max: float) -> LandStage:
        """One tick at ``t`` [s].

        contact_problem: '' when the contact conditions hold now (see
        :func:`surface_contact`), else the reason they do not; thrust: the commanded
        collective thrust now [0..1], None when unknown (then it is never "low");
        thrust_max: the threshold of "low" [0..1].
        """
        if self.stage is LandStage.LANDED:
            return self.stage
        if contact_problem:
            self.stage = LandStage.AIRBORNE
            self._contact = 0
            self._low_since = self._maybe_since = None
            self.why_not = contact_problem
            return self.stage
        self._contact += 1
        if self._contact < self.contact_ticks:
            self.stage = LandStage.AIRBORNE
            self.why_not = f"contact {self._contact}/{self.contact_ticks} ticks"
            return self.stage
        low = thrust is not None and math.isfinite(thrust) and thrust <= thrust_max
        if not low:
            self.stage = LandStage.GROUND_CONTACT
            self._low_since = self._maybe_since = None
            self.why_not = ("thrust unknown" if thrust is None else
                            f"thrust {thrust:.2f} > {thrust_max:.2f}")
            return self.stage
        if self._low_since is None:
            self._low_since = t
        if t - self._low_since < self.maybe_landed_time - EPS_S:
            self.stage = LandStage.GROUND_CONTACT
            self.why_not = f"thrust low for {t - self._low_since:.2f}/{self.maybe_landed_time:g} s"
            return self.stage
        if self._maybe_since is None:
            self._maybe_since = t
        if t - self._maybe_since < self.landed_time - EPS_S:
            self.stage = LandStage.MAYBE_LANDED
            self.why_not = f"maybe landed for {t - self._maybe_since:.2f}/{self.landed_time:g} s"
            return self.stage
        self.stage = LandStage.LANDED
        self.why_not = ""
        return self.stage
