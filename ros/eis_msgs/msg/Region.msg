# One connected unknown region inside the room prior.
uint32 id
float64 area_m2
geometry_msgs/Point centroid
# reachable points on the boundary between known free space and the region
geometry_msgs/Point[] entry_points
