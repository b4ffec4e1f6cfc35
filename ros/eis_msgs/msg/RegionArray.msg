# Unknown regions of the map integrated up to last_scan_stamp.
std_msgs/Header header
builtin_interfaces/Time last_scan_stamp
float64 unknown_area_m2
eis_msgs/Region[] regions
