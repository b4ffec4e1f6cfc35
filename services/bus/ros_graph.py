"""rmw_zenoh's view of the bus: the ROS 2 distro, type hashes, graph tokens and GIDs.

rmw_zenoh has no discovery of its own: a ROS 2 node on it builds the graph (``ros2 topic
list``, ``ros2 node info``, RViz's and foxglove_bridge's topic pickers) only from Zenoh
liveliness tokens, and its subscribers listen on one exact data key whose last segment is
the distro's type hash. This module makes both exactly as rmw_zenoh_cpp does, from its
released sources (branches ``release/<distro>/rmw_zenoh_cpp`` of ``ros2-gbp/rmw_zenoh-release``;
``jazzy`` is 0.2.10, ``humble`` 0.1.9; file:line below are of the jazzy branch unless named):

- token key (``src/detail/liveliness_utils.cpp:100-131,449-484``)::

    @ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP|MS|SS|SC>/<enclave>/<namespace>/<node>
        [/<topic>/<dds type>/<type hash>/<qos>]

  every name field with '/' written as '%' (``mangle_name``, :697-708), so rcl's default
  enclave and namespace "/" are "%" and "/scan" is "%scan"; ``zid`` is the session's Zenoh id
  as zenoh prints it, ``nid`` the node's id and ``id`` the entity's, both from one counter per
  context starting at 0 (``rmw_context_impl_s.cpp:129-131``; the node takes one at
  ``rmw_context_impl_s.cpp:175`` and uses it as nid and id, ``rmw_node_data.cpp:43-54``; each
  publisher and subscription the next, ``rmw_zenoh.cpp:437,987``);
- QoS field (``qos_to_keyexpr``, :290-351): ``rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:
  liv,lease_s,lease_ns``, each value left empty when it is rmw_zenoh's default
  (``src/detail/qos.cpp:18-33``: keep-last 42, reliable, volatile, infinite durations,
  automatic liveliness);
- GID: XXH3-128 of the whole token key, low 64 bits then high 64 bits in memory order
  (``liveliness_utils.cpp:489-493``), carried in every sample's attachment;
- type hash: ``RIHS01_<sha256>`` on Jazzy and later; Humble has none and writes the constant
  ``TypeHashNotSupported`` in keys and tokens (humble ``src/detail/rmw_publisher_data.cpp:75``,
  ``rmw_subscription_data.cpp:78``).

The distro is chosen once, in the bus configuration (``EIS_ROS_DISTRO``, default ``jazzy``;
``services.bus.zenoh_bus.BusConfig``). rmw_zenoh_cpp releases before Humble 0.1.2, Jazzy
0.2.4 and Kilted 0.6.0 (and the Rolling 0.3.x-0.5.x ones) wrote a key-named attachment
(``"sequence_number"``, ``"source_timestamp"``, ``"source_gid"`` before each value; upstream
tag 0.2.3 ``attachment_helpers.cpp:70-75``) that this bus does not speak: naming such a release
(``EIS_ROS_DISTRO=jazzy/0.2.3``) is refused with :class:`DistroError`.
"""

from __future__ import annotations

import itertools
import os
import threading
from dataclasses import dataclass

import xxhash

from services.bus.schema import Qos, Topic

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
HUMBLE_TYPE_HASH = "TypeHashNotSupported"
DEFAULT_DISTRO = "jazzy"
# distro -> the first rmw_zenoh_cpp release of that line with today's attachment layout
# (zenoh-ext serialization of int64 seq, int64 source timestamp, uint8[16] GID)
DISTROS: dict[str, tuple[int, int, int]] = {
    "humble": (0, 1, 2),
    "jazzy": (0, 2, 4),
    "kilted": (0, 6, 0),
    "lyrical": (0, 6, 0),
    "rolling": (0, 6, 0),
}
# releases with the key-named attachment layout (checked against every upstream tag 0.1.0-0.12.0)
OLD_LAYOUT_RANGES = (((0, 0, 0), (0, 1, 2)), ((0, 2, 0), (0, 2, 4)), ((0, 3, 0), (0, 6, 0)))
# rcl's default enclave and namespace
ROOT = "/"

# rmw_qos_*_policy_e values (rmw/types.h), as rmw_zenoh writes them in tokens
_RELIABLE, _BEST_EFFORT = 1, 2
_TRANSIENT_LOCAL, _VOLATILE = 1, 2
_DEFAULT_DEPTH = 42  # qos.cpp:27


class DistroError(ValueError):
    """A ROS 2 distro or rmw_zenoh release this bus cannot talk to."""


