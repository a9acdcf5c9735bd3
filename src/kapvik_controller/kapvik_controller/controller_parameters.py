"""The parameters of controller_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
Only the gains, the compensation switches and the trajectory controller's checks and
tolerances may change while the node runs.

The trajectory controller's parameters are named as joint_trajectory_controller's (Jazzy):
`constraints.<joint>.trajectory` and `.goal` for each joint of the description, with dots,
which a dataclass field cannot have: ControllerValues holds the others (LOOP_PARAMETERS),
default_tolerances() reads the constraints."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

from kapvik_common.clock_parameters import CLOCK_PARAMETERS
from kapvik_common.parameters import FromDescription, NodeParameters, ParameterSpec
from kapvik_common.realtime import MODES, REALTIME_PARAMETERS, REALTIME_TRIGGERS, RealtimeValues
from kapvik_controller import estimator
from kapvik_controller.control_law import (
    DEFAULT_FRICTION_SMOOTHING_VELOCITY,
    DEFAULT_HOLD_DEADBAND,
)
from kapvik_controller.trajectory_follower import Tolerances
from kapvik_controller.trajectory_validation import DEFAULT_REFERENCE_JUMP_TOLERANCE
from kapvik_description import load_description
from kapvik_dynamics.gravity_parameters import GRAVITY_PARAMETERS

# The node's default tolerances (rad, rad/s, s): the report's motions end within a few
# hundredths of a degree of the reference with 0.025 deg encoder noise, well inside these.
DEFAULT_PATH_TOLERANCE = 0.01          # rad (0.57 deg), |q_d - q_hat| while a trajectory runs
DEFAULT_GOAL_TOLERANCE = 0.005         # rad (0.29 deg) at and after the last point
DEFAULT_STOPPED_VELOCITY_TOLERANCE = 0.01   # rad/s, JTC's default
DEFAULT_GOAL_TIME = 1.0                # s after the last point (JTC's 0 waits forever)
JOINT_NAMES = load_description().joint_names   # the node's robot: the same default file

LOOP_SPECS = (
    ParameterSpec('mode', 'string', 'lockstep',
                  "'lockstep': a command per reading; 'realtime': on the wall clock, see "
                  '`realtime_trigger`', choices=MODES),
    ParameterSpec('realtime_trigger', 'string', 'arrival',
                  "realtime: 'arrival': a command per reading as it arrives, in phase with "
                  "the plant; 'timer': a timer at `rate` on the latest reading",
                  choices=REALTIME_TRIGGERS),
    ParameterSpec('rate', 'double', FromDescription(lambda robot: robot.control.rate,
                                                    '`control.rate`'),
                  'control rate (Hz); also the period the estimator assumes between readings',
                  (1.0, 1000.0)),
    ParameterSpec('kp', 'double', FromDescription(lambda robot: robot.control.kp,
                                                  '`control.kp`'),
                  'position gain (1/s^2)', (0.0, 1e4), read_only=False),
    ParameterSpec('kv', 'double', FromDescription(lambda robot: robot.control.kv,
                                                  '`control.kv`'),
                  'velocity gain (1/s)', (0.0, 1e3), read_only=False),
    ParameterSpec('friction_compensation', 'bool', True,
                  'add Coulomb friction at the sign of the reference velocity', read_only=False),
    ParameterSpec('disturbance_compensation', 'bool', True,
                  'cancel the estimated model error (disturbance)', read_only=False),
    ParameterSpec('mass_scale', 'double', 1.0,
                  "link masses of the controller's model vs the description", (0.5, 2.0)),
    ParameterSpec('future_tolerance', 'double', 0.5,
                  'readings stamped further ahead of the clock (s) are rejected', (0.0, 10.0)),
    ParameterSpec('late_trajectory_tolerance', 'double', 0.5,
                  'planner trajectories that started longer ago than this (s) are refused: '
                  'the reference of now would be a jump away from the arm (e.g. the latched '
                  'trajectory a restarted controller receives)', (0.0, 3600.0)),
    ParameterSpec('acceleration_noise', 'double', estimator.DEFAULT_ACCELERATION_NOISE,
                  'estimator: unmodelled acceleration per period in motion (rad/s^2)',
                  (1e-6, 10.0)),
    ParameterSpec('disturbance_drift', 'double', estimator.DEFAULT_DISTURBANCE_DRIFT,
                  'estimator: random walk of the disturbance (rad/s^2 per sqrt(s))',
                  (1e-7, 10.0)),
    ParameterSpec('held_acceleration_noise', 'double',
                  estimator.DEFAULT_HELD_ACCELERATION_NOISE,
                  'estimator: unmodelled acceleration of a joint held at rest (rad/s^2)',
                  (1e-6, 10.0)),
    ParameterSpec('breakaway_disturbance_stddev', 'double',
                  estimator.DEFAULT_BREAKAWAY_DISTURBANCE_STDDEV,
                  'estimator: disturbance uncertainty when a joint starts moving (rad/s^2)',
                  (0.0, 10.0)),
    ParameterSpec('rest_drift', 'double', estimator.DEFAULT_REST_DRIFT,
                  'estimator: creep of a joint friction holds (rad per sqrt(s))', (1e-9, 1.0)),
    ParameterSpec('friction_smoothing_velocity', 'double', DEFAULT_FRICTION_SMOOTHING_VELOCITY,
                  'v_s of the friction compensation level * tanh(qd_d / v_s) (rad/s)',
                  (1e-7, 1.0)),
    ParameterSpec('hold_deadband_deg', 'double', math.degrees(DEFAULT_HOLD_DEADBAND),
                  'at rest, errors below this get no friction assist (deg)', (0.0, 1.0)),
    ParameterSpec('payload_feedforward', 'bool', False,
                  "the model includes the payload the plant publishes on /plant/payload (false: "
                  "the controller's model is the empty arm; the payload is a disturbance)"),
    *GRAVITY_PARAMETERS,
    *CLOCK_PARAMETERS,
    *REALTIME_PARAMETERS,
    ParameterSpec('controller_name', 'string', 'arm_controller',
                  "the trajectory controller's name, as joint_trajectory_controller's: the "
                  'action <name>/follow_joint_trajectory, the topics <name>/joint_trajectory, '
                  '<name>/controller_state and <name>/reference_owner, the service '
                  '<name>/query_state'),
    ParameterSpec('action_monitor_rate', 'double', 20.0,
                  'feedback rate of a running FollowJointTrajectory goal (Hz)', (0.1, 1000.0)),
    ParameterSpec('state_publish_rate', 'double', 20.0,
                  'rate of <controller_name>/controller_state (Hz; 0: every control tick)',
                  (0.0, 1000.0)),
    ParameterSpec('allow_partial_joints_goal', 'bool', False,
                  'accept trajectories that leave joints out: those hold their reference',
                  read_only=False),
    ParameterSpec('allow_nonzero_velocity_at_trajectory_end', 'bool', False,
                  'accept trajectories whose last point has a velocity', read_only=False),
    ParameterSpec('reference_jump_tolerance', 'double', DEFAULT_REFERENCE_JUMP_TOLERANCE,
                  'refuse a trajectory whose reference now lies further than this (rad) from '
                  'the current reference on some joint (one whose first point lies after now '
                  'starts from the current reference instead)', (0.0, 1.0), read_only=False),
)
CONSTRAINT_SPECS = (
    ParameterSpec('constraints.stopped_velocity_tolerance', 'double',
                  DEFAULT_STOPPED_VELOCITY_TOLERANCE,
                  'a goal is reached when every |qd_hat| is below this too (rad/s; 0: no '
                  'check)', (0.0, 10.0), read_only=False),
    ParameterSpec('constraints.goal_time', 'double', DEFAULT_GOAL_TIME,
                  'time after the last point for the goal tolerance to be met (s; 0: no limit)',
                  (0.0, 3600.0), read_only=False),
    *(spec for joint in JOINT_NAMES for spec in (
        ParameterSpec(f'constraints.{joint}.trajectory', 'double', DEFAULT_PATH_TOLERANCE,
                      f'path tolerance of {joint}: |reference - estimate| while a trajectory '
                      'runs (rad; 0: no check)', (0.0, 10.0), read_only=False),
        ParameterSpec(f'constraints.{joint}.goal', 'double', DEFAULT_GOAL_TOLERANCE,
                      f'goal tolerance of {joint}: |reference - estimate| from the last point '
                      'on (rad; 0: no check)', (0.0, 10.0), read_only=False))),
)
CONTROLLER_PARAMETERS = NodeParameters('controller_node', 'kapvik_controller',
                                       LOOP_SPECS + CONSTRAINT_SPECS)
LOOP_PARAMETERS = NodeParameters('controller_node', 'kapvik_controller', LOOP_SPECS)



@dataclass(frozen=True)
class ControllerValues(RealtimeValues):
    """The values of CONTROLLER_PARAMETERS, typed (kapvik_common.parameters.declare_values)."""

    mode: str
    realtime_trigger: str
    rate: float
    kp: float
    kv: float
    friction_compensation: bool
    disturbance_compensation: bool
    mass_scale: float
    future_tolerance: float
    late_trajectory_tolerance: float
    acceleration_noise: float
    disturbance_drift: float
    held_acceleration_noise: float
    breakaway_disturbance_stddev: float
    rest_drift: float
    friction_smoothing_velocity: float
    hold_deadband_deg: float
    payload_feedforward: bool
    controller_name: str
    action_monitor_rate: float
    state_publish_rate: float
    allow_partial_joints_goal: bool
    allow_nonzero_velocity_at_trajectory_end: bool
    reference_jump_tolerance: float
    gravity_source: str
    imu_window: int
    attitude_threshold_deg: float
    clock_from_stamps: bool


# The estimator's keyword for each estimator parameter.
ESTIMATOR_TUNING = {
    'acceleration_noise': 'acceleration_noise_stddev',
    'disturbance_drift': 'disturbance_drift',
    'held_acceleration_noise': 'held_acceleration_noise_stddev',
    'breakaway_disturbance_stddev': 'breakaway_disturbance_stddev',
    'rest_drift': 'rest_drift',
}


def default_tolerances(values: Mapping[str, Any], joint_names: Sequence[str]) -> Tolerances:
    """The node's default tolerances from its parameter values (the constraints)."""
    return Tolerances.defaults(
        [float(values[f'constraints.{joint}.trajectory']) for joint in joint_names],
        [float(values[f'constraints.{joint}.goal']) for joint in joint_names],
        float(values['constraints.stopped_velocity_tolerance']),
        float(values['constraints.goal_time']))
