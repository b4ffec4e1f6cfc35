"""A planner-like process: one move, then heartbeats until killed; or heartbeats only.

``python -m tests.ros2_emulator.commander --path X,Y[;X,Y...] [--heartbeat-hz 10]`` waits for
robot_io's liveliness token, sends the move on ``/robot/command`` (id 1), prints one JSON line,
then sends a heartbeat every period for ever. The watchdog test SIGKILLs it mid-move:
robot_io's watchdog must stop the robot. Without ``--path`` it only beats: the rig's
heartbeats for the commands a test sends, from a process of their own as a planner's are, so
that the test process's garbage collection or a busy GIL never looks like a dead commander.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from services.bus import codec, schema
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import Bus


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="commander", description=__doc__.splitlines()[0])
    p.add_argument("--path", default=None, help="x,y;x,y;... in the map frame (none: beat)")
    p.add_argument("--heartbeat-hz", type=float, default=10.0)
    add_bus_args(p)
    args = p.parse_args(argv)
    setup_logging("commander")
    stop = stop_on_signals()
    beat = codec.make(schema.ROBOT_COMMAND.type, command_id=0, action="heartbeat")
    if args.path is None:
        with Bus(bus_config(args), "heartbeat") as bus:
            bus.publisher(schema.ROBOT_COMMAND)
            bus.declare_alive()
            while not stop.wait(1.0 / args.heartbeat_hz):
                bus.publish(schema.ROBOT_COMMAND, beat)
        return 0
    points = [tuple(float(v) for v in pt.split(",")) for pt in args.path.split(";")]
    with Bus(bus_config(args), "commander") as bus:
        bus.publisher(schema.ROBOT_COMMAND)
        if bus.wait_for_nodes(["robot_io"], 30.0, stop):
            print(json.dumps({"error": "robot_io not alive"}), flush=True)
            return 1
        time.sleep(0.3)  # let the command subscription reach us
        move = codec.make(schema.ROBOT_COMMAND.type, command_id=1, action="move",
                          path_x_m=[x for x, _ in points], path_y_m=[y for _, y in points],
                          yaw_rad=math.nan)
        bus.publish(schema.ROBOT_COMMAND, move)
        print(json.dumps({"sent": 1, "wall_ns": time.time_ns()}), flush=True)
        while not stop.wait(1.0 / args.heartbeat_hz):
            bus.publish(schema.ROBOT_COMMAND, beat)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
