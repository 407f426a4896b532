"""Nothing lost on Ctrl-C: subprocesses get SIGINT at chosen moments (marker files and log
lines say when, never a clock) and the outcomes are checked: the exit code, a cleanup that
ran with a valid context, a recorder's bag that opens (metadata.yaml, MCAP with summary,
counts that match), ``eval``'s partial JSON equal to what a full run gives for those
missions."""

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
import rclpy
from mcap.reader import make_reader
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import assert_clean_exits, default_sigint, private_context
from std_msgs.msg import Bool, Int32, String

from mpc_landing.io import bag
from mpc_landing.nodes.qos import latched_qos, pipeline_qos

HERE = pathlib.Path(__file__).parent
EXE = pathlib.Path(sys.prefix) / "bin" / "mpc-landing"


def _wait_for(cond, what, limit_s=60.0):
    """Poll ``cond()`` (a bound for a hung child, not a timing assertion)."""
    deadline = time.monotonic() + limit_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"never saw {what}")
        time.sleep(0.005)


def _probe(kind, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(HERE.parent) + os.pathsep + str(HERE))
    return subprocess.Popen([sys.executable, str(HERE / "sigint_probe.py"), kind, str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


# --- runtime.run_node ---------------------------------------------------------------------------


def test_sigint_while_a_1khz_timer_publishes_exits_0(tmp_path):
    """The RCLError race: rclpy's own handler invalidated the context under the publishing
    timer, which then raised RCLError and exited 1 (about 1 run in 6 here); now the signal
    is a request and the node is destroyed first. 16 moments of the timer's cycle."""
    for k, delay_s in enumerate([0.0, 0.001, 0.002, 0.003, 0.005, 0.008, 0.01, 0.015, 0.02,
                                 0.03, 0.04, 0.06, 0.09, 0.13, 0.2, 0.3]):
        d = tmp_path / str(k)
        d.mkdir()
        p = _probe("busy", d)
        _wait_for(lambda: (d / "spinning").exists() or p.poll() is not None, "spinning")
        time.sleep(delay_s)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, (delay_s, out)
        assert (d / "destroyed").exists() and "Traceback" not in out


def test_sigint_during_construction_exits_0(tmp_path):
    p = _probe("slow_init", tmp_path)
    _wait_for(lambda: (tmp_path / "in_init").exists(), "construction")
    p.send_signal(signal.SIGINT)
    (tmp_path / "go").write_text("")
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0, out
    assert (tmp_path / "destroyed").exists()          # built, then destroyed cleanly


@pytest.mark.parametrize("signals,code", [(1, 0), (2, 0), (3, 130)])
def test_sigint_during_destroy_lets_cleanup_finish_unless_repeated_three_times(tmp_path,
                                                                               signals, code):
    p = _probe("slow_destroy", tmp_path)
    _wait_for(lambda: (tmp_path / "spinning").exists(), "spinning")
    p.send_signal(signal.SIGINT)
    _wait_for(lambda: (tmp_path / "in_destroy").exists(), "destroy")
    for _ in range(signals - 1):
        p.send_signal(signal.SIGINT)
        time.sleep(0.05)                  # let each one be handled before the next
    (tmp_path / "go").write_text("")
    out, _ = p.communicate(timeout=60)
    assert p.returncode == code, out
    if code == 0:                         # the cleanup published with a valid context
        assert (tmp_path / "published_in_destroy").exists() and (tmp_path / "destroyed").exists()


def test_sigterm_is_a_clean_shutdown_too(tmp_path):
    p = _probe("busy", tmp_path)
    _wait_for(lambda: (tmp_path / "spinning").exists(), "spinning")
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0 and (tmp_path / "destroyed").exists(), out


def test_a_teardown_that_hangs_ends_the_process_with_3_and_names_the_stage(tmp_path):
    """A node whose destroy_node never returns (as a Fast DDS teardown deadlock does) must not
    wait for a SIGKILL: after its TEARDOWN_LIMIT_S (1 s in the probe) the watchdog prints
    the stage and every thread's stack and exits 3."""
    p = _probe("hung_destroy", tmp_path)
    _wait_for(lambda: (tmp_path / "spinning").exists(), "spinning")
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 3, out
    assert "teardown hung: destroy_node(sigint_probe) did not return within 1 s" in out
    assert "sigint_probe.py" in out and "in destroy_node" in out   # the stack of the hang
    assert not (tmp_path / "destroyed").exists()


def test_a_teardown_stuck_holding_the_interpreter_lock_is_ended_by_the_backstop(tmp_path):
    """The watchdog thread cannot run while one C call holds the lock; faulthandler's C-level
    timer still ends the process (exit 1) with the stack."""
    p = _probe("gil_destroy", tmp_path)
    _wait_for(lambda: (tmp_path / "spinning").exists(), "spinning")
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 1, out
    assert "Timeout (0:00:03)!" in out and "in destroy_node" in out


def test_sigusr1_prints_the_stacks_and_the_node_keeps_running(tmp_path):
    p = _probe("busy", tmp_path)
    _wait_for(lambda: (tmp_path / "ticked").exists(), "the first timer callback")
    p.send_signal(signal.SIGUSR1)
    time.sleep(0.5)
    assert p.poll() is None                       # a stack dump, not a stop
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0, out
    assert "Current thread" in out or "Thread 0x" in out
    assert "in spin" in out                       # the main thread was in the spin loop


# --- the recorder --------------------------------------------------------------------------------


class Publishers:
    """In-process publishers: ``probe/fast`` (Int32, pipeline QoS) at every spin, and a latched
    ``probe/quiet`` (String) that never publishes, plus a latched Bool published once."""

    def __init__(self, ctx):
        self.node = rclpy.create_node("shutdown_test_pub", context=ctx)
        self.fast = self.node.create_publisher(Int32, "probe/fast", pipeline_qos())
        self.quiet = self.node.create_publisher(String, "probe/quiet", latched_qos())
        self.flag = self.node.create_publisher(Bool, "probe/flag", latched_qos())
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.sent = 0
        self.flag.publish(Bool(data=True))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            self.sent += 1
            self.fast.publish(Int32(data=self.sent))
            self.ex.spin_once(timeout_sec=0.002)

    def close(self):
        self._stop.set()
        self._thread.join()
        self.ex.shutdown()
        self.node.destroy_node()


def _check_bag(folder: pathlib.Path):
    """The bag opens: metadata.yaml agrees with a finished MCAP (summary present)."""
    opened = bag.open_bag(folder)
    md = opened.metadata
    with open(folder / f"{folder.name}_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None   # finished MCAP
        assert summary.statistics.message_count == md.message_count
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert sum(1 for _ in bag.iter_messages(opened)) == md.message_count
    assert "rosbag2" in records and "mpc_landing.recorder" in records
    return md, records["mpc_landing.recorder"]


def _recorder_cmd(out):
    return [sys.executable, "-m", "mpc_landing.nodes.recorder", "--ros-args",
            "-p", f"out:={out}", "-p", "topics:=[probe/*]", "-p", "discovery_period_s:=0.05",
            "-p", "latched_topics:=[probe/quiet, probe/flag]"]


def _record_and_interrupt(out, pubs, after_messages: int | None, signals: int = 1):
    """Start a recorder, SIGINT it (``signals`` times) once it has subscribed and
    ``after_messages`` more were published (None: as soon as it logged its start, before
    any publisher exists); returns (exit code, log)."""
    p = subprocess.Popen(_recorder_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(p.stdout), daemon=True)
    reader.start()
    if after_messages is None:
        _wait_for(lambda: any("recording to" in ln for ln in lines), "the recorder")
    else:
        # The quiet topic's publisher QoS (what the bag lists) may come a discovery later.
        _wait_for(lambda: any("subscribed /probe/fast" in ln for ln in lines)
                  and any("subscribed /probe/quiet" in ln for ln in lines)
                  and any(("/probe/quiet" in ln and "1 publisher(s)" in ln) for ln in lines),
                  "the subscriptions")
        sent = pubs.sent
        _wait_for(lambda: pubs.sent >= sent + after_messages, f"{after_messages} messages")
    for _ in range(signals):
        p.send_signal(signal.SIGINT)
    p.wait(timeout=60)
    reader.join(timeout=10)
    return p.returncode, "".join(lines)


def _check_recording(out, log, latched_arrived=True):
    md, dropped = _check_bag(out)
    assert "dropped" in log and set(dropped) >= {"dropped.dropped_in_transport",
                                                 "dropped.dropped_before_clock"}
    quiet = md.topic("/probe/quiet")                     # never published: listed, with QoS
    assert quiet.message_count == 0
    assert [q.durability for q in quiet.offered_qos_profiles] == ["transient_local"]
    if latched_arrived:
        assert md.topic("/probe/flag").message_count == 1
    return md


def test_recorder_closes_a_valid_bag_on_sigint_before_any_publisher(tmp_path):
    code, log = _record_and_interrupt(tmp_path / "bag", None, None)
    assert code == 0, log
    md, _ = _check_bag(tmp_path / "bag")
    assert md.message_count == 0 and "dropped 0" in log


@pytest.mark.parametrize("signals", [1, 2])
def test_recorder_closes_a_valid_bag_on_sigint_while_recording(tmp_path, signals):
    """Six moments of a 500 Hz stream (once with a second SIGINT right behind the first)."""
    with private_context() as ctx:
        pubs = Publishers(ctx)
        try:
            for n in ((0, 1, 30, 200, 600, 1500) if signals == 1 else (0, 300)):
                out = tmp_path / f"bag{n}"
                code, log = _record_and_interrupt(out, pubs, n, signals)
                assert code == 0, log
                md = _check_recording(out, log, latched_arrived=n >= 200)
                # A message still in flight when SIGINT comes is not taken (the spin loop
                # ends at the request): seen in CI with n = 1 (0 recorded, the bag valid).
                # From 30 on, some were certainly taken before.
                assert md.topic("/probe/fast").message_count >= (1 if n >= 30 else 0)
        finally:
            pubs.close()


def test_record_cli_closes_a_valid_bag_on_sigint(tmp_path):
    out = tmp_path / "cli"
    with private_context() as ctx:
        pubs = Publishers(ctx)
        p = subprocess.Popen([str(EXE), "record", "--out", str(out), "--topic", "probe/*"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            _wait_for(lambda: (out / "cli_0.mcap").exists(), "the bag")
            sent = pubs.sent
            _wait_for(lambda: pubs.sent > sent + 1000, "1000 messages")
            p.send_signal(signal.SIGINT)
            log, _ = p.communicate(timeout=60)
        finally:
            pubs.close()
    assert p.returncode == 0, log
    md, _ = _check_bag(out)
    assert md.topic("/probe/fast").message_count > 0
    assert f"{out}: {md.message_count} messages" in log and "dropped" in log


# --- eval -------------------------------------------------------------------------------------------


def _eval_until(tmp_path, finished_before_sigint: int, seeds: int = 12):
    """``mpc-landing eval`` interrupted once its progress bar shows that many finished."""
    js = tmp_path / f"e{finished_before_sigint}.json"
    p = subprocess.Popen([str(EXE), "eval", "--scenario", "default", "--seeds", str(seeds),
                          "--jobs", "2", "--json", str(js), "--out", str(tmp_path / "out")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: p.stderr.read(1), "")),
                              daemon=True)
    reader.start()
    def shown():        # tqdm redraws at most every 0.1 s: it may skip a count
        counts = [int(k) for k in re.findall(rf"(\d+)/{seeds} ", "".join(err))]
        return counts and max(counts) >= finished_before_sigint

    _wait_for(shown, "the progress bar", limit_s=300.0)
    p.send_signal(signal.SIGINT)
    out = p.stdout.read()
    p.wait(timeout=120)
    reader.join(timeout=10)
    return p.returncode, out, js


@pytest.mark.parametrize("finished", [0, 2])
def test_eval_writes_the_missions_finished_so_far_marked_partial(tmp_path, finished):
    code, out, js = _eval_until(tmp_path, finished)
    assert code == 130, out
    data = json.loads(js.read_text())
    assert data["partial"] is True and data["missions_planned"] == 12
    missions = data["missions"]
    assert data["missions_finished"] == len(missions) >= finished
    assert len(missions) < 12 and f"PARTIAL (interrupted): {len(missions)} of 12" in out
    if missions:
        assert data["scenarios"]["default"]["runs"] == len(missions)
        # Each finished mission is exactly what an uninterrupted run gives for its seed.
        from mpc_landing.core.evaluation.batch import run_batch
        seeds = sorted(m["seed"] for m in missions)
        full = {r["seed"]: r for r in run_batch(["default"], max(seeds) + 1, jobs=1)}
        for m in missions:
            m = {k: v for k, v in m.items() if k != "transitions"}
            assert m == json.loads(json.dumps(full[m["seed"]])), m["seed"]
        # ... and the runs file kept them, so --resume has only the rest to fly.
        runs = (tmp_path / "out" / "runs.jsonl").read_text().splitlines()
        assert len(runs) == 1 + len(missions)


def test_recorder_counts_the_messages_lost_before_it_took_them(tmp_path):
    """Depth 1 and 49 messages published while the recorder does not spin: it takes the
    last one, and the gap in the publication sequence numbers is counted: recorded +
    dropped = published, exactly."""
    from rclpy.parameter import Parameter
    from ros_helpers import spin_until, spinning

    from mpc_landing.nodes.recorder import Recorder

    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=[
            Parameter("out", value=str(tmp_path / "lossy")), Parameter("depth", value=1),
            Parameter("topics", value=["probe/fast:std_msgs/msg/Int32"])])
        node = rclpy.create_node("lossy_pub", context=ctx)
        pub = node.create_publisher(Int32, "probe/fast", pipeline_qos())
        with spinning(ctx, rec, node) as ex:
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0)
            rec._discover()                              # the offer (one publisher) is known
            pub.publish(Int32(data=1))
            assert spin_until(ex, lambda: rec.writer.message_count == 1, 10.0)
            for k in range(2, 51):
                pub.publish(Int32(data=k))
            assert spin_until(ex, lambda: rec.writer.message_count >= 2
                              and rec._seq.get("/probe/fast") == 50, 10.0)
            md = rec.close()
    dropped = rec.dropped["dropped_in_transport"]
    assert dropped > 0 and md.topic("/probe/fast").message_count + dropped == 50


# --- mpc-landing run --record ------------------------------------------------------------------


def test_ctrl_c_in_run_record_stops_every_node_with_0_and_keeps_the_bag(tmp_path):
    """Ctrl-C to the orchestrator mid-flight: SIGINT to every node, each exits 0, the
    recorder's bag opens with the flight so far."""
    out = tmp_path / "run"
    p = subprocess.Popen([str(EXE), "run", "--record", str(out), "--time-limit", "150"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         preexec_fn=default_sigint)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(p.stdout), daemon=True)
    reader.start()
    # In flight, and the recorder has guidance/mode's first message (discovery between
    # processes takes its time: CI runs interrupted before the recorder had found the topic,
    # and once after it had subscribed but before the latched sample came, and the bag held
    # no mode). Conditions on the logs, never a time.
    _wait_for(lambda: (any("-> PATROL" in ln for ln in lines)
                       and any("first message on /guidance/mode" in ln for ln in lines))
              or p.poll() is not None, "the flight", limit_s=150.0)
    p.send_signal(signal.SIGINT)
    p.wait(timeout=120)
    reader.join(timeout=10)
    log = "".join(lines)
    assert p.returncode == 130, log[-3000:]
    assert "[orchestrator] interrupted; exit codes: " in log
    summary = [ln for ln in lines if "exit codes:" in ln][-1]
    assert_clean_exits(log, ("sim_plant", "mocap_bridge", "target_estimator", "guidance",
                             "mpc_controller", "recorder"), summary)
    md, _ = _check_bag(out)
    # guidance/mode is latched with depth 1: a recorder that discovers it after a switch
    # gets the current mode only (seen: 1 when it joined after TAKEOFF -> PATROL), so at
    # least the mode of the moment is in the bag; the flight itself is the setpoints.
    assert md.topic("/guidance/mode").message_count >= 1
    assert md.topic("/mpc/attitude_setpoint").message_count > 100


def test_assert_clean_exits_tolerates_only_a_reported_teardown_hang():
    log = "[guidance] teardown hung: rclpy shutdown did not return within 4 s; exiting 3.\n"
    line = "[orchestrator] mission ended; exit codes: sim_plant=0, guidance=3"
    with pytest.warns(UserWarning, match="guidance.*teardown hung"):
        assert_clean_exits(log + line, ("sim_plant", "guidance"))
    for bad in ("guidance=-9", "guidance=1", "guidance=130"):
        with pytest.raises(AssertionError, match="guidance exited"):
            assert_clean_exits(log + line.replace("guidance=3", bad), ("sim_plant", "guidance"))
    with pytest.raises(AssertionError, match="guidance exited 3"):   # 3 without the report
        assert_clean_exits(line, ("sim_plant", "guidance"))
    with pytest.raises(AssertionError, match="px4_bridge missing"):
        assert_clean_exits(line, ("px4_bridge",))
    # 1 with faulthandler's backstop (a hang holding the interpreter lock): a warning; 1
    # with a traceback, or without the backstop's line, fails with the node's own lines.
    one = line.replace("guidance=3", "guidance=1")
    stack = "[guidance] Timeout (0:00:06)!\n[guidance] Thread 0x7f (most recent call first):\n"
    with pytest.warns(UserWarning, match="guidance: teardown ended by the faulthandler"):
        assert_clean_exits(stack + one, ("sim_plant", "guidance"))
    trace = "[guidance] Traceback (most recent call last):\n[guidance] RuntimeError: boom\n"
    with pytest.raises(AssertionError, match="(?s)guidance exited 1.*RuntimeError: boom"):
        assert_clean_exits(stack + trace + one, ("sim_plant", "guidance"))
    with pytest.raises(AssertionError, match="guidance exited 1"):
        assert_clean_exits(one, ("sim_plant", "guidance"))


def test_a_node_refuses_unknown_arguments_and_a_bad_executor():
    """Nothing silently ignored: a node's own arguments are --executor only."""
    for argv, msg in ((["--executor", "multi"], "--executor 'multi': expected one of"),
                      (["--rate", "50"], "unknown argument '--rate'")):
        out = subprocess.run([sys.executable, "-m", "mpc_landing.nodes.guidance", *argv,
                              "--ros-args", "-r", "__ns:=/argcheck"],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, out.stderr
        assert msg in out.stderr


@pytest.mark.parametrize("kind", ["events", "single"])
def test_sigint_exits_0_on_either_executor(tmp_path, kind):
    env = dict(os.environ, PYTHONPATH=str(HERE.parent) + os.pathsep + str(HERE))
    p = subprocess.Popen([sys.executable, str(HERE / "sigint_probe.py"), "busy", str(tmp_path),
                          kind], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=env)
    _wait_for(lambda: (tmp_path / "spinning").exists() or p.poll() is not None, "spinning")
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0 and (tmp_path / "destroyed").exists(), out
    assert f"executor {kind}" in out


def test_settle_garbage_collector_freezes_what_start_up_left():
    import gc

    from mpc_landing.nodes.runtime import settle_garbage_collector

    junk = [[i] for i in range(10_000)]           # start-up objects that survive
    try:
        took = settle_garbage_collector()
        assert took >= 0.0
        assert gc.get_freeze_count() >= len(junk)   # frozen: never scanned again
        assert gc.get_count()[0] < 50               # the young generation starts empty
    finally:
        gc.unfreeze()
