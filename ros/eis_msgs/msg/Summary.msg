# The environment information summary, published once when the mission ends.
std_msgs/Header header
string stop_reason
uint32 verified_count
uint32 candidate_count
float64 unknown_area_m2
float64 total_time_s
# the whole summary document (summary.json) as JSON text
string json
