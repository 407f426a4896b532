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

from __future__ import annotations

import datetime
import functools
import os
import pathlib
import re
import struct
import sys
from dataclasses import dataclass, field, replace
from typing import Iterable, Iterator, Sequence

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
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
# rosbag2's field-type pattern: the first word of a line ("foo_msgs/Bar" in "foo_msgs/Bar[] x").
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and what is wrong."""


class DefinitionNotFoundError(BagError):
    """No ``.msg``/``.idl`` file for a message type under any interface prefix."""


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
    return _dump([p.to_dict() for p in profiles]).rstrip("\n")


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
        return _dump({"rosbag2_bagfile_information": self.to_dict()})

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


def _dump(data) -> str:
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


@dataclass(frozen=True)
class MessageDefinition:
    """A schema: type name ``pkg/msg/Name``, encoding ``ros2msg`` | ``ros2idl``, full text."""

    type_name: str
    encoding: str
    text: str


def interface_prefixes() -> tuple[pathlib.Path, ...]:
    """Install prefixes searched for ``share/<pkg>/``: ``AMENT_PREFIX_PATH`` in order, then
    this interpreter's prefix (the ROS wheels install their ``share/`` into the venv)."""
    out: list[pathlib.Path] = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(pathlib.Path(p))
    out += [pathlib.Path(sys.prefix), pathlib.Path(sys.base_prefix)]
    seen, unique = set(), []
    for p in out:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return tuple(unique)


def _split_type(type_name: str) -> tuple[str, str, str]:
    m = _TYPE_NAME.match(type_name)
    if not m:
        raise BagError(f"message type '{type_name}' is not of the form pkg/msg/Name or pkg/Name")
    return m.group(1), m.group(2) or "msg", m.group(3)


def find_interface_file(type_name: str, ext: str = ".msg") -> pathlib.Path:
    """``<prefix>/share/<pkg>/<msg>/<Name><ext>`` for the first prefix that has it."""
    pkg, ns, name = _split_type(type_name)
    for prefix in interface_prefixes():
        path = prefix / "share" / pkg / ns / f"{name}{ext}"
        if path.is_file():
            return path
    raise DefinitionNotFoundError(
        f"no {ext} file for '{type_name}' under share/{pkg}/{ns}/ of "
        f"{', '.join(str(p) for p in interface_prefixes())}")


def _dependencies(text: str, package: str, encoding: str) -> list[str]:
    if encoding == "ros2idl":
        return sorted(set(_IDL_INCLUDE.findall(text)))
    deps = set()
    for t in _MSG_FIELD_TYPE.findall(text):
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> MessageDefinition:
    """The schema text of ``type_name`` as rosbag2 records it.

    The type's ``.msg`` text, then for each dependency not yet written (sorted, depth-first)
    ``"\\n" + 80*"=" + "\\nMSG: <dep as written in the field>\\n" + <its text>``. Falls back to
    the ``.idl`` files (encoding ``ros2idl``, every part after an ``IDL:`` delimiter) when
    there is no ``.msg``, as rosbag2 does. DefinitionNotFoundError if neither exists.
    """
    try:
        return MessageDefinition(type_name, "ros2msg", _full_text(type_name, "ros2msg"))
    except DefinitionNotFoundError:
        pkg, ns, name = _split_type(type_name)
        text = _full_text(type_name, "ros2idl")
        return MessageDefinition(type_name, "ros2idl",
                                 f"{DELIMITER}\nIDL: {pkg}/{ns}/{name}\n{text}")


def _full_text(root: str, encoding: str) -> str:
    ext, tag = (".msg", "MSG") if encoding == "ros2msg" else (".idl", "IDL")
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of '{root}': dependencies nest too deep")
        text = find_interface_file(type_name, ext).read_text()
        out = text
        for dep in _dependencies(text, _split_type(type_name)[0], encoding):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{DELIMITER}\n{tag}: {dep}\n" + append(dep, depth - 1)
        return out

    return append(root, 50)


# --- MCAP summary, bag folder ------------------------------------------------------------


