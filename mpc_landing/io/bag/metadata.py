"""metadata.yaml of a rosbag2 bag (versions <= 9 read, 9 written) and the QoS profiles in it.

Times are integers in nanoseconds; QoS policies are written by name (``keep_last``,
``reliable``, ...), ``offered_qos_profiles`` as a YAML sequence. ROS-free.
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass, field
from typing import Sequence

import yaml

#: metadata.yaml version written (rosbag2 in Jazzy).
METADATA_VERSION = 9
STORAGE_ID = "mcap"
SERIALIZATION_FORMAT = "cdr"
PROFILE = "ros2"
ROS_DISTRO = "jazzy"
METADATA_FILE = "metadata.yaml"
#: rmw's RMW_DURATION_INFINITE [ns], as rosbag2 writes it: sec 9223372036, nsec 854775807.
INFINITE_NS = 2**63 - 1
#: rosbag2's starting time of a bag without messages (int64 max) [ns].
NO_MESSAGES_START_NS = 2**63 - 1
DELIMITER = "=" * 80

# Pre-9 metadata stores QoS policies as rmw enum integers.
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
               5: "best_available"}
# "Infinite" as Foxy-era rmw implementations reported it (rosbag2 maps these on read).
_FOXY_INFINITE = {(0x7FFFFFFFFFFFFFFF // 10**9, 0x7FFFFFFFFFFFFFFF % 10**9),
                  (0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and what is wrong."""


# --- QoS ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it.

    history, reliability, durability, liveliness: rmw policy names (``keep_last``,
    ``reliable``, ``transient_local``, ``automatic``, ``unknown`` ...); depth: history depth
    [messages] (0 when the graph reports history ``unknown``); deadline_ns, lifespan_ns,
    liveliness_lease_duration_ns: [ns], ``INFINITE_NS`` for infinite, 0 for unspecified.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict:
        """rosbag2's YAML layout (version 9: policies by name, durations as sec/nsec)."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration_dict(self.deadline_ns),
            "lifespan": _duration_dict(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "QosProfile":
        """Either layout: integer policies (metadata version < 9) or names (9)."""
        return cls(
            history=_policy(d.get("history", "keep_last"), _HISTORY),
            depth=int(d.get("depth", 0)),
            reliability=_policy(d.get("reliability", "reliable"), _RELIABILITY),
            durability=_policy(d.get("durability", "volatile"), _DURABILITY),
            deadline_ns=_duration_ns(d.get("deadline")),
            lifespan_ns=_duration_ns(d.get("lifespan")),
            liveliness=_policy(d.get("liveliness", "automatic"), _LIVELINESS),
            liveliness_lease_duration_ns=_duration_ns(d.get("liveliness_lease_duration")),
            avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)),
        )


def _duration_dict(ns: int) -> dict:
    return {"sec": int(ns) // 10**9, "nsec": int(ns) % 10**9}


def _duration_ns(d) -> int:
    if not d:
        return INFINITE_NS
    sec, nsec = int(d.get("sec", 0)), int(d.get("nsec", 0))
    if (sec, nsec) in _FOXY_INFINITE:
        return INFINITE_NS
    return min(sec * 10**9 + nsec, INFINITE_NS)


def _policy(value, table: dict) -> str:
    if isinstance(value, bool):
        raise ValueError(f"QoS policy {value!r} is not a name or an rmw enum value")
    if isinstance(value, int):
        if value not in table:
            raise ValueError(f"QoS policy value {value} is not one of {sorted(table)}")
        return table[value]
    value = str(value)
    if value not in table.values():
        raise ValueError(f"QoS policy '{value}' is not one of {sorted(set(table.values()))}")
    return value


def qos_profiles_to_yaml_string(profiles: Sequence[QosProfile]) -> str:
    """The string rosbag2 puts in the MCAP channel's ``offered_qos_profiles`` (yaml-cpp's
    ``Dump`` of the sequence: block style, no trailing newline; ``[]`` when empty)."""
    if not profiles:
        return "[]"
    return dump_yaml([p.to_dict() for p in profiles]).rstrip("\n")


def qos_profiles_from_yaml(value) -> tuple[QosProfile, ...]:
    """Offered profiles from either form: a YAML sequence (metadata.yaml v9) or the string
    form (pre-9 metadata.yaml, MCAP channel metadata); ``""``/``[]``/None -> ()."""
    if value is None or value == "":
        return ()
    if isinstance(value, str):
        value = yaml.safe_load(value)
        if value is None:
            return ()
    if not isinstance(value, list):
        raise ValueError("offered_qos_profiles is neither a sequence nor a YAML string of one")
    return tuple(QosProfile.from_dict(d) for d in value)


# --- metadata.yaml ----------------------------------------------------------------------


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: name (absolute), type (``pkg/msg/Name``), serialization_format,
    offered QoS profiles, type_description_hash (``RIHS01_...`` or ""), message_count."""

    name: str
    type: str
    serialization_format: str = SERIALIZATION_FORMAT
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""
    message_count: int = 0

    @property
    def latched(self) -> bool:
        """True if every recorded publisher offered transient-local durability."""
        return bool(self.offered_qos_profiles) and all(
            p.durability == "transient_local" for p in self.offered_qos_profiles)


