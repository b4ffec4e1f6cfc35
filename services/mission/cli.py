"""``eis mission check FILE|NAME``: validate a mission file as the services will read it.

Checks the schema (every key, type and range; unknown keys), that every reference image
decodes and that the appearance model covers every catalog class, then prints a summary.
A bad file is one line naming the key or file, exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from services.mission.load import MissionError, appearance_model, check_mission, load_mission
from services.mission.types import Mission


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def describe(m: Mission) -> list[str]:
    """A human-readable summary of what the robot is told."""
    r, p = m.robot, m.planner
    room = "unknown (the mapper maps the LRF's reach around the start)" \
        if m.room_outline_m is None else f"{len(m.room_outline_m)}-corner outline"
    lines = [f"{m.name}: {m.description}".rstrip(": "), f"  file: {m.source}", f"  room: {room}"]
    lines += [f"  class {n}: value {c.value:g}, expected {c.expected_number:g}, size "
              f"{' x '.join(f'{v:g}' for v in c.size_m)} m, faces {', '.join(c.faces)}"
              for n, c in m.catalog.items()]
    lines.append(f"  robot: start {r.start_m} yaw {r.start_yaw_rad:+.2f} rad, goal {r.goal_m}, "
                 f"{r.v_robot_m_s:g} m/s, {r.yaw_rate_rad_s:g} rad/s, radius {r.radius_m:g} m")
    lines.append(f"  planner: loss {p.loss}, t_limit {p.t_limit_s:g} s, k_limit {p.k_limit:g}, "
                 f"range {p.max_recognisable_range_m:g} m, core {dict(p.core)}")
    model = appearance_model(m)
    lines.append(f"  appearance model: {m.appearance_model or 'the shipped one'} "
                 f"({', '.join(sorted(model.classes))})")
    return lines


def main(argv: list[str]) -> int:
    """Entry point of ``eis mission``."""
    p = _Parser(prog="eis mission", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a mission file and print a summary")
    check.add_argument("mission", help="mission file or shipped mission name")
    args = p.parse_args(argv)
    try:
        mission = check_mission(load_mission(args.mission))
        print("\n".join(describe(mission)))
    except MissionError as exc:
        print(f"eis mission: {exc}", file=sys.stderr)
        return 2
    return 0