@dataclass(frozen=True)
class ChannelSummary:
    """One MCAP channel: topic, schema name/encoding, message encoding, message count, and
    the channel metadata (``offered_qos_profiles``, ``topic_type_hash``)."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int
    metadata: dict


@dataclass(frozen=True)
class McapSummary:
    """What an MCAP file's summary says: header profile and library, message count, first and
    last log time [ns], channels, file size [B]."""

    path: str
    profile: str
    library: str
    message_count: int
    start_ns: int
    end_ns: int
    channels: tuple[ChannelSummary, ...]
    size_bytes: int

    def channel(self, topic: str) -> ChannelSummary:
        """The channel of ``topic``; KeyError if none."""
        for c in self.channels:
            if c.topic == topic:
                return c
        raise KeyError(topic)


def read_mcap_summary(path: str | os.PathLike) -> McapSummary:
    """The summary of an MCAP file; when it has none (a recorder killed before closing the
    file), the same figures from a scan of every complete record."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = pathlib.Path(path)
    if not path.is_file():
        raise BagError(f"{path}: no such file")
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            try:
                summary = reader.get_summary()
            except (McapError, EOFError, ValueError, struct.error):
                summary = None      # no footer: cut short
            if summary is None or summary.statistics is None:
                return _scan_summary(path, header)
            st = summary.statistics
            channels = tuple(
                _channel_summary(c, summary.schemas.get(c.schema_id),
                                 st.channel_message_counts.get(cid, 0))
                for cid, c in sorted(summary.channels.items()))
            return McapSummary(str(path), header.profile, header.library, st.message_count,
                               st.message_start_time, st.message_end_time, channels,
                               path.stat().st_size)
    except (McapError, EOFError, ValueError, struct.error, OSError) as exc:
        raise BagError(f"{path}: not a readable MCAP file: {exc}") from None


