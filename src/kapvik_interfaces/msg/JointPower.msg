# The drives over the last control period, per joint (kapvik_dynamics.power).
std_msgs/Header header
string[] joint_names
float64[] power               # W, mechanical power tau * qd at the joint output, at the stamp
float64[] current             # A, motor current |tau| / (G k_t)
float64[] positive_work       # J, integral of max(P, 0) since the plant started
float64[] net_work            # J, integral of P since the plant started
float64 total_power           # W, sum over the joints
float64 total_positive_work   # J
float64 total_net_work        # J
