"""TRANSIENT_LOCAL topics (/map, /mapper/regions, /camera/camera_info): a late joiner gets the
last message at once, from the publisher's cache (Zenoh's advanced publisher and querying
subscriber, as rmw_zenoh declares them), on an open hub and under the hub's access control,
where only the topic's readers get it; a ROS 2 node's transient-local subscriber (rmw_zenoh's
advanced subscriber on the exact key) gets it too. VOLATILE topics are not replayed."""

from __future__ import annotations

import time

import pytest
import zenoh
import zenoh.ext

from services.bus import codec, schema
from services.bus.zenoh_bus import Bus, BusConfig, Inbox, Received
from services.launch.credentials import Credentials
from tests.bus.conftest import client_of
from tests.bus.rmw_zenoh_format import dds_type, expected_hash
from tests.bus.sample_messages import sample

LATCHED = [t for t in schema.TOPICS if t.qos.transient_local]
WAIT_S = 10.0  # a bound on waiting, never an assertion


def _grid(version: int) -> object:
    grid = sample(schema.MAP)
    grid.info.map_load_time.sec = version  # tells the versions apart
    return grid


def _first(inbox: Inbox) -> Received | None:
    return inbox.get(timeout_s=WAIT_S)


def test_the_latched_topics_are_the_maps_regions_and_intrinsics() -> None:
    assert {t.name for t in LATCHED} == {"/map", "/mapper/regions", "/camera/camera_info"}
    assert all(t.qos.depth == 1 and t.qos.reliable for t in LATCHED)


@pytest.mark.parametrize("topic", LATCHED, ids=lambda t: t.name)
def test_a_late_subscriber_gets_the_last_message_at_once(zenoh_hub: str,
                                                         topic: schema.Topic) -> None:
    with Bus(BusConfig(connect=(zenoh_hub,)), topic.owner) as owner:
        msgs = [sample(topic), sample(topic)]
        if topic is schema.MAP:
            msgs = [_grid(1), _grid(2)]
        for msg in msgs:
            owner.publish(topic, msg)
        time.sleep(0.3)  # nobody listens yet: a volatile topic would lose both
        with Bus(BusConfig(connect=(zenoh_hub,)), "late") as late:
            inbox = Inbox(late, (topic,))
            got = _first(inbox)
            time.sleep(0.5)
            more = inbox.drain()
    assert got is not None, f"the late subscriber of {topic.name} got nothing"
    assert codec.encode(got.msg) == codec.encode(msgs[-1])  # the newest only (depth 1)
    assert got.meta.seq == len(msgs) and more == []


def test_a_volatile_topic_is_not_replayed(zenoh_hub: str) -> None:
    with Bus(BusConfig(connect=(zenoh_hub,)), "robot_io") as robot:
        robot.publish(schema.SCAN, sample(schema.SCAN))
        time.sleep(0.3)
        with Bus(BusConfig(connect=(zenoh_hub,)), "late") as late:
            inbox = Inbox(late, (schema.SCAN,))
            time.sleep(1.0)
            assert inbox.drain() == []


def test_a_ros2_transient_local_subscriber_gets_the_map(zenoh_hub: str) -> None:
    """rmw_zenoh's subscription of a TRANSIENT_LOCAL topic: an advanced subscriber on the
    exact key, history of late-detected publishers, depth samples
    (release/jazzy/rmw_zenoh_cpp src/detail/rmw_subscription_data.cpp:192-208)."""
    key = f"0/map/{dds_type(schema.MAP.type)}/{expected_hash(schema.MAP.type, 'jazzy')}"
    got: list[zenoh.Sample] = []
    with Bus(BusConfig(connect=(zenoh_hub,)), "mapper") as mapper:
        mapper.publish(schema.MAP, _grid(7))
        time.sleep(0.3)
        with zenoh.open(BusConfig(connect=(zenoh_hub,)).zenoh_config()) as ros:
            sub = zenoh.ext.declare_advanced_subscriber(
                ros, key, got.append,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
                subscriber_detection=True)
            deadline = time.monotonic() + WAIT_S
            while not got and time.monotonic() < deadline:
                time.sleep(0.05)
            sub.undeclare()
    assert len(got) == 1 and str(got[0].key_expr) == key
    assert codec.decode(got[0].payload.to_bytes(), schema.MAP.type).info.map_load_time.sec == 7


def test_under_access_control_the_readers_get_the_cached_map(
        acl_hub: tuple[str, Credentials]) -> None:
    """The planner (a reader of /map) joining late gets the mapper's cached map; perception
    (not a reader) gets nothing, neither live nor from the cache."""
    with Bus(client_of(acl_hub, "mapper"), "mapper") as mapper:
        mapper.publish(schema.MAP, _grid(3))
        time.sleep(0.3)
        with (Bus(client_of(acl_hub, "planner"), "planner") as planner,
              Bus(client_of(acl_hub, "perception"), "perception") as perception):
            reader, outsider = Inbox(planner, (schema.MAP,)), Inbox(perception, (schema.MAP,))
            got = _first(reader)
            mapper.publish(schema.MAP, _grid(4))
            live = _first(reader)
            time.sleep(0.5)
            assert outsider.drain() == []
    assert got is not None and got.msg.info.map_load_time.sec == 3
    assert live is not None and live.msg.info.map_load_time.sec == 4
