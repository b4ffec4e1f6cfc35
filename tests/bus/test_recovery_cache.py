"""What a restarted recorder missed, it gets from the publishers: every publisher keeps its
last samples (Zenoh's advanced publisher cache, ``mission_log.recovery_depth``) and the
recorder's subscribers ask for them, under the hub's access control, where no other identity
may; a lockstep robot_io sees the recorder go down and come back (``RecorderWatch``)."""

from __future__ import annotations

import threading
import time

from services.bus import codec, schema
from services.bus.mission_log import recovery_depth
from services.bus.node_runner import RecorderWatch
from services.bus.zenoh_bus import Bus, Inbox, Received
from services.launch.credentials import Credentials
from tests.bus.conftest import client_of
from tests.bus.sample_messages import sample

WAIT_S = 10.0  # a bound on waiting, never an assertion


def _until(predicate, timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.05)
    return predicate()


def test_every_topic_keeps_samples_for_the_recorder() -> None:
    assert all(recovery_depth(t) >= max(16, t.qos.depth) for t in schema.TOPICS)
    assert recovery_depth(schema.SCAN) >= 1000 and recovery_depth(schema.IMAGE) == 16


def test_a_restarted_recorder_gets_what_was_sent_while_it_was_down(
        acl_hub: tuple[str, Credentials]) -> None:
    scans = [sample(schema.SCAN) for _ in range(5)]
    for k, scan in enumerate(scans):
        scan.header.stamp.sec = k
    with Bus(client_of(acl_hub, "robot_io"), "robot_io") as robot:
        for scan in scans:
            robot.publish(schema.SCAN, scan)
        robot.publish(schema.ROBOT_STATUS, sample(schema.ROBOT_STATUS))
        time.sleep(0.3)  # nobody listens: a plain subscriber would get none of them
        with (Bus(client_of(acl_hub, "recorder"), "recorder") as recorder,
              Bus(client_of(acl_hub, "mapper"), "mapper") as mapper):
            got: list[Received] = []
            for topic in (schema.SCAN, schema.ROBOT_STATUS):
                recorder.subscribe(topic, got.append, raw=True, history=recovery_depth(topic))
            other: list[Received] = []  # a reader, but not the recorder: no history for it
            mapper.subscribe(schema.SCAN, other.append, history=recovery_depth(schema.SCAN))
            plain = Inbox(mapper, (schema.ROBOT_STATUS,))
            assert _until(lambda: len(got) >= 6)
            robot.publish(schema.SCAN, scans[0])  # live again
            assert _until(lambda: len(got) >= 7 and other)
            time.sleep(0.3)
    by_topic = [(r.topic.name, r.meta.seq) for r in got]
    assert sorted(by_topic) == sorted([("/scan", k) for k in range(1, 7)]
                                      + [("/robot/status", 1)])
    recovered = [r for r in got if r.topic is schema.SCAN][:5]
    assert [codec.decode(r.payload, schema.SCAN.type).header.stamp.sec for r in recovered] == [
        0, 1, 2, 3, 4]
    assert all(r.meta.gid == recovered[0].meta.gid for r in recovered)  # robot_io's GID
    assert [r.meta.seq for r in other] == [6] and plain.drain() == []


def test_robot_io_sees_the_recorder_go_down_and_come_back(
        acl_hub: tuple[str, Credentials]) -> None:
    stop = threading.Event()
    with Bus(client_of(acl_hub, "robot_io"), "robot_io") as robot:
        watch = RecorderWatch(robot)
        try:
            assert not watch.down() and not watch.wait(0.2, stop)  # never had a recorder
            with Bus(client_of(acl_hub, "recorder"), "recorder") as recorder:
                recorder.declare_alive()
                assert _until(lambda: watch.seen) and not watch.down()
            assert _until(watch.down)
            back = threading.Timer(0.3, lambda: restarted.declare_alive())
            with Bus(client_of(acl_hub, "recorder"), "recorder") as restarted:
                back.start()
                assert watch.wait(WAIT_S, stop) and not watch.down()
                back.join()
            assert _until(watch.down)
            assert not watch.wait(0.2, stop) and not watch.down()  # given up: no more holds
        finally:
            watch.close()
