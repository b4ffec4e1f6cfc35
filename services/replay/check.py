"""``eis replay FILE --service NAME --check``: does a fresh service reproduce the recording?

A fresh handler of the service (built with the argv the recording says it ran with) is fed the
recorded inputs in log-time order, in-process; its outputs are compared, per topic and in
order, with the outputs the live service published. Equal CDR bytes match; otherwise the two
messages are decoded and match when every field is equal, floating-point numbers within a
relative ``FLOAT_RTOL`` or an absolute ``FLOAT_ATOL`` (also inside JSON text fields). Why not
bytes only: numpy picks its SIMD kernels by CPU (AVX-512 or not), which changes the order of
float sums, so a recording made on one machine replays with last-bit differences (1e-15
relative, measured) on another; every discrete decision and every number beyond rounding must
still agree. ``exact=True`` asks for bytes. Heartbeats are liveness traffic, not behaviour, and
are left out of the comparison. A recorded input that does not decode is skipped, as the live
bus dropped it, and reported (``corrupt``); a recorded output that does not decode is a
difference.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec
from services.bus.node_runner import Handler, Output, is_behaviour
from services.bus.schema import Topic
from services.bus.zenoh_bus import Meta, Received

MAX_REPORTED = 20
# relative tolerance of a float field: far above the 1e-15 of a CPU's SIMD rounding, far
# below any change of behaviour (a plan's time printed to 1e-3 s is 1e-5 of 60 s); and an
# absolute one for values that are zero up to rounding (1e-12 m, s or probability)
FLOAT_RTOL = 1e-9
FLOAT_ATOL = 1e-12


@dataclass
class Difference:
    """One output that differs from the recording."""

    topic: str
    index: int
    what: str

    def __str__(self) -> str:
        return f"{self.topic}[{self.index}]: {self.what}"


@dataclass
class CheckResult:
    """What a replay check found."""

    compared: dict[str, int] = field(default_factory=dict)
    differences: list[Difference] = field(default_factory=list)
    rounded: int = 0  # messages that differ in bytes but match within FLOAT_RTOL

    @property
    def ok(self) -> bool:
        return not self.differences


def run_handler_offline(
    handler: Handler, records: Iterable[tuple[Topic, bytes, int, int]],
    corrupt: list[str] | None = None,
) -> list[Output]:
    """Feed recorded inputs to ``handler`` in order; every output it produces.

    An input that does not decode is skipped and described in ``corrupt`` (if given). A
    handler's injected wall clock (``search_clock``: the planner's cap on its search) is
    removed first, so the replay depends on the recording only, not on the machine's speed.
    """
    if getattr(handler, "search_clock", None) is not None:
        handler.search_clock = None
    inputs = set(handler.inputs)
    outputs: list[Output] = list(handler.start() or ())
    for index, (topic, payload, log_ns, pub_ns) in enumerate(records):
        if topic not in inputs:
            continue
        try:
            msg = codec.decode(payload, topic.type)
        except codec.CodecError as exc:
            if corrupt is not None:
                corrupt.append(f"message {index} on {topic.name} (log time {log_ns / 1e9:.3f} s, "
                               f"{len(payload)} bytes) does not decode: {exc}")
            continue
        meta = Meta(topic.name, "", len(payload), log_ns, None, pub_ns, None)
        outputs.extend(handler.handle(Received(topic, msg, meta, payload)) or ())
    return outputs


def field_differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Readable paths of the fields where two decoded messages differ."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        out: list[str] = []
        for f in dataclasses.fields(a):
            out += field_differences(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
        return out
    da, db = codec.to_dict(a), codec.to_dict(b)
    if (
        isinstance(da, list)
        and isinstance(db, list)
        and len(da) == len(db)
        and da
        and dataclasses.is_dataclass(a[0])
    ):
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += field_differences(x, y, f"{path}[{i}]")
        return out
    if da != db:
        sa, sb = _short(da), _short(db)
        return [f"{path.lstrip('.')}: recorded {sa}, replayed {sb}"]
    return []


def _json_or(value: Any) -> Any:
    """A string field's parsed JSON (summaries travel as JSON text), else the value."""
    if isinstance(value, str) and value[:1] in ("{", "["):
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value


def close(a: Any, b: Any, rtol: float = FLOAT_RTOL) -> bool:
    """Whether two decoded values are equal, floats within ``rtol`` or ``FLOAT_ATOL`` (NaN
    equals NaN)."""
    a, b = _json_or(a), _json_or(b)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k], rtol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(close(x, y, rtol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) or isinstance(b, float):
        if isinstance(a, bool | str) or isinstance(b, bool | str):
            return False
        fa, fb = float(a), float(b)
        if math.isnan(fa) or math.isnan(fb):
            return math.isnan(fa) and math.isnan(fb)
        return math.isclose(fa, fb, rel_tol=rtol, abs_tol=FLOAT_ATOL) or fa == fb
    return a == b


def _matches(recorded: bytes, replayed: bytes, type_name: str) -> bool:
    """Whether two payloads that differ in bytes carry the same message within rounding."""
    try:
        a, b = codec.decode(recorded, type_name), codec.decode(replayed, type_name)
    except codec.CodecError:
        return False
    return close(codec.to_dict(a), codec.to_dict(b))


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _what_differs(recorded: bytes, replayed: bytes, type_name: str) -> str:
    """The differing fields of two payloads (or why the recorded one cannot be compared)."""
    try:
        fields = field_differences(codec.decode(recorded, type_name),
                                   codec.decode(replayed, type_name))
    except codec.CodecError as exc:
        return f"recorded payload does not decode: {exc}"
    return "; ".join(fields[:4]) or "payload bytes differ"


def compare(
    recorded: Sequence[tuple[Topic, bytes]], replayed: Sequence[Output], *, exact: bool = False
) -> CheckResult:
    """Per-topic, in-order comparison of recorded and replayed outputs (see the module
    docstring; ``exact``: bytes only)."""
    rec: dict[str, list[bytes]] = defaultdict(list)
    rep: dict[str, list[bytes]] = defaultdict(list)
    types: dict[str, Topic] = {}
    for topic, payload in recorded:
        if is_behaviour(topic, payload):
            rec[topic.name].append(payload)
            types[topic.name] = topic
    for out in replayed:
        payload = codec.encode(out.msg)
        if is_behaviour(out.topic, payload):
            rep[out.topic.name].append(payload)
            types[out.topic.name] = out.topic
    result = CheckResult()
    for name in sorted(set(rec) | set(rep)):
        a, b = rec[name], rep[name]
        result.compared[name] = max(len(a), len(b))
        for i in range(max(len(a), len(b))):
            if i >= len(a):
                result.differences.append(Difference(name, i, "extra output (not recorded)"))
            elif i >= len(b):
                result.differences.append(Difference(name, i, "missing output (recorded only)"))
            elif a[i] == b[i]:
                continue
            elif not exact and _matches(a[i], b[i], types[name].type):
                result.rounded += 1
            else:
                result.differences.append(Difference(name, i, _what_differs(a[i], b[i],
                                                                            types[name].type)))
    return result
