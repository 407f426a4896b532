"""StampPairer with three parts (the guidance node's target pose + twist + accel), ROS-free."""

import pytest

from mpc_landing.core.flight.pairing import SetpointPairer, StampPairer

PARTS = ("pose", "twist", "accel")


def test_three_parts_complete_only_with_every_part_of_one_stamp():
    p = StampPairer(PARTS, max_pending=4)
    assert p.offer("pose", 100, "p100") is None
    assert p.offer("twist", 100, "t100") is None
    assert p.offer("accel", 101, "a101") is None                  # other stamp
    assert p.offer("accel", 100, "a100") == (100, "p100", "t100", "a100")
    assert p.paired == 1 and p.discarded == {}                    # a101 may still complete
    # Arrival order does not matter; the payloads come back in the order of PARTS.
    assert p.offer("accel", 120, "a120") is None
    assert p.offer("twist", 120, "t120") is None
    assert p.offer("pose", 120, "p120") == (120, "p120", "t120", "a120")
    assert p.discarded == {"accel": 1}                            # a101 lost its chance
    assert [p.pending(k) for k in PARTS] == [0, 0, 0]


def test_three_parts_old_duplicate_and_flooded_parts_are_counted():
    p = StampPairer(PARTS, max_pending=2)
    p.offer("pose", 10, 1), p.offer("twist", 10, 1), p.offer("accel", 10, 1)
    assert p.offer("twist", 10, 2) is None                         # not after a complete set
    assert p.offer("pose", 5, 2) is None
    assert p.discarded == {"twist": 1, "pose": 1}
    assert p.offer("pose", 20, "x") is None
    assert p.offer("pose", 20, "y") is None                        # duplicate: newest kept
    assert p.discarded["pose"] == 2
    for s in (30, 40):                                             # flood: oldest goes
        p.offer("pose", s, s)
    assert p.pending("pose") == 2 and p.discarded["pose"] == 3
    assert p.offer("twist", 20, "t") is None and p.offer("accel", 20, "a") is None  # 20 gone
    assert p.offer("twist", 40, "t") is None
    assert p.offer("accel", 40, "a") == (40, 40, "t", "a")
    # pose 30, twist 20 and accel 20 were older than the set of 40.
    assert p.discarded == {"twist": 2, "pose": 4, "accel": 1} and p.paired == 2
    assert p.expire(1000) == 0


def test_parts_are_checked():
    with pytest.raises(ValueError, match="parts"):
        StampPairer(("pose",))
    with pytest.raises(ValueError, match="parts"):
        StampPairer(("pose", "pose"))
    with pytest.raises(ValueError, match="max_pending"):
        StampPairer(PARTS, max_pending=0)
    with pytest.raises(ValueError, match="part"):
        StampPairer(PARTS).offer("attitude", 1, None)
    assert SetpointPairer().parts == ("attitude", "thrust")
