# All candidates known to perception, after processing every image up to last_image_stamp.
std_msgs/Header header
builtin_interfaces/Time last_image_stamp
eis_msgs/Candidate[] candidates
# where the camera has looked for objects (services/perception/core/coverage.py): 0 = a cell
# an object standing in would have shown in some image up to last_image_stamp, -1 = not yet
nav_msgs/OccupancyGrid coverage
