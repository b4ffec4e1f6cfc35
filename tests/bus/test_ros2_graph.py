"""The stack in the ROS 2 graph, as rmw_zenoh builds it: from liveliness tokens only.

Every token the services declare parses with a parser written from rmw_zenoh's sources
(``tests/bus/rmw_zenoh_format.py``), names each node and each endpoint of the topic table
with the configured distro's type hash and the table's QoS; a stand-in for a ROS 2 node on
rmw_zenoh (its own tokens, a subscriber on the exact key of its distro) receives our scans
with an attachment whose GID is the one rmw_zenoh derives from our publisher's token; the
distro is configured once (``EIS_ROS_DISTRO``) and releases with the old attachment layout
are refused, at configuration and on the wire. ``tests/launch/test_view.py`` checks the
tokens of the real stack (``eis up``).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from services.bus import codec, schema
from services.bus.ros_graph import Distro, DistroError
from services.bus.zenoh_bus import Bus, BusConfig, Inbox
from services.launch.credentials import Credentials
from tests.bus.conftest import client_of
from tests.bus.rmw_zenoh_format import (
    Token,
    dds_type,
    expected_hash,
    gid,
    parse_attachment,
    parse_token,
)
from tests.bus.sample_messages import sample

DISTROS = ("jazzy", "humble", "kilted")
WAIT_S = 20.0  # a bound on waiting for tokens to propagate, never an assertion


def graph(session: zenoh.Session, domain: int = 0) -> list[Token]:
    """Every rmw_zenoh token visible from ``session``, parsed (duplicates merged)."""
    replies = session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0)
    keys = {str(r.ok.key_expr) for r in replies if r.ok is not None}
    return [parse_token(k) for k in sorted(keys)]


def wait_for_graph(session: zenoh.Session, done: Callable[[list[Token]], bool],
                   domain: int = 0) -> list[Token]:
    """The graph once ``done(tokens)`` holds (or what there is after ``WAIT_S``)."""
    deadline = time.monotonic() + WAIT_S
    tokens = graph(session, domain)
    while not done(tokens) and time.monotonic() < deadline:
        time.sleep(0.2)
        tokens = graph(session, domain)
    return tokens


def graph_problems(tokens: Iterable[Token], distro: str,
                   identities: Iterable[str] = schema.IDENTITIES,
                   every_reader: bool = True) -> list[str]:
    """What the graph lacks or gets wrong against the topic table, for ``identities``:
    one node each; every topic a publisher of its owner and a subscription of each reader
    (or, without ``every_reader``, of the recorder and the viewer, which read everything:
    a service subscribes only to the part of its inputs its code uses), with the table's
    type, the distro's type hash and the table's reliability, durability and depth; no
    endpoint of an identity the table does not name for it."""
    tokens = list(tokens)
    wanted = set(identities)
    problems = []
    nodes = [t.node for t in tokens if t.entity == "NN"]
    problems += [f"no node {n}" for n in sorted(wanted - set(nodes))]
    problems += [f"node {n} twice" for n in sorted(wanted) if nodes.count(n) > 1]
    for topic in schema.TOPICS:
        pubs = [t for t in tokens if t.entity == "MP" and t.topic == topic.name]
        subs = [t for t in tokens if t.entity == "MS" and t.topic == topic.name]
        if topic.owner in wanted and [t.node for t in pubs] != [topic.owner]:
            problems.append(f"{topic.name}: publishers {[t.node for t in pubs]}")
        readers = set(topic.readers) if every_reader else {schema.RECORDER, schema.VIEWER}
        for reader in sorted(readers & wanted):
            if reader not in [t.node for t in subs]:
                problems.append(f"{topic.name}: no subscription of {reader}")
        for t in pubs + subs:
            problems += _endpoint_problems(t, topic, distro)
    return problems


def _endpoint_problems(token: Token, topic: schema.Topic, distro: str) -> list[str]:
    out = []
    if token.type != dds_type(topic.type):
        out.append(f"{token.key}: type {token.type}")
    if token.type_hash != expected_hash(topic.type, distro):
        out.append(f"{token.key}: hash {token.type_hash}, {distro} has "
                   f"{expected_hash(topic.type, distro)}")
    qos = token.qos or {}
    want = {"reliability": 1 if topic.qos.reliable else 2,
            "durability": 1 if topic.qos.transient_local else 2, "depth": topic.qos.depth}
    out += [f"{token.key}: {k} {qos.get(k)} != {v}" for k, v in want.items() if qos.get(k) != v]
    if token.node != topic.owner and token.entity == "MP":
        out.append(f"{token.key}: published by {token.node}, not the owner {topic.owner}")
    if token.entity == "MS" and token.node not in topic.readers:
        out.append(f"{token.key}: {token.node} does not read {topic.name}")
    return out


def _open_identities(endpoint: str, distro: str) -> list[Bus]:
    """A session per identity with the endpoints the table gives it, as the services open
    them (publishers of what it owns, subscriptions of what it reads)."""
    buses = []
    for identity in schema.IDENTITIES:
        bus = Bus(BusConfig(connect=(endpoint,), distro=Distro(distro)), identity)
        for topic in schema.owned_by(identity):
            bus.publisher(topic)
        for topic in schema.read_by(identity):
            bus.subscribe(topic, lambda _r: None)
        buses.append(bus)
    return buses


@pytest.mark.parametrize("distro", DISTROS)
def test_every_token_parses_and_names_each_node_and_endpoint(zenoh_hub: str,
                                                             distro: str) -> None:
    buses = _open_identities(zenoh_hub, distro)
    try:
        with zenoh.open(BusConfig(connect=(zenoh_hub,)).zenoh_config()) as observer:
            tokens = wait_for_graph(observer, lambda ts: not graph_problems(ts, distro))
        assert not graph_problems(tokens, distro), graph_problems(tokens, distro)
        declared = {e.key for bus in buses for e in bus.graph}
        assert declared == {t.key for t in tokens}  # every token parses, none is missing
        for bus in buses:  # one node per session: the node id, then one id per endpoint
            ids = [parse_token(e.key) for e in bus.graph]
            assert {t.zid for t in ids} == {str(bus.session.info.zid())}
            assert [t.id for t in ids] == [str(i) for i in range(len(ids))]
            assert {t.nid for t in ids} == {"0"} and {t.enclave for t in ids} == {"/"}
            for topic_name, pub in bus._publishers.items():  # GID from the token, as rmw_zenoh
                token = next(t for t in ids if t.entity == "MP" and t.topic == topic_name)
                assert pub.gid == gid(token.key)
    finally:
        for bus in buses:
            bus.close()


@pytest.mark.parametrize("distro", DISTROS)
def test_a_ros2_node_on_rmw_zenoh_receives_our_scans(zenoh_hub: str, distro: str) -> None:
    """The stand-in declares what rmw_zenoh declares for a node with one subscription and
    listens on the exact key of its distro, as rmw_zenoh's subscriber does."""
    type_hash = expected_hash(schema.SCAN.type, distro)
    exact = f"0/scan/{dds_type(schema.SCAN.type)}/{type_hash}"
    got: list[zenoh.Sample] = []
    with zenoh.open(BusConfig(connect=(zenoh_hub,)).zenoh_config()) as ros:
        zid = str(ros.info.zid())
        node = f"@ros2_lv/0/{zid}/0/0/NN/%/%/ros2_listener"
        sub_token = (f"@ros2_lv/0/{zid}/0/1/MS/%/%/ros2_listener/%scan/"
                     f"{dds_type(schema.SCAN.type)}/{type_hash}/2::,5:,:,:,,")
        tokens = [ros.liveliness().declare_token(k) for k in (node, sub_token)]
        ros.declare_subscriber(exact, got.append)
        with Bus(BusConfig(connect=(zenoh_hub,), distro=Distro(distro)), "robot_io") as robot:
            publisher = robot.publisher(schema.SCAN)
            ours = wait_for_graph(ros, lambda ts: any(t.entity == "MP" for t in ts))
            publisher_token = next(t for t in ours if t.entity == "MP")
            seen = {t.node for t in ours}
            before_ns = time.time_ns()
            deadline = time.monotonic() + WAIT_S
            while len(got) < 3 and time.monotonic() < deadline:
                publisher.publish(sample(schema.SCAN))
                time.sleep(0.1)
        for token in tokens:
            token.undeclare()
    assert {"ros2_listener", "robot_io"} <= seen
    assert len(got) >= 3
    for sample_ in got:
        assert str(sample_.key_expr) == exact
        scan = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(sample_.payload.to_bytes(),
                                                                schema.SCAN.type)
        assert list(scan.ranges) == list(sample(schema.SCAN).ranges)
        seq, source_ts_ns, sender = parse_attachment(sample_.attachment.to_bytes())
        assert sender == gid(publisher_token.key)  # as rmw_zenoh derives it
        assert before_ns <= source_ts_ns <= time.time_ns()  # the wall clock at publish
    seqs = [parse_attachment(s.attachment.to_bytes())[0] for s in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(got)))  # one publisher, in order


