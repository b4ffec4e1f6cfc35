# All candidates known to perception, after processing every image up to last_image_stamp.
std_msgs/Header header
builtin_interfaces/Time last_image_stamp
eis_msgs/Candidate[] candidates
