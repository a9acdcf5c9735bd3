"""controller_node in-process: lockstep answers, tracking, rejected inputs, realtime timer,
realtime checks beside the loop."""

from __future__ import annotations

import math
import threading

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from kapvik_common.joint_state_io import joint_state_msg
from kapvik_controller.controller_node import LATCHED_QOS, LOOP_QOS, ControllerNode
from kapvik_dynamics.plant import ArmPlant
from kapvik_encoder_sim.encoder_model import EncoderModel
from kapvik_interfaces.msg import ControllerState
from kapvik_planner.trajectory import LspbTrajectory, knot_points
from ros_helpers import events_executor, spin_until, spin_until_future

PERIOD_NS = 10_000_000


def stamp(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 10 ** 9, nanosec=nanoseconds % 10 ** 9)


def nanoseconds(msg) -> int:
    return msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec


class FakeArm(Node):
    """Plant and encoder stand-in owning /clock: a reading per tick, the plant advanced by
    each command (the lockstep ring of docs/architecture.md)."""

    def __init__(self, robot, context, start):
        super().__init__('fake_arm', context=context)
        self.robot = robot
        self.plant = ArmPlant(robot, initial_positions=start)
        self.encoder = EncoderModel(robot.encoder_noise_stddev, seed=1)
        self.tick = 0
        self.truth: dict[int, np.ndarray] = {}
        self.commands: list[JointState] = []
        self.states: list[ControllerState] = []
        self.clock = self.create_publisher(Clock, 'clock', LOOP_QOS)
        self.readings = self.create_publisher(JointState, 'joint_states', LOOP_QOS)
        self.trajectories = self.create_publisher(JointTrajectory, 'planned_trajectory',
                                                  LATCHED_QOS)
        self.create_subscription(JointState, 'effort_command', self.on_command, LOOP_QOS)
        self.create_subscription(ControllerState, 'controller/state', self.states.append,
                                 LOOP_QOS)

    def publish_clock(self, time_ns: int) -> None:
        self.clock.publish(Clock(clock=stamp(time_ns)))

    def read(self, *, positions=None, names=None, time_ns=None) -> None:
        time_ns = self.tick * PERIOD_NS if time_ns is None else time_ns
        self.publish_clock(time_ns)
        self.truth[time_ns] = self.plant.positions
        reading = self.encoder.measure(self.plant.positions) if positions is None else positions
        self.readings.publish(joint_state_msg(
            self.robot.joint_names if names is None else names, stamp(time_ns),
            position=reading))

    def on_command(self, msg: JointState) -> None:
        self.commands.append(msg)
        if nanoseconds(msg) == self.tick * PERIOD_NS:
            self.plant.set_command(np.array(msg.effort))
            self.plant.advance(PERIOD_NS * 1e-9)
            self.tick += 1


def make_graph(robot, context, *, start=None, **parameters):
    start = np.array(robot.configuration('stowage').positions) if start is None else start
    overrides = [Parameter('use_sim_time', value=True)] + [
        Parameter(name, value=value) for name, value in parameters.items()]
    node = ControllerNode(context=context, parameter_overrides=overrides)
    arm = FakeArm(robot, context, start)
    executor = events_executor(context)
    executor.add_node(node)
    executor.add_node(arm)
    assert spin_until(executor, lambda: arm.count_subscribers('joint_states') > 0
                      and node.count_subscribers('effort_command') > 0, 10.0)
    arm.publish_clock(0)
    assert spin_until(executor, lambda: node.get_clock().now().nanoseconds == 0
                      or node.get_clock().ros_time_is_active, 5.0)
    return node, arm, executor