def test_old_attachment_layout_is_refused_on_the_wire(zenoh_hub: str,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    """A sender on rmw_zenoh_cpp before Jazzy 0.2.4 puts the field names in the attachment
    (upstream 0.2.3 attachment_helpers.cpp:70-75): dropped, and the log says why."""
    old = zenoh.ext.z_serialize(("sequence_number", zenoh.ext.Int64(1), "source_timestamp",
                                 zenoh.ext.Int64(5), "source_gid",
                                 [zenoh.ext.UInt8(1)] * 16)).to_bytes()
    with Bus(BusConfig(connect=(zenoh_hub,)), "mapper") as bus, caplog.at_level(logging.ERROR):
        inbox = Inbox(bus, (schema.SCAN,))
        with zenoh.open(BusConfig(connect=(zenoh_hub,)).zenoh_config()) as sender:
            key = f"0/scan/{dds_type(schema.SCAN.type)}/{codec.type_hash(schema.SCAN.type)}"
            deadline = time.monotonic() + WAIT_S
            while not bus.decode_errors["/scan"] and time.monotonic() < deadline:
                sender.put(key, codec.encode(sample(schema.SCAN)), attachment=old)
                time.sleep(0.1)
        assert inbox.drain() == []
    assert "key-named layout of rmw_zenoh_cpp before Jazzy 0.2.4" in caplog.text


@pytest.mark.parametrize("text, name", [(None, "jazzy"), ("humble", "humble"),
                                        ("Jazzy", "jazzy"), ("jazzy/0.2.4", "jazzy"),
                                        ("humble/0.1.2", "humble"), ("kilted/0.6.0", "kilted"),
                                        ("rolling/0.12.0", "rolling")])
def test_the_distro_is_configured_once(monkeypatch: pytest.MonkeyPatch, text: str | None,
                                       name: str) -> None:
    if text is None:
        monkeypatch.delenv("EIS_ROS_DISTRO", raising=False)
    else:
        monkeypatch.setenv("EIS_ROS_DISTRO", text)
    config = BusConfig.from_env()
    assert config.distro.name == name
    hash_ = config.distro.type_hash(schema.MAP.type)
    assert hash_ == ("TypeHashNotSupported" if name == "humble"
                     else codec.type_hash(schema.MAP.type))


@pytest.mark.parametrize("text, says", [
    ("jazzy/0.2.3", "upgrade the ROS 2 side to rmw_zenoh_cpp >= 0.2.4"),
    ("humble/0.1.1", ">= 0.1.2"), ("rolling/0.5.0", ">= 0.6.0"),
    ("iron", "not a ROS 2 distro with rmw_zenoh"), ("jazzy/2.4", "X.Y.Z")])
def test_releases_with_the_old_layout_and_unknown_distros_are_refused(text: str,
                                                                      says: str) -> None:
    with pytest.raises(DistroError) as err:
        Distro.parse(text)
    assert says in str(err.value)


def test_eis_refuses_an_old_release_in_one_line(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet",
                          "--out", str(tmp_path / "run")], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "EIS_ROS_DISTRO": "jazzy/0.2.3"})
    assert out.returncode == 2
    assert out.stderr.startswith("eis: rmw_zenoh_cpp 0.2.3 writes the old key-named")
    assert out.stderr.count("\n") == 1


