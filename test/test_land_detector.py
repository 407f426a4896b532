"""The staged land detector: no single signal lands, each stage held for its time."""

import pytest

from mpc_landing.core.flight.land_detector import (
    LandDetector,
    LandStage,
    surface_contact,
    unknown_surface_contact,
)

DT = 0.02


def run(det, ticks, contact="", thrust=0.25, thrust_max=0.4, t0=0.0):
    stages = []
    for k in range(ticks):
        stages.append(det.update(t0 + k * DT, contact, thrust, thrust_max))
    return stages


def test_stages_in_order_with_their_times():
    det = LandDetector(contact_ticks=5, maybe_landed_time=0.1, landed_time=0.1)
    stages = run(det, 20)
    # 4 ticks airborne, contact from the 5th; low thrust held 0.1 s -> maybe landed at the
    # 5 + 5th tick, landed 0.1 s later.
    assert stages[:4] == [LandStage.AIRBORNE] * 4
    assert stages[4:9] == [LandStage.GROUND_CONTACT] * 5
    assert stages[9:14] == [LandStage.MAYBE_LANDED] * 5
    assert stages[14] is LandStage.LANDED and det.why_not == ""
    assert run(det, 3, contact="gone")[-1] is LandStage.LANDED     # latched until reset
    det.reset()
    assert det.stage is LandStage.AIRBORNE


@pytest.mark.parametrize("thrust", [0.5, 0.41, None, float("nan")])
def test_contact_without_low_thrust_never_lands(thrust):
    """Height and velocity in contact, but the rotors still carry the vehicle (or the
    thrust is unknown): ground contact at most, never the motors off."""
    det = LandDetector(5, 0.1, 0.1)
    stages = run(det, 500, thrust=thrust)
    assert max(stages) is LandStage.GROUND_CONTACT
    assert "thrust" in det.why_not


def test_any_break_drops_back():
    det = LandDetector(3, 0.1, 0.1)
    run(det, 9)                                          # maybe landed by now
    assert det.stage is LandStage.MAYBE_LANDED
    assert det.update(0.5, "", 0.45, 0.4) is LandStage.GROUND_CONTACT   # thrust up
    assert det.update(0.52, "lifted", 0.25, 0.4) is LandStage.AIRBORNE  # contact lost
    stages = run(det, 9, t0=0.54)
    assert LandStage.LANDED not in stages[:8]            # the stages start over


def test_surface_contact_names_the_failing_condition():
    assert surface_contact(0.01, -0.05, 0.1, 0.1, 0.02, 0.15, 0.5, 0.25) == ""
    assert "above the surface" in surface_contact(0.03, 0.0, 0.0, 0.0, 0.02, 0.15, 0.5, 0.25)
    assert "relative vz" in surface_contact(0.0, -0.2, 0.0, 0.0, 0.02, 0.15, 0.5, 0.25)
    assert "horizontal" in surface_contact(0.0, 0.0, 0.6, 0.0, 0.02, 0.15, 0.5, 0.25)
    assert "pad centre" in surface_contact(0.0, 0.0, 0.0, 0.3, 0.02, 0.15, 0.5, 0.25)
    # The floor: no radius, horizontal speed unknown allowed.
    assert surface_contact(0.0, 0.0, None, None, 0.02, 0.15, 0.5) == ""


def test_unknown_surface_needs_only_vertical_standstill():
    # Carried by a moving platform at 1 m/s: still "standing" on it.
    assert unknown_surface_contact((1.0, 0.5, 0.02), 0.1) == ""
    assert "vertical speed" in unknown_surface_contact((0.0, 0.0, -0.3), 0.1)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match="contact_ticks"):
        LandDetector(0, 0.1, 0.1)
