"""Paper reproduction: Table II (Fig. 7(a)) and Fig. 9 (Fig. 7(b), the deadline sweep)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from services.planner.core import exact_dp, loss_l1, loss_l2, loss_l3, plan_observations
from services.planner.core.planner import prepare
from services.planner.offline import setup_from_scenario, subset_table

from .helpers import FIG7A, fig7a_setup

PAPER_TABLE_II = {  # plan: (V, L2, U under L1, L2)
    "G1": (50.0, 0.0, 50.0, 50.0),
    "G2": (100.0, 2.76, 100.0, 97.24),
    "G1->G2": (150.0, 296.26, 150.0, -146.26),
}


def _rows(prep):
    rows = subset_table(prep, FIG7A["t_limit_s"], FIG7A["k_limit"])
    return {"->".join(f"G{g + 1}" for g in sorted(r["plan"])): r for r in rows}


def test_fig7a_table_ii_decisions_values_and_losses(capsys):
    state, params, tt, model = fig7a_setup()
    prep = prepare(state, params, loss_l1(), tt, model)
    assert [g.id for g in prep.groups] == ["obj:B", "obj:A"]  # G1 = B, G2 = A
    rows = _rows(prep)
    with capsys.disabled():
        print("\nTable II (paper vs ours)       V      L2 paper   L2 ours    U(L2) paper  ours")
        for name, (_v, l2, _u1, u2) in PAPER_TABLE_II.items():
            r = rows[name]
            print(f"  {name:<8} {r['value']:10.2f} {l2:12.2f} {r['L2']:10.2f} {u2:12.2f}"
                  f" {r['U_L2']:8.2f}")
    for name, (v, l2, u1, u2) in PAPER_TABLE_II.items():
        r = rows[name]
        assert r["value"] == v
        assert r["L1"] == 0.0 and r["U_L1"] == u1
        assert r["L2"] == pytest.approx(l2, abs=0.05 if l2 < 10 else 0.5)
        assert r["U_L2"] == pytest.approx(u2, abs=0.5)
    assert rows["G1"]["L3"] == 0.0 and math.isinf(rows["G2"]["L3"])
    assert math.isinf(rows["G1->G2"]["L3"]) and rows["G1->G2"]["U_L3"] == -math.inf
    chosen = {}
    for name, loss in (("L1", loss_l1()), ("L2", loss_l2(FIG7A["t_limit_s"], FIG7A["k_limit"])),
                       ("L3", loss_l3(FIG7A["t_limit_s"]))):
        for method in ("brute_force", "exact_dp", "anytime"):
            plan = plan_observations(state, params, loss, tt, model, method=method)
            chosen.setdefault(name, set()).add(tuple(sorted(plan.group_ids)))
    assert chosen["L1"] == {("obj:A", "obj:B")}   # both objects
    assert chosen["L2"] == {("obj:A",)}            # the more valuable A, farther away
    assert chosen["L3"] == {("obj:B",)}            # the nearer B within the hard deadline


def test_fig7a_scenario_file_gives_the_same_table():
    setup = setup_from_scenario("paper_fig7a")
    prep = prepare(setup.state, setup.params, loss_l1(), setup.travel_time_fn,
                   setup.p_recog_by_bin)
    assert setup.t_limit_s == FIG7A["t_limit_s"] and setup.k_limit == FIG7A["k_limit"]
    # The scenario's tables may still stand at the objects' old places (obstacles for
    # viewpoints): the times agree closely, the decisions exactly.
    state, params, tt, model = fig7a_setup()
    ref = prepare(state, params, loss_l1(), tt, model)
    for a, b in zip(_rows(prep).values(), _rows(ref).values(), strict=True):
        assert a["time_s"] == pytest.approx(b["time_s"], abs=0.05)
        assert a["value"] == b["value"]
        for k in ("L2", "L3"):
            assert (math.isinf(a[k]) and math.isinf(b[k])) or a[k] == pytest.approx(b[k], abs=0.5)


def test_fig7b_groups_and_looser_deadline_observes_more():
    setup = setup_from_scenario("paper_fig7b")
    prep = prepare(setup.state, setup.params, loss_l1(), setup.travel_time_fn,
                   setup.p_recog_by_bin)
    assert [g.id for g in prep.groups] == ["obj:A1+C1", "obj:B1", "obj:B2", "region:R1",
                                           "region:R2"]
    sweep = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 120.0, 150.0, 200.0]
    for make in (lambda t: loss_l3(t), lambda t: loss_l2(t, setup.k_limit)):
        values, times = [], []
        for t_limit in sweep:
            res = dataclasses.replace(prep.problem, loss=make(t_limit))
            r = exact_dp(res)
            values.append(r.value)
            times.append(r.time_s)
        assert all(b >= a for a, b in zip(values, values[1:], strict=False)), values
        assert all(b >= a - 1e-9 for a, b in zip(times, times[1:], strict=False)), times
        assert values[0] < values[-1] and values[-1] == pytest.approx(sum(prep.problem.values))


def test_fig7b_looser_loss_observes_more_groups():
    """Fig. 9: at the same t_limit, hard <= soft <= no deadline in groups observed (and V)."""
    setup = setup_from_scenario("paper_fig7b")
    prep = prepare(setup.state, setup.params, loss_l1(), setup.travel_time_fn,
                   setup.p_recog_by_bin)
    for t_limit in (20.0, 40.0, 60.0, 80.0, 100.0, 150.0):
        counts, values = [], []
        for loss in (loss_l3(t_limit), loss_l2(t_limit, setup.k_limit), loss_l1()):
            r = exact_dp(dataclasses.replace(prep.problem, loss=loss))
            counts.append(len(r.sequence))
            values.append(r.value)
        assert counts == sorted(counts), (t_limit, counts)
        assert values == sorted(values), (t_limit, values)
