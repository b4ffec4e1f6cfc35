"""Bus and recorder figures: loopback round-trip latency, and MCAP recording throughput.

1. Round trip between two processes over the Bus (raw payloads, rmw_zenoh keys, an embedded
   hub on a free loopback port): this process publishes on ``/bench/ping``, an echo process
   republishes each payload on ``/bench/pong``; median and p99 for a LaserScan (1081 beams,
   with intensities) and a 640x480 rgb8 Image. CDR encode/decode costs are printed apart.
2. Recorder throughput: ``McapRecordingWriter`` alone (in this process, the 100 Hz scan +
   10 Hz image mix), and the recorder process fed by ``services.recorder.loadgen`` at several
   times the testbed's rates (messages published vs recorded).

Run: ``python benchmarks/bus.py`` (``--quick`` for fewer samples).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from services.bus import codec, schema
from services.bus.lifecycle import stop_on_signals
from services.bus.mcap_io import McapRecordingWriter, read_recording
from services.bus.schema import Topic
from services.bus.zenoh_bus import Bus, BusConfig, Received
from services.recorder.loadgen import image_message, scan_message, wait_for_subscribers

COMMAND = "python benchmarks/bus.py"


def bench_topics(type_name: str) -> tuple[Topic, Topic]:
    """Private ping and pong topics of one message type (not in the contract)."""
    short = type_name.rsplit("/", 1)[-1].lower()
    return (
        Topic(f"/bench/ping_{short}", type_name, doc="benchmark"),
        Topic(f"/bench/pong_{short}", type_name, doc="benchmark"),
    )


TYPES = ("sensor_msgs/msg/LaserScan", "sensor_msgs/msg/Image")


def echo_main(endpoint: str) -> int:
    """The echo process: republish every ping payload on the matching pong topic."""
    stop = stop_on_signals()
    with Bus(BusConfig(connect=(endpoint,)), "bench-echo") as bus:
        for type_name in TYPES:
            ping, pong = bench_topics(type_name)
            publisher = bus.publisher(pong)

            def echo(received: Received, publisher=publisher) -> None:
                publisher.publish_raw(received.payload, received.meta.source_ts_ns or 0)

            bus.subscribe(ping, echo, raw=True)
        bus.declare_alive()
        stop.wait()
    return 0


def free_tcp_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def round_trips(bus: Bus, type_name: str, payload: bytes, count: int) -> np.ndarray:
    """``count`` ping-pong round trips of ``payload`` (seconds), after 20 warm-up ones."""
    ping, pong = bench_topics(type_name)
    replies: queue.SimpleQueue[int] = queue.SimpleQueue()
    bus.subscribe(pong, lambda r: replies.put(time.perf_counter_ns()), raw=True)
    publisher = bus.publisher(ping)
    if not wait_for_subscribers(bus, [ping], 10.0):
        raise RuntimeError("the echo process does not subscribe")
    time.sleep(0.3)  # the echo's pong publisher must see our pong subscriber too
    samples = []
    for i in range(count + 20):
        start = time.perf_counter_ns()
        publisher.publish_raw(payload, i)
        end = replies.get(timeout=5.0)
        if i >= 20:
            samples.append((end - start) / 1e9)
    return np.array(samples)


def codec_costs(msg: object, type_name: str, repeat: int = 50) -> tuple[float, float]:
    """Median CDR encode and decode time (seconds) of ``msg``."""
    enc, dec = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        payload = codec.encode(msg)
        enc.append(time.perf_counter() - t)
        t = time.perf_counter()
        codec.decode(payload, type_name)
        dec.append(time.perf_counter() - t)
    return float(np.median(enc)), float(np.median(dec))


def latency(quick: bool) -> None:
    """Part 1: round-trip latency between two processes."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    messages = {
        "sensor_msgs/msg/LaserScan": scan_message(0, 1),
        "sensor_msgs/msg/Image": image_message(0, 1),
    }
    counts = {
        "sensor_msgs/msg/LaserScan": 300 if quick else 2000,
        "sensor_msgs/msg/Image": 100 if quick else 500,
    }
    with Bus(BusConfig().hub(endpoint), "bench-hub"):
        echo = subprocess.Popen(
            [sys.executable, __file__, "echo", endpoint],
            stdin=subprocess.DEVNULL,
        )
        try:
            with Bus(BusConfig(connect=(endpoint,)), "bench-ping") as bus:
                if bus.wait_for_nodes(["bench-echo"], 30):
                    raise RuntimeError("the echo process did not come up")
                print("round trip between two processes (loopback, raw payloads):")
                for type_name, msg in messages.items():
                    payload = codec.encode(msg)
                    rtt = round_trips(bus, type_name, payload, counts[type_name])
                    enc, dec = codec_costs(msg, type_name)
                    print(
                        f"  {type_name:<26} {len(payload) / 1e3:8.1f} kB  n={len(rtt):4d}  "
                        f"median {np.median(rtt) * 1e3:6.3f} ms  p99 "
                        f"{np.percentile(rtt, 99) * 1e3:6.3f} ms   "
                        f"(CDR encode {enc * 1e3:.3f} ms, decode {dec * 1e3:.3f} ms)"
                    )
        finally:
            echo.send_signal(signal.SIGTERM)
            echo.wait(timeout=10)


