"""Who may do what on the bus: the hub's authentication and access control, made from the schema.

Pure: the topic table (``services.bus.schema``) in, Zenoh config dicts and JSON5 text out; the
launcher (``eis up``) and compose (``deploy/zenohd.json5``, ``eis access config``) both use it.

Mechanism: Zenoh's own user/password authentication (``transport.auth.usrpwd``: the hub holds
a ``user:password`` dictionary file, each session its own user and password) and the hub's
``access_control`` with ``default_permission: deny``, one ACL subject per username. Why
user/password and not mutual TLS: per-run credentials are one random string per identity
(no CA, certificates or expiry to manage, nothing to install), zenohd reads the same
dictionary from a compose secret, the ACL subjects are the usernames, and the stack's links
are loopback or a compose network, where TLS's encryption would only cost time on 1.2 MB
images. The handshake proves the password without sending it; a deployment whose links leave
the machine should add TLS links, and its ACL subjects could then be certificate names.

Every authenticated session is a *client* of the hub, so every message passes the hub's ACL.
Peers link to each other directly by gossip and those links bypass the hub: measured with
zenoh 1.10.2 (a router with an ACL, peers "alice" and "bob"): without authentication alice's
put on a key the ACL denies her reached bob over their direct link; with authentication the
peers did not link to each other and nothing reached bob at all, even allowed puts; as clients,
the allowed put arrived and the denied one did not, and a session without (or with a wrong)
password could not open. Per-peer ACLs would need every peer to hold every password (to check
the others), so one leaked service would be every service.

Rules of an identity (its username), on keys of ``domain_id``:

- ``put`` (ingress) on ``<domain>/<topic>/<its DDS type>/*`` of each topic it owns: nobody else
  can publish a topic, nor the owner another type on it;
- ``declare_subscriber`` (egress) on its own topics (``<domain>/<topic>/**``), so the hub may
  tell a publisher that someone listens (matching status);
- ``declare_subscriber`` (ingress) and ``put`` (egress) on ``<domain>/<topic>/**`` of each topic
  it reads;
- ``liveliness_token`` (ingress) on its own ``eis/@alive/<domain>/<identity>`` only (no one can
  pretend another node is alive); ``liveliness_token`` (egress), ``liveliness_query`` and
  ``declare_liveliness_subscriber`` (ingress) on ``eis/@alive/<domain>/*`` (waiting for nodes).

- the ROS 2 graph (``services.bus.ros_graph``): ``liveliness_token`` (ingress) on rmw_zenoh's
  tokens of its own node only, ``@ros2_lv/<domain>/*/*/*/NN/%/%/<identity>``, with ``MP``
  tokens for the topics it owns and ``MS`` tokens for those it reads (its node name, each topic
  and DDS type fixed, any zid, ids, type hash and QoS): no identity can make another appear in
  ``ros2 node list`` or claim a topic in ``ros2 topic info``; the operator and the viewer may
  also look at the graph (``liveliness_query``, ``declare_liveliness_subscriber``, and
  ``liveliness_token`` egress on ``@ros2_lv/<domain>/**``);
- TRANSIENT_LOCAL topics (Zenoh's advanced publisher and subscriber, as rmw_zenoh): the owner
  may declare its cache's queryable, its publisher token and put its heartbeats on
  ``<domain>/<topic>/<its DDS type>/*/@adv/pub/**``, reply with its own samples, and be asked
  (queries, heartbeat subscribers) on ``<domain>/<topic>/**/@adv/**``; each reader may query
  there, see the publisher tokens and heartbeats, receive the replies, and declare its own
  subscriber token under ``.../@adv/sub/**``.
- the recovery caches (``services.bus.mission_log.recovery_depth``): every owner's publisher
  of every topic keeps its last samples, with the same cache rules as above; only the
  recorder, restarted after a crash, asks for them, so it has the readers' history rules on
  every topic it reads.

- the mission's log (``services.bus.mission_log``): the recorder declares the queryable on
  ``eis/@log/<domain>/**`` and replies; every other identity may query, and receive the
  replies of, its own ``eis/@log/<domain>/<identity>/**`` only.

Anything else, by anyone (a session without credentials included), is denied.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from services.bus import codec, schema
from services.bus.mission_log import LOG_PREFIX
from services.bus.ros_graph import (
    ADMIN_SPACE,
    NODE,
    PUBLISHER,
    ROOT,
    SUBSCRIPTION,
    mangle,
    ros_node_name,
)
from services.bus.zenoh_bus import ALIVE_PREFIX

# identities that may look at the whole ROS graph (`eis up` as the operator, the live view)
GRAPH_VIEWERS = (schema.OPERATOR, schema.VIEWER)

# compose: the router listens inside its container; the dictionary is a compose secret
COMPOSE_LISTEN = ("tcp/[::]:7447",)
COMPOSE_DICTIONARY_FILE = "/run/secrets/zenoh_credentials"


def data_keys(topic: schema.Topic, domain_id: int) -> str:
    """Every key of ``topic``: what its subscribers declare and what reaches them."""
    return f"{domain_id}/{topic.key_name}/**"


def put_key(topic: schema.Topic, domain_id: int) -> str:
    """The keys a topic's owner may put on: its topic and type, any type hash."""
    return f"{domain_id}/{topic.key_name}/{codec.dds_type_name(topic.type)}/*"


