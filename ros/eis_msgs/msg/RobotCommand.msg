# A command to robot_io (one action at a time; see ACTIONS in services/bus/schema.py).
# action: move | look_around | observe | verify | stop | heartbeat
std_msgs/Header header
uint32 command_id
string action
# move: waypoints in the map frame, followed at v_robot; the last one is the goal
float64[] path_x_m
float64[] path_y_m
# final heading after a move or before an observe/verify (NaN = keep the current heading)
float64 yaw_rad
# look_around / observe / verify: camera pan angles relative to the body, one image each
float64[] pan_rad
# verify: the candidate being verified (informational, recorded for the summary)
string target_id
# lockstep clock: sim time charged for planning before the action starts
float64 planning_charge_s
