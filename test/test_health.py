"""Diagnostics levels (core.flight.health), ROS-free: what OK, WARN and ERROR mean."""

from mpc_landing.core.flight.health import Health, Level, pick, prefixed, since_note


def test_a_grown_counter_warns_once_then_ok():
    h = Health()
    assert h.level({"skipped_stale": 0}) == (Level.OK, {})
    assert h.level({"skipped_stale": 3}) == (Level.WARN, {"skipped_stale": 3})
    assert h.level({"skipped_stale": 3}) == (Level.OK, {})          # nothing new since
    assert h.level({"skipped_stale": 5}) == (Level.WARN, {"skipped_stale": 2})


def test_a_counter_appearing_later_counts_from_zero():
    h = Health()
    assert h.level({}) == (Level.OK, {})
    assert h.level({"rejected.nan": 1}) == (Level.WARN, {"rejected.nan": 1})
    assert h.level({"rejected.nan": 1, "rejected.future": 0}) == (Level.OK, {})


def test_failed_is_error_and_degraded_is_warn_whatever_the_counters():
    h = Health()
    assert h.level({"a": 0}, failed=True)[0] is Level.ERROR
    assert h.level({"a": 0}, degraded=True)[0] is Level.WARN
    assert h.level({"a": 1}, failed=True, degraded=True) == (Level.ERROR, {"a": 1})
    assert h.level({"a": 1})[0] is Level.OK       # the growth was seen by the ERROR report


def test_levels_are_diagnostic_msgs_numbers_and_helpers():
    assert [int(v) for v in (Level.OK, Level.WARN, Level.ERROR, Level.STALE)] == [0, 1, 2, 3]
    assert prefixed("count", {"b": 2, "a": 1}) == {"count.a": 1, "count.b": 2}
    assert list(prefixed("count", {"b": 2, "a": 1})) == ["count.a", "count.b"]
    assert pick({"a": 4}, ("a", "b")) == {"a": 4, "b": 0}
    assert since_note({}) == ""
    assert since_note({"b": 1, "a": 2}) == "; since last report: a +2, b +1"
