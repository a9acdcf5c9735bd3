# Who owns the controller's one reference, and where it holds when that motion is over.
# Published by controller_node on /arm_controller/reference_owner (reliable, transient
# local, depth 1) at start-up and every time the owner or `moving` changes.
string SOURCE_HOLD="hold"                                  # the controller holds a point of its own
string SOURCE_PLANNER="planner"                            # /planned_trajectory
string SOURCE_FOLLOW_JOINT_TRAJECTORY="follow_joint_trajectory"   # a FollowJointTrajectory goal
string SOURCE_JOINT_TRAJECTORY="joint_trajectory"          # /arm_controller/joint_trajectory
string SOURCE_STOPPING="stopping"                          # a cancelled goal brought to rest

std_msgs/Header header                      # stamp: when it changed (node clock)
string source                               # one of the SOURCE_ values
string[] joint_names
float64[] hold_positions                    # rad: where the reference rests once this motion is over (empty: no reading yet)
bool moving                                 # the reference still moves (its trajectory has not ended)
builtin_interfaces/Time trajectory_start    # node clock: the trajectory's first point (zero: no trajectory)
builtin_interfaces/Time trajectory_end      # node clock: its last point