def graph_keys(identity: str, domain_id: int) -> list[str]:
    """The rmw_zenoh tokens ``identity`` may declare: its node's, and an ``MP`` / ``MS``
    token per topic it owns / reads (``services.bus.ros_graph`` has the layout)."""
    node = f"{mangle(ROOT)}/{mangle(ROOT)}/{ros_node_name(identity)}"
    ids = f"{ADMIN_SPACE}/{domain_id}/*/*/*"
    keys = [f"{ids}/{NODE}/{node}"]
    for kind, topics in ((PUBLISHER, schema.owned_by(identity)),
                         (SUBSCRIPTION, schema.read_by(identity))):
        keys += [f"{ids}/{kind}/{node}/{mangle(t.name)}/{mangle(codec.dds_type_name(t.type))}/*/*"
                 for t in topics]
    return keys


def advanced_keys(topic: schema.Topic, domain_id: int) -> str:
    """Where Zenoh's advanced subscribers of ``topic`` ask for history and recovery, and see
    publishers (``<key>/@adv/...``; '@adv' is a verbatim chunk, so ``/**`` alone misses it)."""
    return f"{domain_id}/{topic.key_name}/**/@adv/**"


def cache_keys(topic: schema.Topic, domain_id: int) -> str:
    """The owner's advanced-publisher keys: cache queryable, token, heartbeats."""
    return f"{put_key(topic, domain_id)}/@adv/pub/**"


def _latched_rules(identity: str, domain_id: int) -> list[dict[str, Any]]:
    """The rules of the advanced publisher and subscriber of TRANSIENT_LOCAL topics, and of
    the recovery caches of every topic (its owner serves, the recorder asks)."""
    owned = list(schema.owned_by(identity))
    read = [t for t in schema.read_by(identity)
            if t.qos.transient_local or identity == schema.RECORDER]
    latched = [t for t in read if t.qos.transient_local]
    return [
        _rule(f"{identity}/cache", ["declare_queryable", "liveliness_token", "put"], "ingress",
              (cache_keys(t, domain_id) for t in owned)),
        _rule(f"{identity}/cache-reply", ["reply"], "ingress",
              (put_key(t, domain_id) for t in owned)),
        _rule(f"{identity}/cache-asked", ["query", "declare_subscriber"], "egress",
              (advanced_keys(t, domain_id) for t in owned)),
        _rule(f"{identity}/history", ["query", "declare_subscriber", "liveliness_query",
                                      "declare_liveliness_subscriber"], "ingress",
              (advanced_keys(t, domain_id) for t in read)),
        _rule(f"{identity}/history-in", ["reply"], "egress",
              (data_keys(t, domain_id) for t in read)),
        _rule(f"{identity}/heartbeat", ["put", "liveliness_token"], "egress",
              (advanced_keys(t, domain_id) for t in read)),
        _rule(f"{identity}/detected", ["liveliness_token"], "ingress",
              (f"{domain_id}/{t.key_name}/**/@adv/sub/**" for t in latched)),
    ]