def test_one_rihs01_hash_serves_jazzy_and_later() -> None:
    """Kilted and Lyrical define our standard types as Jazzy does (rosbags' stores), so the
    Jazzy RIHS01 hashes are theirs too."""
    for topic in schema.TOPICS:
        assert {expected_hash(topic.type, d) for d in ("jazzy", "kilted", "lyrical")} == {
            codec.type_hash(topic.type)}, topic.type


def test_under_access_control_an_identity_declares_its_own_tokens_only(
        acl_hub: tuple[str, Credentials]) -> None:
    """On a hub with the generated access control: the mapper's own node and endpoints reach
    the graph, its forged tokens (robot_io's node, a publisher of /robot/command) do not; the
    operator may read the graph, the mapper may not."""
    with Bus(client_of(acl_hub, "mapper"), "mapper") as mapper:
        mapper.publisher(schema.MAP)
        mapper.subscribe(schema.SCAN, lambda _r: None)
        zid = str(mapper.session.info.zid())
        forged = [f"@ros2_lv/0/{zid}/0/9/NN/%/%/robot_io",
                  f"@ros2_lv/0/{zid}/0/10/MP/%/%/mapper/%robot%command/"
                  f"{dds_type(schema.ROBOT_COMMAND.type)}/"
                  f"{codec.type_hash(schema.ROBOT_COMMAND.type)}/::,10:,:,:,,"]
        fakes = [mapper.session.liveliness().declare_token(k) for k in forged]
        own = {e.key for e in mapper.graph}
        with zenoh.open(client_of(acl_hub, schema.OPERATOR).zenoh_config()) as operator:
            seen = wait_for_graph(operator, lambda ts: own <= {t.key for t in ts})
        looked = graph(mapper.session)
        for fake in fakes:
            fake.undeclare()
    keys = {t.key for t in seen}
    assert own <= keys and not set(forged) & keys
    assert {t.key for t in looked} <= own | set(forged)  # the mapper sees its own tokens only
