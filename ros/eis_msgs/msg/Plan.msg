# The full plan of one planning cycle: U = V - L(t) (paper eq. 2); only the first group runs.
std_msgs/Header header
uint32 cycle
string loss
float64 elapsed_s
float64 value
float64 time_s
float64 loss_value
float64 utility
eis_msgs/PlanGroup[] groups
string next_action
