"""Bags: schemas from the installed .msg files, rosbag2 metadata.yaml v9, a recording made in
a private context on sim time (the test's /clock: log times are exact) read back with the mcap
libraries, replay order, pacing and /clock, and clear errors for a missing or corrupt bag."""

import math
import pathlib
import shutil
import sys
import time

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_helpers import SIM_TIME, SimClock, private_context, spin_ready, spin_until, spinning
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool

from mpc_landing.cli.main import build_parser
from mpc_landing.cli.main import main as cli_main
from mpc_landing.io import bag
from mpc_landing.nodes.params import StartupError
from mpc_landing.nodes.qos import latched_qos, pipeline_qos, sensor_qos
from mpc_landing.nodes.recorder import Recorder
from mpc_landing.nodes.replayer import Replayer

N_POSE, POSE_DT_S = 20, 0.02          # 20 poses 20 ms apart: a 0.38 s recording
ARM_EVERY = 5                          # guidance/arm (latched) with every 5th pose
N_ARM = N_POSE // ARM_EVERY
SHARE = pathlib.Path(sys.prefix) / "share"


def _pose(k: int) -> PoseStamped:
    m = PoseStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = 100 + k, 1000 * k
    m.header.frame_id = "map"
    m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.1 * k, -0.05 * k, 1.0 + k / 3.0
    half = 0.05 * k                    # yaw 0.1 k rad about z: a unit quaternion
    m.pose.orientation.z, m.pose.orientation.w = math.sin(half), math.cos(half)
    return m


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Record N_POSE poses and N_ARM arm flags published in-process, one per POSE_DT_S step of
    the test's sim time, then close the bag."""
    out = tmp_path_factory.mktemp("bags") / "flight"
    sent = {"/uav/pose": [], "/guidance/arm": []}      # (sim time when sent [ns], message)
    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=SIM_TIME + [
            Parameter("out", value=str(out)),
            Parameter("topics", value=["uav/pose", "guidance/*"]),
            Parameter("discovery_period_s", value=0.05)])
        helper = rclpy.create_node("bag_test_publisher", context=ctx)
        pub_pose = helper.create_publisher(PoseStamped, "uav/pose", pipeline_qos())
        pub_arm = helper.create_publisher(Bool, "guidance/arm", latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(rec)
        ex.add_node(helper)
        try:
            assert spin_until(ex, lambda: pub_pose.get_subscription_count() > 0
                              and pub_arm.get_subscription_count() > 0)
            clock = SimClock(ex, helper, [rec])
            for k in range(N_POSE):
                if k:
                    clock.step(POSE_DT_S)                  # the recorder's clock reads t_k
                msg = _pose(k)
                sent["/uav/pose"].append((clock.t_ns, msg))
                pub_pose.publish(msg)
                if k % ARM_EVERY == 0:
                    flag = Bool(data=(k // ARM_EVERY) % 2 == 0)
                    sent["/guidance/arm"].append((clock.t_ns, flag))
                    pub_arm.publish(flag)
                spin_ready(ex)
            assert not rec.counts["dropped_before_clock"]
            subscribed = rec.subscribed
            md = rec.close()
            assert md.message_count == N_POSE + N_ARM     # the writer thread wrote them all
            assert sum(rec.dropped.values()) == 0
        finally:
            ex.shutdown()
            rec.destroy_node()
            helper.destroy_node()
    return {"out": out, "sent": sent, "metadata": md, "subscribed": subscribed}


def _read_mcap(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        messages = list(reader.iter_decoded_messages())
    return header, summary, messages


def test_recorder_writes_off_the_callback_and_counts_a_full_queue(tmp_path):
    """The callback only enqueues: with the writer thread stuck in a write (a stalled disk)
    the executor keeps taking messages; what exceeds queue_size is dropped and counted, and
    the rest is in the bag once the disk comes back."""
    import threading

    out = tmp_path / "stalled"
    n_sent, queue_size = 30, 10
    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=SIM_TIME + [
            Parameter("out", value=str(out)), Parameter("topics", value=["uav/pose"]),
            Parameter("queue_size", value=queue_size), Parameter("flush_period_s", value=0.0),
            Parameter("discovery_period_s", value=0.05)])
        disk = threading.Event()
        real_write = rec.writer.write

        def stalled_write(*a, **k):
            disk.wait(60.0)
            return real_write(*a, **k)

        rec.writer.write = stalled_write
        helper = rclpy.create_node("bag_test_stall_pub", context=ctx)
        pub = helper.create_publisher(PoseStamped, "uav/pose", pipeline_qos())
        with spinning(ctx, rec, helper) as ex:
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
            clock = SimClock(ex, helper, [rec])
            for k in range(n_sent):
                clock.step(POSE_DT_S)
                pub.publish(_pose(k))
                spin_ready(ex)
            assert spin_until(ex, lambda: rec.counts["dropped_queue_full"]
                              + len(rec._queue) + 1 >= n_sent)
            dropped = rec.counts["dropped_queue_full"]
            disk.set()
            md = rec.close()
    # One message in the stalled write plus a full queue went to the bag; the rest counted.
    assert md.message_count + dropped == n_sent
    assert md.message_count in (queue_size, queue_size + 1)
    assert rec.dropped["dropped_queue_full"] == dropped and rec.dropped["write_failed"] == 0
    assert md.topic("/uav/pose").message_count == md.message_count


# --- (a) the MCAP file -------------------------------------------------------------------


def test_mcap_decodes_to_the_values_sent_with_the_ros2_profile(recorded):
    assert recorded["subscribed"] == {"/uav/pose": "geometry_msgs/msg/PoseStamped",
                                      "/guidance/arm": "std_msgs/msg/Bool"}
    header, summary, messages = _read_mcap(recorded["out"] / "flight_0.mcap")
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {s.name for s in summary.schemas.values()} == {"geometry_msgs/msg/PoseStamped",
                                                          "std_msgs/msg/Bool"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    by_topic = {}
    for schema, channel, message, decoded in messages:
        by_topic.setdefault(channel.topic, []).append((message, decoded))
    poses = by_topic["/uav/pose"]
    assert len(poses) == N_POSE
    for (sent_ns, sent), (message, got) in zip(recorded["sent"]["/uav/pose"], poses):
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (sent.header.stamp.sec,
                                                                    sent.header.stamp.nanosec)
        assert got.header.frame_id == "map"
        p, q = got.pose.position, got.pose.orientation
        assert (p.x, p.y, p.z) == (sent.pose.position.x, sent.pose.position.y, sent.pose.position.z)
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, sent.pose.orientation.z, sent.pose.orientation.w)
        # Log time = receive time on the node clock: the sim time it was sent at.
        assert message.log_time == sent_ns
    arms = [decoded.data for _, decoded in by_topic["/guidance/arm"]]
    assert arms == [m.data for _, m in recorded["sent"]["/guidance/arm"]] == [True, False] * 2
    # Channel metadata as rosbag2 writes it: the publishers' QoS as a YAML string.
    qos = {c.topic: bag.qos_profiles_from_yaml(c.metadata["offered_qos_profiles"])
           for c in summary.channels.values()}
    assert [(p.reliability, p.durability) for p in qos["/uav/pose"]] == [("reliable", "volatile")]
    assert [(p.reliability, p.durability) for p in qos["/guidance/arm"]] == [
        ("reliable", "transient_local")]
    assert all(c.metadata["topic_type_hash"].startswith("RIHS01_")
               for c in summary.channels.values())


def test_schema_is_the_msg_text_with_dependencies_in_rosbag2_order(recorded):
    _, summary, _ = _read_mcap(recorded["out"] / "flight_0.mcap")
    schema = next(s for s in summary.schemas.values() if s.name == "geometry_msgs/msg/PoseStamped")
    text = schema.data.decode()
    # Hand-derived: PoseStamped's deps sorted {geometry_msgs/Pose, std_msgs/Header}, depth
    # first: Pose -> Point, Quaternion; Header -> builtin_interfaces/Time.
    order = [("geometry_msgs", "PoseStamped"), ("geometry_msgs", "Pose"),
             ("geometry_msgs", "Point"), ("geometry_msgs", "Quaternion"),
             ("std_msgs", "Header"), ("builtin_interfaces", "Time")]
    parts = text.split("\n" + "=" * 80 + "\n")
    assert len(parts) == len(order)
    for i, ((pkg, name), part) in enumerate(zip(order, parts)):
        body = (SHARE / pkg / "msg" / f"{name}.msg").read_text()
        assert part == (body if i == 0 else f"MSG: {pkg}/{name}\n{body}")
    bool_schema = next(s for s in summary.schemas.values() if s.name == "std_msgs/msg/Bool")
    assert bool_schema.data.decode() == (SHARE / "std_msgs" / "msg" / "Bool.msg").read_text()


def test_qos_string_is_byte_for_byte_rosbag2s():
    # `mcap list channels` of a bag recorded by ros2 bag (rosbag2, 2025): /chatter's metadata.
    rosbag2 = ("- history: keep_last\n  depth: 7\n  reliability: reliable\n  durability: volatile\n"
               "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n"
               "    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n"
               "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
               "  avoid_ros_namespace_conventions: false")
    assert bag.qos_profiles_to_yaml_string([bag.QosProfile(depth=7)]) == rosbag2
    assert bag.qos_profiles_from_yaml(rosbag2) == (bag.QosProfile(depth=7),)


# --- (b) metadata.yaml --------------------------------------------------------------------


def test_metadata_yaml_matches_the_mcap(recorded):
    out = recorded["out"]
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    _, summary, _ = _read_mcap(out / "flight_0.mcap")
    st = summary.statistics
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["flight_0.mcap"]
    assert info["message_count"] == st.message_count == N_POSE + N_ARM
    assert info["starting_time"]["nanoseconds_since_epoch"] == st.message_start_time
    assert info["duration"]["nanoseconds"] == st.message_end_time - st.message_start_time
    # 19 pose periods of 20 ms of sim time.
    assert info["duration"]["nanoseconds"] == round((N_POSE - 1) * POSE_DT_S * 1e9)
    assert info["files"] == [{"path": "flight_0.mcap",
                              "starting_time": info["starting_time"],
                              "duration": info["duration"], "message_count": st.message_count}]
    counts = {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()}
    types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == set(counts) == {"/uav/pose", "/guidance/arm"}
    for name, t in topics.items():
        assert t["message_count"] == counts[name]
        assert t["topic_metadata"]["type"] == types[name]
        assert t["topic_metadata"]["serialization_format"] == "cdr"
        assert t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        # Version 9: the offered profiles are a YAML sequence, policies by name.
        (offer,) = t["topic_metadata"]["offered_qos_profiles"]
        assert offer["reliability"] == "reliable"
        assert offer["durability"] == ("transient_local" if name == "/guidance/arm" else "volatile")
    assert bag.read_metadata(out) == recorded["metadata"]


def test_bag_info_prints_what_ros2_bag_info_would(recorded, capsys):
    assert cli_main(["bag-info", str(recorded["out"])]) == 0
    out = capsys.readouterr().out
    assert "Files:             flight_0.mcap" in out
    assert "Storage id:        mcap" in out and "ROS Distro:        jazzy" in out
    assert f"Messages:          {N_POSE + N_ARM}" in out
    assert (f"Topic: /uav/pose | Type: geometry_msgs/msg/PoseStamped | Count: {N_POSE} | "
            "Serialization Format: cdr") in out
    assert f"Topic: /guidance/arm | Type: std_msgs/msg/Bool | Count: {N_ARM} |" in out
    md = recorded["metadata"]
    assert f"Duration:          {md.duration_ns // 10**9}.{md.duration_ns % 10**9:09d}s" in out
    assert f"({md.starting_time_ns // 10**9}.{md.starting_time_ns % 10**9:09d})" in out
    assert "warning" not in out
    # A bare .mcap gives the same counts from its summary.
    assert cli_main(["bag-info", str(recorded["out"] / "flight_0.mcap")]) == 0
    assert f"Count: {N_POSE} |" in capsys.readouterr().out


def test_metadata_round_trip_and_pre_9_form():
    qos = bag.QosProfile(history="unknown", depth=0, durability="transient_local")
    md = bag.BagMetadata(starting_time_ns=1_700_000_000_123_456_789, duration_ns=2_500_000_000,
                         message_count=3, topics=(bag.TopicInfo("/guidance/mode",
                                                                "std_msgs/msg/String",
                                                                offered_qos_profiles=(qos,),
                                                                message_count=3),),
                         relative_file_paths=("b_0.mcap",),
                         files=(bag.FileInfo("b_0.mcap", 1_700_000_000_123_456_789,
                                             2_500_000_000, 3),))
    data = yaml.safe_load(md.to_yaml())
    assert bag.BagMetadata.from_dict(data["rosbag2_bagfile_information"]) == md
    # Version 8 (Iron): integer policies inside a YAML string.
    v8 = data["rosbag2_bagfile_information"]
    v8["version"] = 8
    v8["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"] = (
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 0\n"
        "    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n"
        "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false")
    (p,) = bag.BagMetadata.from_dict(v8).topics[0].offered_qos_profiles
    assert (p.history, p.reliability, p.durability, p.liveliness) == (
        "unknown", "reliable", "transient_local", "automatic")
    assert p.deadline_ns == 0


def test_recording_and_playback_qos_follow_the_offers():
    rel, be = bag.QosProfile(), bag.QosProfile(reliability="best_effort")
    latched = bag.QosProfile(history="unknown", depth=0, durability="transient_local")
    assert bag.recording_qos([rel, be]).reliability == "best_effort"
    assert bag.recording_qos([rel]).reliability == "reliable"
    assert bag.recording_qos([latched]).durability == "transient_local"
    assert bag.recording_qos([latched, rel]).durability == "volatile"
    assert bag.recording_qos([], latched=True).durability == "transient_local"
    assert bag.qos_incompatible(bag.recording_qos([]), [be])
    assert not bag.qos_incompatible(bag.recording_qos([be]), [be, rel])
    assert bag.qos_incompatible(bag.recording_qos([], latched=True), [rel])
    p = bag.playback_qos([latched])
    assert (p.history, p.depth, p.durability) == ("keep_last", 1, "transient_local")
    assert bag.playback_qos([rel, be]) == bag.QosProfile(depth=10)


def test_playback_clock_scales_log_time():
    pc = bag.PlaybackClock(start_wall_s=10.0, start_log_ns=5_000_000_000, rate=2.0)
    assert pc.due_s(5_000_000_000) == 10.0
    assert pc.due_s(6_000_000_000) == pytest.approx(10.5)
    assert pc.bag_time_ns(10.5) == 6_000_000_000
    with pytest.raises(ValueError, match="rate"):
        bag.PlaybackClock(0.0, 0, rate=0.0)


def test_topic_specs():
    specs = bag.parse_topic_specs(["uav/pose", "mpc/*", "/clock:rosgraph_msgs/msg/Clock"], "/")
    assert [s.pattern for s in specs] == ["/uav/pose", "/mpc/*", "/clock"]
    assert specs[1].matches("/mpc/attitude_setpoint") and not specs[1].matches("/uav/pose")
    assert specs[2].type == "rosgraph_msgs/msg/Clock" and not specs[2].is_pattern
    assert bag.parse_topic_specs(["guidance/*"], "/rig")[0].matches("/rig/guidance/reference/pose")
    with pytest.raises(ValueError, match="pkg/msg/Name"):
        bag.parse_topic_specs(["uav/pose:PoseStamped"])


# --- (c) replay ----------------------------------------------------------------------------


def test_replay_at_rate_2_keeps_the_timing_and_publishes_clock(recorded):
    out, md = recorded["out"], recorded["metadata"]
    stored = {}
    for m in bag.iter_messages(bag.open_bag(out)):
        stored.setdefault(m.topic, []).append(m)
    got = {"/uav/pose": [], "/guidance/arm": [], "/clock": []}     # (steady time [s], data)
    with private_context() as ctx:
        node = Replayer(context=ctx, parameter_overrides=[
            Parameter("bag", value=str(out)), Parameter("rate", value=2.0),
            Parameter("clock", value=True), Parameter("start_paused", value=True)])
        sink = rclpy.create_node("bag_test_sink", context=ctx)
        deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls, qos in (("/uav/pose", PoseStamped, deep), ("/guidance/arm", Bool, latched_qos()),
                                ("/clock", ClockMsg, deep)):
            sink.create_subscription(cls, topic, lambda data, t=topic: got[t].append(
                (time.monotonic(), data)), qos, raw=True)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(sink)
        try:
            pubs = list(node._pubs.values()) + [node._pub_clock]
            assert spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in pubs))
            resumed = time.monotonic()                  # playback starts after this [s, steady]
            node.resume()
            assert spin_until(ex, lambda: node.done and len(got["/uav/pose"]) == N_POSE
                              and len(got["/guidance/arm"]) == N_ARM, step_s=0.001)
            spin_ready(ex)                                   # the last /clock taken too
        finally:
            ex.shutdown()
            node.destroy_node()
            sink.destroy_node()
    # Every message, byte for byte as recorded.
    for topic in ("/uav/pose", "/guidance/arm"):
        assert [d for _, d in got[topic]] == [m.data for m in stored[topic]]
    # Paced at rate 2: no message goes out before its log time / rate after the start. Only
    # this one-sided bound is asserted: a busy machine may publish late, never early (how
    # late is the machine's business, not the replayer's).
    start_log = md.starting_time_ns
    for topic in ("/uav/pose", "/guidance/arm"):
        for (t_recv, _), m in zip(got[topic], stored[topic]):
            assert t_recv - resumed >= (m.log_time_ns - start_log) * 1e-9 / 2.0 - 0.001
    # /clock: the bag's log time, never backwards, within the bag, at every message's time.
    ns = [c.clock.sec * 10**9 + c.clock.nanosec
          for c in (deserialize_message(d, ClockMsg) for _, d in got["/clock"])]
    assert ns == sorted(ns) and len(set(ns)) == len(ns)
    assert md.starting_time_ns <= ns[0] and ns[-1] <= md.end_time_ns
    assert {m.log_time_ns for ms in stored.values() for m in ms} <= set(ns)
    assert node.counts["/uav/pose"] == N_POSE and node.passes == 1


def test_replay_loops_a_filtered_topic(recorded):
    got = []
    with private_context() as ctx:
        node = Replayer(context=ctx, parameter_overrides=[
            Parameter("bag", value=str(recorded["out"])), Parameter("topics", value=["uav/pose"]),
            Parameter("rate", value=4.0), Parameter("loop", value=True),
            Parameter("start_paused", value=True)])
        sink = rclpy.create_node("bag_test_loop_sink", context=ctx)
        sink.create_subscription(PoseStamped, "uav/pose", got.append, 100)
        sink.create_subscription(Bool, "guidance/arm", got.append, latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(sink)
        try:
            assert node.topics == ("/uav/pose",) and node._pub_clock is None
            assert spin_until(ex, lambda: node._pubs["/uav/pose"].get_subscription_count() > 0)
            node.resume()
            assert spin_until(ex, lambda: len(got) >= N_POSE + 5, step_s=0.002)
            assert node.passes >= 2 and not node.done
        finally:
            ex.shutdown()
            node.destroy_node()
            sink.destroy_node()
    assert all(isinstance(m, PoseStamped) for m in got)
    assert [m.pose.position.x for m in got[:N_POSE + 5]] == [
        _pose(k % N_POSE).pose.position.x for k in range(N_POSE + 5)]


def test_replay_of_a_topic_not_in_the_bag_refuses_naming_it(recorded):
    with private_context() as ctx:
        with pytest.raises(StartupError, match="/mocap/pose not in the bag"):
            Replayer(context=ctx, parameter_overrides=[
                Parameter("bag", value=str(recorded["out"])),
                Parameter("topics", value=["mocap/pose"])])


# --- (d) errors ----------------------------------------------------------------------------


def test_missing_bag_is_a_clear_error(tmp_path, capsys):
    missing = tmp_path / "no_such_bag"
    with pytest.raises(bag.BagError, match="no_such_bag: no such bag"):
        bag.open_bag(missing)
    assert cli_main(["bag-info", str(missing)]) == 2
    assert cli_main(["replay", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.count(f"{missing}: no such bag") == 2 and "Traceback" not in err
    (tmp_path / "empty").mkdir()
    with pytest.raises(bag.BagError, match=r"empty/metadata.yaml: no such file"):
        bag.open_bag(tmp_path / "empty")


@pytest.mark.parametrize("edit,message", [
    (lambda text: text[: len(text) // 2] + "\n  files: [ {\n", r"metadata.yaml: not valid YAML"),
    (lambda text: text.replace("  duration:\n    nanoseconds:", "  span:\n    nanoseconds:"),
     r"metadata.yaml: missing 'rosbag2_bagfile_information.duration'"),
    (lambda text: text.replace("flight_0.mcap", "gone_0.mcap"),
     r"gone_0.mcap: listed in .*metadata.yaml but missing"),
    (lambda text: "just: a mapping\n", r"metadata.yaml: missing 'rosbag2_bagfile_information'"),
])
def test_corrupt_metadata_is_a_clear_error_naming_the_file(recorded, tmp_path, capsys, edit,
                                                           message):
    copy = tmp_path / "flight"
    shutil.copytree(recorded["out"], copy)
    path = copy / "metadata.yaml"
    path.write_text(edit(path.read_text()))
    with pytest.raises(bag.BagError, match=message):
        bag.open_bag(copy)
    assert cli_main(["bag-info", str(copy)]) == 2
    assert str(copy) in capsys.readouterr().err


def test_typed_topic_is_subscribed_at_once_and_again_for_best_effort_publishers(tmp_path):
    """'topic:type' subscribes before any publisher (reliable); a best-effort publisher
    (a mocap driver's sensor QoS) appearing later is matched by subscribing again."""
    out = tmp_path / "mocap"
    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=[
            Parameter("out", value=str(out)),
            Parameter("topics", value=["mocap/pose:geometry_msgs/msg/PoseStamped"]),
            Parameter("discovery_period_s", value=0.05)])
        helper = rclpy.create_node("bag_test_mocap", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(rec)
        ex.add_node(helper)
        try:
            assert rec.subscribed == {"/mocap/pose": "geometry_msgs/msg/PoseStamped"}
            assert rec._subs["/mocap/pose"][2].reliability == "reliable"
            pub = helper.create_publisher(PoseStamped, "mocap/pose", sensor_qos())
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
            assert rec._subs["/mocap/pose"][2].reliability == "best_effort"
            assert spin_until(ex, lambda: rec.writer.message_count >= 3,
                              between=lambda: pub.publish(_pose(7)))
            md = rec.close()
        finally:
            ex.shutdown()
            rec.destroy_node()
            helper.destroy_node()
    assert md.topic("/mocap/pose").message_count >= 3
    assert md.topic("/mocap/pose").offered_qos_profiles[0].reliability == "best_effort"


def _latched_before_clock(out, start_clock: bool):
    """A latched flag published before the first /clock (the recorder holds it), then the
    bag's metadata and the dropped counts after close, with or without sim time started."""
    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=SIM_TIME + [
            Parameter("out", value=str(out)),
            Parameter("topics", value=["guidance/arm:std_msgs/msg/Bool"]),
            Parameter("discovery_period_s", value=0.05)])
        helper = rclpy.create_node("bag_test_early_latch", context=ctx)
        pub = helper.create_publisher(Bool, "guidance/arm", latched_qos())
        with spinning(ctx, rec, helper) as ex:
            pub.publish(Bool(data=True))              # before any /clock: sim time reads 0
            assert spin_until(ex, lambda: len(rec._before_clock) == 1)
            if start_clock:
                SimClock(ex, helper, [rec], start_s=42.0)
                # Released by the discovery timer, with no other message to carry it.
                assert spin_until(ex, lambda: rec.writer.message_count == 1)
                assert not rec._before_clock
            md = rec.close()
    return md, rec.dropped


def test_a_latched_message_before_the_first_clock_is_held_and_logged_at_its_first_reading(
        tmp_path):
    """A transient-local sample is sent once, and may match before /clock does (seen in CI:
    the run's bag held no /guidance/mode). Held, then logged at the first clock reading."""
    md, dropped = _latched_before_clock(tmp_path / "early", start_clock=True)
    assert md.topic("/guidance/arm").message_count == 1
    assert dropped["dropped_before_clock"] == 0
    with open(next((tmp_path / "early").glob("*.mcap")), "rb") as f:
        (_, _, message), = list(make_reader(f).iter_messages())
    assert message.log_time == 42_000_000_000
    assert deserialize_message(message.data, Bool).data is True


def test_a_message_held_for_a_clock_that_never_comes_is_counted_dropped(tmp_path):
    md, dropped = _latched_before_clock(tmp_path / "never", start_clock=False)
    assert md.message_count == 0
    assert dropped["dropped_before_clock"] == 1


def test_recorder_refuses_an_existing_folder(recorded):
    with private_context() as ctx:
        with pytest.raises(StartupError, match="already exists"):
            Recorder(context=ctx, parameter_overrides=[Parameter("out", value=str(recorded["out"]))])


@pytest.mark.parametrize("sub", ["record", "replay", "bag-info"])
def test_bag_subcommands_have_help(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([sub, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out) > 100


def test_a_recording_cut_short_is_still_readable(tmp_path):
    """A recorder killed before close leaves an MCAP without summary or footer (and no
    metadata.yaml): the complete chunks are still counted and replayable, in receive order."""
    w = bag.BagWriter(tmp_path / "cut", chunk_size=256)
    w.add_topic("/guidance/arm", "std_msgs/msg/Bool", [bag.QosProfile(durability="transient_local")])
    cdr = [bytes([0, 1, 0, 0, k % 2, 0, 0, 0]) for k in range(50)]     # Bool, little-endian CDR
    for k, data in enumerate(cdr):
        w.write("/guidance/arm", data, 1_000_000_000 + 10_000_000 * k)
    w._stream.flush()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(w.path.read_bytes()[:-10])           # not even a complete last record
    with pytest.raises(bag.BagError, match="metadata.yaml: no such file .* the .mcap file itself"):
        bag.open_bag(tmp_path / "cut")
    summary = bag.read_mcap_summary(cut)
    n = summary.message_count
    assert 40 <= n <= 50 and summary.start_ns == 1_000_000_000
    assert summary.end_ns == 1_000_000_000 + 10_000_000 * (n - 1)
    opened = bag.open_bag(cut)
    assert opened.metadata.topic("/guidance/arm").latched
    assert [m.data for m in bag.iter_messages(opened)] == cdr[:n]
    w.close()
