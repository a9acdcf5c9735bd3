# One computed-torque control tick: reference, estimate, error and command.
std_msgs/Header header
string[] joint_names
float64[] reference_position       # rad, q_d
float64[] reference_velocity       # rad/s, qd_d
float64[] reference_acceleration   # rad/s^2, qdd_d
float64[] measured_position        # rad, the encoder reading used this tick
float64[] estimated_position       # rad, filtered
float64[] estimated_velocity       # rad/s, filtered
float64[] position_error           # rad, q_d - q_hat
float64[] velocity_error           # rad/s, qd_d - qd_hat
float64[] torque_command           # N m at the joint output
bool tracking                      # true while a trajectory runs, false while holding
bool measurement_stale             # true when no fresh encoder reading arrived this tick
string source                      # who owns the reference (ControllerReference's SOURCE_ values)
