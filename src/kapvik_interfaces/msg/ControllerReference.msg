# Who moves the arm, and where the controller holds it. Published by the controller on every
# change of owner (latched), so that a planner starts new motions from the exact held
# reference and learns when another client took the arm over.
std_msgs/Header header
string source                  # hold, planner, follow_joint_trajectory, joint_trajectory, stopping
string[] joint_names
float64[] hold_positions       # rad: where the controller holds when idle (the last point of the finished trajectory, the stop point, or where it started holding); the active trajectory's last point while moving
bool moving                    # a trajectory is running
builtin_interfaces/Time trajectory_start
builtin_interfaces/Time trajectory_end
