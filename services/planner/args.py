"""The planner service's flags, apart from ``node.py`` so that reading a recorded planner's
argv (``eis up``'s summary files: its deadline and mission) does not import the planner."""

from __future__ import annotations

import argparse

from services.bus.cli_args import add_bus_args
from services.mission.load import add_mission_args

LOCKSTEP_PLANNING_CHARGE_S = 0.5
PLANNERS = ("eis", "greedy")
DEFAULT_SEARCH_WALL_S = 1.0  # the anytime search's work budget takes ~0.3 s at 60 groups


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The flags of ``eis service planner``."""
    p = argparse.ArgumentParser(prog="eis service planner",
                                description="planner service: the paper's two-level "
                                            "observation planner and the mission's executive.")
    add_mission_args(p, default="paper_fig10")
    p.add_argument("--loss", default=None,
                   help="none|soft|hard (or L1|L2|L3; default: the mission's [planner] loss)")
    p.add_argument("--t-limit", type=float, default=None, help="deadline t_limit in s")
    p.add_argument("--k-limit", type=float, default=None, help="soft-deadline k_limit")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--planner", choices=PLANNERS, default="eis",
                   help="eis: the paper's planner; greedy: nearest candidate / frontier baseline")
    p.add_argument("--planning-charge-s", type=float, default=None,
                   help=f"sim s charged per planning cycle (lockstep default "
                        f"{LOCKSTEP_PLANNING_CHARGE_S}; realtime: 0, planning takes real time)")
    p.add_argument("--search-wall-s", type=float, default=DEFAULT_SEARCH_WALL_S,
                   help="wall-clock cap in s on the anytime order search, on top of its "
                        "deterministic work budget (0: none; eis replay --check uses none, "
                        f"so replays do not depend on the machine's speed; default "
                        f"{DEFAULT_SEARCH_WALL_S})")
    add_bus_args(p)
    return p.parse_args(argv)