def _graph_rules(identity: str, domain_id: int) -> list[dict[str, Any]]:
    """Its own rmw_zenoh tokens; the whole graph for the operator and the viewer."""
    rules = [_rule(f"{identity}/graph", ["liveliness_token"], "ingress",
                   graph_keys(identity, domain_id))]
    if identity in GRAPH_VIEWERS:
        graph = [f"{ADMIN_SPACE}/{domain_id}/**"]
        rules += [_rule(f"{identity}/see-graph", ["liveliness_token"], "egress", graph),
                  _rule(f"{identity}/ask-graph",
                        ["liveliness_query", "declare_liveliness_subscriber"], "ingress", graph)]
    return rules


def _rule(rule_id: str, messages: Sequence[str], flow: str, keys: Iterable[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": sorted(set(keys))}


def identity_rules(identity: str, domain_id: int = 0) -> list[dict[str, Any]]:
    """The allow rules of one identity (see the module docstring); empty lists are left out."""
    owned, read = schema.owned_by(identity), schema.read_by(identity)
    alive_all = f"{ALIVE_PREFIX}/{domain_id}/*"
    rules = [
        _rule(f"{identity}/put", ["put"], "ingress", (put_key(t, domain_id) for t in owned)),
        _rule(f"{identity}/matching", ["declare_subscriber"], "egress",
              (data_keys(t, domain_id) for t in owned)),
        _rule(f"{identity}/subscribe", ["declare_subscriber"], "ingress",
              (data_keys(t, domain_id) for t in read)),
        _rule(f"{identity}/receive", ["put"], "egress", (data_keys(t, domain_id) for t in read)),
        _rule(f"{identity}/alive", ["liveliness_token"], "ingress",
              [f"{ALIVE_PREFIX}/{domain_id}/{identity}"]),
        _rule(f"{identity}/see-alive", ["liveliness_token"], "egress", [alive_all]),
        _rule(f"{identity}/ask-alive", ["liveliness_query", "declare_liveliness_subscriber"],
              "ingress", [alive_all]),
    ]
    log_own = [f"{LOG_PREFIX}/{domain_id}/{identity}/**"]
    if identity == schema.RECORDER:  # serves the mission's log to restarted services
        log_all = [f"{LOG_PREFIX}/{domain_id}/**"]
        rules += [_rule("recorder/log-serve", ["declare_queryable", "reply"], "ingress", log_all),
                  _rule("recorder/log-asked", ["query"], "egress", log_all)]
    else:  # a restarted identity reads its own part of the log (mission_log.topics_of)
        rules += [_rule(f"{identity}/log-ask", ["query"], "ingress", log_own),
                  _rule(f"{identity}/log-answer", ["reply", "declare_queryable"], "egress",
                        log_own)]
    rules += _graph_rules(identity, domain_id) + _latched_rules(identity, domain_id)
    return [r for r in rules if r["key_exprs"]]


def access_control(domain_id: int = 0, identities: Sequence[str] = schema.IDENTITIES) -> dict:
    """The hub's ``access_control`` section: deny by default, each identity's rules allowed."""
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for identity in identities:
        own = identity_rules(identity, domain_id)
        rules += own
        policies.append({"id": identity, "subjects": [identity],
                         "rules": [r["id"] for r in own]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": identity, "usernames": [identity]} for identity in identities],
        "policies": policies,
    }


def router_config(listen: Sequence[str], dictionary_file: str, domain_id: int = 0) -> dict:
    """A complete hub (Zenoh router) config: listen, require a password, enforce the ACL.

    Scouting is off: no multicast, and no gossip that would tell sessions about each other.
    """
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": dictionary_file}}},
        "access_control": access_control(domain_id),
    }


def compose_router_config() -> dict:
    """The zenohd config of docker-compose.yml (``deploy/zenohd.json5``)."""
    return router_config(COMPOSE_LISTEN, COMPOSE_DICTIONARY_FILE)


def to_json5(config: Mapping[str, Any], header: str = "") -> str:
    """``config`` as JSON5 text (plain JSON, with ``header`` as leading comment lines)."""
    comment = "".join(f"// {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + json.dumps(config, indent=2) + "\n"


def dictionary(passwords: Mapping[str, str]) -> str:
    """The hub's ``user:password`` dictionary file; ValueError for a name it cannot hold."""
    lines = []
    for user, password in passwords.items():
        for what, text in (("name", user), ("password", password)):
            if not text or any(c in text for c in ":\n\r"):
                raise ValueError(f"the {what} of user {user!r} is empty or holds ':' or a newline")
        lines.append(f"{user}:{password}\n")
    return "".join(lines)