def _complete_records(path: pathlib.Path):
    """Every record of the file in file order (chunks opened), up to where it is cut short."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    with path.open("rb") as f:
        records = iter(StreamReader(f).records)
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except (McapError, EOFError, ValueError, struct.error):
                return      # a truncated tail: what came before still counts
            yield record


def _channel_summary(channel, schema, count: int) -> ChannelSummary:
    return ChannelSummary(channel.topic, schema.name if schema else "",
                          schema.encoding if schema else "", channel.message_encoding,
                          int(count), dict(channel.metadata))


def _scan_summary(path: pathlib.Path, header) -> McapSummary:
    from mcap.records import Channel, Message, Schema

    schemas, channels, counts = {}, {}, {}
    n, start, end = 0, None, None
    for record in _complete_records(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            n += 1
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            start = record.log_time if start is None else min(start, record.log_time)
            end = record.log_time if end is None else max(end, record.log_time)
    chans = tuple(_channel_summary(c, schemas.get(c.schema_id), counts.get(cid, 0))
                  for cid, c in sorted(channels.items()))
    return McapSummary(str(path), header.profile, header.library, n, start or 0, end or 0,
                       chans, path.stat().st_size)


def metadata_from_summary(summary: McapSummary, relative_path: str) -> BagMetadata:
    """Bag metadata rebuilt from an MCAP summary (what rosbag2 does for an MCAP file read
    without its metadata.yaml)."""
    topics = tuple(TopicInfo(
        name=c.topic, type=c.schema_name, serialization_format=c.message_encoding,
        offered_qos_profiles=qos_profiles_from_yaml(c.metadata.get("offered_qos_profiles")),
        type_description_hash=c.metadata.get("topic_type_hash", ""),
        message_count=c.message_count) for c in summary.channels)
    start = summary.start_ns if summary.message_count else NO_MESSAGES_START_NS
    duration = summary.end_ns - summary.start_ns if summary.message_count else 0
    return BagMetadata(starting_time_ns=start, duration_ns=duration,
                       message_count=summary.message_count, topics=topics,
                       relative_file_paths=(relative_path,),
                       files=(FileInfo(relative_path, start, duration, summary.message_count),))


@dataclass(frozen=True)
class Bag:
    """An opened bag: its folder (None for a bare .mcap), metadata, storage files."""

    folder: pathlib.Path | None
    metadata: BagMetadata
    files: tuple[pathlib.Path, ...]

    @property
    def size_bytes(self) -> int:
        """Size of the storage files [B] (``ros2 bag info``'s "Bag size")."""
        return sum(p.stat().st_size for p in self.files)


def open_bag(path: str | os.PathLike) -> Bag:
    """A bag folder (``metadata.yaml`` + files) or a bare ``.mcap`` file; BagError naming the
    missing or malformed file otherwise."""
    path = pathlib.Path(path)
    if path.is_file() and path.suffix == ".mcap":
        return Bag(None, metadata_from_summary(read_mcap_summary(path), path.name), (path,))
    if not path.exists():
        raise BagError(f"{path}: no such bag (neither a folder nor an .mcap file)")
    md = read_metadata(path)
    files = []
    for rel in md.relative_file_paths:
        f = path / rel
        if not f.is_file():
            raise BagError(f"{f}: listed in {metadata_path(path)} but missing")
        if f.suffix != ".mcap":
            raise BagError(f"{f}: only .mcap storage files are supported")
        files.append(f)
    if not files:
        raise BagError(f"{metadata_path(path)}: relative_file_paths is empty")
    return Bag(path, md, tuple(files))


@dataclass(frozen=True)
class BagMessage:
    """One stored message: topic, type ``pkg/msg/Name``, log (receive) time [ns], publish
    (send) time [ns], CDR bytes as received (encapsulation header included)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def iter_messages(bag: Bag, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Every message of ``bag`` in log-time order (file by file), optionally only ``topics``.
    A file without a summary (cut short) is read in file order, i.e. receive order."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Schema

    wanted = None if topics is None else set(topics)
    for path in bag.files:
        with path.open("rb") as f:
            try:
                reader = make_reader(f)
                try:
                    indexed = reader.get_summary() is not None
                except (McapError, EOFError, ValueError, struct.error):
                    indexed = False
                if indexed:
                    for schema, channel, msg in reader.iter_messages(topics=wanted):
                        yield BagMessage(channel.topic, schema.name if schema else "",
                                         msg.log_time, msg.publish_time, bytes(msg.data))
                    continue
            except (McapError, EOFError, ValueError, struct.error) as exc:
                raise BagError(f"{path}: cannot read messages: {exc}") from None
        schemas, channels = {}, {}
        for record in _complete_records(path):
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
            elif isinstance(record, Message) and record.channel_id in channels:
                topic, type_name = channels[record.channel_id]
                if wanted is None or topic in wanted:
                    yield BagMessage(topic, type_name, record.log_time, record.publish_time,
                                     bytes(record.data))


# --- writing -----------------------------------------------------------------------------


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` (local time), rosbag2's default folder name."""
    return (now or datetime.datetime.now()).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class BagWriter:
    """Writes one rosbag2 bag folder: ``<out>/<name>_0.mcap`` then, on :meth:`close`,
    ``<out>/metadata.yaml``.

    Messages go to the MCAP file as they come (chunked, so a crash loses at most the open
    chunk); topics are registered with :meth:`add_topic` before their first message.
    """

    def __init__(self, out_dir: str | os.PathLike, compression: str = "none",
                 library: str = "mpc_landing bag", ros_distro: str = ROS_DISTRO,
                 chunk_size: int = 768 * 1024):
        from mcap.writer import CompressionType, Writer

        self.folder = pathlib.Path(out_dir)
        if self.folder.exists():
            raise BagError(f"{self.folder}: output folder already exists (rosbag2 refuses too)")
        kinds = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
                 "lz4": CompressionType.LZ4}
        if compression not in kinds:
            raise BagError(f"chunk compression '{compression}' is not one of {sorted(kinds)}")
        self.folder.mkdir(parents=True)
        self.relative_path = f"{self.folder.name}_0.mcap"
        self.path = self.folder / self.relative_path
        self.ros_distro = ros_distro
        self._stream = self.path.open("wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=kinds[compression])
        self._writer.start(profile=PROFILE, library=library)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._start = self._end = None
        self._closed = False

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    @property
    def topics(self) -> tuple[str, ...]:
        """Registered topic names."""
        return tuple(self._topics)

    def has_topic(self, name: str) -> bool:
        """True if ``name`` is registered."""
        return name in self._topics

    def add_topic(self, name: str, type_name: str, qos_profiles: Sequence[QosProfile] = (),
                  type_hash: str = "") -> None:
        """Register a topic: its schema (built from the installed ``.msg`` files; BagError if
        there are none) and its channel with rosbag2's metadata keys."""
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        if name in self._topics:
            return
        if type_name not in self._schemas:
            d = message_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                type_name, d.encoding, d.text.encode())
        self._channels[name] = self._writer.register_channel(
            name, SERIALIZATION_FORMAT, self._schemas[type_name],
            {"offered_qos_profiles": qos_profiles_to_yaml_string(qos_profiles),
             "topic_type_hash": type_hash})
        self._topics[name] = TopicInfo(name, type_name, SERIALIZATION_FORMAT, tuple(qos_profiles),
                                       type_hash)
        self._counts[name] = 0

    def update_qos(self, name: str, qos_profiles: Sequence[QosProfile]) -> None:
        """Replace the offered profiles written to metadata.yaml (publishers found later)."""
        self._topics[name] = replace(self._topics[name], offered_qos_profiles=tuple(qos_profiles))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Store one message's CDR bytes at log (receive) time ``log_time_ns`` [ns]."""
        if self._closed:
            raise BagError(f"{self.path}: bag is closed")
        if topic not in self._channels:
            raise BagError(f"topic '{topic}' was not added to the bag")
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f"log time {log_time_ns} ns is negative")
        self._writer.add_message(self._channels[topic], log_time_ns, bytes(data),
                                 int(log_time_ns if publish_time_ns is None else publish_time_ns),
                                 int(sequence) & 0xFFFFFFFF)
        self._counts[topic] += 1
        self._start = log_time_ns if self._start is None else min(self._start, log_time_ns)
        self._end = log_time_ns if self._end is None else max(self._end, log_time_ns)

    def metadata(self) -> BagMetadata:
        """The metadata as it stands (what :meth:`close` writes)."""
        n = self.message_count
        start = self._start if n else NO_MESSAGES_START_NS
        duration = (self._end - self._start) if n else 0
        topics = tuple(replace(t, message_count=self._counts[t.name])
                       for t in self._topics.values())
        return BagMetadata(starting_time_ns=start, duration_ns=duration, message_count=n,
                           topics=topics, relative_file_paths=(self.relative_path,),
                           files=(FileInfo(self.relative_path, start, duration, n),),
                           ros_distro=self.ros_distro)

    def close(self) -> BagMetadata | None:
        """Finish the MCAP file (summary, and rosbag2's ``rosbag2`` metadata record) and write
        metadata.yaml. Idempotent: returns None when already closed."""
        if self._closed:
            return None
        self._closed = True
        md = self.metadata()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump(md.to_dict())})
        self._writer.finish()
        self._stream.close()
        write_metadata(self.folder, md)
        return md


