"""The topic table names one owner and the readers of every topic, and the hub's access control
is generated from it: each identity may put only on its own topics and subscribe only to what
its code reads; every other message is denied. Pure: no bus here (tests/launch/test_auth.py
runs the generated config on a hub)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import zenoh

from services.bus import access, schema
from services.bus.ros_graph import PUBLISHER, SUBSCRIPTION, Distro, RosNode, ros_node_name
from services.bus.zenoh_bus import ALIVE_PREFIX

ROOT = Path(__file__).resolve().parents[2]


def test_every_topic_has_one_owner_and_known_readers() -> None:
    assert schema.OPERATOR not in schema.SERVICES
    for topic in schema.TOPICS:
        assert topic.owner in schema.IDENTITIES, topic.name
        assert set(topic.readers) <= set(schema.IDENTITIES), topic.name
        assert schema.RECORDER in topic.readers, f"the recorder does not read {topic.name}"
        assert topic.owner not in topic.readers, topic.name
    assert schema.ESTOP.owner == schema.OPERATOR
    assert schema.ROBOT_COMMAND.owner == "planner"
    assert schema.ROBOT_COMMAND.readers == (schema.RECORDER, schema.VIEWER, "robot_io")
    # the live view reads every topic and publishes none
    assert schema.read_by(schema.VIEWER) == schema.TOPICS and not schema.owned_by(schema.VIEWER)


def _handler_classes() -> dict[str, type]:
    from services.mapper.node import MapperHandler
    from services.perception.node import PerceptionHandler
    from services.planner.executive import Executive
    from services.planner.greedy import GreedyExecutive

    return {"mapper": MapperHandler, "perception": PerceptionHandler, "planner": Executive,
            "planner (greedy)": GreedyExecutive}


def test_readers_and_owners_match_what_the_services_do() -> None:
    for label, cls in _handler_classes().items():
        name = label.split()[0]
        reads = {t.name for t in schema.read_by(name)}
        owns = {t.name for t in schema.owned_by(name)}
        assert {t.name for t in cls.inputs} <= reads, f"{label} reads more than the schema says"
        assert {t.name for t in cls.outputs} <= owns, f"{label} publishes what it does not own"
    # robot_io declares its inputs in an Inbox, its outputs in messages.py
    robot_src = (ROOT / "services/robot_io/node.py").read_text()
    inbox = re.search(r"Inbox\(bus, \(([^)]*)\)\)", robot_src)
    assert inbox is not None
    robot_inputs = {getattr(schema, n).name for n in re.findall(r"schema\.([A-Z_]+)", inbox[1])}
    assert robot_inputs == {t.name for t in schema.read_by("robot_io")}
    messages_src = (ROOT / "services/robot_io/messages.py").read_text()
    robot_outputs = {getattr(schema, n).name for n in re.findall(r"schema\.([A-Z_]+)",
                                                                 messages_src)
                     if isinstance(getattr(schema, n, None), schema.Topic)}
    assert robot_outputs <= {t.name for t in schema.owned_by("robot_io")}
    # eis up follows the mission as the operator
    from services.launch.up import FOLLOWED

    assert set(FOLLOWED) <= set(schema.read_by(schema.OPERATOR))


def _rules_of(acl: dict, identity: str) -> list[dict]:
    policy = next(p for p in acl["policies"] if p["subjects"] == [identity])
    ids = set(policy["rules"])
    return [r for r in acl["rules"] if r["id"] in ids]


def _keys(rules: list[dict], message: str, flow: str) -> set[str]:
    return {k for r in rules if message in r["messages"] and flow in r["flows"]
            for k in r["key_exprs"]}


@pytest.mark.parametrize("identity", schema.IDENTITIES)
def test_each_identity_may_put_its_topics_and_read_its_inputs_only(identity: str) -> None:
    acl = access.access_control(domain_id=3)
    rules = _rules_of(acl, identity)
    assert all(r["permission"] == "allow" for r in rules)
    owned, read = schema.owned_by(identity), schema.read_by(identity)
    # every owner's recovery cache (and TRANSIENT_LOCAL heartbeats); the readers' history and
    # recovery of TRANSIENT_LOCAL topics, and the recorder's history of every topic
    cache = {access.cache_keys(t, 3) for t in owned}
    history = {access.advanced_keys(t, 3) for t in read
               if t.qos.transient_local or identity == schema.RECORDER}
    assert _keys(rules, "put", "ingress") == {access.put_key(t, 3) for t in owned} | cache
    assert _keys(rules, "declare_subscriber", "ingress") == (
        {f"3/{t.key_name}/**" for t in read} | history)
    assert _keys(rules, "put", "egress") == {f"3/{t.key_name}/**" for t in read} | history
    assert _keys(rules, "liveliness_token", "ingress") == (
        {f"{ALIVE_PREFIX}/3/{identity}"} | set(access.graph_keys(identity, 3)) | cache
        | {f"3/{t.key_name}/**/@adv/sub/**" for t in read if t.qos.transient_local})
    graph = {"@ros2_lv/3/**"} if identity in access.GRAPH_VIEWERS else set()
    for r in rules:  # no wildcard beyond one topic (or the ROS graph), no other message kinds
        assert not any(k in ("**", "3/**") for k in r["key_exprs"]), r
        assert not set(r["key_exprs"]) & {"@ros2_lv/3/**"} - graph, r
        assert set(r["messages"]) <= {"put", "declare_subscriber", "liveliness_token",
                                      "liveliness_query", "declare_liveliness_subscriber",
                                      "query", "reply", "declare_queryable"}
    for t in owned:  # the owner may put its own type only
        assert access.put_key(t, 3).endswith(f"::dds_::{t.type.split('/')[-1]}_/*")


def _graph_tokens(identity: str, distro: str, topics_of: str = "own") -> list[str]:
    """The rmw_zenoh tokens a session of ``identity`` declares (node, its publishers and
    subscriptions), or with ``topics_of="others"`` publisher and subscription tokens for
    every topic it neither owns nor reads."""
    node = RosNode(3, "a03755be2e38e04c72d1d1fd15a68cd3", ros_node_name(identity),
                   Distro(distro))
    if topics_of == "own":
        return [node.node.key, *(node.endpoint(PUBLISHER, t).key
                                 for t in schema.owned_by(identity)),
                *(node.endpoint(SUBSCRIPTION, t).key for t in schema.read_by(identity))]
    return [*(node.endpoint(PUBLISHER, t).key for t in schema.TOPICS if t.owner != identity),
            *(node.endpoint(SUBSCRIPTION, t).key for t in schema.TOPICS
              if identity not in t.readers)]


def _allowed(rule_keys: set[str], key: str) -> bool:
    return any(zenoh.KeyExpr(rule).includes(zenoh.KeyExpr(key)) for rule in rule_keys)


@pytest.mark.parametrize("distro", ["jazzy", "humble"])
@pytest.mark.parametrize("identity", schema.IDENTITIES)
def test_each_identity_may_declare_its_own_ros_graph_tokens_and_nothing_else(
        identity: str, distro: str) -> None:
    """Its node, its publishers and subscriptions (any zid, ids, hash); not another
    identity's node, not a publisher of a topic it does not own nor a subscription of one it
    does not read."""
    allowed = _keys(_rules_of(access.access_control(domain_id=3), identity),
                    "liveliness_token", "ingress")
    for who in schema.IDENTITIES:
        for key in _graph_tokens(who, distro):
            assert _allowed(allowed, key) == (who == identity), (identity, key)
    for key in _graph_tokens(identity, distro, topics_of="others"):
        assert not _allowed(allowed, key), key
    looks = _keys(_rules_of(access.access_control(domain_id=3), identity), "liveliness_query",
                  "ingress")
    assert ("@ros2_lv/3/**" in looks) == (identity in (schema.OPERATOR, schema.VIEWER))


def test_only_the_planner_commands_and_only_the_operator_estops() -> None:
    acl = access.access_control()
    cmd, estop = access.put_key(schema.ROBOT_COMMAND, 0), access.put_key(schema.ESTOP, 0)
    putters = {i: _keys(_rules_of(acl, i), "put", "ingress") for i in schema.IDENTITIES}
    assert [i for i, keys in putters.items() if cmd in keys] == ["planner"]
    assert [i for i, keys in putters.items() if estop in keys] == [schema.OPERATOR]


def test_the_acl_denies_by_default_and_is_consistent() -> None:
    acl = access.access_control()
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rule_ids = [r["id"] for r in acl["rules"]]
    assert len(rule_ids) == len(set(rule_ids))
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert set(subjects) == set(schema.IDENTITIES)
    assert all(s["usernames"] == [sid] for sid, s in subjects.items())
    for policy in acl["policies"]:
        assert set(policy["rules"]) <= set(rule_ids) and set(policy["subjects"]) <= set(subjects)
    for rule in acl["rules"]:
        for key in rule["key_exprs"]:
            zenoh.KeyExpr(key)  # a valid key expression


def test_zenoh_accepts_the_router_config() -> None:
    text = access.to_json5(access.router_config(["tcp/127.0.0.1:7447"], "/x/credentials.txt"),
                           "a header\nof two lines")
    assert text.startswith("// a header\n// of two lines\n")
    config = zenoh.Config.from_json5(text)
    got = json.loads(config.get_json("access_control"))
    assert got["default_permission"] == "deny" and len(got["rules"]) > 0
    assert json.loads(config.get_json("transport/auth/usrpwd/dictionary_file")) == (
        "/x/credentials.txt")
    assert json.loads(config.get_json("mode")) == "router"


def test_dictionary_refuses_names_it_cannot_hold() -> None:
    assert access.dictionary({"a": "x1", "b": "y2"}) == "a:x1\nb:y2\n"
    for bad in ({"a:b": "x"}, {"a": "sec:ret"}, {"a": ""}, {"a": "sec\nret"}):
        with pytest.raises(ValueError) as err:
            access.dictionary(bad)
        assert "sec" not in str(err.value)  # a password is never echoed