def writer_throughput(quick: bool) -> None:
    """Part 2a: McapRecordingWriter alone, the testbed's mix (10 scans per image)."""
    frames = [codec.encode(image_message(i, i)) for i in range(20)]
    scans = [codec.encode(scan_message(i, i)) for i in range(100)]
    seconds_of_data = 5 if quick else 20
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        start = time.perf_counter()
        with McapRecordingWriter(path) as writer:
            for tick in range(seconds_of_data * 100):
                t_ns = 1_000_000_000 + tick * 10_000_000
                writer.write(schema.SCAN, scans[tick % 100], t_ns, t_ns)
                if tick % 10 == 0:
                    writer.write(schema.IMAGE, frames[(tick // 10) % 20], t_ns, t_ns)
        elapsed = time.perf_counter() - start
        size = path.stat().st_size
        start = time.perf_counter()
        read = sum(1 for _ in read_recording(path))
        read_s = time.perf_counter() - start
    n, mb = writer.message_count, writer.payload_bytes / 1e6
    print("MCAP writer alone (100 Hz LaserScan + 10 Hz 640x480 rgb8, zstd chunks):")
    print(
        f"  {n} messages, {mb:.1f} MB in {elapsed:.2f} s: {n / elapsed:,.0f} msg/s, "
        f"{mb / elapsed:.0f} MB/s ({n / elapsed / 110:.0f}x real time); file {size / 1e6:.1f} MB "
        f"({mb * 1e6 / size:.0f}x smaller), {writer.chunk_count} chunks; read back "
        f"{read} in {read_s:.2f} s"
    )


def recorder_throughput(quick: bool, factor: float) -> None:
    """Part 2b: the recorder process fed by the load generator at ``factor`` x the rates."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    duration_s = 3.0 if quick else 6.0
    env = {**os.environ, "EIS_CONNECT": endpoint}
    with tempfile.TemporaryDirectory() as tmp, Bus(BusConfig().hub(endpoint), "bench-hub"):
        path = Path(tmp) / "rec.mcap"
        recorder = subprocess.Popen(
            [sys.executable, "-m", "services.recorder.node", "-o", str(path)],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        )
        loadgen = subprocess.run(
            [
                sys.executable,
                "-m",
                "services.recorder.loadgen",
                "--duration-s",
                str(duration_s),
                "--scan-hz",
                str(100 * factor),
                "--image-hz",
                str(10 * factor),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        recorder.send_signal(signal.SIGTERM)
        _, err = recorder.communicate(timeout=10)
        report = json.loads(loadgen.stdout.strip().splitlines()[-1])
        published = sum(report["published"].values())
        recorded = 0
        payload_bytes = 0
        first = last = None
        for m in read_recording(path):
            recorded += 1
            payload_bytes += len(m.payload)
            first = m.log_time_ns if first is None else first
            last = m.log_time_ns
    span_s = max((last - first) / 1e9 if first is not None and last is not None else 0.0, 1e-9)
    print(
        f"  x{factor:<4g} ({100 * factor:.0f} Hz scans + {10 * factor:.0f} Hz images): published "
        f"{published} in {report['elapsed_s']:.2f} s, recorded {recorded} "
        f"({recorded / span_s:,.0f} msg/s, {payload_bytes / 1e6 / span_s:.0f} "
        f"MB/s over {span_s:.2f} s)"
    )
    summary = [ln for ln in err.splitlines() if "recorded" in ln]
    if recorded != published:
        print(f"    lost {published - recorded}; recorder said: {summary}")


def main(argv: list[str]) -> int:
    """Run every part, or the echo process."""
    if argv[:1] == ["echo"]:
        return echo_main(argv[1])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples")
    args = parser.parse_args(argv)
    print(f"# {COMMAND}{' --quick' if args.quick else ''}  ({os.cpu_count()} cores)")
    latency(args.quick)
    writer_throughput(args.quick)
    print("recorder process fed by another process over the bus:")
    for factor in (1, 6) if args.quick else (1, 6, 20):
        recorder_throughput(args.quick, factor)
    print(f"reproduce: {COMMAND}{' --quick' if args.quick else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
