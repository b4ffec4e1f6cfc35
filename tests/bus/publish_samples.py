"""A separate process for the exchange tests: publishes every sample message, then bad ones.

Usage: python -m tests.bus.publish_samples ENDPOINT WAIT_FOR_NODE
Waits for the listening test's liveliness token, then sends, per topic, one sample; then on
/scan: garbage bytes, a truncated CDR payload, a Clock payload (wrong type) and a sample of
another type name on the same topic; then one valid scan.
"""

from __future__ import annotations

import sys
import time

from services.bus import codec, schema
from services.bus.zenoh_bus import Bus, BusConfig, data_key, pack_attachment
from tests.bus.sample_messages import sample


def main(endpoint: str, wait_for: str) -> int:
    with Bus(BusConfig(connect=(endpoint,)), "sample-publisher") as bus:
        if bus.wait_for_nodes([wait_for], timeout_s=20):
            print("listener never came up", file=sys.stderr)
            return 1
        time.sleep(0.3)  # let the listener's subscriptions propagate to this session
        for topic in schema.TOPICS:
            bus.publish(topic, sample(topic))
        scan_key = data_key(0, "/scan", schema.SCAN.type)
        clock_key = data_key(0, "/scan", schema.CLOCK.type)
        good = codec.encode(sample(schema.SCAN))
        att = pack_attachment(1, 0, b"\x01" * 16)
        bus.session.put(scan_key, b"\xde\xad\xbe\xef garbage", attachment=att)
        bus.session.put(scan_key, good[: len(good) // 3], attachment=att)
        bus.session.put(scan_key, codec.encode(sample(schema.CLOCK)), attachment=att)
        bus.session.put(clock_key, codec.encode(sample(schema.CLOCK)), attachment=att)
        bus.session.put(scan_key, good, attachment=b"short")
        bus.publish(schema.SCAN, sample(schema.SCAN))
        time.sleep(0.5)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