def trajectory_message(robot, start, goal, duration, start_ns):
    acceleration = 4.0 * np.abs(goal - start) / duration ** 2 + 1e-6
    lspb = LspbTrajectory(np.array([start, goal]), np.array([duration]),
                          np.maximum(acceleration, 1e-6))
    times_ns, q, qd = knot_points(lspb)   # as the planner publishes it: the knots
    msg = JointTrajectory()
    msg.header.stamp = stamp(start_ns)
    msg.joint_names = list(robot.joint_names)
    for index, whole in enumerate(times_ns.tolist()):
        msg.points.append(JointTrajectoryPoint(
            positions=q[index].tolist(), velocities=qd[index].tolist(),
            time_from_start=Duration(sec=whole // 10 ** 9, nanosec=whole % 10 ** 9)))
    return msg, lspb


def run_ticks(arm, executor, count):
    for _ in range(count):
        tick = arm.tick
        arm.read()
        assert spin_until(executor, lambda tick=tick: arm.tick > tick, 5.0), \
            f'no answer to tick {tick}'


def test_lockstep_answers_each_reading_with_its_stamp_and_tracks(robot, ros_context):
    start = np.array(robot.configuration('stowage').positions)
    node, arm, executor = make_graph(robot, ros_context, start=start)
    goal = start + np.array([0.0, 0.0, math.radians(0.5), 0.0])
    msg, lspb = trajectory_message(robot, start, goal, 2.0, 50 * PERIOD_NS)
    assert len(msg.points) == 4               # start, blend end, blend start, goal
    arm.trajectories.publish(msg)
    assert spin_until(executor, lambda: node.trajectory is not None, 5.0)
    assert node.trajectory.interpolation == 'cubic'
    run_ticks(arm, executor, 320)
    assert spin_until(executor, lambda: len(arm.states) >= 320, 5.0)
    # one command per reading, stamped with the reading's stamp, in order
    assert [nanoseconds(command) for command in arm.commands] == \
        [tick * PERIOD_NS for tick in range(320)]
    assert all(list(command.name) == list(robot.joint_names) for command in arm.commands)
    assert node.commands_published == 320 and node.rejected_readings == 0
    states = {nanoseconds(state): state for state in arm.states}
    # holding before the start, tracking during, holding the goal after
    assert not states[40 * PERIOD_NS].tracking and states[100 * PERIOD_NS].tracking
    assert not states[300 * PERIOD_NS].tracking
    for tick in (60, 100, 150, 249):   # the cubic through the knots is the LSPB itself
        q, qd, qdd = lspb.sample((tick - 50) * PERIOD_NS * 1e-9)
        np.testing.assert_allclose(states[tick * PERIOD_NS].reference_position, q, rtol=0,
                                   atol=1e-11)
        np.testing.assert_allclose(states[tick * PERIOD_NS].reference_velocity, qd, rtol=0,
                                   atol=1e-11)
        np.testing.assert_allclose(states[tick * PERIOD_NS].reference_acceleration, qdd,
                                   rtol=0, atol=1e-9)
    assert np.array(states[300 * PERIOD_NS].reference_position) == pytest.approx(goal)
    # the arm went there: true error after the motion far below the encoder noise
    final = arm.truth[319 * PERIOD_NS]
    assert np.degrees(np.abs(final - goal)).max() < 0.01
    assert len(states[100 * PERIOD_NS].measured_position) == robot.dof
    assert not any(state.measurement_stale for state in arm.states)


def test_malformed_readings_are_rejected_counted_and_survived(robot, ros_context):
    node, arm, executor = make_graph(robot, ros_context)
    run_ticks(arm, executor, 5)
    names = list(robot.joint_names)
    good = np.array(robot.configuration('stowage').positions)
    now = arm.tick * PERIOD_NS
    bad = [
        {'positions': [0.0, math.nan, 0.0, 0.0]},
        {'positions': [0.0, math.inf, 0.0, 0.0]},
        {'positions': [0.0, 0.0, 0.0]},
        {'positions': good.tolist(), 'names': names[:3] + ['gripper_joint']},
        {'positions': good.tolist(), 'time_ns': now - 3 * PERIOD_NS},      # from the past
        {'positions': good.tolist(), 'time_ns': now - PERIOD_NS},          # a repeat
    ]
    for rejected, case in enumerate(bad, start=1):
        arm.read(**case)
        assert spin_until(executor, lambda rejected=rejected: node.rejected_readings == rejected,
                          5.0)
    # from the future: a stamp beyond future_tolerance ahead of the clock
    arm.publish_clock(now)
    future = joint_state_msg(names, stamp(now + 10 ** 9), position=good)
    arm.readings.publish(future)
    assert spin_until(executor, lambda: node.rejected_readings == len(bad) + 1, 5.0)
    assert len(arm.commands) == 5                  # no answer to any of them
    run_ticks(arm, executor, 5)                    # and the node runs on
    assert len(arm.commands) == 10


def test_a_lost_reading_is_answered_from_the_prediction(robot, ros_context):
    node, arm, executor = make_graph(robot, ros_context)
    run_ticks(arm, executor, 3)
    tick = arm.tick
    arm.publish_clock(tick * PERIOD_NS)
    arm.readings.publish(joint_state_msg(robot.joint_names, stamp(tick * PERIOD_NS)))
    assert spin_until(executor, lambda: arm.tick > tick, 5.0)
    assert spin_until(executor, lambda: len(arm.states) == 4, 5.0)
    assert arm.states[-1].measurement_stale and len(arm.states[-1].measured_position) == 0
    assert node.stale_ticks == 1 and node.rejected_readings == 0


def test_bad_trajectories_are_rejected_and_the_hold_goes_on(robot, ros_context):
    node, arm, executor = make_graph(robot, ros_context)
    start = np.array(robot.configuration('stowage').positions)
    goal = start + np.array([0.01, -0.01, 0.01, -0.01])   # within the limits: q2 is at one
    good, _ = trajectory_message(robot, start, goal, 1.0, 0)

    def variant(change):
        msg, _ = trajectory_message(robot, start, goal, 1.0, 0)
        change(msg)
        return msg

    def swap_times(msg):
        msg.points[1].time_from_start, msg.points[2].time_from_start = \
            msg.points[2].time_from_start, msg.points[1].time_from_start

    def nan_acceleration(msg):
        for point in msg.points:
            point.accelerations = [0.0] * 4
        msg.points[1].accelerations = [0.0, math.nan, 0.0, 0.0]
    bad = [
        variant(lambda msg: setattr(msg, 'joint_names', ['a', 'b', 'c', 'd'])),
        variant(lambda msg: setattr(msg.points[2], 'positions', [0.0, 0.0, 0.0])),
        variant(lambda msg: setattr(msg.points[2], 'velocities', [])),
        variant(lambda msg: setattr(msg.points[2], 'accelerations', [0.0] * 4)),  # one only
        variant(nan_acceleration),
        variant(swap_times),
        variant(lambda msg: setattr(msg, 'points', [])),
    ]
    for rejected, msg in enumerate(bad, start=1):
        arm.trajectories.publish(msg)
        assert spin_until(executor,
                          lambda rejected=rejected: node.rejected_trajectories == rejected, 5.0)
    assert node.trajectory is None
    run_ticks(arm, executor, 20)                   # holding, answering
    assert not arm.states[-1].tracking
    # reordered joint names are fine: the node maps them to the description's order
    reordered = good
    order = [3, 2, 1, 0]
    reordered.joint_names = [robot.joint_names[index] for index in order]
    for point in reordered.points:
        for field in ('positions', 'velocities'):
            values = list(getattr(point, field))
            setattr(point, field, [values[index] for index in order])
    arm.trajectories.publish(reordered)
    assert spin_until(executor, lambda: node.trajectory is not None, 5.0)
    assert node.trajectory.goal == pytest.approx(goal)


def test_gains_change_at_runtime_and_bad_values_are_refused(robot, ros_context):
    node, _, _ = make_graph(robot, ros_context)
    assert node.set_parameters([Parameter('kp', value=64.0)])[0].successful
    assert node.controller.kp == pytest.approx(np.full(4, 64.0))
    assert not node.set_parameters([Parameter('kv', value=-1.0)])[0].successful
    assert not node.set_parameters([Parameter('kp', value=math.nan)])[0].successful
    assert node.controller.kv == pytest.approx(np.full(4, robot.control.kv))
    assert node.controller.kp == pytest.approx(np.full(4, 64.0))
    assert not node.set_parameters([Parameter('mode', value='realtime')])[0].successful
    assert node.set_parameters([Parameter('friction_compensation', value=False)])[0].successful
    assert node.controller.friction_compensation is False


def test_an_unknown_trigger_is_refused_naming_the_choices(ros_context):
    with pytest.raises(ValueError, match="realtime_trigger must be one of 'arrival', 'timer', "
                       "got 'poll'"):
        ControllerNode(context=ros_context, parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('realtime_trigger', value='poll')])


def test_realtime_runs_on_its_timer_and_flags_stale_measurements(robot, ros_context):
    node = ControllerNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'), Parameter('realtime_trigger', value='timer'),
        Parameter('rate', value=100.0)])
    source = Node('fake_encoder', context=ros_context)
    readings = source.create_publisher(JointState, 'joint_states', LOOP_QOS)
    states: list[ControllerState] = []
    source.create_subscription(ControllerState, 'controller/state', states.append, LOOP_QOS)
    executor = events_executor(ros_context)
    executor.add_node(node)
    executor.add_node(source)
    assert spin_until(executor, lambda: readings.get_subscription_count() > 0, 10.0)
    q = np.array(robot.configuration('stowage').positions)

    def read():
        readings.publish(joint_state_msg(robot.joint_names, source.get_clock().now().to_msg(),
                                         position=q))
    timer = source.create_timer(0.01, read)
    assert spin_until(executor, lambda: len(states) >= 30, 10.0)
    source.destroy_timer(timer)
    fresh = [state for state in states if not state.measurement_stale]
    assert fresh                                    # the timer ran on readings
    assert all(list(state.measured_position) == pytest.approx(q) for state in fresh)
    count = len(states)
    assert spin_until(executor, lambda: len(states) >= count + 10, 5.0)   # and runs on
    assert all(state.measurement_stale for state in states[-5:])
    assert node.stale_ticks >= 5


