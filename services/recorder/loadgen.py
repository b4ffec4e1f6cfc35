"""Synthetic sensor load for the recorder's tests and benchmarks: LaserScans and rgb8 Images.

``python -m services.recorder.loadgen --duration-s 2 --scan-hz 100 --image-hz 10`` waits for the
recorder's liveliness token, publishes for the given time at the given rates, and prints one
JSON line: what it published (counts, first stamps, periods), so a test can check the
recording against it. Message content is a pure function of (index, stamp), see
:func:`scan_message` and :func:`image_message`, so a reader can rebuild every expected message.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from typing import Any

import numpy as np

from services.bus import codec, schema, stamps
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import Bus, data_key

log = logging.getLogger("loadgen")

LINGER_S = 0.3  # after the last put, before closing the session (let Zenoh flush)


def wait_for_subscribers(bus: Bus, topics: list[schema.Topic], timeout_s: float) -> bool:
    """Wait until Zenoh reports a matching subscriber on each topic's key (True if so).

    A liveliness token can arrive before the subscriber declarations that preceded it (they
    may travel over different links), and a put with no known subscriber is dropped.
    """
    deadline = time.monotonic() + timeout_s
    for topic in topics:
        key = data_key(bus.config.domain_id, topic.name, topic.type)
        probe = bus.session.declare_publisher(key)
        try:
            while not probe.matching_status.matching:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.01)
        finally:
            probe.undeclare()
    return True


def scan_message(index: int, stamp_ns: int, beams: int = 1081) -> Any:
    """LaserScan ``index``: 270 deg, ranges and intensities that change with the index."""
    k = np.arange(beams)
    ranges = (0.5 + ((index * 7 + k) % 200) * 0.02).astype(np.float32)
    return codec.make(
        "sensor_msgs/msg/LaserScan",
        header=stamps.header(stamp_ns, "laser"),
        angle_min=float(np.float32(-2.356194)),
        angle_max=float(np.float32(2.356194)),
        angle_increment=float(np.float32(4.712389 / max(beams - 1, 1))),
        scan_time=0.01,
        range_min=0.05,
        range_max=30.0,
        ranges=ranges,
        intensities=((index + k) % 256).astype(np.float32),
    )


def image_message(index: int, stamp_ns: int, width_px: int = 640, height_px: int = 480) -> Any:
    """rgb8 Image ``index``: a gradient that shifts with the index (compresses like sim frames)."""
    x = (np.arange(width_px) % 256).astype(np.uint8)
    y = (np.arange(height_px) % 256).astype(np.uint8)[:, None]
    rgb = np.empty((height_px, width_px, 3), dtype=np.uint8)
    rgb[..., 0] = x + np.uint8(3 * index % 256)  # uint8 arithmetic wraps: mod 256
    rgb[..., 1] = y + np.uint8(index % 256)
    rgb[..., 2] = x + y
    return codec.make(
        "sensor_msgs/msg/Image",
        header=stamps.header(stamp_ns, "camera"),
        height=height_px,
        width=width_px,
        encoding="rgb8",
        is_bigendian=0,
        step=width_px * 3,
        data=rgb.reshape(-1),
    )


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The load generator's flags."""
    parser = argparse.ArgumentParser(prog="loadgen", description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=2.0)
    parser.add_argument("--scan-hz", type=float, default=100.0, help="0: no scans")
    parser.add_argument("--image-hz", type=float, default=10.0, help="0: no images")
    parser.add_argument("--beams", type=int, default=1081)
    parser.add_argument("--width-px", type=int, default=640)
    parser.add_argument("--height-px", type=int, default=480)
    parser.add_argument("--wait-for", default="recorder", help="node to wait for ('' = none)")
    parser.add_argument("--wait-s", type=float, default=30.0)
    add_bus_args(parser)
    return parser.parse_args(argv)


def main(argv: list[str]) -> int:
    """Publish the load; 0 when done, 1 if the awaited node never came up."""
    args = parse_args(argv)
    setup_logging("loadgen")
    stop = stop_on_signals()
    streams = [
        (schema.SCAN, args.scan_hz, lambda i, t: scan_message(i, t, args.beams)),
        (
            schema.IMAGE,
            args.image_hz,
            lambda i, t: image_message(i, t, args.width_px, args.height_px),
        ),
    ]
    streams = [s for s in streams if s[1] > 0]
    with Bus(bus_config(args), "loadgen") as bus:
        for topic, _, _ in streams:
            bus.publisher(topic)
        if args.wait_for and bus.wait_for_nodes([args.wait_for], args.wait_s, stop):
            log.error("%s did not come up within %.0f s", args.wait_for, args.wait_s)
            return 1
        if args.wait_for and not wait_for_subscribers(bus, [t for t, _, _ in streams], 5.0):
            log.error("no subscriber matches the published topics")
            return 1
        t0_ns = time.time_ns()
        start = time.monotonic()
        periods_ns = [round(1e9 / hz) for _, hz, _ in streams]
        counts = [0] * len(streams)
        totals = [int(args.duration_s * hz + 1e-9) for _, hz, _ in streams]
        while not stop.is_set():
            due = [
                (counts[s] * periods_ns[s], s) for s in range(len(streams)) if counts[s] < totals[s]
            ]
            if not due:
                break
            offset_ns, s = min(due)
            delay_s = start + offset_ns / 1e9 - time.monotonic()
            if delay_s > 0:
                time.sleep(delay_s)
            topic, _, build = streams[s]
            bus.publish(topic, build(counts[s], t0_ns + offset_ns))
            counts[s] += 1
        elapsed_s = time.monotonic() - start
        time.sleep(LINGER_S)
    report = {
        "published": {streams[s][0].name: counts[s] for s in range(len(streams))},
        "t0_ns": t0_ns,
        "periods_ns": {streams[s][0].name: periods_ns[s] for s in range(len(streams))},
        "elapsed_s": round(elapsed_s, 3),
    }
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
