"""The parameters of plant_node: the one table its declarations, docs and params file come
from (kapvik_common.parameters). No rclpy here, so the table loads without ROS."""

from __future__ import annotations

from kapvik_common.parameters import FromDescription, NodeParameters, ParameterSpec
from kapvik_common.realtime import MODES, REALTIME_PARAMETERS

PLANT_PARAMETERS = NodeParameters('plant_node', 'kapvik_dynamics', (
    ParameterSpec('mode', 'string', 'lockstep',
                  "'lockstep': the plant owns /clock and advances one control_period per "
                  "command; 'realtime': a wall timer of period control_period", choices=MODES),
    ParameterSpec('initial_configuration', 'string', 'stowage',
                  'named configuration the arm starts at'),
    ParameterSpec('initial_positions', 'double[]', [],
                  'start joint positions (rad); empty: use initial_configuration'),
    ParameterSpec('step', 'double', FromDescription(lambda robot: 1.0 / robot.plant_rate,
                                                    '1 / `plant.rate`'),
                  'integration step (s)', (1e-5, 0.01)),
    ParameterSpec('smooth_step', 'double',
                  FromDescription(lambda robot: 1.0 / robot.control.rate, '1 / `control.rate`'),
                  'one RK4 step of this length (s, a multiple of step) over a block in which '
                  'no joint changes friction mode or hits a stop, else steps of `step` '
                  '(docs/dynamics.md); 0: always `step`', (0.0, 0.1)),
    ParameterSpec('control_period', 'double',
                  FromDescription(lambda robot: 1.0 / robot.control.rate, '1 / `control.rate`'),
                  'time advanced per command in lockstep, state publication period (s)',
                  (1e-3, 1.0)),
    ParameterSpec('command_timeout', 'double', 0.05,
                  'realtime: brake when no valid command arrived for this long (s); 0: never',
                  (0.0, 10.0)),
    ParameterSpec('lockstep_warn_after', 'double', 2.0,
                  'lockstep: warn which node is late after this many wall seconds', (0.1, 60.0)),
    ParameterSpec('mass_scale', 'double', 1.0, 'scale of the link masses vs the description',
                  (0.5, 2.0)),
    ParameterSpec('friction_scale', 'double', 1.0,
                  'scale of the Coulomb friction vs the description', (0.0, 2.0)),
    # Per-joint model mismatch (kapvik_dynamics.mismatch): one factor per joint, base to
    # tip; empty: 1 on every joint. They compose with mass_scale and friction_scale.
    ParameterSpec('link_mass_factors', 'double[]', [],
                  'true / described mass of the link each joint moves (tube and next actuator)'),
    ParameterSpec('friction_positive_factors', 'double[]', [],
                  'true / described Coulomb friction while qd > 0, per joint'),
    ParameterSpec('friction_negative_factors', 'double[]', [],
                  'true / described Coulomb friction while qd < 0, per joint'),
    ParameterSpec('efficiency_factors', 'double[]', [],
                  'true / described gearbox efficiency: delivered / commanded torque, per joint'),
    ParameterSpec('tool_mass_factor', 'double', 1.0, 'true / described tool mass', (0.1, 10.0)),
    ParameterSpec('rotor_inertia_factor', 'double', 1.0, 'true / described rotor inertia Jm',
                  (0.1, 10.0)),
    ParameterSpec('start_on_request', 'bool', False,
                  'wait for a /plant/start call before the first tick (realtime: braked, '
                  'publishing nothing until then)'),
    ParameterSpec('status_period', 'double', 0.1,
                  'longest interval between /plant/status messages (s)', (0.0, 10.0)),
    ParameterSpec('gravity', 'double',
                  FromDescription(lambda robot: robot.gravity, '`gravity.acceleration`'),
                  'gravity (m/s^2)', (0.0, 20.0)),
    ParameterSpec('rover_roll', 'double', 0.0,
                  "the rover's roll on its slope (rad, REP 103: about its x axis, right side "
                  'down positive): turns gravity in arm_base; /plant/set_attitude changes it',
                  (-1.0, 1.0)),
    ParameterSpec('rover_pitch', 'double', 0.0,
                  "the rover's pitch (rad, about its y axis after the roll, nose down "
                  'positive)', (-1.0, 1.0)),
    ParameterSpec('imu_rate', 'double', 100.0,
                  "rate of the rover's IMU on /rover/imu (Hz): at the first tick at or after "
                  'each 1 / imu_rate, at most one per control period; 0: no IMU',
                  (0.0, 1000.0)),
    ParameterSpec('imu_seed', 'integer', 1, "seed of the IMU's noise and biases",
                  (0, 2 ** 31 - 1)),
    ParameterSpec('payload_mass', 'double', 0.0,
                  "kg of the described sample the tool carries from the start, as in the "
                  "scoop (the sample's centre of mass, inertia in proportion to the mass); "
                  "0: empty; /plant/set_payload changes it", (0.0, 5.0)),
    ParameterSpec('exclusive_command', 'bool', False,
                  'brake (and report command_conflict on /plant/status) while more than one '
                  'node publishes /effort_command: a stray second controller'),
    ParameterSpec('publish_loads', 'bool', False,
                  'publish /plant/power (kapvik_interfaces/JointPower) and /arm/base_wrench '
                  '(geometry_msgs/WrenchStamped) every control period; two messages more '
                  'per period, so off unless asked for (kapvik sim: missions, --loads)'),
    *REALTIME_PARAMETERS,
))
