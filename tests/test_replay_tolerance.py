"""``eis replay --check`` compares behaviour, not rounding: a replayed output that differs from
the recording only in a float's last bits (a CPU with other SIMD kernels) matches; a changed
decision, a changed number beyond FLOAT_RTOL, or a changed field in the summary's JSON does
not; ``exact`` asks for bytes."""

from __future__ import annotations

import json
import math

from services.bus import codec, schema
from services.bus.node_runner import Output
from services.replay.check import FLOAT_RTOL, close, compare


def summary(total_s: float, verified: int = 2, stop: str = "nothing left") -> object:
    doc = {"total_time_s": total_s, "verified": ["A-1", "C-1"][:verified], "unknown": [0.25]}
    return codec.make(schema.SUMMARY.type, stop_reason=stop, verified_count=verified,
                      total_time_s=total_s, unknown_area_m2=0.25, json=json.dumps(doc))


def check(recorded: object, replayed: object, exact: bool = False):
    return compare([(schema.SUMMARY, codec.encode(recorded))],
                   [Output(schema.SUMMARY, replayed)], exact=exact)


def test_last_bit_rounding_matches_but_not_exactly() -> None:
    t = 76.4852365373553
    rounded = math.nextafter(t, 100.0) + 2e-14  # the difference measured between two CPUs
    result = check(summary(t), summary(rounded))
    assert result.ok and result.rounded == 1
    assert not check(summary(t), summary(rounded), exact=True).ok
    assert check(summary(t), summary(t), exact=True).ok


def test_changes_beyond_rounding_are_differences() -> None:
    t = 76.4852365373553
    assert not check(summary(t), summary(t * (1 + 100 * FLOAT_RTOL))).ok
    assert not check(summary(t), summary(t, verified=1)).ok  # a decision: fewer verified
    assert not check(summary(t), summary(t, stop="deadline")).ok


def test_close_reads_json_text_and_nan() -> None:
    assert close('{"a": [1.0, 2.0]}', '{"a": [1.0, 2.0000000000000004]}')
    assert not close('{"a": [1.0, 2.0]}', '{"a": [1.0, 2.0], "b": 1}')
    assert close(math.nan, math.nan) and not close(math.nan, 1.0)
    assert close(0.0, 3e-17) and not close(0.0, 1e-9)  # zero up to rounding
    assert not close("1.0", 1.0) and not close(True, 1.0)
    assert close([1, 2], [1, 2]) and not close([1, 2], [1, 2, 3])
