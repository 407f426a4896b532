"""``mpc-landing bench plumbing`` runs and reports every figure (it prints CPU per event;
nothing here judges the figures: speed is measured by the command, not by tests)."""

import math

from mpc_landing.cli import bench_plumbing


def test_plumbing_measures_every_event_kind_against_a_peer_process(capfd):
    res = bench_plumbing.measure(window_s=0.5)
    # Events really happened in each window (a peer that never matched would give none).
    assert res["timer_ticks"] > 0 and res["received"] > 0 and res["published"] > 0
    for key in ("sleep_wake_us", "idle_spin_pct", "timer_tick_us", "receive_us",
                "publish_us", "composed_graph_floor_pct"):
        assert math.isfinite(res[key]), key
    bench_plumbing.print_table(res)
    out = capfd.readouterr().out
    assert "message received from a process" in out and "floor of the composed" in out
