"""Look-up tables (Sec. IV-B): table entries equal direct evaluations of eq. (1)."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core import (
    AnalyticRecognitionModel,
    ClassPrior,
    VerificationTables,
    combine_belief,
    make_eq1_problem,
    precompute_free_space,
    solve_dp,
    uniform_belief,
)
from services.planner.core.lookup import _key, entry_to_entry_table, free_space_pattern
from services.planner.core.verification import solve_recursive

MODEL = AnalyticRecognitionModel()


def test_precomputed_tables_match_direct_solves():
    tables = VerificationTables()
    out = precompute_free_space(tables, MODEL.p_by_bin, {"A": ClassPrior(100, 1, 3.0)}, 0.25,
                                3.0)
    assert set(out) == {("A", o) for o in range(-1, 8)}
    off, c_vv = free_space_pattern(3.0, 0.25)
    by_bin = MODEL(off, np.zeros(2))
    fresh = VerificationTables()
    for o in (-1, 0, 3):
        b = uniform_belief() if o < 0 else np.eye(8)[o]
        p = combine_belief(by_bin, b)
        for i, j in ((0, 0), (2, 5), (7, 1)):
            s, g = 16 + i, 16 + j
            direct = fresh.eq1(p, c_vv, c_vv[s], c_vv[:, g], float(c_vv[s, g]), 3.0)
            assert out[("A", o)][i, j] == pytest.approx(direct.expected_time_s, abs=1e-9)
    # Rotational symmetry of the uniform-belief table (4 recognisable faces, 8 bearings).
    t = out[("A", -1)]
    assert np.allclose(np.diag(t), t[0, 0], atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_table_for_a_masked_pattern_matches_subset_dp(seed):
    # A viewpoint pattern with 10 of 24 usable: the table must equal the direct recurrence.
    rng = np.random.default_rng(seed)
    off, c_vv = free_space_pattern(3.0, 0.25)
    keep = np.sort(np.concatenate([[16], rng.choice(np.arange(16), 9, replace=False)]))
    belief = rng.dirichlet(np.ones(8))
    p = combine_belief(MODEL(off, np.zeros(2)), belief)[keep]
    c = c_vv[np.ix_(keep, keep)]
    tables = VerificationTables(eps_s=1e-9)
    start = int(np.flatnonzero(keep == 16)[0])
    table = tables.eq1(p, c, c[start], c[:, start], 0.0, 3.0)
    prob = make_eq1_problem(p, c, c[start], c[:, start], 0.0, 3.0)
    assert table.expected_time_s == pytest.approx(solve_recursive(prob), abs=1e-8)
    assert table.expected_time_s == pytest.approx(solve_dp(prob).expected_time_s, abs=1e-8)


def test_tables_are_shared_between_translated_objects():
    tables = VerificationTables()
    for centre in ((0.0, 0.0), (3.7, -1.2), (10.0, 20.0)):
        vp = off = free_space_pattern(3.0, 0.25)[0]
        vp = off + np.asarray(centre)
        c_vv = np.linalg.norm(vp[:, None] - vp[None], axis=-1) / 0.25
        p = combine_belief(MODEL(vp, np.asarray(centre)), uniform_belief())
        tables.eq1(p, c_vv, c_vv[16], c_vv[:, 16], 0.0, 3.0)
    assert tables.misses == 1 and tables.hits == 2


def test_entry_table_shape_and_symmetry():
    off, c_vv = free_space_pattern(3.0, 0.25)
    p = combine_belief(MODEL(off, np.zeros(2)), uniform_belief())
    t = entry_to_entry_table(VerificationTables(), p, c_vv, 3.0)
    assert t.shape == (8, 8) and np.all(np.isfinite(t))
    # Going to a farther goal never takes less expected time than returning to the start.
    assert np.all(t >= np.diag(t)[:, None] - 1e-6)


def _reference_key(*arrays, scale) -> bytes:
    """The key's definition: sizes, then every value / its scale rounded half to even, with
    non-finite values as +-1e300 (NaN stays NaN)."""
    flat = [np.asarray(a, dtype=float).ravel() for a in arrays]
    sizes = np.array([f.size for f in flat], dtype=np.int64)
    arr = np.concatenate(flat) / np.repeat(np.asarray(scale, dtype=float), sizes)
    q = np.where(np.isfinite(arr), np.round(arr), np.sign(arr) * 1e300)
    return sizes.tobytes() + q.tobytes()


def test_key_bytes_match_their_definition():
    """Keys equal the reference bytes, with halves, infinities, NaN and empty arrays."""
    rng = np.random.default_rng(9)
    for _ in range(300):
        a = rng.uniform(-50.0, 50.0, int(rng.integers(0, 30)))
        if a.size and rng.uniform() < 0.4:
            a[int(rng.integers(0, a.size))] = rng.choice([np.inf, -np.inf, np.nan])
        b = np.round(rng.uniform(0.0, 1.0, (3, 3)) * 8) / 8 * 1e-12  # exact halves of a scale
        args = (a, b, [3.0])
        assert _key(*args, scale=(1e-9, 1e-12, 1e-9)) == _reference_key(
            *args, scale=(1e-9, 1e-12, 1e-9))
