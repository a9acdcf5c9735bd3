"""plant_node: the simulated Kapvik arm, integrating the forward dynamics.

The physics is kapvik_dynamics.plant.ArmPlant; this node only wires it to ROS.

Published topics:
  /plant/joint_states (sensor_msgs/JointState): true position (rad), velocity (rad/s) and
    effort = the applied (saturated) torque (N m), once per control period.
  /plant/status (kapvik_interfaces/PlantStatus): saturation, hard stops, watchdog,
    rejected commands, publishers of /effort_command: at every step with a saturated joint
    or a change, else every `status_period`.
  /clock (rosgraph_msgs/Clock): simulated time, lockstep mode only.
  /plant/payload (kapvik_interfaces/Payload, latched): what the tool carries now.
  /plant/power (kapvik_interfaces/JointPower): per joint, mechanical power tau qd, motor
    current and positive and net work since the start, every control period
    (`publish_loads`).
  /arm/base_wrench (geometry_msgs/WrenchStamped, frame arm_base): the force and moment the
    arm exerts on the rover deck (Newton-Euler base wrench, payload included, qdd the mean
    over the period), every control period (`publish_loads`).
  /rover/imu (sensor_msgs/Imu, frame base_link): the rover's IMU at rest on its slope
    (kapvik_encoder_sim.imu_model: the specific force -g with the noise and biases of the
    description's `imu` record, no rotation, the orientation its accelerometer levels), at
    `imu_rate`, published before the joint state of the same tick.
  /tf_static (tf2_msgs/TFMessage, latched): world -> base_link (the rover's attitude) ->
    arm_base (kapvik_dynamics.rover_messages), again whenever the attitude changes.
  /rover/gravity (visualization_msgs/Marker, latched, frame arm_base): an arrow along the
    gravity the dynamics use, for the live 3D view.
Subscribed topics:
  /effort_command (sensor_msgs/JointState): joint torques (N m) in `effort`, with names.
Services:
  /plant/set_payload (kapvik_interfaces/SetPayload): attach a payload to the tool or release
    it; the dynamics include it from the next step on.
  /plant/set_attitude (kapvik_interfaces/SetAttitude): the rover settled at a new roll and
    pitch (rad); the dynamics, the IMU and /tf_static take it from the next step on; the
    answer holds the new gravity vector in arm_base.
  /plant/start (std_srvs/Trigger): with `start_on_request`: start the clock (a runner first
    waits for its recorder to connect so that the bag holds every tick) once the encoder and
    the controller are connected, in both modes. Realtime: until then the plant holds
    braked and does not tick (it publishes no state).
Slope (parameters `rover_roll`, `rover_pitch`): gravity turns in arm_base
(kapvik_description.attitude); the terrain under the rover stays parallel to its deck.
Services (lockstep only):
  /plant/run (kapvik_interfaces/RunSimulation): start the clock if needed and run until the
    tick stamped `pause_at`, then pause (zero: run on). A runner pauses to send a goal at
    a known simulated time, which makes whole lockstep runs reproducible.
Modes (parameter `mode`):
  lockstep: the plant owns /clock and advances one control period only once the
    controller's command for the current tick (same stamp as the reading) has arrived.
    The first tick's true state goes out again every FIRST_TICK_RESEND s until answered
    (the encoder answers it with the same reading): across processes the encoder and the
    controller may match each other after the plant has seen both.
  realtime: a wall-clock timer advances the plant; a command watchdog brakes the arm
    (holds its position) when no valid command arrived for `command_timeout`.
Exclusive command (parameter `exclusive_command`): while more than one node publishes
/effort_command (a stray second controller), the plant brakes, ignores every command and
reports command_conflict on /plant/status. The check is the graph's publisher count, with
each publisher's node and gid in the log: rclpy's message info carries no publisher gid
(and its EventsExecutor cannot deliver message info at all).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import time
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Vector3, WrenchStamped
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker

from kapvik_common import intra_process
from kapvik_common.joint_state_io import JointStateMessages, read_joint_vector
from kapvik_common.node_main import run_node
from kapvik_common.parameters import declare_parameters
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_common.realtime import HEAP, IDLE_GARBAGE
from kapvik_common.stamps import NANOSECONDS, nanoseconds, time_msg
from kapvik_description import Attitude, load_description
from kapvik_description.model import Payload
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.mismatch import ModelMismatch
from kapvik_dynamics.plant import ArmPlant
from kapvik_dynamics.plant_parameters import PLANT_PARAMETERS
from kapvik_dynamics.power import EnergyMeter
from kapvik_dynamics.rover_messages import RoverImu, gravity_marker, rover_frames
from kapvik_encoder_sim.imu_model import ImuModel
from kapvik_interfaces.msg import JointPower, PlantStatus
from kapvik_interfaces.msg import Payload as PayloadMsg
from kapvik_interfaces.srv import RunSimulation, SetAttitude, SetPayload

GRAPH_CHECK_PERIOD = 0.1   # s between counts of the publishers of /effort_command
# lockstep: wall s after which the first tick's true state goes out again while unanswered.
# Each process discovers the others on its own: the plant can see the encoder and the
# controller before they have matched each other, and a reading sent before that is lost.
FIRST_TICK_RESEND = 1.0


class PlantNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(PLANT_PARAMETERS.node, **kwargs)
        self.robot = load_description()
        robot = self.robot
        values = declare_parameters(self, PLANT_PARAMETERS, robot)
        self.mode = values['mode']
        self.control_period = values['control_period']
        self.command_timeout = values['command_timeout']
        self.lockstep_warn_after = values['lockstep_warn_after']
        self.start_requested = not values['start_on_request']
        self.status_period_ns = round(values['status_period'] * NANOSECONDS)
        self.exclusive_command = values['exclusive_command']
        self.publish_loads = values['publish_loads']
        start_name, mismatch = self._build_plant(values)
        self._build_imu(values)

        self.period_ns = round(self.control_period * NANOSECONDS)
        self.tick_ns = 0                 # simulated time of the current tick
        self.rejected_commands = 0
        self.braking = False
        self.saturated = np.zeros(robot.dof, dtype=bool)
        self.last_status: tuple[Any, ...] | None = None
        self.last_status_ns = 0
        self.at_limit = np.zeros(robot.dof, dtype=bool)
        self.commanded_effort = np.zeros(robot.dof)
        self.command_publishers = 0
        self.command_conflict = False     # exclusive_command and a second publisher
        self.energy_meter = EnergyMeter(robot)
        self.period_start_positions = self.plant.positions
        self.period_start_velocities = self.plant.velocities
        self.period_start_ns = 0

        self._create_interfaces()
        self.publish_payload(time_msg(0))
        self.publish_rover(time_msg(0))
        if self.mode == 'lockstep':
            self._start_lockstep()
        else:
            self._start_realtime()
        # run_node: a loop on a wall timer spins on the SingleThreadedExecutor (see there)
        self.wall_clock_loop = self.mode == 'realtime'
        self.get_logger().info(
            f'{self.mode} plant at {start_name}, '
            f'step {values["step"] * 1e3:g} ms (smooth {values["smooth_step"] * 1e3:g} ms), '
            f'masses x{values["mass_scale"]:g}, friction x{values["friction_scale"]:g}'
            + ('' if mismatch.is_nominal else ', per-joint model mismatch')
            + ('' if self.payload is None
               else f', carrying {self.payload.name} ({self.payload.mass:.4g} kg)')
            + ('' if self.attitude.level else f', on a slope: {self._attitude_text()}'))

    def _build_plant(self, values: dict[str, Any]) -> tuple[str, ModelMismatch]:
        """The true arm (the description with the per-joint mismatch and the payload) and
        its plant at the initial configuration. Returns the start's name and the mismatch.
        """
        robot = self.robot
        initial_name = values['initial_configuration']
        initial_positions = values['initial_positions']
        start_name = initial_name
        if len(initial_positions) == 0:
            initial_positions = robot.configuration(initial_name).positions
        elif len(initial_positions) != robot.dof or not robot.within_limits(initial_positions):
            raise ValueError(f'initial_positions needs {robot.dof} values within the joint '
                             f'limits, got {list(initial_positions)}')
        else:
            start_name = 'initial_positions'
        mismatch = ModelMismatch.from_parameters(robot.dof, values)
        self.attitude = Attitude(values['rover_roll'], values['rover_pitch'])
        self.true_robot = mismatch.apply(robot).with_attitude(self.attitude)
        self.model_scales = {'gravity': values['gravity'], 'mass_scale': values['mass_scale'],
                             'friction_scale': values['friction_scale']}
        self.payload: Payload | None = None
        if values['payload_mass'] > 0.0:
            if robot.sample is None:
                raise ValueError("payload_mass needs the description's `payload` record")
            self.payload = robot.sample.payload(values['payload_mass'])
        dynamics = self._true_dynamics(self.true_robot, self.payload)
        self.plant = ArmPlant(robot, dynamics, step=values['step'],
                              smooth_step=values['smooth_step'] or None,
                              initial_positions=np.asarray(initial_positions, dtype=float),
                              torque_gains=None if mismatch.is_nominal
                              else mismatch.torque_gains)
        return start_name, mismatch

    def _true_dynamics(self, true_robot: Any, payload: Payload | None) -> ArmDynamics:
        return ArmDynamics(true_robot.with_payload(payload), **self.model_scales)

    def _build_imu(self, values: dict[str, Any]) -> None:
        """The rover's IMU at imu_rate (None at 0 or without the description's `imu`)."""
        rate = values['imu_rate']
        self.imu: RoverImu | None = None
        self.imu_period_ns = round(NANOSECONDS / rate) if rate > 0.0 else 0
        self.next_imu_ns = 0
        spec = self.robot.imu
        if rate > 0.0 and spec is None:
            self.get_logger().warning('imu_rate > 0 but the description has no `imu` record: '
                                      'no /rover/imu')
        elif spec is not None and rate > 0.0:
            model = ImuModel(spec, rate, seed=values['imu_seed'])
            self.imu = RoverImu(self.robot, model, self.plant.dynamics.gravity_vector)

    def _attitude_text(self) -> str:
        return (f'roll {math.degrees(self.attitude.roll):.4g} deg, pitch '
                f'{math.degrees(self.attitude.pitch):.4g} deg, gravity '
                f'{np.round(self.plant.dynamics.gravity_vector, 4).tolist()} m/s^2 in '
                f'{self.robot.base_frame}')

    def _create_interfaces(self) -> None:
        """The topics and services of both modes."""
        self.state_publisher = intra_process.create_publisher(
            self, JointState, 'plant/joint_states', LOOP_QOS)
        self.state_messages = JointStateMessages(self.robot.joint_names,
                                                 reuse=self.state_publisher.serializes)
        self.status_publisher = intra_process.create_publisher(
            self, PlantStatus, 'plant/status', LOOP_QOS)
        intra_process.create_subscription(self, JointState, 'effort_command', self.on_command,
                                          LOOP_QOS)
        self.create_timer(GRAPH_CHECK_PERIOD, self.check_command_publishers)
        self.payload_publisher = self.create_publisher(PayloadMsg, 'plant/payload', LATCHED_QOS)
        self.create_service(SetPayload, 'plant/set_payload', self.on_set_payload)
        self.create_service(SetAttitude, 'plant/set_attitude', self.on_set_attitude)
        # before the joint state of its tick on the bus: a controller has it for that tick
        self.imu_publisher = intra_process.create_publisher(self, Imu, 'rover/imu', LOOP_QOS)
        self.frames_publisher = self.create_publisher(TFMessage, 'tf_static', LATCHED_QOS)
        self.marker_publisher = self.create_publisher(Marker, 'rover/gravity', LATCHED_QOS)
        if self.publish_loads:
            self.power_publisher = intra_process.create_publisher(
                self, JointPower, 'plant/power', LOOP_QOS)
            self.wrench_publisher = intra_process.create_publisher(
                self, WrenchStamped, 'arm/base_wrench', LOOP_QOS)

    def _start_lockstep(self) -> None:
        """/clock, the supervisor and the start and run services; the clock waits."""
        self.clock_publisher = intra_process.create_publisher(self, Clock, 'clock', LOOP_QOS)
        self.started = False
        self.waiting_since = time.monotonic()
        self.create_timer(0.05, self.lockstep_supervisor)
        self.create_service(Trigger, 'plant/start', self.on_start_request)
        self.create_service(RunSimulation, 'plant/run', self.on_run_request)
        self.pause_ns: int | None = None    # pause after publishing this tick
        self.paused_with_command = False    # the answer to the paused tick, held
        self.resend_due = math.inf          # wall time to send the unanswered first tick again
        self.resent_ns: int | None = None   # the tick sent again, once answered

    def _start_realtime(self) -> None:
        """The wall-clock timer that advances the plant, brakes engaged."""
        # Brakes stay engaged until the first valid command, as on the real arm.
        self.braking = True
        self.plant.brake()
        self.last_command_wall = time.monotonic()
        self.last_advance_wall = time.monotonic()
        self.started = self.start_requested
        if not self.started:
            self.create_service(Trigger, 'plant/start', self.on_start_request)
        self.create_timer(self.control_period, self.realtime_tick)

    # -- commands --------------------------------------------------------------------------
    def check_command_publishers(self) -> None:
        """Count the publishers of /effort_command; with exclusive_command, more than one
        is a conflict: brake until only one is left."""
        self.command_publishers = self.count_publishers('effort_command')
        conflict = self.exclusive_command and self.command_publishers > 1
        if conflict == self.command_conflict:
            return
        self.command_conflict = conflict
        if conflict:
            publishers = ', '.join(
                f'{info.node_namespace.rstrip("/")}/{info.node_name} '
                f'(gid {bytes(info.endpoint_gid[:16]).hex()})'
                for info in self.get_publishers_info_by_topic('effort_command'))
            self.get_logger().error(
                f'exclusive_command: {self.command_publishers} publishers of /effort_command '
                f'({publishers}): braking and ignoring every command until one is left')
            self.brake()
        else:
            self.get_logger().warning('exclusive_command: one publisher of /effort_command '
                                      'again: the next valid command releases the brakes')

    def brake(self) -> None:
        self.braking = True
        self.plant.brake()

    def on_command(self, msg: JointState) -> None:
        if self.command_conflict:
            if self.mode == 'lockstep' and nanoseconds(msg.header.stamp) == self.tick_ns:
                self.brake()           # time goes on, the arm held where it is
                self.advance_and_publish()
            return
        try:
            torque = read_joint_vector(msg, 'effort', self.robot.joint_names)
        except ValueError as error:
            self.rejected_commands += 1
            self.get_logger().warning(f'rejected /effort_command: {error}',
                                      throttle_duration_sec=1.0)
            return
        if self.mode == 'lockstep' and nanoseconds(msg.header.stamp) != self.tick_ns:
            if nanoseconds(msg.header.stamp) == self.resent_ns:
                return   # the ring's second answer to the first tick sent twice
            # An answer to an earlier reading (or a confused publisher): not this tick's.
            self.rejected_commands += 1
            self.get_logger().warning(
                f'ignored /effort_command stamped {nanoseconds(msg.header.stamp)} ns '
                f'while waiting for tick {self.tick_ns} ns', throttle_duration_sec=1.0)
            return
        self.commanded_effort = torque
        self.saturated = self.plant.set_command(torque)
        if self.mode == 'lockstep':
            self.resend_due = math.inf
            if self.pause_ns is not None and self.tick_ns >= self.pause_ns:
                self.paused_with_command = True   # resumed by the next /plant/run
                return
            self.advance_and_publish()
        else:
            self.last_command_wall = time.monotonic()
            if self.braking:
                self.braking = False
                self.get_logger().info('valid command: brakes released')

    def on_start_request(self, request: Trigger.Request, response: Trigger.Response
                         ) -> Trigger.Response:
        response.success = not self.started
        response.message = 'starting the clock' if response.success else 'already running'
        self.start_requested = True
        return response

    def on_run_request(self, request: RunSimulation.Request,
                       response: RunSimulation.Response) -> RunSimulation.Response:
        pause_ns = nanoseconds(request.pause_at)
        self.pause_ns = pause_ns or None
        self.start_requested = True
        if self.paused_with_command and (self.pause_ns is None or self.pause_ns > self.tick_ns):
            self.paused_with_command = False
            self.advance_and_publish()
        response.success = True
        response.message = ('running on' if self.pause_ns is None else
                            f'pausing at {self.pause_ns / NANOSECONDS:.3f} s')
        response.now = time_msg(self.tick_ns)
        return response

    def on_set_payload(self, request: SetPayload.Request, response: SetPayload.Response
                       ) -> SetPayload.Response:
        message = request.payload
        payload = None
        if message.attached:
            com = [float(value) for value in message.center_of_mass]
            inertia = [float(value) for value in message.inertia_diagonal]
            payload = Payload(name=message.name or 'payload', mass=float(message.mass),
                              center_of_mass=(com[0], com[1], com[2]),
                              inertia_diagonal=(inertia[0], inertia[1], inertia[2]),
                              source='/plant/set_payload')
        try:
            dynamics = self._true_dynamics(self.true_robot, payload)
        except ValueError as error:
            response.success = False
            response.message = f'payload refused: {error}'
            self.get_logger().warning(response.message)
            return response
        self.plant.set_dynamics(dynamics)
        self.payload = payload
        self.publish_payload(self._event_stamp())
        response.success = True
        response.message = (f'carrying {payload.name} ({payload.mass:.4g} kg)' if payload
                            else 'the tool carries nothing')
        self.get_logger().info(f'payload: {response.message}')
        return response

    def on_set_attitude(self, request: SetAttitude.Request, response: SetAttitude.Response
                        ) -> SetAttitude.Response:
        try:
            for name, value in (('rover_roll', request.roll), ('rover_pitch', request.pitch)):
                PLANT_PARAMETERS[name].check(float(value))
            attitude = Attitude(float(request.roll), float(request.pitch))
            true_robot = self.true_robot.with_attitude(attitude)
            dynamics = self._true_dynamics(true_robot, self.payload)
        except ValueError as error:
            response.success = False
            response.message = f'attitude refused: {error}'
            self.get_logger().warning(response.message)
            return response
        self.attitude, self.true_robot = attitude, true_robot
        self.plant.set_dynamics(dynamics)
        if self.imu is not None:
            self.imu.set_gravity(dynamics.gravity_vector)
        self.publish_rover(self._event_stamp())
        response.success = True
        response.message = self._attitude_text()
        response.gravity = Vector3(**dict(zip('xyz', dynamics.gravity_vector.tolist(),
                                              strict=True)))
        self.get_logger().info(f'attitude: {response.message}')
        return response

    def _event_stamp(self) -> TimeMsg:
        """The stamp of a change made by a service: the tick's (lockstep) or now."""
        return time_msg(self.tick_ns) if self.mode == 'lockstep' \
            else self.get_clock().now().to_msg()

    # -- lockstep --------------------------------------------------------------------------
    def graph_ready(self) -> bool:
        """Encoder and controller both connected: the first tick will not be lost."""
        return (self.count_subscribers('plant/joint_states') > 0
                and self.count_publishers('joint_states') > 0
                and self.count_subscribers('joint_states') > 0
                and self.count_publishers('effort_command') > 0)

    def lockstep_supervisor(self) -> None:
        waited = time.monotonic() - self.waiting_since
        if not self.started:
            if self.start_requested and self.graph_ready():
                self.started = True
                self.publish_tick()
                self.resend_due = time.monotonic() + FIRST_TICK_RESEND
            elif waited > self.lockstep_warn_after:
                self.get_logger().warning(
                    'lockstep: waiting for the encoder (/plant/joint_states -> /joint_states) '
                    'and the controller (/joint_states -> /effort_command) to connect',
                    throttle_duration_sec=5.0)
            return
        if time.monotonic() >= self.resend_due:   # the first tick, unanswered (see above)
            self.resend_due = time.monotonic() + FIRST_TICK_RESEND
            self.resent_ns = self.tick_ns
            self.state_publisher.publish(self.true_state(time_msg(self.tick_ns)))
            self.get_logger().info(f'lockstep: the first tick sent again (unanswered for '
                                   f'{FIRST_TICK_RESEND:g} s)', throttle_duration_sec=5.0)
        if waited > self.lockstep_warn_after and not self.paused_with_command:
            encoder_missing = self.count_publishers('joint_states') == 0
            late = ('no encoder publishes /joint_states' if encoder_missing
                    else 'no controller publishes /effort_command'
                    if self.count_publishers('effort_command') == 0
                    else 'the encoder or the controller has not answered')
            self.get_logger().warning(
                f'lockstep: time stopped at {self.tick_ns / NANOSECONDS:.3f} s for '
                f'{waited:.1f} s; {late} for this tick', throttle_duration_sec=5.0)

    def advance_and_publish(self) -> None:
        self.begin_period()
        report = self.plant.advance(self.control_period)
        self.at_limit = report.at_limit
        self.tick_ns += self.period_ns
        self.publish_tick()

    def publish_tick(self) -> None:
        stamp = time_msg(self.tick_ns)
        self.clock_publisher.publish(Clock(clock=stamp))
        self.publish_state(stamp)
        self.waiting_since = time.monotonic()

    # -- realtime --------------------------------------------------------------------------
    def realtime_tick(self) -> None:
        now = time.monotonic()
        if not self.started:   # start_on_request: braked, no tick before /plant/start
            # and the ring connected: the encoder and the controller answer the first tick
            self.started = self.start_requested and self.graph_ready()
            self.last_command_wall = self.last_advance_wall = now
            return
        silent = now - self.last_command_wall
        if not self.braking and self.command_timeout > 0.0 and silent > self.command_timeout:
            self.braking = True
            self.get_logger().warning(
                f'no valid /effort_command for {silent:.3f} s (> {self.command_timeout} s): '
                'braking, holding position')
        if self.braking:
            self.plant.brake()
        elapsed = min(now - self.last_advance_wall, 10 * self.control_period)  # no catch-up storm
        self.last_advance_wall = now
        self.begin_period()
        report = self.plant.advance(elapsed)
        self.at_limit = report.at_limit
        self.publish_state(self.get_clock().now().to_msg())
        # the state is out: collect only while the arm rests (kapvik_common.realtime)
        HEAP.mark('plant', not self.braking and bool(np.any(self.plant.velocities != 0.0)))
        HEAP.collect_idle(IDLE_GARBAGE)

    # -- output ----------------------------------------------------------------------------
    def begin_period(self) -> None:
        """Note the state and the torque held over the period about to be integrated."""
        self.period_start_positions = self.plant.positions
        self.period_start_velocities = self.plant.velocities
        self.period_torque = self.plant.applied_torque
        self.period_start_time = self.plant.time

    def publish_rover(self, stamp: TimeMsg) -> None:
        """The rover's frames and its gravity arrow (latched), for its attitude now."""
        self.frames_publisher.publish(rover_frames(self.robot, self.attitude, stamp))
        self.marker_publisher.publish(gravity_marker(self.robot, self.attitude, stamp))

    def publish_imu(self, stamp: TimeMsg, now_ns: int) -> None:
        """One IMU reading when its time has come (at most one per call)."""
        if self.imu is None or now_ns < self.next_imu_ns:
            return
        self.imu_publisher.publish(self.imu.message(stamp))
        periods = (now_ns - self.next_imu_ns) // self.imu_period_ns + 1
        self.next_imu_ns += periods * self.imu_period_ns

    def publish_payload(self, stamp: TimeMsg) -> None:
        message = PayloadMsg(attached=self.payload is not None)
        message.header.stamp = stamp
        message.header.frame_id = self.robot.tool_frame
        if self.payload is not None:
            message.name = self.payload.name
            message.mass = self.payload.mass
            message.center_of_mass = list(self.payload.center_of_mass)
            message.inertia_diagonal = list(self.payload.inertia_diagonal)
        self.payload_publisher.publish(message)

    def publish_loads_of_period(self, stamp: TimeMsg) -> None:
        """Power, current and work of the period just integrated; the base wrench now."""
        q, qd = self.plant.positions, self.plant.velocities
        sample = self.energy_meter.add_period(self.period_torque, self.period_start_positions,
                                              q, qd)
        names = list(self.robot.joint_names)
        power = JointPower(joint_names=names, power=sample.power.tolist(),
                           current=sample.current.tolist(),
                           positive_work=sample.positive_work.tolist(),
                           net_work=sample.net_work.tolist(),
                           total_power=float(sample.power.sum()),
                           total_positive_work=float(sample.positive_work.sum()),
                           total_net_work=float(sample.net_work.sum()))
        power.header.stamp = stamp
        self.power_publisher.publish(power)
        elapsed = self.plant.time - self.period_start_time
        qdd = (qd - self.period_start_velocities) / elapsed if elapsed > 0.0 \
            else np.zeros(self.robot.dof)
        wrench = self.plant.dynamics.base_wrench(q, qd, qdd)
        message = WrenchStamped()
        message.header.stamp = stamp
        message.header.frame_id = self.robot.base_frame
        force, moment = message.wrench.force, message.wrench.torque
        force.x, force.y, force.z = (float(value) for value in wrench[:3])
        moment.x, moment.y, moment.z = (float(value) for value in wrench[3:])
        self.wrench_publisher.publish(message)

    def true_state(self, stamp: TimeMsg) -> JointState:
        """/plant/joint_states of the plant now, stamped."""
        message: JointState = self.state_messages.make(
            stamp, position=self.plant.positions, velocity=self.plant.velocities,
            effort=self.plant.applied_torque)
        return message

    def publish_state(self, stamp: TimeMsg) -> None:
        now_ns = nanoseconds(stamp)
        self.publish_imu(stamp, now_ns)
        self.state_publisher.publish(self.true_state(stamp))
        if self.publish_loads and hasattr(self, 'period_torque'):
            self.publish_loads_of_period(stamp)
        # Status on every saturated step or change, else at a low rate: it is per-tick
        # information only while something happens.
        summary = (tuple(self.saturated), tuple(self.at_limit), self.rejected_commands,
                   self.braking, self.command_publishers, self.command_conflict)
        if (not any(self.saturated) and summary == self.last_status
                and now_ns - self.last_status_ns < self.status_period_ns):
            return
        self.last_status, self.last_status_ns = summary, now_ns
        status = PlantStatus()
        status.header.stamp = stamp
        status.joint_names = list(self.robot.joint_names)
        status.saturated = [bool(value) for value in self.saturated]
        status.at_limit = [bool(value) for value in self.at_limit]
        status.commanded_effort = [float(value) for value in self.commanded_effort]
        status.saturation_count = int(self.plant.saturation_count)
        status.rejected_commands = self.rejected_commands
        status.braking = self.braking
        status.command_publishers = self.command_publishers
        status.command_conflict = self.command_conflict
        self.status_publisher.publish(status)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
