"""`eis plan`: the offline table for the paper's scenarios, and clean failures."""

from __future__ import annotations

import json

from services.planner.offline import main


def test_eis_plan_fig7a_prints_table_and_choices(capsys):
    assert main(["paper_fig7a"]) == 0
    out = capsys.readouterr().out
    assert "G1 -> G2" in out and "U(L2)" in out
    assert "chosen under L1: G1 -> G2" in out or "chosen under L1: G2 -> G1" in out
    assert "chosen under L2: G2 " in out and "chosen under L3: G1 " in out


def test_eis_plan_single_loss_json(capsys):
    assert main(["paper_fig7b", "--loss", "L3", "--t-limit", "70", "--json"]) == 0
    out = capsys.readouterr().out
    plans = json.loads(out[out.index("{"):])
    assert set(plans) == {"L3"} and plans["L3"]["loss"]["t_limit_s"] == 70.0


def test_eis_plan_grid_travel(capsys):
    assert main(["paper_fig7b", "--loss", "L1", "--travel", "grid"]) == 0
    assert "chosen under L1" in capsys.readouterr().out


def test_eis_plan_bad_inputs(capsys):
    assert main(["no_such_scenario"]) == 2
    assert main(["paper_fig7a", "--loss", "L7"]) == 2
    err = capsys.readouterr().err
    assert "cannot load scenario" in err and "unknown loss" in err
