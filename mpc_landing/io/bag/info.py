"""``ros2 bag info`` stand-in: what a bag holds, checked against its MCAP summaries."""

from __future__ import annotations

import datetime
import sys
from typing import Sequence

from mpc_landing.io.bag.metadata import BagError, BagMetadata
from mpc_landing.io.bag.reader import Bag, McapSummary, open_bag, read_mcap_summary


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
