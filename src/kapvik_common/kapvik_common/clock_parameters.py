"""The parameter of a lockstep node whose clock may follow the loop's stamps instead of
/clock (the controller, the planner and the recorder share it;
kapvik_common.intra_process.StampClock does the following). No rclpy here, so the tables
load without ROS."""

from __future__ import annotations

from kapvik_common.parameters import ParameterSpec

CLOCK_PARAMETERS = (
    ParameterSpec('clock_from_stamps', 'bool', False,
                  'lockstep with use_sim_time false: the node clock follows the loop '
                  "messages it takes (the controller's and planner's: the stamp of the latest "
                  "/joint_states reading; the recorder's: the /clock it records), where /clock "
                  'would have set it (no /clock subscription of its own: between processes, a '
                  'delivery and a wake per tick less)'),
)