@dataclass(frozen=True)
class FileInfo:
    """One storage file: path relative to the bag folder, first log time [ns], log-time
    span [ns], message_count."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass(frozen=True)
class BagMetadata:
    """``rosbag2_bagfile_information``: times in ns on the recorder's clock (log time)."""

    starting_time_ns: int
    duration_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    relative_file_paths: tuple[str, ...]
    files: tuple[FileInfo, ...] = ()
    version: int = METADATA_VERSION
    storage_identifier: str = STORAGE_ID
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO

    @property
    def end_time_ns(self) -> int:
        """Last log time [ns]."""
        return self.starting_time_ns + self.duration_ns

    def topic(self, name: str) -> TopicInfo:
        """The topic called ``name``; KeyError if the bag has none."""
        for t in self.topics:
            if t.name == name:
                return t
        raise KeyError(name)

    def to_dict(self) -> dict:
        """The mapping under ``rosbag2_bagfile_information`` (rosbag2's key order)."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": int(self.duration_ns)},
            "starting_time": {"nanoseconds_since_epoch": int(self.starting_time_ns)},
            "message_count": int(self.message_count),
            "topics_with_message_count": [{
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [p.to_dict() for p in t.offered_qos_profiles],
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": int(t.message_count),
            } for t in self.topics],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [{
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": int(f.starting_time_ns)},
                "duration": {"nanoseconds": int(f.duration_ns)},
                "message_count": int(f.message_count),
            } for f in self.files],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def to_yaml(self) -> str:
        """The text of ``metadata.yaml``."""
        return dump_yaml({"rosbag2_bagfile_information": self.to_dict()})

    @classmethod
    def from_dict(cls, info: dict, source: str = METADATA_FILE) -> "BagMetadata":
        """From the mapping under ``rosbag2_bagfile_information``; BagError naming
        ``source`` and the key when a field is missing or malformed."""
        key = "rosbag2_bagfile_information"
        try:
            version = int(_get(info, "version", source, key))
            topics = []
            entries = _get(info, "topics_with_message_count", source, key) or []
            for i, entry in enumerate(entries):
                where = f"{key}.topics_with_message_count[{i}]"
                tm = _get(entry, "topic_metadata", source, where)
                where += ".topic_metadata"
                topics.append(TopicInfo(
                    name=str(_get(tm, "name", source, where)),
                    type=str(_get(tm, "type", source, where)),
                    serialization_format=str(tm.get("serialization_format", SERIALIZATION_FORMAT)),
                    offered_qos_profiles=_qos_field(tm, source, where),
                    type_description_hash=str(tm.get("type_description_hash") or ""),
                    message_count=int(_get(entry, "message_count", source,
                                           f"{key}.topics_with_message_count[{i}]")),
                ))
            files = tuple(FileInfo(
                path=str(_get(f, "path", source, f"{key}.files[{i}]")),
                starting_time_ns=int(_get(_get(f, "starting_time", source, f"{key}.files[{i}]"),
                                          "nanoseconds_since_epoch", source,
                                          f"{key}.files[{i}].starting_time")),
                duration_ns=int(_get(_get(f, "duration", source, f"{key}.files[{i}]"),
                                     "nanoseconds", source, f"{key}.files[{i}].duration")),
                message_count=int(_get(f, "message_count", source, f"{key}.files[{i}]")),
            ) for i, f in enumerate(info.get("files") or ()))
            return cls(
                version=version,
                storage_identifier=str(_get(info, "storage_identifier", source, key)),
                duration_ns=int(_get(_get(info, "duration", source, key), "nanoseconds", source,
                                     f"{key}.duration")),
                starting_time_ns=int(_get(_get(info, "starting_time", source, key),
                                          "nanoseconds_since_epoch", source,
                                          f"{key}.starting_time")),
                message_count=int(_get(info, "message_count", source, key)),
                topics=tuple(topics),
                relative_file_paths=tuple(str(p) for p in
                                          _get(info, "relative_file_paths", source, key) or ()),
                files=files,
                compression_format=str(info.get("compression_format") or ""),
                compression_mode=str(info.get("compression_mode") or ""),
                custom_data=dict(info.get("custom_data") or {}),
                ros_distro=str(info.get("ros_distro") or ""),
            )
        except (TypeError, ValueError, AttributeError) as exc:
            raise BagError(f"{source}: malformed {key}: {exc}") from None


def _get(mapping, name: str, source: str, where: str):
    if not isinstance(mapping, dict):
        raise BagError(f"{source}: '{where}' is not a mapping")
    if name not in mapping:
        raise BagError(f"{source}: missing '{where}.{name}'")
    return mapping[name]


def _qos_field(tm: dict, source: str, where: str) -> tuple[QosProfile, ...]:
    try:
        return qos_profiles_from_yaml(tm.get("offered_qos_profiles"))
    except (ValueError, TypeError, yaml.YAMLError) as exc:
        raise BagError(f"{source}: '{where}.offered_qos_profiles': {exc}") from None


class _Dumper(yaml.SafeDumper):
    """Block style with sequences indented under their key, null as ``~`` (yaml-cpp's look)."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Dumper.add_representer(type(None), lambda d, _: d.represent_scalar("tag:yaml.org,2002:null", "~"))


def dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16)


