"""The parameters of controller_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
Only the gains and the compensation switches may change while the node runs."""

from __future__ import annotations

from dataclasses import dataclass
import math

from kapvik_common.parameters import FromDescription, NodeParameters, ParameterSpec
from kapvik_common.realtime import MODES, REALTIME_PARAMETERS, REALTIME_TRIGGERS, RealtimeValues
from kapvik_controller import estimator
from kapvik_controller.control_law import (
    DEFAULT_FRICTION_SMOOTHING_VELOCITY,
    DEFAULT_HOLD_DEADBAND,
)
from kapvik_dynamics.gravity_parameters import GRAVITY_PARAMETERS

CONTROLLER_PARAMETERS = NodeParameters('controller_node', 'kapvik_controller', (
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
                  'trajectories that started longer ago than this (s) are refused: the '
                  'reference of now would be a jump away from the arm (e.g. the latched '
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
    *REALTIME_PARAMETERS,
))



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
    gravity_source: str
    imu_window: int
    attitude_threshold_deg: float


# The estimator's keyword for each estimator parameter.
ESTIMATOR_TUNING = {
    'acceleration_noise': 'acceleration_noise_stddev',
    'disturbance_drift': 'disturbance_drift',
    'held_acceleration_noise': 'held_acceleration_noise_stddev',
    'breakaway_disturbance_stddev': 'breakaway_disturbance_stddev',
    'rest_drift': 'rest_drift',
}