# --- what to record, with which QoS; playback timing ----------------------------------------

_GLOB = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class TopicSpec:
    """One entry of the recorder's ``topics``: an absolute name or glob pattern (``*`` also
    crosses ``/``), and the type ``pkg/msg/Name`` when given as ``topic:type``."""

    pattern: str
    type: str | None = None

    @property
    def is_pattern(self) -> bool:
        """True for a glob pattern (matched against the discovered topics)."""
        return bool(_GLOB.search(self.pattern))

    def matches(self, name: str) -> bool:
        """True if the absolute topic ``name`` is selected."""
        import fnmatch

        return fnmatch.fnmatchcase(name, self.pattern) if self.is_pattern else name == self.pattern


def absolute_name(name: str, namespace: str = "/") -> str:
    """``name`` made absolute in ``namespace`` (``uav/pose`` in ``/`` -> ``/uav/pose``)."""
    if name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name


def parse_topic_specs(entries: Iterable[str], namespace: str = "/") -> tuple[TopicSpec, ...]:
    """``["uav/pose", "mpc/*", "/clock:rosgraph_msgs/msg/Clock"]`` -> specs with absolute
    names; ValueError naming the entry when it is empty or its type is malformed."""
    out = []
    for entry in entries:
        text = entry.strip()
        name, _, type_name = text.partition(":")
        name, type_name = name.strip(), type_name.strip() or None
        if not name:
            raise ValueError(f"topic entry '{entry}' has no topic name")
        if type_name is not None:
            if not _TYPE_NAME.match(type_name) or type_name.count("/") != 2:
                raise ValueError(f"topic entry '{entry}': type '{type_name}' is not pkg/msg/Name")
            if _GLOB.search(name):
                raise ValueError(f"topic entry '{entry}': a pattern cannot carry a type")
        out.append(TopicSpec(absolute_name(name, namespace), type_name))
    return tuple(out)


