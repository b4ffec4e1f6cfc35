# One object candidate tracked by perception.
uint8 CANDIDATE=0
uint8 VERIFIED=1
uint8 REJECTED=2
string id
string class_name
geometry_msgs/Point position
# 2x2 position covariance in the map frame, row-major (m^2)
float64[4] covariance_xy
uint8 state
# probability of each of 8 object-yaw bins (bin k centred on k*45 deg)
float64[8] orientation_belief
# SIFT inliers of every verification attempt, oldest first
int32[] inliers_history
# number of images in which the candidate was detected
uint32 detections
# P(the candidate is an object of its class | its SIFT scores so far), and the same
# probability before any score (perception's prior): their ratio is how much the evidence
# has raised or lowered the chance that observing it is worth its class's value
float64 p_real
float64 p_real_prior
