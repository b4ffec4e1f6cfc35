# One observation group in an ordered plan (paper Sec. IV-A, IV-C).
string kind
string id
string[] members
float64 value
float64 t_mov_s
float64 t_obs_s
float64 t_cum_s
geometry_msgs/Point target
