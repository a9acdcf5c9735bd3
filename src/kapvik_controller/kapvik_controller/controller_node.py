"""controller_node: 100 Hz computed-torque control of the arm from the encoder readings.

The law is kapvik_controller.control_law.ComputedTorqueController (with the estimator of
kapvik_controller.estimator and the reference of kapvik_controller.reference); this node
converts messages, validates them and keeps time.

Subscribed topics:
  /joint_states (sensor_msgs/JointState): encoder readings, positions with names
    (reliable, volatile, depth 10). A message with the names and no positions is a lost
    reading: the controller answers it from its prediction.
  /planned_trajectory (trajectory_msgs/JointTrajectory): the planner's reference, header
    stamp = its start on the node clock (0: now), points with positions and optionally
    velocities and accelerations, interpolated like joint_trajectory_controller does
    (linear, cubic or quintic; kapvik_controller.reference) (reliable, transient local,
    depth 1). The planner sends only its knots.
  /arm_controller/joint_trajectory and the action /arm_controller/follow_joint_trajectory:
    joint_trajectory_controller's interface (kapvik_controller.trajectory_interface).
    Whichever trajectory comes last, from any of the three, replaces the running one.
  /plant/payload (kapvik_interfaces/Payload, latched), with `payload_feedforward` only: the
    model includes what the tool carries. Without it the payload is a disturbance the
    estimator and the feedback absorb.
  /rover/imu (sensor_msgs/Imu), with `gravity_source` 'imu' (default): the rover's attitude,
    levelled from the mean specific force of the last `imu_window` readings
    (kapvik_dynamics.attitude_estimator); the model's gravity turns with it whenever it has
    turned by more than `attitude_threshold_deg`. With 'level' the model keeps the
    description's level deck: on a slope, a model mismatch like any other.
Published topics:
  /effort_command (sensor_msgs/JointState): names + effort (N m), header stamp = the stamp
    of the reading it answers (reliable, volatile, depth 10).
  /controller/state (kapvik_interfaces/ControllerState): reference, reading, estimate,
    error, torque and the reference's owner of each tick (reliable, volatile, depth 10).
  /arm_controller/controller_state, /arm_controller/reference_owner and the service
    /arm_controller/query_state: kapvik_controller.trajectory_interface.

Modes (parameter `mode`):
  lockstep: one command per reading, computed and published in the subscription callback
    (the plant advances time only once it has it). Readings must have increasing stamps.
  realtime: with `realtime_trigger` 'arrival' (default) one command per reading as it
    arrives, as in lockstep: the command of period k answers the plant's state of period
    k, and the plant's timer is the loop's only clock (no reading, no command: the plant's
    watchdog brakes). With 'timer', a timer at `rate` Hz runs the law on the latest
    reading; measurement_stale is set when no new reading arrived since the last tick.
    Collections of the garbage collector wait for the holds between motions
    (kapvik_common.realtime.HEAP, started by run_node).
Before any trajectory the arm holds where it rests; after one it holds the last goal.
Malformed readings (NaN, inf, wrong length, unknown or missing names, a stamp older than
the last or further than `future_tolerance` ahead of the clock) and trajectories on the
topics that fail the validation (kapvik_controller.trajectory_validation: joint names,
sizes, times, values, limits, torques, the scene; the planner's: a start further back than
`late_trajectory_tolerance`) are rejected, counted (`rejected_readings`,
`rejected_trajectories`) and logged with a throttle; the node keeps running.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import Any

import numpy as np
import numpy.typing as npt
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from kapvik_common import intra_process
from kapvik_common.joint_state_io import JointStateMessages, read_joint_vector
from kapvik_common.node_main import destroy_waitables, run_node
from kapvik_common.parameters import declare_parameters, typed_values
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_common.realtime import HEAP, IDLE_GARBAGE
from kapvik_common.stamps import NANOSECONDS, clock_reader, nanoseconds
from kapvik_controller.control_law import ComputedTorqueController, ControlOutput
from kapvik_controller.controller_parameters import (
    CONTROLLER_PARAMETERS,
    ESTIMATOR_TUNING,
    LOOP_PARAMETERS,
    ControllerValues,
)
from kapvik_controller.estimator import JointStateEstimator
from kapvik_controller.reference import InterpolatedTrajectory, Reference
from kapvik_controller.trajectory_interface import TrajectoryInterface, fallback_hold
from kapvik_description import Attitude, load_description
from kapvik_description.model import Payload
from kapvik_dynamics.attitude_estimator import AttitudeEstimator
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_interfaces.msg import ControllerState
from kapvik_interfaces.msg import Payload as PayloadMsg

FloatArray = npt.NDArray[np.float64]

LOG_THROTTLE = 1.0           # s between repeated warnings


class _NothingToPredict(ValueError):
    """A lost reading before any reading: there is no estimate to predict from."""


class ControllerNode(Node):
    """Computed-torque controller: a reading in, a torque command out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CONTROLLER_PARAMETERS.node, **kwargs)
        self.robot = robot = load_description()
        parameter_values = declare_parameters(self, CONTROLLER_PARAMETERS, robot)
        values = typed_values(LOOP_PARAMETERS, {name: parameter_values[name] for name in
                                                LOOP_PARAMETERS.names}, ControllerValues)
        self.mode = values.mode
        self.rate = values.rate
        self.on_arrival = self.mode == 'lockstep' or values.realtime_trigger == 'arrival'
        kp, kv = values.kp, values.kv
        friction = values.friction_compensation
        disturbance = values.disturbance_compensation
        mass_scale = values.mass_scale
        self.future_tolerance = values.future_tolerance
        tuning = {keyword: getattr(values, name) for name, keyword in ESTIMATOR_TUNING.items()}
        smoothing = values.friction_smoothing_velocity
        hold_deadband_deg = values.hold_deadband_deg
        self.add_post_set_parameters_callback(self._apply_parameters)

        estimator = JointStateEstimator(robot.dof, 1.0 / self.rate, robot.encoder_noise_stddev,
                                        **tuning)
        self.mass_scale = mass_scale
        self.controller = ComputedTorqueController(
            robot, ArmDynamics(robot, mass_scale=mass_scale), kp=kp, kv=kv,
            estimator=estimator, friction_compensation=friction,
            disturbance_compensation=disturbance, friction_smoothing_velocity=smoothing,
            hold_deadband=math.radians(hold_deadband_deg))
        self.rejected_readings = 0
        self.rejected_trajectories = 0
        self.commands_published = 0
        self.stale_ticks = 0
        self._last_stamp_ns: int | None = None
        self._latest: tuple[Any, FloatArray | None] | None = None   # realtime: stamp, reading
        self._latest_used = True
        self._zeros = np.zeros(robot.dof)

        self.stamp_clock = intra_process.StampClock(self) if values.clock_from_stamps else None
        self._now_ns = clock_reader(self.get_clock())
        self.command_publisher = intra_process.create_publisher(
            self, JointState, 'effort_command', LOOP_QOS)
        self.command_messages = JointStateMessages(
            robot.joint_names, reuse=self.command_publisher.serializes)
        self.state_publisher = intra_process.create_publisher(
            self, ControllerState, 'controller/state', LOOP_QOS)
        intra_process.create_subscription(self, JointState, 'joint_states', self.on_reading,
                                          LOOP_QOS)
        self.trajectories = TrajectoryInterface(
            self, robot, values, parameter_values,
            lambda time: fallback_hold(self.controller.hold_target), self._reject_trajectory)
        if not self.on_arrival:
            self.timer = self.create_timer(1.0 / self.rate, self.on_timer)
        if values.payload_feedforward:
            self.create_subscription(PayloadMsg, 'plant/payload', self.on_payload, LATCHED_QOS)
        self.model_robot = robot            # the description with the attitude the IMU gives
        self.model_payload: Payload | None = None
        if values.gravity_source == 'imu':
            self.attitude = AttitudeEstimator(values.imu_window,
                                              math.radians(values.attitude_threshold_deg))
            intra_process.create_subscription(self, Imu, 'rover/imu', self.on_imu, LOOP_QOS)
        self.get_logger().info(
            f'{self.mode} computed torque at {self.rate:g} Hz: kp {kp:g}, kv {kv:g}, '
            f'friction compensation {"on" if friction else "off"}, model masses '
            f'x{mass_scale:g}')

    def on_payload(self, msg: PayloadMsg) -> None:
        """payload_feedforward: the model carries what the plant says the tool carries."""
        payload = None
        if msg.attached:
            com = [float(value) for value in msg.center_of_mass]
            inertia = [float(value) for value in msg.inertia_diagonal]
            payload = Payload(name=msg.name, mass=float(msg.mass),
                              center_of_mass=(com[0], com[1], com[2]),
                              inertia_diagonal=(inertia[0], inertia[1], inertia[2]),
                              source='/plant/payload')
        try:
            dynamics = ArmDynamics(self.model_robot.with_payload(payload),
                                   mass_scale=self.mass_scale)
        except ValueError as error:
            self.get_logger().error(f'ignoring /plant/payload: {error}')
            return
        self.controller.set_dynamics(dynamics)
        self.model_payload = payload
        self.get_logger().info('model payload: ' + (f'{payload.name} ({payload.mass:.4g} kg)'
                                                    if payload else 'none'))

    def on_imu(self, msg: Imu) -> None:
        """gravity_source 'imu': the model's gravity follows the rover's levelled attitude."""
        force = msg.linear_acceleration
        try:
            attitude = self.attitude.add((force.x, force.y, force.z))
        except ValueError as error:
            self.get_logger().warning(f'ignoring /rover/imu: {error}',
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        if attitude is not None:
            self.use_attitude(attitude)

    def use_attitude(self, attitude: Attitude) -> None:
        """The model's gravity from this attitude on (the payload it knows is kept)."""
        self.model_robot = self.robot.with_attitude(attitude)
        self.controller.set_dynamics(ArmDynamics(
            self.model_robot.with_payload(self.model_payload), mass_scale=self.mass_scale))
        self.get_logger().info(
            f'model attitude: roll {math.degrees(attitude.roll):.3f} deg, pitch '
            f'{math.degrees(attitude.pitch):.3f} deg (from /rover/imu)')

    # -- parameters ------------------------------------------------------------------------
    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """kp, kv and the compensation switches may change while running (their specs have
        checked the new values before this runs)."""
        gains = {'kp': self.controller.kp, 'kv': self.controller.kv}
        for parameter in parameters:
            if parameter.name in gains:
                gains[parameter.name] = parameter.value
            elif parameter.name == 'friction_compensation':
                self.controller.friction_compensation = bool(parameter.value)
            elif parameter.name == 'disturbance_compensation':
                self.controller.disturbance_compensation = bool(parameter.value)
        self.controller.set_gains(gains['kp'], gains['kv'])
        self.trajectories.apply_parameters(parameters)

    def destroy_node(self) -> None:
        self.trajectories.close()
        destroy_waitables(self)    # the action server, which rclpy's destroy_node leaves
        super().destroy_node()

    # -- inputs ----------------------------------------------------------------------------
    @property
    def trajectory(self) -> InterpolatedTrajectory | None:
        """The trajectory the reference follows (None: it holds)."""
        motion = self.trajectories.follower.motion
        return None if motion is None else motion.trajectory

    def _reject_trajectory(self, topic: str, error: str) -> None:
        self.rejected_trajectories += 1
        self.get_logger().warning(
            f'rejected {topic} ({self.rejected_trajectories} so far): {error}',
            throttle_duration_sec=LOG_THROTTLE)

    def on_reading(self, msg: JointState) -> None:
        if self.stamp_clock is not None:
            self.stamp_clock.follow(msg.header.stamp)
        stamp_ns = nanoseconds(msg.header.stamp)
        try:
            reading = self._reading_from(msg, stamp_ns)
        except _NothingToPredict:
            # Lockstep waits for this tick's command: answer with no torque (for one period
            # the resting arm barely moves) rather than stopping time.
            self._last_stamp_ns = stamp_ns
            self.stale_ticks += 1
            self.command_publisher.publish(self.command_messages.make(
                msg.header.stamp, effort=self._zeros))
            self.commands_published += 1
            return
        except ValueError as error:
            self.rejected_readings += 1
            self.get_logger().warning(
                f'rejected /joint_states ({self.rejected_readings} so far): {error}',
                throttle_duration_sec=LOG_THROTTLE)
            return
        self._last_stamp_ns = stamp_ns
        if self.on_arrival:
            self.control(msg.header.stamp, stamp_ns * 1e-9, reading)
        else:
            self._latest = (msg.header.stamp, reading)
            self._latest_used = False

    def _reading_from(self, msg: JointState, stamp_ns: int) -> FloatArray | None:
        """The positions in description order, None for a lost reading; ValueError if bad."""
        last = self._last_stamp_ns
        if last is not None and (stamp_ns < last or (stamp_ns == last and self.on_arrival)):
            raise ValueError(f'stamp {stamp_ns / NANOSECONDS:.3f} s is not after the last '
                             f'reading {last / NANOSECONDS:.3f} s')
        now_ns = self._now_ns()
        if stamp_ns > now_ns + self.future_tolerance * NANOSECONDS:
            raise ValueError(f'stamp {stamp_ns / NANOSECONDS:.3f} s is ahead of the clock '
                             f'{now_ns / NANOSECONDS:.3f} s')
        if len(msg.position) == 0 and len(msg.name) > 0:
            if sorted(msg.name) != sorted(self.robot.joint_names):
                raise ValueError(f'joint names {list(msg.name)} do not match the arm')
            if not self.controller.estimator.initialized:
                if self.mode == 'lockstep':
                    raise _NothingToPredict('a lost reading before the first one')
                raise ValueError('a lost reading before the first one: nothing to predict')
            return None
        return read_joint_vector(msg, 'position', self.robot.joint_names)

    def on_timer(self) -> None:
        if self._latest is None:
            return   # nothing read yet: no estimate to control from
        stamp, reading = self._latest
        stale = self._latest_used
        self._latest_used = True
        self.control(stamp, self.get_clock().now().nanoseconds * 1e-9,
                     None if stale else reading)

    # -- output ----------------------------------------------------------------------------
    def control(self, stamp: Any, time: float, reading: FloatArray | None) -> None:
        """Run one tick at time (s, node clock) and publish the command stamped `stamp`."""
        reference = self.trajectories.follower.reference(time)
        try:
            output = self.controller.step(reading, reference)
        except ValueError as error:   # a reference of the wrong size cannot come from here
            self.get_logger().error(f'control step failed: {error}',
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if output.stale:
            self.stale_ticks += 1
        self.command_publisher.publish(self.command_messages.make(stamp, effort=output.torque))
        self.commands_published += 1
        self.state_publisher.publish(self._state_message(stamp, reference, reading, output))
        self.trajectories.after_tick(stamp, time, output)
        if self.mode == 'realtime':   # the command is out: collect only between motions
            HEAP.mark('controller', reference is not None and reference.tracking)
            HEAP.collect_idle(IDLE_GARBAGE)
        if output.saturated.any():
            saturated = [name for name, flag in zip(self.robot.joint_names, output.saturated,
                                                    strict=True) if flag]
            self.get_logger().warning(
                f'torque saturated on {", ".join(saturated)}'
                f' ({self.controller.saturation_count} ticks so far)',
                throttle_duration_sec=LOG_THROTTLE)

    def _state_message(self, stamp: Any, reference: Reference | None,
                       reading: FloatArray | None, output: ControlOutput) -> ControllerState:
        if reference is None:
            hold = self.controller.hold_target
            positions = output.q_hat if hold is None else hold
            reference = Reference(positions, self._zeros, self._zeros, tracking=False)
        msg = ControllerState()
        msg.header.stamp = stamp
        msg.joint_names = list(self.robot.joint_names)
        msg.reference_position = reference.positions.tolist()
        msg.reference_velocity = reference.velocities.tolist()
        msg.reference_acceleration = reference.accelerations.tolist()
        msg.measured_position = [] if reading is None else reading.tolist()
        msg.estimated_position = output.q_hat.tolist()
        msg.estimated_velocity = output.qd_hat.tolist()
        msg.position_error = output.position_error.tolist()
        msg.velocity_error = output.velocity_error.tolist()
        msg.torque_command = output.torque.tolist()
        msg.tracking = bool(reference.tracking)
        msg.measurement_stale = bool(output.stale)
        msg.source = self.trajectories.follower.source
        return msg


def main(args: Sequence[str] | None = None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
