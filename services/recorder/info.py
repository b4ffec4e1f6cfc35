"""``eis info FILE``: what an MCAP recording holds, laid out like ``ros2 bag info``.

Inputs: one MCAP recording (complete, or truncated by a killed recorder: then it says so and
counts the complete messages). A recording that a restarted recorder continued in segments
(``recording.mcap``, ``recording.1.mcap``, ...) is described as one: every file listed, each
message counted once (``mcap_io.recording_segments``); naming a segment (``recording.1.mcap``)
describes that file alone. Output: text on stdout; exit 1 with a one-line error for a file
that is missing or not a recording.

``eis info --repair FILE`` turns a file cut short by a crash (no footer, a truncated chunk)
into a complete one (every complete message, the channels and metadata kept) that rosbags,
Foxglove and ``ros2 bag`` open; the original bytes are kept as ``FILE.truncated``. Of a
recording in segments, each segment cut short is repaired.
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import sys
from pathlib import Path

from services.bus.lifecycle import setup_logging
from services.bus.mcap_io import (
    RecordingError,
    RecordingInfo,
    file_info,
    recording_info,
    recording_segments,
    rewrite_recording,
)

log = logging.getLogger("info")

LABEL_WIDTH = 19


def human_size(size_bytes: int) -> str:
    """``ros2 bag info``'s size format: B, KiB, MiB, GiB with 1 decimal."""
    value = float(size_bytes)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{size_bytes} B"
        value /= 1024
    raise AssertionError("unreachable")


def format_stamp(ns: int | None) -> str:
    """``Mon DD YYYY HH:MM:SS.mmm (seconds.nanoseconds)`` in UTC, or ``-`` without messages."""
    if ns is None:
        return "-"
    sec, nsec = divmod(ns, 1_000_000_000)
    when = dt.datetime.fromtimestamp(sec, dt.UTC)
    return f"{when:%b %d %Y %H:%M:%S}.{nsec // 1_000_000:03d} UTC ({sec}.{nsec:09d})"


def format_info(info: RecordingInfo) -> str:
    """The report text for one recording."""

    def line(label: str, value: object) -> str:
        return f"{label + ':':<{LABEL_WIDTH}}{value}"

    status = "complete" if info.complete else f"INCOMPLETE: {info.problem}"
    files = [seg.path for seg in info.segments] or [info.path]
    lines = [line("Files", files[0]), *(f"{'':<{LABEL_WIDTH}}{f}" for f in files[1:])]
    if info.segments:
        dup = f", {info.duplicates} messages stored twice counted once" if info.duplicates else ""
        lines.append(line("Segments", f"{len(info.segments)} (a restarted recorder continued "
                                      f"the recording{dup})"))
    lines += [
        line("Bag size", human_size(info.size_bytes)),
        line("Storage id", "mcap"),
        line("Profile", info.profile or "-"),
        line("Status", status),
        line("Duration", f"{info.duration_ns / 1e9:.3f}s"),
        line("Start", format_stamp(info.start_ns)),
        line("End", format_stamp(info.end_ns)),
        line("Messages", info.message_count),
        line("Chunks", info.chunk_count),
    ]
    width = max((len(t.topic) for t in info.topics), default=0)
    type_width = max((len(t.type) for t in info.topics), default=0)
    for i, topic in enumerate(info.topics):
        label = "Topic information:" if i == 0 else ""
        lines.append(
            f"{label:<{LABEL_WIDTH}}Topic: {topic.topic:<{width}} | "
            f"Type: {topic.type:<{type_width}} | Count: {topic.count} | "
            f"Serialization Format: {topic.serialization_format}"
        )
    if not info.topics:
        lines.append(line("Topic information", "(none)"))
    return "\n".join(lines)


def repair(path: Path) -> str:
    """Repair ``path`` (each of its segments) in place (see the module docstring); returns
    what was done."""
    return "\n".join(_repair_file(segment) for segment in recording_segments(path))


def _repair_file(path: Path) -> str:
    info = file_info(path)
    if info.complete:
        return f"{path}: complete, nothing to repair"
    fixed = path.with_name(path.name + ".repairing")
    try:
        count, problem = rewrite_recording(path, fixed)
    except BaseException:
        fixed.unlink(missing_ok=True)
        raise
    kept = path.with_name(path.name + ".truncated")
    path.rename(kept)
    fixed.rename(path)
    return f"{path}: repaired ({problem}): {count} messages kept; the original is {kept}"


def main(argv: list[str]) -> int:
    """Print the report (or repair) of each FILE; 1 if any is not a readable recording."""
    parser = argparse.ArgumentParser(prog="eis info", description="Describe MCAP recordings.")
    parser.add_argument("files", nargs="+", metavar="FILE")
    parser.add_argument("--repair", action="store_true",
                        help="rewrite a file cut short by a crash as a complete one")
    args = parser.parse_args(argv)
    setup_logging("info", logging.WARNING)
    if args.repair:
        return _repair_all(args.files)
    status = 0
    for i, path in enumerate(args.files):
        try:
            info = recording_info(path)
        except RecordingError as exc:
            print(f"eis info: {exc}", file=sys.stderr)
            status = 1
            continue
        if i:
            print()
        print(format_info(info))
    return status


def _repair_all(files: list[str]) -> int:
    status = 0
    for name in files:
        try:
            print(repair(Path(name)))
        except (RecordingError, OSError) as exc:
            print(f"eis info: cannot repair {name}: {exc}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
