"""``eis replay FILE``: regression-check a service against a recording, or play it back.

- ``eis replay FILE --service NAME --check``: a fresh instance of the service (built with the
  argv the recording's metadata says it ran with, or ``--args``) gets the recorded inputs in
  log-time order; every output that differs from the recorded one is printed, and the exit
  code is 1 if any does. A corrupt file, or a recorded input that does not decode (skipped,
  as the live service never got it), is an ``eis replay:`` error line and exit code 2.
- ``eis replay FILE --rate X [--topics T ...] [--loop] [--clock] [--start-offset S]``: publish
  the recording onto the bus paced by log time, like ``ros2 bag play``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import shlex
import sys
import threading
import time
from pathlib import Path

from services.bus import codec, schema, stamps
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.mcap_io import RecordingError, read_metadata, read_recording
from services.bus.zenoh_bus import Bus
from services.replay.check import (
    FLOAT_ATOL,
    FLOAT_RTOL,
    MAX_REPORTED,
    compare,
    run_handler_offline,
)

log = logging.getLogger("replay")

REPLAYABLE = ("mapper", "perception", "planner")


def service_argv(path: Path, service: str, override: str | None) -> list[str]:
    """The argv the service ran with: ``--args`` if given, else the recording's metadata."""
    if override is not None:
        return shlex.split(override)
    services = read_metadata(path).get("eis.services", {})
    if service not in services:
        raise RecordingError(f"{path} does not say how {service} was started; pass --args")
    return json.loads(services[service])


def check(path: Path, service: str, args_override: str | None, exact: bool = False) -> int:
    """Run the check; prints a report and returns the exit code."""
    module = importlib.import_module(f"services.{service}.node")
    handler = module.build_handler(service_argv(path, service, args_override))
    records = list(read_recording(path))
    t0 = time.perf_counter()
    corrupt: list[str] = []
    replayed = run_handler_offline(handler, records, corrupt)
    wall_s = time.perf_counter() - t0
    outputs = set(handler.outputs)
    recorded = [(r.topic, r.payload) for r in records if r.topic in outputs]
    result = compare(recorded, replayed, exact=exact)
    for name, count in result.compared.items():
        print(f"  {name}: {count} messages compared")
    for diff in result.differences[:MAX_REPORTED]:
        print(f"  DIFF {diff}")
    if len(result.differences) > MAX_REPORTED:
        print(f"  ... and {len(result.differences) - MAX_REPORTED} more differences")
    if result.rounded:
        print(f"  {result.rounded} message(s) equal within float rounding "
              f"(relative {FLOAT_RTOL:g}, absolute {FLOAT_ATOL:g}), not in bytes")
    verdict = "OK" if result.ok else f"FAILED ({len(result.differences)} differences)"
    print(f"replay check of {service} on {path}: {verdict} in {wall_s:.2f} s")
    for line in corrupt[:MAX_REPORTED]:
        print(f"eis replay: {path}: corrupt: {line}", file=sys.stderr)
    if corrupt:
        print(f"eis replay: {path}: {len(corrupt)} corrupt input message(s) skipped",
              file=sys.stderr)
        return 2
    return 0 if result.ok else 1


def play(path: Path, args: argparse.Namespace, stop: threading.Event) -> int:
    """Publish the recording onto the bus paced by log time / rate."""
    wanted = set(args.topics) if args.topics else None
    with Bus(bus_config(args), "replay") as bus:
        time.sleep(0.5)  # let subscribers' interest reach this session
        while True:
            count = _play_once(bus, path, args, wanted, stop)
            log.info("played %d messages", count)
            if not args.loop or stop.is_set():
                return 0


def _play_once(
    bus: Bus, path: Path, args: argparse.Namespace, wanted: set[str] | None, stop: threading.Event
) -> int:
    first_ns: int | None = None
    wall0 = time.monotonic()
    count = 0
    for rec in read_recording(path):
        if stop.is_set():
            break
        if first_ns is None:
            first_ns = rec.log_time_ns + int(args.start_offset * 1e9)
        if rec.log_time_ns < first_ns or (wanted and rec.topic.name not in wanted):
            continue
        due = wall0 + (rec.log_time_ns - first_ns) / 1e9 / args.rate
        if due > time.monotonic():
            stop.wait(due - time.monotonic())
        if args.clock and rec.topic is not schema.CLOCK:
            clock = codec.make(schema.CLOCK.type, clock=stamps.from_ns(_sim_stamp_ns(rec)))
            bus.publish(schema.CLOCK, clock)
        bus.publisher(rec.topic).publish_raw(rec.payload, rec.publish_time_ns)
        count += 1
    return count


def _sim_stamp_ns(rec: object) -> int:
    """The message's header stamp (sim time; a recording's publish time is the wall clock
    at send, as in rosbag2); the publish time for messages without a header."""
    try:
        header = getattr(codec.decode(rec.payload, rec.topic.type), "header", None)  # type: ignore[attr-defined]
    except codec.CodecError:
        header = None
    return stamps.to_ns(header.stamp) if header is not None else rec.publish_time_ns  # type: ignore[attr-defined]


def main(argv: list[str]) -> int:
    """Entry point of ``eis replay``."""
    p = argparse.ArgumentParser(prog="eis replay", description=__doc__.split("\n\n")[0])
    p.add_argument("file", type=Path)
    p.add_argument("--service", choices=REPLAYABLE, help="service to check (with --check)")
    p.add_argument("--check", action="store_true", help="diff the service's outputs")
    p.add_argument("--exact", action="store_true",
                   help="with --check: outputs must equal the recording byte for byte (the "
                        "default allows float rounding, which differs between CPUs)")
    p.add_argument("--args", default=None, help="the service's argv (default: recorded)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    p.add_argument("--topics", nargs="*", default=None, help="play only these topics")
    p.add_argument("--loop", action="store_true", help="play again and again")
    p.add_argument("--clock", action="store_true", help="publish /clock from the stamps")
    p.add_argument("--start-offset", type=float, default=0.0, help="skip the first S seconds")
    add_bus_args(p)
    args = p.parse_args(argv)
    setup_logging("replay")
    try:
        if args.check:
            if not args.service:
                p.error("--check needs --service")
            return check(args.file, args.service, args.args, args.exact)
        if args.rate <= 0:
            p.error("--rate must be positive")
        return play(args.file, args, stop_on_signals())
    except RecordingError as exc:
        print(f"eis replay: {exc}", file=sys.stderr)
        return 2
