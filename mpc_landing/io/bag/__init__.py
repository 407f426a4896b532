"""rosbag2-compatible bags, ROS-free: folder layout, ``metadata.yaml``, MCAP schemas and I/O.

A bag is what ``ros2 bag record -s mcap`` (Jazzy) writes: a folder ``<name>/`` holding
``<name>_0.mcap`` and ``metadata.yaml``. The MCAP file uses the ``ros2`` profile: every
channel has message encoding ``cdr`` and the metadata keys ``offered_qos_profiles`` (the
publishers' QoS as a YAML string) and ``topic_type_hash``; every schema has encoding
``ros2msg`` and as data the type's ``.msg`` text followed by each dependency, DFS in sorted
order, each after a line of 80 ``=`` and a line ``MSG: pkg/Name`` (the MCAP registry's
``ros2msg`` format, built exactly as rosbag2's ``LocalMessageDefinitionSource`` does). The
``.msg`` files come from ``<prefix>/share/<pkg>/msg/`` of every prefix on
``AMENT_PREFIX_PATH`` and of this interpreter's prefix (where the ROS wheels install them).
Like rosbag2, the finished MCAP also carries the bag metadata in a ``rosbag2`` metadata
record (key ``serialized_metadata``).

``metadata.yaml`` is version 9 (Jazzy): QoS policies written by name (``keep_last``,
``reliable``, ...) and, in ``metadata.yaml``, ``offered_qos_profiles`` as a YAML sequence (a
version-9 reader rejects the pre-9 string form there); earlier versions (integer policies,
string form) are read too. Times are integers in nanoseconds: log time = receive time on the
recorder's clock (ROS time, so sim time when ``use_sim_time``). No frames are touched here.
Nothing in this module imports rclpy or message packages; the nodes in
``mpc_landing.nodes.recorder`` / ``replayer`` do the ROS side.
"""

# The public API of the bag package, one import per submodule.
from mpc_landing.io.bag.definitions import (  # noqa: F401
    DefinitionNotFoundError,
    MessageDefinition,
    find_interface_file,
    interface_prefixes,
    message_definition,
)
from mpc_landing.io.bag.info import check_against_summaries, format_info, info_main  # noqa: F401
from mpc_landing.io.bag.metadata import (  # noqa: F401
    DELIMITER,
    INFINITE_NS,
    METADATA_FILE,
    METADATA_VERSION,
    NO_MESSAGES_START_NS,
    PROFILE,
    ROS_DISTRO,
    SERIALIZATION_FORMAT,
    STORAGE_ID,
    BagError,
    BagMetadata,
    FileInfo,
    QosProfile,
    TopicInfo,
    metadata_path,
    qos_profiles_from_yaml,
    qos_profiles_to_yaml_string,
    read_metadata,
    write_metadata,
)
from mpc_landing.io.bag.reader import (  # noqa: F401
    Bag,
    BagMessage,
    ChannelSummary,
    McapSummary,
    default_bag_name,
    iter_messages,
    metadata_from_summary,
    open_bag,
    read_mcap_summary,
)
from mpc_landing.io.bag.topics import (  # noqa: F401
    PlaybackClock,
    TopicSpec,
    absolute_name,
    parse_topic_specs,
    playback_qos,
    qos_incompatible,
    recording_qos,
)
from mpc_landing.io.bag.writer import BagWriter  # noqa: F401