def test_realtime_checks_a_trajectory_beside_the_loop(robot, ros_context):
    """Realtime: a trajectory's checks run on a thread of their own (held here until
    released): every reading is answered meanwhile, the trajectory is taken up once they are
    through, a stamp of 0 starting then; a goal canceled while its checks run ends CANCELED
    and never moves the arm."""
    node = ControllerNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime')])
    source = Node('fake_encoder', context=ros_context)
    readings = source.create_publisher(JointState, 'joint_states', LOOP_QOS)
    topic = source.create_publisher(JointTrajectory, 'arm_controller/joint_trajectory', 10)
    commands: list[JointState] = []
    source.create_subscription(JointState, 'effort_command', commands.append, LOOP_QOS)
    client = ActionClient(source, FollowJointTrajectory,
                          'arm_controller/follow_joint_trajectory')
    executor = events_executor(ros_context)
    executor.add_node(node)
    executor.add_node(source)
    assert spin_until(executor, lambda: readings.get_subscription_count() > 0
                      and topic.get_subscription_count() > 0
                      and source.count_publishers('effort_command') > 0
                      and client.server_is_ready(), 10.0)
    q = np.array(robot.configuration('stowage').positions)
    source.create_timer(0.01, lambda: readings.publish(joint_state_msg(
        robot.joint_names, source.get_clock().now().to_msg(), position=q)))
    assert spin_until(executor, lambda: len(commands) >= 10, 10.0)

    validator = node.trajectories.validator
    prepare = validator.prepare
    release = threading.Event()
    checked_on: list[int] = []

    def held_prepare(*args, **kwargs):
        checked_on.append(threading.get_ident())
        assert release.wait(20.0)
        return prepare(*args, **kwargs)

    validator.prepare = held_prepare
    msg, _ = trajectory_message(robot, q, q + np.array([0.01, -0.01, 0.01, -0.01]), 1.0, 0)
    topic.publish(msg)
    assert spin_until(executor, lambda: checked_on, 10.0)
    answered = len(commands)
    assert spin_until(executor, lambda: len(commands) >= answered + 20, 10.0)
    assert node.trajectory is None                  # not taken up while its checks run
    released_ns = node.get_clock().now().nanoseconds
    release.set()
    assert spin_until(executor, lambda: node.trajectory is not None, 10.0)
    assert checked_on == [checked_on[0]] and checked_on[0] != threading.get_ident()
    assert node.trajectory.start_time * 1e9 >= released_ns   # "now" is when taken up
    assert node.trajectory.goal == pytest.approx(q + np.array([0.01, -0.01, 0.01, -0.01]))

    release.clear()
    goal = FollowJointTrajectory.Goal(trajectory=msg)
    handle = spin_until_future(executor, client.send_goal_async(goal))
    assert handle.accepted
    assert spin_until(executor, lambda: len(checked_on) == 2, 10.0)
    cancel = spin_until_future(executor, handle.cancel_goal_async())
    assert [bytes(info.goal_id.uuid) for info in cancel.goals_canceling] \
        == [bytes(handle.goal_id.uuid)]
    release.set()
    result = spin_until_future(executor, handle.get_result_async())
    assert result.status == GoalStatus.STATUS_CANCELED
    assert result.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert node.trajectories.follower.motion.goal is None   # the topic's trajectory runs on
    validator.prepare = prepare
