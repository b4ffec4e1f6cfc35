# Progress of one /robot/command (and the watchdog's and e-stop's reports).
uint8 ACCEPTED=0
uint8 RUNNING=1
uint8 DONE=2
uint8 FAILED=3
std_msgs/Header header
uint32 command_id
string action
uint8 state
string reason
# stamp of the last sensor message the action produced: consumers wait until they have
# processed up to it (consistent state, see ARCHITECTURE.md "Time and determinism")
builtin_interfaces/Time last_sensor_stamp
# the action's last scan and last image (zero if it produced none): topics may arrive out of
# order with each other, so consumers acknowledge only once they have processed these
builtin_interfaces/Time last_scan_stamp
builtin_interfaces/Time last_image_stamp
float64 duration_s
float64 pose_x_m
float64 pose_y_m
float64 pose_yaw_rad
