"""Reading bags: the MCAP summary (or a scan of an unfinished file), open, iterate messages.

Log times are integers in nanoseconds on the recorder's clock.
"""

from __future__ import annotations

import datetime
import os
import pathlib
import struct
from dataclasses import dataclass
from typing import Iterable, Iterator

from mpc_landing.io.bag.metadata import (
    NO_MESSAGES_START_NS,
    BagError,
    BagMetadata,
    FileInfo,
    TopicInfo,
    metadata_path,
    qos_profiles_from_yaml,
    read_metadata,
)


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


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` (local time), rosbag2's default folder name."""
    return (now or datetime.datetime.now()).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
