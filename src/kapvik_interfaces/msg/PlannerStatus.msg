# Planner state, published on every change and at a low rate.
uint8 IDLE=0            # arm at rest, no motion commanded
uint8 MOVING=1          # a trajectory is being executed
uint8 SETTLING=2        # trajectory time is over, waiting for the arm to settle at the goal

std_msgs/Header header
uint8 state
string current_configuration   # name of the configuration the arm rests at, or "" if none
bool at_rest                   # idle, and the arm rests where a new motion would start
float64[] current_positions    # rad: where a new motion would start (empty: not at rest)
string goal_configuration      # name of the goal of the running motion, or ""
float64 progress               # 0..1 of the running motion (1 when idle)
float64 remaining              # s of planned motion left
uint32 accepted_requests
uint32 rejected_requests
uint32 joint_state_publishers   # matched on the planner's joint-state topic (0: it cannot see the arm)
