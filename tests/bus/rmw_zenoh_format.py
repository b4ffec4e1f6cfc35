"""rmw_zenoh's graph-token and attachment formats, written for the tests from its sources.

Independent of ``services.bus.ros_graph`` (which makes the tokens): a token is parsed as
``Entity::make(const std::string & keyexpr)`` does (release/jazzy/rmw_zenoh_cpp
``src/detail/liveliness_utils.cpp:536-619``, QoS by ``keyexpr_to_qos`` :354-425), a GID is
XXH3-128 of the token key, low 64 bits then high 64 bits (:489-493), and an attachment is
zenoh-ext serialization of (int64 sequence, int64 source timestamp, uint8[16] GID)
(``src/detail/attachment_helpers.cpp:67-82``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import xxhash
import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from services.bus.codec import MSG_DIR

ADMIN_SPACE = "@ros2_lv"
ENTITIES = ("NN", "MP", "MS", "SS", "SC")
# rmw_zenoh's defaults (src/detail/qos.cpp:18-33) and rmw's enum values (rmw/types.h)
DEFAULTS = {"reliability": 1, "durability": 2, "history": 1, "depth": 42}
INFINITE = (9223372036, 854775807)  # RMW_DURATION_INFINITE


@dataclass(frozen=True)
class Token:
    """One parsed liveliness token."""

    key: str
    domain: int
    zid: str
    nid: str
    id: str
    entity: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    type: str | None = None
    type_hash: str | None = None
    qos: dict[str, object] | None = None


def demangle(name: str) -> str:
    """'%' -> '/' (``demangle_name``, :711-722)."""
    return name.replace("%", "/")


def parse_qos(text: str) -> dict[str, object]:
    """``keyexpr_to_qos``: rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:liv,lease_s,lease_ns."""
    parts = text.split(":")
    if len(parts) < 6:
        raise ValueError(f"QoS {text!r}: {len(parts)} ':' parts, need 6")
    history, deadline, lifespan = (parts[2].split(","), parts[3].split(","),
                                   parts[4].split(","))
    liveliness = parts[5].split(",")
    if len(history) < 2 or len(deadline) < 2 or len(lifespan) < 2 or len(liveliness) < 3:
        raise ValueError(f"QoS {text!r}: a component has too few ',' parts")

    def number(value: str, default: int) -> int:
        return default if value == "" else int(value)

    return {
        "reliability": number(parts[0], DEFAULTS["reliability"]),
        "durability": number(parts[1], DEFAULTS["durability"]),
        "history": number(history[0], DEFAULTS["history"]),
        "depth": number(history[1], DEFAULTS["depth"]),
        "deadline": (number(deadline[0], INFINITE[0]), number(deadline[1], INFINITE[1])),
        "lifespan": (number(lifespan[0], INFINITE[0]), number(lifespan[1], INFINITE[1])),
        "liveliness": number(liveliness[0], 1),
        "lease": (number(liveliness[1], INFINITE[0]), number(liveliness[2], INFINITE[1])),
    }


def parse_token(key: str) -> Token:
    """A liveliness token as rmw_zenoh reads it; ValueError where it would refuse it."""
    parts = key.split("/")
    if len(parts) < 9 or any(p == "" for p in parts):
        raise ValueError(f"{key}: {len(parts)} parts (at least 9, none empty)")
    if parts[0] != ADMIN_SPACE or parts[5] not in ENTITIES:
        raise ValueError(f"{key}: admin space {parts[0]!r}, entity {parts[5]!r}")
    base = dict(key=key, domain=int(parts[1]), zid=parts[2], nid=parts[3], id=parts[4],
                entity=parts[5], enclave=demangle(parts[6]), namespace=demangle(parts[7]),
                node=demangle(parts[8]))
    if parts[5] == "NN":
        if len(parts) != 9:
            raise ValueError(f"{key}: a node token has 9 parts")
        return Token(**base)
    if len(parts) != 13:
        raise ValueError(f"{key}: an endpoint token has 13 parts")
    return Token(**base, topic=demangle(parts[9]), type=demangle(parts[10]),
                 type_hash=demangle(parts[11]), qos=parse_qos(parts[12]))


def gid(key: str) -> bytes:
    """rmw_zenoh's GID of an entity from its token key."""
    h = xxhash.xxh3_128(key.encode())
    return (h.intdigest() & (2**64 - 1)).to_bytes(8, "little") + (
        h.intdigest() >> 64).to_bytes(8, "little")


def parse_attachment(raw: bytes) -> tuple[int, int, bytes]:
    """(sequence, source timestamp ns, GID) as rmw_zenoh's ``AttachmentData(bytes)``."""
    seq, ts, gid_bytes = zenoh.ext.z_deserialize(
        tuple[zenoh.ext.Int64, zenoh.ext.Int64, list[zenoh.ext.UInt8]], zenoh.ZBytes(raw))
    return int(seq), int(ts), bytes(int(b) for b in gid_bytes)


@functools.cache
def _store(distro: str) -> Any:
    store = get_typestore({"jazzy": Stores.ROS2_JAZZY, "kilted": Stores.ROS2_KILTED,
                           "lyrical": Stores.ROS2_LYRICAL}.get(distro, Stores.ROS2_LYRICAL))
    for path in sorted(MSG_DIR.glob("*.msg")):  # eis_msgs, as colcon builds ros/eis_msgs
        store.register(get_types_from_msg(path.read_text(), f"eis_msgs/msg/{path.stem}"))
    return store


def expected_hash(type_name: str, distro: str) -> str:
    """The type-hash segment a real node of ``distro`` uses: none on Humble (the constant of
    humble rmw_publisher_data.cpp:75), RIHS01 from the distro's own definitions otherwise."""
    if distro == "humble":
        return "TypeHashNotSupported"
    return _store(distro).hash_rihs01(type_name)


def dds_type(type_name: str) -> str:
    """``pkg/msg/Type`` -> ``pkg::msg::dds_::Type_`` (rmw_zenoh's type name)."""
    pkg, _, name = type_name.split("/")
    return f"{pkg}::msg::dds_::{name}_"
