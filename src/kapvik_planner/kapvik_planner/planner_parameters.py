"""The parameters of planner_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
The tolerances and timings may change while the node runs."""

from __future__ import annotations

from kapvik_common.clock_parameters import CLOCK_PARAMETERS
from kapvik_common.parameters import FromDescription, NodeParameters, ParameterSpec
from kapvik_dynamics.gravity_parameters import GRAVITY_PARAMETERS

TIMINGS = ('lspb', 'time_optimal')

PLANNER_PARAMETERS = NodeParameters('planner_node', 'kapvik_planner', (
    ParameterSpec('configurations', 'string[]',
                  FromDescription(lambda robot: list(robot.configuration_names),
                                  'the names of `configurations`'),
                  'names of the configurations the planner moves between (informational)'),
    ParameterSpec('joint_state_topic', 'string', 'joint_states',
                  'measured joint positions (sensor_msgs/JointState, encoder)'),
    ParameterSpec('at_rest_tolerance', 'double', 0.01,
                  'rad: a new motion starts only when every reading of the last rest_window s '
                  'is this close to a named configuration', (1e-6, 0.5), read_only=False),
    ParameterSpec('rest_window', 'double', 0.25, 's of readings that must all be at rest '
                  '(also averaged to check settling)', (0.0, 10.0), read_only=False),
    ParameterSpec('goal_tolerance', 'double', 0.0005,
                  'rad: the arm has settled when the mean reading of the last rest_window s is '
                  'this close to the goal on every joint', (1e-6, 0.5), read_only=False),
    ParameterSpec('settle_timeout', 'double', 10.0,
                  's after the planned end before an unsettled motion is aborted',
                  (0.0, 3600.0), read_only=False),
    ParameterSpec('start_delay', 'double', 1.0,
                  's between planning and the trajectory start stamp, so that the controller '
                  'has it before it starts, also across hosts and on a busy machine '
                  '(`kapvik sim` lockstep: 2.0)', (0.0, 60.0),
                  read_only=False),
    ParameterSpec('sample_mass', 'double', 0.0,
                  "kg of the sample a mission's `attach` puts in the scoop (the described "
                  "sample's shape, inertia in proportion); 0: the described mass",
                  (0.0, 5.0), read_only=False),
    ParameterSpec('check_clearance', 'bool', True,
                  'check every plan against the scene (links and scoop clear of the ground, '
                  'the deck and the container) and warn near singularities', read_only=False),
    ParameterSpec('timing', 'string', 'lspb',
                  "how a path is timed: 'lspb': the route's segment times (report sec. 6); "
                  "'time_optimal': the fastest timing within the joint speed and torque "
                  'limits (kapvik_planner.time_optimal)', choices=TIMINGS, read_only=False),
    ParameterSpec('torque_margin', 'double', 0.1,
                  "time_optimal: the fraction of each joint's torque limit kept in reserve",
                  (0.0, 0.9), read_only=False),
    *GRAVITY_PARAMETERS,
    *CLOCK_PARAMETERS,
))