@dataclass(frozen=True)
class Distro:
    """The ROS 2 distro of the peers (and, optionally, their rmw_zenoh_cpp release)."""

    name: str = DEFAULT_DISTRO
    release: tuple[int, int, int] | None = None

    @classmethod
    def parse(cls, text: str | None) -> Distro:
        """``jazzy``, ``humble``, ... or ``<distro>/<rmw_zenoh_cpp version>``; DistroError if
        unknown, or if the release writes the old key-named attachment layout."""
        text = (text or DEFAULT_DISTRO).strip().lower()
        name, _, version = text.partition("/")
        if name not in DISTROS:
            raise DistroError(
                f"EIS_ROS_DISTRO={text!r}: not a ROS 2 distro with rmw_zenoh; one of "
                f"{', '.join(DISTROS)} (optionally /<rmw_zenoh_cpp version>, e.g. jazzy/0.2.10)")
        release = _version(text, version) if version else None
        if release is not None and old_attachment_layout(release):
            first = ".".join(map(str, DISTROS[name]))
            raise DistroError(
                f"rmw_zenoh_cpp {version} writes the old key-named attachment layout "
                f"(\"sequence_number\", \"source_timestamp\", \"source_gid\"), which this bus "
                f"neither reads nor writes: upgrade the ROS 2 side to rmw_zenoh_cpp >= {first} "
                f"for {name} (Humble 0.1.2, Jazzy 0.2.4, Kilted 0.6.0)")
        return cls(name, release)

    @classmethod
    def from_env(cls) -> Distro:
        """The distro ``EIS_ROS_DISTRO`` names (default jazzy); DistroError as :meth:`parse`."""
        return cls.parse(os.environ.get("EIS_ROS_DISTRO"))

    def type_hash(self, type_name: str) -> str:
        """The type-hash segment of keys and tokens for ``type_name`` on this distro."""
        if self.name == "humble":
            return HUMBLE_TYPE_HASH
        from services.bus import codec  # not at import: the hub needs no codec (zenoh_bus)

        return codec.type_hash(type_name)

    def __str__(self) -> str:
        if self.release is None:
            return self.name
        return f"{self.name}/{'.'.join(map(str, self.release))}"


def _version(text: str, version: str) -> tuple[int, int, int]:
    parts = version.split(".")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        raise DistroError(f"EIS_ROS_DISTRO={text!r}: the release must be X.Y.Z, not {version!r}")
    return int(parts[0]), int(parts[1]), int(parts[2])


def old_attachment_layout(release: tuple[int, int, int]) -> bool:
    """Whether an rmw_zenoh_cpp release writes the key-named attachment (see the docstring)."""
    return any(low <= release < high for low, high in OLD_LAYOUT_RANGES)


def mangle(name: str) -> str:
    """rmw_zenoh's ``mangle_name``: '/' -> '%' (liveliness_utils.cpp:697-708)."""
    return name.replace("/", "%")


def qos_field(qos: Qos) -> str:
    """rmw_zenoh's ``qos_to_keyexpr`` for a topic's QoS (liveliness_utils.cpp:290-351).

    Only reliability, durability and depth differ from rmw_zenoh's defaults on our topics;
    history is keep-last and every duration infinite (the defaults, so empty).
    """
    reliability = "" if qos.reliable else str(_BEST_EFFORT)
    durability = str(_TRANSIENT_LOCAL) if qos.transient_local else ""
    depth = "" if qos.depth == _DEFAULT_DEPTH else str(qos.depth)
    return f"{reliability}:{durability}:,{depth}:,:,:,,"


def gid_of(token_key: str) -> bytes:
    """The 16-byte GID rmw_zenoh derives from an entity's token key (:489-493)."""
    value = xxhash.xxh3_128_intdigest(token_key.encode())
    return (value & (2**64 - 1)).to_bytes(8, "little") + (value >> 64).to_bytes(8, "little")


@dataclass(frozen=True)
class Entity:
    """One declared graph entity: its token key and GID."""

    key: str
    gid: bytes


class RosNode:
    """The rmw_zenoh node of one Zenoh session: makes its token keys, in declaration order.

    Like an rmw_zenoh context with one node: the node takes id 0 (as nid and id), each
    publisher and subscription the next id of the same counter.
    """

    def __init__(self, domain_id: int, zid: str, name: str, distro: Distro,
                 namespace: str = ROOT, enclave: str = ROOT) -> None:
        self.domain_id, self.zid, self.name, self.distro = domain_id, zid, name, distro
        self._ids = itertools.count()
        self._lock = threading.Lock()
        self.nid = next(self._ids)
        self._prefix = f"{ADMIN_SPACE}/{domain_id}/{zid}/{self.nid}"
        self._names = f"{mangle(enclave)}/{mangle(namespace)}/{mangle(name)}"
        node_key = f"{self._prefix}/{self.nid}/{NODE}/{self._names}"
        self.node = Entity(node_key, gid_of(node_key))

    def endpoint(self, kind: str, topic: Topic) -> Entity:
        """A new publisher (``MP``) or subscription (``MS``) of ``topic``."""
        with self._lock:
            eid = next(self._ids)
        from services.bus import codec

        dds, type_hash = codec.dds_type_name(topic.type), self.distro.type_hash(topic.type)
        key = (f"{self._prefix}/{eid}/{kind}/{self._names}/{mangle(topic.name)}/{mangle(dds)}/"
               f"{mangle(type_hash)}/{qos_field(topic.qos)}")
        return Entity(key, gid_of(key))


def ros_node_name(name: str) -> str:
    """A valid ROS 2 node name for a bus name ([A-Za-z_][A-Za-z0-9_]*; others become '_')."""
    cleaned = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "_"
    return cleaned if not cleaned[0].isdigit() else f"_{cleaned}"