def recording_qos(offered: Sequence[QosProfile], latched: bool = False,
                  depth: int = 100) -> QosProfile:
    """The subscription QoS that receives from every offering publisher (rosbag2's
    ``adapt_request_to_offers``): reliable only if all offer reliable, transient-local only if
    all offer it. With no publisher known yet: reliable, and transient-local if ``latched``."""
    if offered:
        reliable = all(p.reliability == "reliable" for p in offered)
        transient = all(p.durability == "transient_local" for p in offered)
    else:
        reliable, transient = True, latched
    return QosProfile(history="keep_last", depth=depth,
                      reliability="reliable" if reliable else "best_effort",
                      durability="transient_local" if transient else "volatile")


def qos_incompatible(requested: QosProfile, offers: Sequence[QosProfile]) -> bool:
    """True if some offer cannot match the requested profile (DDS request/offer rules: a
    reliable request needs a reliable offer, a transient-local one a transient-local offer)."""
    return any((requested.reliability == "reliable" and o.reliability == "best_effort")
               or (requested.durability == "transient_local" and o.durability == "volatile")
               for o in offers)


def playback_qos(offered: Sequence[QosProfile]) -> QosProfile:
    """The publisher QoS for replaying a topic (rosbag2's ``adapt_offer_to_recorded_offers``):
    the recorded offer when all publishers agreed on the policies that matter for matching,
    keep-last with the recorded depth (10 when the graph reported none, 1 for a latched
    topic so that a late subscriber gets the current value only); else reliable, volatile,
    keep last 10."""
    if not offered:
        return QosProfile(depth=10)
    ref = offered[0]
    same = all((p.reliability, p.durability, p.deadline_ns, p.liveliness,
                p.liveliness_lease_duration_ns) ==
               (ref.reliability, ref.durability, ref.deadline_ns, ref.liveliness,
                ref.liveliness_lease_duration_ns) for p in offered)
    if not same:
        return QosProfile(depth=10)
    depth = ref.depth if ref.history == "keep_last" and ref.depth > 0 else (
        1 if ref.durability == "transient_local" else 10)
    return replace(ref, history="keep_last", depth=depth)


@dataclass(frozen=True)
class PlaybackClock:
    """Maps bag log time to wall (steady) time for replay at ``rate``.

    start_wall_s: steady time [s] at which the bag's ``start_log_ns`` is replayed; rate:
    playback speed factor (2.0 = twice as fast). Message at log time L is due at
    ``start_wall_s + (L - start_log_ns) * 1e-9 / rate``.
    """

    start_wall_s: float
    start_log_ns: int
    rate: float = 1.0

    def __post_init__(self):
        if not self.rate > 0.0:
            raise ValueError(f"playback rate {self.rate} is not > 0")

    def due_s(self, log_ns: int) -> float:
        """Steady time [s] at which a message logged at ``log_ns`` is published."""
        return self.start_wall_s + (log_ns - self.start_log_ns) * 1e-9 / self.rate

    def bag_time_ns(self, wall_s: float) -> int:
        """The bag (log) time [ns] being replayed at steady time ``wall_s``."""
        return self.start_log_ns + int(round((wall_s - self.start_wall_s) * self.rate * 1e9))


