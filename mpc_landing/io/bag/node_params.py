"""The parameters of the ``recorder`` and ``replayer`` nodes, whole (see
``core/flight/node_params.py``)."""

from __future__ import annotations

from dataclasses import dataclass

from mpc_landing.core.flight.schema import param, validate

#: The pipeline's topics; patterns match every topic under the prefix.
DEFAULT_TOPICS = ("uav/pose", "uav/twist", "platform/pose", "target/*", "guidance/*", "mpc/*",
                  "/clock", "mocap/*", "sim/*", "px4/*", "px4_bridge/*")
#: Latched in the graph: subscribed transient local even before discovery.
DEFAULT_LATCHED = ("guidance/mode", "guidance/arm", "guidance/status", "px4/state",
                   "px4/battery")
#: MCAP chunk compressions the writer offers.
COMPRESSIONS = ("none", "zstd", "lz4")


@dataclass(frozen=True)
class RecorderParams:
    """``recorder``: topics into a rosbag2-compatible MCAP bag."""

    out: str = param("", "", "bag folder to create (must not exist); empty: "
                     "rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory")
    discovery_period_s: float = param(0.5, "s, steady", "how often the graph is searched for "
                                      "topics matching 'topics'", "[0.01, 60]")
    depth: int = param(100, "messages", "history depth of each recording subscription",
                       "[1, 100000]")
    compression: str = param("none", "", "MCAP chunk compression", choices=COMPRESSIONS)
    queue_size: int = param(10000, "messages", "messages waiting for the writer thread (the "
                            "callbacks only enqueue; the thread writes the MCAP); beyond it "
                            "messages are dropped and counted (dropped_queue_full)",
                            "[10, 10000000]")
    flush_period_s: float = param(1.0, "s, steady", "write the open MCAP chunk out this often, "
                                  "so a killed recorder loses at most this much; 0 = only full "
                                  "chunks", "[0, 3600]")
    topics: tuple[str, ...] = param(DEFAULT_TOPICS, "", "topics to record: names (relative to "
                                    "the node namespace or absolute), glob patterns ('mpc/*'), "
                                    "or 'topic:pkg/msg/Type' pairs")
    latched_topics: tuple[str, ...] = param(DEFAULT_LATCHED, "", "topics subscribed transient "
                                            "local when no publisher is known yet")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ReplayerParams:
    """``replayer``: a bag republished with its original timing."""

    bag: str = param("", "", "bag folder (metadata.yaml + .mcap) or .mcap file (required)")
    rate: float = param(1.0, "-", "playback speed factor (2.0 = twice as fast)", "[0.01, 100]")
    clock: bool = param(False, "", "publish /clock from the bag's log times")
    clock_rate_hz: float = param(40.0, "Hz, steady", "/clock rate between messages",
                                 "[1, 1000]")
    loop: bool = param(False, "", "start over at the end")
    delay_s: float = param(0.0, "s, steady", "wait before the first message", "[0, 3600]")
    start_paused: bool = param(False, "", "wait for resume() before playing")
    topics: tuple[str, ...] = param((), "", "replay only these topics (names relative to the "
                                    "node namespace or absolute); empty: every topic of the bag")

    def __post_init__(self) -> None:
        validate(self)
