"""CDR codec for the project's ROS 2 messages (standard types and ``eis_msgs``), via rosbags.

rosbags serialises ROS 2 messages in pure Python (no ROS install) and gives the message
definitions and RIHS01 type hashes that MCAP schemas and rmw_zenoh keys need. The custom
``eis_msgs`` types are loaded from ``services/bus/msg/*.msg``.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from services.bus import ros2_types
from services.bus.limits import max_payload_bytes

MSG_DIR = Path(__file__).with_name("msg")
CUSTOM_PACKAGE = "eis_msgs"

# numpy dtypes of ROS primitive types, for default arrays
_PRIMITIVE_DTYPES: dict[str, Any] = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


class CodecError(ValueError):
    """A payload that is not a valid CDR message of the expected type."""


@functools.cache
def typestore() -> Typestore:
    """The shared typestore: the ROS 2 Jazzy types the project uses (``ros2_types``, a copy
    of rosbags' definitions) plus every ``eis_msgs`` message; any other Jazzy type is added
    from rosbags' full store the first time it is named (:func:`store_with`)."""
    store = Typestore()
    types: dict[str, Any] = dict(ros2_types.FIELDDEFS)
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{CUSTOM_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


_ADD_LOCK = threading.Lock()


@functools.cache
def _full_jazzy_fielddefs() -> dict[str, Any]:
    return get_typestore(Stores.ROS2_JAZZY).fielddefs


def store_with(type_name: str) -> Typestore:
    """The shared typestore, holding ``type_name`` if rosbags' Jazzy store knows it (a type
    outside ``ros2_types``, e.g. a foreign topic's, costs rosbags' full store once)."""
    store = typestore()
    if type_name in store.fielddefs:
        return store
    with _ADD_LOCK:
        full = _full_jazzy_fielddefs()
        if type_name in full and type_name not in store.fielddefs:
            from services.bus.gen_ros2_types import closure

            store.register({k: v for k, v in closure(full, (type_name,)).items()
                            if k not in store.fielddefs})
    return store


def message_class(type_name: str) -> type:
    """The dataclass of a ROS 2 type such as ``sensor_msgs/msg/LaserScan``."""
    try:
        return store_with(type_name).types[type_name]
    except KeyError:
        raise KeyError(f"unknown message type {type_name!r}") from None


def _default_for(store: Typestore, field_def: tuple) -> Any:
    """The zero value of one field (rosbags field definition)."""
    kind, spec = field_def[1]
    node = field_def[1]
    if kind == 1:  # BASE: primitive or string
        name = spec[0] if isinstance(spec, tuple) else spec
        return "" if name == "string" else _PRIMITIVE_DTYPES[name](0).item()
    if kind == 2:  # NAME: nested message
        return make(spec)
    if kind in (3, 4):  # ARRAY (fixed) / SEQUENCE
        inner, length = node[1]
        inner_kind, inner_spec = inner
        count = length if kind == 3 else 0
        if inner_kind == 1:
            name = inner_spec[0] if isinstance(inner_spec, tuple) else inner_spec
            if name == "string":
                return [""] * count
            return np.zeros(count, dtype=_PRIMITIVE_DTYPES[name])
        return [make(inner_spec) for _ in range(count)]
    raise TypeError(f"unsupported field definition {field_def!r}")


def make(type_name: str, **fields: Any) -> Any:
    """Build a message of ``type_name``; fields not given take their ROS default (zero).

    Arrays of primitives are numpy arrays of the field's dtype (``float32[] ranges`` is a
    float32 array); passing a list is converted.
    """
    cls = message_class(type_name)
    store = typestore()
    _, field_defs = store.fielddefs[type_name]
    names = {f[0] for f in field_defs}
    unknown = set(fields) - names
    if unknown:
        raise TypeError(f"{type_name} has no field(s) {sorted(unknown)}")
    values: dict[str, Any] = {}
    for fdef in field_defs:
        name = fdef[0]
        if name in fields:
            values[name] = _coerce(fdef, fields[name])
        else:
            values[name] = _default_for(store, fdef)
    return cls(**values)


def _coerce(field_def: tuple, value: Any) -> Any:
    """Turn lists into numpy arrays for primitive array fields."""
    kind, spec = field_def[1]
    if kind in (3, 4):
        inner_kind, inner_spec = spec[0]
        if inner_kind == 1:
            name = inner_spec[0] if isinstance(inner_spec, tuple) else inner_spec
            if name != "string":
                return np.asarray(value, dtype=_PRIMITIVE_DTYPES[name])
    return value


def encode(msg: Any) -> bytes:
    """CDR bytes (with the 4-byte encapsulation header) of a message."""
    return bytes(store_with(msg.__msgtype__).serialize_cdr(msg, msg.__msgtype__))


def decode(payload: bytes | bytearray | memoryview, type_name: str) -> Any:
    """Decode CDR bytes of ``type_name``; any failure becomes a :class:`CodecError`.

    A payload larger than the type's bound (:func:`limits.max_payload_bytes`) is refused
    before it is copied or parsed: a 50 MB blob on a scan topic costs nothing but its count.
    """
    limit = max_payload_bytes(type_name)
    if len(payload) > limit:
        raise CodecError(f"{type_name}: payload of {len(payload)} bytes exceeds the "
                         f"{limit} bytes allowed for this type")
    data = bytes(payload)
    if len(data) < 4:
        raise CodecError(f"{type_name}: payload of {len(data)} bytes is shorter than a header")
    if data[0] != 0 or data[1] not in (0, 1):
        raise CodecError(f"{type_name}: bad CDR encapsulation header {data[:4].hex()}")
    try:
        return store_with(type_name).deserialize_cdr(data, type_name)
    except Exception as exc:  # rosbags raises assorted errors on truncated/garbage data
        raise CodecError(f"{type_name}: {type(exc).__name__}: {exc}") from exc


@functools.cache
def msgdef(type_name: str) -> str:
    """The concatenated ``.msg`` definition (rosbag2's MCAP schema data, ``ros2msg``)."""
    return store_with(type_name).generate_msgdef(type_name, ros_version=2)[0]


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash used in rmw_zenoh keys (``RIHS01_<hex>``)."""
    return store_with(type_name).hash_rihs01(type_name)


def dds_type_name(type_name: str) -> str:
    """rmw_zenoh's type segment: ``a/msg/B`` -> ``a::msg::dds_::B_``."""
    pkg, _, name = type_name.split("/")
    return f"{pkg}::msg::dds_::{name}_"


def to_dict(msg: Any) -> Any:
    """A plain, JSON-friendly view of a message (for diffs, logs and summaries)."""
    if dataclasses.is_dataclass(msg):
        return {f.name: to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, list | tuple):
        return [to_dict(v) for v in msg]
    return msg
