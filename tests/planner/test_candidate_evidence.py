"""A candidate is worth its class's V times how much its SIFT scores lowered the chance that
it is its object (perception's P(real) over its prior, at most 1): a distractor that failed a
good look is not walked back to at full value."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from services.bus import codec, schema, stamps
from services.planner.core import (
    Candidate,
    ClassPrior,
    PlannerState,
    loss_l1,
    loss_l3,
    plan_observations,
)
from services.planner.core.planner import prepare
from services.planner.node import build_handler
from services.planner.world_model import evidence_factor
from tests.planner.helpers import SMALL_CLASSES as CLASSES
from tests.planner.helpers import SMALL_MODEL as MODEL
from tests.planner.helpers import SMALL_PARAMS as PARAMS
from tests.planner.helpers import SMALL_TT as TT
from tests.planner.test_executive import (
    START,
    S,
    commands,
    grid_at,
    point,
    regions,
    rx,
    status,
)
from tests.planner.test_executive import grid_msg as grid_msg  # noqa: F401 (fixture)


def _state(*cands: Candidate) -> PlannerState:
    return PlannerState((0.5, 2.5), (0.5, 2.5), 0.0, cands, (), None, CLASSES)


@pytest.mark.parametrize(("factor", "worth"), [(1.0, 1.0), (0.2, 0.2), (0.0, 0.0),
                                               (1.7, 1.0), (-0.3, 0.0), (math.nan, 1.0),
                                               (math.inf, 1.0)])
def test_a_candidate_is_worth_v_times_its_clamped_factor(factor, worth):
    prep = prepare(_state(Candidate("A-1", "A", (3.5, 2.5), None, factor)), PARAMS, loss_l1(),
                   TT, MODEL)
    (group,) = [g for g in prep.groups if g.kind == "objects"]
    assert group.value == pytest.approx(100.0 * worth)


def test_a_group_is_worth_the_sum_of_its_members_scaled_values():
    prep = prepare(_state(Candidate("A-1", "A", (3.5, 2.5), None, 0.25),
                          Candidate("B-1", "B", (3.7, 2.6), None, 1.0)),
                   PARAMS, loss_l1(), TT, MODEL)
    (group,) = [g for g in prep.groups if g.kind == "objects"]
    assert sorted(group.members) == ["A-1", "B-1"]
    assert group.value == pytest.approx(100.0 * 0.25 + 50.0)


def test_under_a_deadline_the_doubtful_candidate_gives_way_to_a_likely_one():
    """Two candidates at the same distance on either side, time for one: A (V 100) is
    chosen while nothing speaks against it; once its scores put P(real) at a tenth of the
    prior (worth 10), B (V 50) is."""
    a, b = Candidate("A-1", "A", (0.5, 5.0)), Candidate("B-1", "B", (0.5, 0.0))
    prep = prepare(_state(a, b), PARAMS, loss_l1(), TT, MODEL)
    ids = [g.id for g in prep.groups]
    ia, ib = ids.index("obj:A-1"), ids.index("obj:B-1")
    alone = max(prep.problem.route_time([ia]), prep.problem.route_time([ib]))
    both = min(prep.problem.route_time([ia, ib]), prep.problem.route_time([ib, ia]))
    assert both > alone + 1.0
    loss = loss_l3(alone + 0.5)  # time for either, not for both
    fresh = plan_observations(_state(a, b), PARAMS, loss, TT, MODEL)
    assert [s.group_id for s in fresh.steps] == ["obj:A-1"]
    doubtful = Candidate("A-1", "A", (0.5, 5.0), None, 0.1)
    plan = plan_observations(_state(doubtful, b), PARAMS, loss, TT, MODEL)
    assert [s.group_id for s in plan.steps] == ["obj:B-1"]
    assert plan.total_time_s < alone + 0.5


@pytest.mark.parametrize(("p_real", "prior", "factor"), [
    (0.5, 0.5, 1.0), (0.05, 0.5, 0.1), (0.9, 0.5, 1.0), (0.0, 0.5, 0.0),
    (0.2, 0.0, 1.0),  # a message without a prior (an older sender): the paper's V
    (math.nan, 0.5, 1.0), (0.2, math.inf, 1.0), (0.2, -1.0, 1.0), (0.2, 1.5, 1.0)])
def test_evidence_factor_from_the_message(p_real, prior, factor):
    assert evidence_factor(p_real, prior) == pytest.approx(factor)


def _candidates(t_ns: int, p_real: dict[str, float]):
    pos = {"A-1": (3.9, 0.7), "C-1": (4.8, 0.8), "B-1": (2.8, 4.9)}
    cands = [codec.make("eis_msgs/msg/Candidate", id=cid, class_name=cid[0],
                        position=point(x, y, 0.9), state=0,
                        orientation_belief=np.full(8, 1 / 8),
                        p_real=p_real.get(cid, 0.5), p_real_prior=0.5)
             for cid, (x, y) in pos.items()]
    return rx(schema.CANDIDATES, codec.make(
        schema.CANDIDATES.type, last_image_stamp=stamps.from_ns(t_ns), candidates=cands))


def test_the_executive_plans_with_perceptions_evidence(grid_msg):
    """paper_fig10's candidates as perception publishes them: B-1's P(real) at a fifth of
    the prior makes its group worth 10 instead of 50 (Table III's A & C group stays 110)."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = list(ex.handle(grid_at(grid_msg, 5 * S)))
    outs += ex.handle(regions(5 * S))
    outs += ex.handle(_candidates(5 * S, {"B-1": 0.1}))
    (plan,) = [o.msg for o in outs if o.topic is schema.PLAN]
    values = {g.id: g.value for g in plan.groups if g.id.startswith("obj:")}
    assert values == pytest.approx({"obj:B-1": 10.0, "obj:A-1+C-1": 110.0})
    assert commands(outs)


def _best_by_enumeration(prep, t_limit_s: float) -> float:
    """The largest value of any order of any subset of prep's groups ending by t_limit_s."""
    from itertools import permutations
    n, best = len(prep.groups), 0.0
    for k in range(1, n + 1):
        for seq in permutations(range(n), k):
            if prep.problem.route_time(list(seq)) < t_limit_s:
                best = max(best, float(sum(prep.groups[g].value for g in seq)))
    return best


def test_a_chosen_group_is_split_when_that_lets_a_better_member_of_another_fit():
    """Two C boxes side by side near the start (one group, 20), A beside a doubtful B far
    off (one group, 100 + 1). Under a deadline with time for A and one C only, the whole
    groups give at best A alone (100) or the Cs (20); splitting every group, chosen ones
    too, gives A and one C (110): the best of every grouping, by enumeration."""
    classes = {**CLASSES, "C": ClassPrior(10.0, 2.0, 1.2)}
    cands = (Candidate("C-1", "C", (2.0, 2.5)), Candidate("C-2", "C", (2.0, 3.6)),
             Candidate("A-1", "A", (2.0, -1.0)), Candidate("B-1", "B", (2.0, -2.0), None, 0.02))
    state = PlannerState((0.5, 2.5), (0.5, 2.5), 0.0, cands, (), None, classes)
    whole = prepare(state, PARAMS, loss_l1(), TT, MODEL)
    assert sorted(g.id for g in whole.groups) == ["obj:A-1+B-1", "obj:C-1+C-2"]
    t_limit = 24.0
    loss = loss_l3(t_limit)
    part = prepare(state, PARAMS, loss, TT, MODEL, split={"obj:A-1+B-1"})
    every = prepare(state, PARAMS, loss, TT, MODEL, split={"obj:A-1+B-1", "obj:C-1+C-2"})
    assert _best_by_enumeration(whole, t_limit) == pytest.approx(20.0)
    assert _best_by_enumeration(part, t_limit) == pytest.approx(100.0)
    assert _best_by_enumeration(every, t_limit) == pytest.approx(110.0)
    plan = plan_observations(state, PARAMS, loss, TT, MODEL)
    assert sorted(s.group_id for s in plan.steps) == ["obj:A-1", "obj:C-1"]
    assert plan.total_value == pytest.approx(110.0) and plan.total_time_s < t_limit
    # whole plans only (no one-look attempts): splitting just the left-out groups gives A
    whole_plans = replace(PARAMS, one_look=False)
    split = plan_observations(state, whole_plans, loss, TT, MODEL)
    assert sorted(s.group_id for s in split.steps) == ["obj:A-1", "obj:C-1"]
    paper = plan_observations(state, replace(whole_plans, split_chosen_groups=False), loss,
                              TT, MODEL)
    assert [s.group_id for s in paper.steps] == ["obj:A-1"]
