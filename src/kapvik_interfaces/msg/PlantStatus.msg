# Health of the simulated plant: saturation, limits, watchdog, rejected commands.
std_msgs/Header header
string[] joint_names
bool[] saturated            # commanded torque clipped at tau_m * G this step
bool[] at_limit             # joint resting against a hard stop
float64[] commanded_effort  # N m, last valid command before saturation
uint64 saturation_count     # steps with any joint saturated since start
uint64 rejected_commands    # commands dropped (NaN, inf, wrong length, unknown joint)
bool braking                # watchdog: no valid command in time, holding position
uint32 command_publishers   # publishers of /effort_command in the graph (0 before discovery)
bool command_conflict       # exclusive_command: more than one publisher, braking until one is left
