"""Writing bags: :class:`BagWriter` makes the folder, the ``ros2``-profile MCAP and metadata.yaml.
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import replace
from typing import Sequence

from mpc_landing.io.bag.definitions import message_definition
from mpc_landing.io.bag.metadata import (
    NO_MESSAGES_START_NS,
    PROFILE,
    ROS_DISTRO,
    SERIALIZATION_FORMAT,
    BagError,
    BagMetadata,
    FileInfo,
    QosProfile,
    TopicInfo,
    dump_yaml,
    qos_profiles_to_yaml_string,
    write_metadata,
)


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
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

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

    def flush(self) -> None:
        """Write the open chunk (and its message index) to the file now: a process killed
        later still leaves everything written so far readable (summary-less MCAP)."""
        if self._closed:
            return
        self._writer.flush()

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

    def close(self, extra_metadata: dict[str, dict[str, str]] | None = None) -> BagMetadata | None:
        """Finish the MCAP file (summary, rosbag2's ``rosbag2`` metadata record and any
        ``extra_metadata`` records {name: {key: value}}) and write metadata.yaml. Idempotent:
        returns None when already closed."""
        if self._closed:
            return None
        self._closed = True
        md = self.metadata()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(md.to_dict())})
        for name, record in (extra_metadata or {}).items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in record.items()})
        self._writer.finish()
        self._stream.close()
        write_metadata(self.folder, md)
        return md