def metadata_path(bag_dir: str | os.PathLike) -> pathlib.Path:
    """``<bag>/metadata.yaml``."""
    return pathlib.Path(bag_dir) / METADATA_FILE


def write_metadata(bag_dir: str | os.PathLike, metadata: BagMetadata) -> pathlib.Path:
    """Write ``<bag>/metadata.yaml``; returns its path."""
    path = metadata_path(bag_dir)
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(metadata.to_yaml())
    os.replace(tmp, path)     # never a half-written metadata.yaml
    return path


def read_metadata(bag_dir: str | os.PathLike) -> BagMetadata:
    """Parse ``<bag>/metadata.yaml``; BagError naming the file when missing or malformed."""
    path = metadata_path(bag_dir)
    if not pathlib.Path(bag_dir).is_dir():
        raise BagError(f"{bag_dir}: no such bag folder")
    if not path.is_file():
        raise BagError(f"{path}: no such file (not a rosbag2 bag folder, or a recording cut "
                       f"short: then give the .mcap file itself)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise BagError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f"{path}: cannot be read: {exc}") from None
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise BagError(f"{path}: missing 'rosbag2_bagfile_information' (not rosbag2 metadata)")
    md = BagMetadata.from_dict(data["rosbag2_bagfile_information"], str(path))
    if md.storage_identifier != STORAGE_ID:
        raise BagError(f"{path}: storage_identifier '{md.storage_identifier}' is not supported "
                       f"(only '{STORAGE_ID}')")
    if md.compression_format:
        raise BagError(f"{path}: rosbag2 file/message compression "
                       f"('{md.compression_format}') is not supported")
    return md


# --- message definitions (MCAP schemas) -------------------------------------------------


# --- MCAP summary, bag folder ------------------------------------------------------------


# --- writing -----------------------------------------------------------------------------


# --- what to record, with which QoS; playback timing ----------------------------------------


# --- ros2 bag info ------------------------------------------------------------------------