# --- ros2 bag info ------------------------------------------------------------------------


def _format_time(ns: int) -> str:
    sec, frac = divmod(int(ns), 10**9)
    try:
        t = datetime.datetime.fromtimestamp(sec)
    except (OverflowError, OSError, ValueError):
        return f"- ({sec}.{frac:09d})"
    # std::put_time's "%b %e %Y %H:%M:%S", then the nanoseconds, as ros2 bag info prints.
    return (f"{t.strftime('%b')} {t.day:2d} {t.year} {t.strftime('%H:%M:%S')}.{frac:09d} "
            f"({sec}.{frac:09d})")


def _format_size(n: int) -> str:
    size, units, i = float(n), ("B", "KiB", "MiB", "GiB", "TiB"), 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f"{size:.0f} {units[i]}" if i == 0 else f"{size:.1f} {units[i]}"


def format_info(bag: Bag, summary: Sequence[McapSummary] = ()) -> str:
    """What ``ros2 bag info`` prints (Jazzy layout; local time), from the metadata, with a
    line per disagreement between the metadata and the MCAP summaries."""
    md = bag.metadata
    pad = " " * 19
    lines = ["", "Files:             " + ("\n" + pad).join(md.relative_file_paths),
             f"Bag size:          {_format_size(bag.size_bytes)}",
             f"Storage id:        {md.storage_identifier}",
             f"ROS Distro:        {md.ros_distro or 'unknown'}",
             f"Duration:          {md.duration_ns // 10**9}.{md.duration_ns % 10**9:09d}s",
             f"Start:             {_format_time(md.starting_time_ns)}",
             f"End:               {_format_time(md.end_time_ns)}",
             f"Messages:          {md.message_count}"]
    topic_lines = [f"Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
                   f"Serialization Format: {t.serialization_format}" for t in md.topics]
    lines.append("Topic information: " + ("\n" + pad).join(topic_lines))
    lines += ["Services:          0", "Service information: "]
    lines += [f"warning: {w}" for w in check_against_summaries(md, summary)]
    return "\n".join(lines) + "\n"


def check_against_summaries(md: BagMetadata, summaries: Sequence[McapSummary]) -> list[str]:
    """Disagreements between metadata.yaml and the MCAP summaries (empty when they agree)."""
    if not summaries:
        return []
    out = []
    n = sum(s.message_count for s in summaries)
    if n != md.message_count:
        out.append(f"metadata.yaml says {md.message_count} messages, the MCAP files hold {n}")
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    for s in summaries:
        for c in s.channels:
            counts[c.topic] = counts.get(c.topic, 0) + c.message_count
            types[c.topic] = c.schema_name
    for t in md.topics:
        if counts.get(t.name, 0) != t.message_count:
            out.append(f"{t.name}: metadata.yaml count {t.message_count}, MCAP "
                       f"{counts.get(t.name, 0)}")
        if t.name in types and types[t.name] != t.type:
            out.append(f"{t.name}: metadata.yaml type {t.type}, MCAP schema {types[t.name]}")
    if n:
        start = min(s.start_ns for s in summaries if s.message_count)
        end = max(s.end_ns for s in summaries if s.message_count)
        if (start, end - start) != (md.starting_time_ns, md.duration_ns):
            out.append(f"metadata.yaml start/duration {md.starting_time_ns}/{md.duration_ns} ns, "
                       f"MCAP {start}/{end - start} ns")
    return out


def info_main(args) -> int:
    """``mpc-landing bag-info BAG``: print the ``ros2 bag info`` summary; 2 on a bad bag."""
    try:
        bag = open_bag(args.bag)
        summaries = [read_mcap_summary(p) for p in bag.files]
    except BagError as exc:
        print(f"mpc-landing bag-info: error: {exc}", file=sys.stderr)
        return 2
    print(format_info(bag, summaries), end="")
    return 0
