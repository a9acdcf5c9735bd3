"""controller_node's trajectory controller through joint_trajectory_controller's interface,
on a real graph of plant, encoder and controller in this process (the commander), driven by
an rclpy ActionClient on control_msgs' types.

Lockstep runs are paced: the plant pauses at SEND_AT, the goal (or topic trajectory) goes
out and is taken while it is paused, then the plant runs on; so each run has the same ticks
whatever the machine's load. Nothing is timed: the assertions are on stamps, codes,
messages and values."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import math
from typing import Any

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance, JointTrajectoryControllerState
from control_msgs.srv import QueryTrajectoryState
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from kapvik_bringup.commander import ArmCommander, GraphOptions
from kapvik_common.qos import LATCHED_QOS
from kapvik_common.stamps import nanoseconds, time_msg
from kapvik_interfaces.msg import ControllerReference, ControllerState
from kapvik_planner.planning import plan_between
from kapvik_planner.trajectory import knot_points

NANOSECONDS = 1_000_000_000
SEND_AT = 500_000_000          # ns: the plant pauses here for the goal
POINT_TIMES = (2.0, 4.0, 6.0, 8.0)
# a 4-point motion from navigation: every joint a few degrees, out and back in part
STEPS_DEG = np.array([[2.0, 1.0, -2.0, -2.0], [4.0, 2.0, -4.0, -4.0],
                      [5.0, 2.5, -5.0, -3.0], [6.0, 3.0, -6.0, -2.0]])
TRACKING_TOLERANCE = math.radians(0.05)   # a path tolerance the nominal arm keeps 4x over
CODES = FollowJointTrajectory.Result
# the observers keep every tick: a lockstep graph publishes faster than they are served
OBSERVER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Client:
    """The test's node on the graph: the action client, the topic, the service and the
    observers of what the controller says."""

    def __init__(self, arm: ArmCommander) -> None:
        self.arm = arm
        node = self.node = Node('trajectory_client', context=arm.context)
        self.action = ActionClient(node, FollowJointTrajectory,
                                   'arm_controller/follow_joint_trajectory')
        self.topic = node.create_publisher(JointTrajectory, 'arm_controller/joint_trajectory',
                                           10)
        self.query = node.create_client(QueryTrajectoryState, 'arm_controller/query_state')
        self.owners: list[ControllerReference] = []
        self.states: list[ControllerState] = []
        self.trajectory_states: list[JointTrajectoryControllerState] = []
        self.commands: dict[int, list[float]] = {}
        self.feedback: list[Any] = []
        node.create_subscription(ControllerReference, 'arm_controller/reference_owner',
                                 self.owners.append, LATCHED_QOS)
        node.create_subscription(ControllerState, 'controller/state', self.states.append,
                                 OBSERVER_QOS)
        node.create_subscription(JointTrajectoryControllerState,
                                 'arm_controller/controller_state',
                                 self.trajectory_states.append, OBSERVER_QOS)
        node.create_subscription(JointState, 'effort_command', lambda msg: self.commands.update(
            {nanoseconds(msg.header.stamp): list(msg.effort)}), OBSERVER_QOS)
        arm.add_node(node)
        assert arm.spin_until(lambda: self.action.server_is_ready()
                              and self.topic.get_subscription_count() > 0
                              and self.query.service_is_ready() and self.owners, 30.0)

    def pause_at(self, stamp_ns: int) -> None:
        """Lockstep: run the plant to the tick stamped stamp_ns and wait there."""
        if self.arm.options.lockstep:
            self.arm.run_plant(stamp_ns)
            assert self.arm.spin_until(lambda: self.arm.log.reached(stamp_ns), 60.0)
        else:
            assert self.arm.spin_until(lambda: self.arm.log.ticks >= 50, 30.0)

    def resume(self) -> None:
        if self.arm.options.lockstep:
            self.arm.run_plant(0)

    def send(self, goal: FollowJointTrajectory.Goal) -> Any:
        """Send goal (with the plant paused) and its goal handle once accepted."""
        future = self.action.send_goal_async(goal, feedback_callback=self.feedback.append)
        assert self.arm.spin_until(future.done, 30.0)
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle: Any, timeout: float = 120.0) -> Any:
        future = handle.get_result_async()
        assert self.arm.spin_until(future.done, timeout), 'no result'
        return future.result()

    def run(self, goal: FollowJointTrajectory.Goal, at_ns: int = SEND_AT) -> Any:
        """Send goal at at_ns, run the plant on, the result response (status, result)."""
        self.pause_at(at_ns)
        handle = self.send(goal)
        self.resume()
        return self.result(handle)

    def call_query(self, time_ns: int) -> Any:
        future = self.query.call_async(QueryTrajectoryState.Request(time=time_msg(time_ns)))
        assert self.arm.spin_until(future.done, 30.0)
        return future.result()

    def states_until(self, stamp_ns: int) -> dict[int, ControllerState]:
        """The controller's states by stamp, once the one stamped stamp_ns has come."""
        assert self.arm.spin_until(lambda: any(
            nanoseconds(state.header.stamp) >= stamp_ns for state in self.states[-50:]), 60.0)
        return states_by_stamp(self)

    def wait_for_ticks(self, count: int) -> None:
        """Until count more of the controller's states have come."""
        seen = len(self.states)
        assert self.arm.spin_until(lambda: len(self.states) >= seen + count, 60.0)


@pytest.fixture
def graph_with(robot, ros_context) -> Iterator[Callable[..., Client]]:
    """graph_with(**options): a graph of plant, encoder and controller (lockstep, resting
    at navigation unless options say otherwise: GraphOptions fields), and its client."""
    with contextlib.ExitStack() as stack:
        def start(**options: Any) -> Client:
            options = {'start': 'navigation', **options}
            arm = stack.enter_context(ArmCommander(robot, GraphOptions(
                roles=('plant', 'encoder', 'controller'), **options), context=ros_context))
            return Client(arm)

        yield start


@pytest.fixture
def graph(graph_with) -> Client:
    return graph_with()


def motion_points(robot) -> tuple[np.ndarray, np.ndarray]:
    """(positions, velocities) of the 4-point motion: velocities by central differences,
    the last one at rest."""
    start = np.array(robot.configuration('navigation').positions)
    positions = start + np.radians(STEPS_DEG)
    velocities = np.gradient(positions, np.array(POINT_TIMES), axis=0)
    velocities[-1] = 0.0
    return positions, velocities


def trajectory(robot, positions, velocities=None, times=POINT_TIMES, names=None,
               stamp_ns: int = 0) -> JointTrajectory:
    names = list(robot.joint_names) if names is None else names
    msg = JointTrajectory(joint_names=names)
    msg.header.stamp = time_msg(stamp_ns)
    for index, time in enumerate(times):
        sec, nanosec = divmod(round(time * NANOSECONDS), NANOSECONDS)
        point = JointTrajectoryPoint(positions=list(positions[index]),
                                     time_from_start=Duration(sec=sec, nanosec=nanosec))
        if velocities is not None:
            point.velocities = list(velocities[index])
        msg.points.append(point)
    return msg


def motion_goal(robot, **tolerances: Any) -> FollowJointTrajectory.Goal:
    positions, velocities = motion_points(robot)
    return FollowJointTrajectory.Goal(trajectory=trajectory(robot, positions, velocities),
                                      **tolerances)


def all_joints(robot, position: float) -> list[JointTolerance]:
    return [JointTolerance(name=name, position=position) for name in robot.joint_names]


def assert_continues(before: ControllerState, after: ControllerState) -> None:
    """The reference of the tick after `before` is where its velocity took it, give or take
    a tick's change of speed: no jump."""
    step = np.array(after.reference_position) - np.array(before.reference_position)
    assert np.all(np.abs(step) <= np.abs(before.reference_velocity) * 0.011 + 1e-9), step


def states_by_stamp(client: Client) -> dict[int, ControllerState]:
    return {nanoseconds(state.header.stamp): state for state in client.states}


# -- success, and what the controller says meanwhile ---------------------------------------

def test_a_four_point_goal_reaches_its_goal_tolerance(graph, robot):
    positions, _ = motion_points(robot)
    goal = motion_goal(robot, path_tolerance=all_joints(robot, TRACKING_TOLERANCE))
    response = graph.run(goal)
    assert response.status == GoalStatus.STATUS_SUCCEEDED
    assert response.result.error_code == CODES.SUCCESSFUL
    assert response.result.error_string == 'Goal successfully reached!'
    end_ns = SEND_AT + round(POINT_TIMES[-1] * NANOSECONDS)
    states = graph.states_until(end_ns)
    # the reference went through every point at its time, from the goal's acceptance
    for point, time in zip(positions, POINT_TIMES, strict=True):
        stamp = SEND_AT + round(time * NANOSECONDS)
        np.testing.assert_allclose(states[stamp].reference_position, point, rtol=0, atol=1e-9)
        assert states[stamp].source == 'follow_joint_trajectory'
    assert states[SEND_AT - 10_000_000].source == 'hold'
    # the goal ended once its tolerance was met, at the last point or after it
    last = max(stamp for stamp, state in states.items() if state.tracking)
    assert last <= end_ns
    error = np.array(states[end_ns].position_error)
    assert np.all(np.abs(error) <= 0.005)       # constraints.<joint>.goal's default
    # feedback: desired, actual and error of the running goal, at the monitor rate
    assert len(graph.feedback) >= 10
    for message in graph.feedback:
        feedback = message.feedback
        assert list(feedback.joint_names) == list(robot.joint_names)
        np.testing.assert_allclose(np.array(feedback.error.positions),
                                   np.array(feedback.desired.positions)
                                   - np.array(feedback.actual.positions), atol=1e-12)
        state = states[nanoseconds(feedback.header.stamp)]
        assert list(feedback.desired.positions) == list(state.reference_position)
        assert list(feedback.actual.positions) == list(state.estimated_position)


def test_controller_state_carries_reference_feedback_error_and_output(graph, robot):
    graph.run(motion_goal(robot))
    messages = graph.trajectory_states
    stamps = np.array([nanoseconds(message.header.stamp) for message in messages])
    assert np.all(np.diff(stamps) == 50_000_000)     # state_publish_rate 20 Hz of sim time
    states = states_by_stamp(graph)
    checked = 0
    for message, stamp in zip(messages, stamps, strict=True):
        state = states.get(int(stamp))
        if state is None or int(stamp) not in graph.commands:
            continue
        checked += 1
        assert list(message.joint_names) == list(robot.joint_names)
        assert list(message.reference.positions) == list(state.reference_position)
        assert list(message.reference.velocities) == list(state.reference_velocity)
        assert list(message.feedback.positions) == list(state.estimated_position)
        assert list(message.feedback.velocities) == list(state.estimated_velocity)
        assert list(message.error.positions) == list(state.position_error)
        assert list(message.output.effort) == graph.commands[int(stamp)]
    assert checked >= 100


def test_query_state_answers_within_the_running_trajectory(graph, robot):
    positions, _ = motion_points(robot)
    graph.pause_at(SEND_AT)
    assert not graph.call_query(SEND_AT).success        # holding: no trajectory yet
    handle = graph.send(motion_goal(robot))
    second = SEND_AT + round(POINT_TIMES[1] * NANOSECONDS)
    answer = graph.call_query(second)
    assert answer.success and list(answer.name) == list(robot.joint_names)
    np.testing.assert_allclose(answer.position, positions[1], rtol=0, atol=1e-12)
    after = graph.call_query(SEND_AT + 20 * NANOSECONDS)
    assert not after.success and after.message
    np.testing.assert_allclose(after.position, positions[-1], rtol=0, atol=1e-12)
    graph.resume()
    assert graph.result(handle).status == GoalStatus.STATUS_SUCCEEDED


def test_reference_owner_says_who_moves_the_arm(graph, robot):
    positions, _ = motion_points(robot)
    graph.run(motion_goal(robot))
    graph.wait_for_ticks(20)
    owners = graph.owners
    # at start-up the law holds the resting arm at its estimate: no point of its own
    assert [(owner.source, owner.moving, list(owner.hold_positions)) for owner in owners[:-2]] \
        == [('hold', False, [])]
    moving, done = owners[-2], owners[-1]
    assert (moving.source, moving.moving) == ('follow_joint_trajectory', True)
    assert (done.source, done.moving) == ('follow_joint_trajectory', False)
    for owner in (moving, done):
        assert nanoseconds(owner.trajectory_start) == SEND_AT
        assert nanoseconds(owner.trajectory_end) == SEND_AT + 8 * NANOSECONDS
        np.testing.assert_allclose(owner.hold_positions, positions[-1], rtol=0, atol=1e-12)
    assert nanoseconds(done.header.stamp) == SEND_AT + 8 * NANOSECONDS


def test_a_four_point_goal_succeeds_in_realtime(graph_with, robot):
    graph = graph_with(mode='realtime')
    positions, _ = motion_points(robot)
    response = graph.run(motion_goal(robot))
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_string
    graph.wait_for_ticks(10)
    final = graph.states[-1]
    np.testing.assert_allclose(final.reference_position, positions[-1], rtol=0, atol=1e-12)
    assert np.all(np.abs(final.position_error) <= 0.005)


# -- refused goals: nothing moves ----------------------------------------------------------

def refused(graph: Client, goal: FollowJointTrajectory.Goal, at_ns: int = SEND_AT) -> Any:
    """The result of a goal the controller refuses; the arm kept holding."""
    response = graph.run(goal, at_ns)
    assert response.status == GoalStatus.STATUS_ABORTED
    graph.wait_for_ticks(5)
    assert all(state.source == 'hold' for state in graph.states)
    return response.result


def test_a_goal_with_a_joint_missing_is_invalid_joints(graph, robot):
    positions, velocities = motion_points(robot)
    goal = FollowJointTrajectory.Goal(trajectory=trajectory(
        robot, positions[:, :3], velocities[:, :3], names=list(robot.joint_names[:3])))
    result = refused(graph, goal)
    assert result.error_code == CODES.INVALID_JOINTS
    assert 'wrist_joint' in result.error_string and 'missing' in result.error_string


def test_a_goal_beyond_a_joint_limit_is_invalid(graph, robot):
    positions, velocities = motion_points(robot)
    positions[2:, 3] = math.radians(8.0)       # the wrist's upper limit is 5 deg
    result = refused(graph, FollowJointTrajectory.Goal(
        trajectory=trajectory(robot, positions, velocities)))
    assert result.error_code == CODES.INVALID_GOAL
    assert result.error_string.startswith('joint wrist_joint: position')
    assert 'upper limit 0.0872665 rad' in result.error_string


def test_a_goal_into_the_deck_is_invalid(graph, robot):
    start = np.array(robot.configuration('navigation').positions)
    into = start + np.radians([[0.0, 10.0, 0.0, 0.0], [0.0, 20.0, 0.0, 0.0]])
    result = refused(graph, FollowJointTrajectory.Goal(
        trajectory=trajectory(robot, into, np.zeros_like(into), times=(20.0, 40.0))))
    assert result.error_code == CODES.INVALID_GOAL
    assert result.error_string.startswith('clearance: ') and 'deck' in result.error_string


def test_a_goal_that_ended_before_now_is_old_header_timestamp(graph, robot):
    positions, velocities = motion_points(robot)
    # stamped 1 s, its last point 8 s later: sent at 10 s, it ended a second ago
    goal = FollowJointTrajectory.Goal(trajectory=trajectory(
        robot, positions, velocities, stamp_ns=NANOSECONDS))
    result = refused(graph, goal, at_ns=10 * NANOSECONDS)
    assert result.error_code == CODES.OLD_HEADER_TIMESTAMP
    assert 'before now' in result.error_string


# -- tolerances ----------------------------------------------------------------------------

def test_a_heavier_plant_without_compensation_breaks_the_path_tolerance(graph_with, robot):
    graph = graph_with(mass_scale=1.3, node_overrides={'controller': {
        'disturbance_compensation': False, 'friction_compensation': False}})
    response = graph.run(motion_goal(robot, path_tolerance=all_joints(robot,
                                                                      TRACKING_TOLERANCE)))
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == CODES.PATH_TOLERANCE_VIOLATED
    text = response.result.error_string
    assert text.startswith('Aborted due to path tolerance violation: joint ')
    # the arm holds where it was when it broke the tolerance
    graph.wait_for_ticks(100)
    last = graph.states[-1]
    assert last.source == 'hold' and not last.tracking
    owner = graph.owners[-1]
    assert owner.source == 'hold' and not owner.moving
    np.testing.assert_allclose(last.reference_position, owner.hold_positions, atol=0)
    broke_at = max(nanoseconds(state.header.stamp) for state in graph.states
                   if state.source == 'follow_joint_trajectory')
    at_break = states_by_stamp(graph)[broke_at]
    np.testing.assert_allclose(owner.hold_positions, at_break.estimated_position, atol=0)


def test_a_goal_time_tolerance_missed_is_goal_tolerance_violated(graph, robot):
    # a goal tolerance the estimate of a noisy reading never meets, half a second to try
    goal = motion_goal(robot, goal_tolerance=all_joints(robot, 1e-7),
                       goal_time_tolerance=Duration(nanosec=500_000_000))
    response = graph.run(goal)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == CODES.GOAL_TOLERANCE_VIOLATED
    assert response.result.error_string.startswith(
        'Aborted due to goal_time_tolerance exceeding by ')
    graph.wait_for_ticks(5)
    end_ns = SEND_AT + 8 * NANOSECONDS
    judged = [nanoseconds(state.header.stamp) for state in graph.states
              if state.source == 'follow_joint_trajectory']
    assert max(judged) == end_ns + 500_000_000 + 10_000_000   # the first tick past the time
    assert graph.states[-1].source == 'hold'


# -- cancel and replacement ----------------------------------------------------------------

def test_cancel_brings_the_arm_to_rest_and_ends_canceled(graph, robot):
    graph.pause_at(SEND_AT)
    handle = graph.send(motion_goal(robot))
    cancel_at = SEND_AT + 3 * NANOSECONDS
    graph.pause_at(cancel_at)
    future = handle.cancel_goal_async()
    assert graph.arm.spin_until(future.done, 30.0)
    assert len(future.result().goals_canceling) == 1
    graph.resume()
    response = graph.result(handle)
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.error_code == CODES.SUCCESSFUL
    assert response.result.error_string.startswith('Goal canceled: the arm stopped at')
    graph.wait_for_ticks(50)
    states = states_by_stamp(graph)
    at_cancel = states[cancel_at]
    stopping = [state for state in graph.states if state.source == 'stopping']
    assert stopping and nanoseconds(stopping[0].header.stamp) == cancel_at + 10_000_000
    # the stop continues the reference and ends at rest, short of the goal
    assert_continues(at_cancel, stopping[0])
    rest = graph.states[-1]
    assert rest.source == 'stopping' and not np.any(rest.reference_velocity)
    positions, _ = motion_points(robot)
    assert np.abs(np.array(rest.reference_position) - positions[-1]).max() > math.radians(1)
    owner = graph.owners[-1]
    assert owner.source == 'stopping' and not owner.moving
    np.testing.assert_allclose(owner.hold_positions, rest.reference_position, atol=0)


def test_a_second_goal_replaces_the_first(graph, robot):
    graph.pause_at(SEND_AT)
    first = graph.send(motion_goal(robot))
    switch_at = SEND_AT + 3 * NANOSECONDS
    graph.pause_at(switch_at)
    back = np.array(robot.configuration('navigation').positions)
    second = graph.send(FollowJointTrajectory.Goal(trajectory=trajectory(
        robot, back[None], np.zeros((1, 4)), times=(6.0,))))
    preempted = graph.result(first)
    assert preempted.status == GoalStatus.STATUS_ABORTED
    assert preempted.result.error_code == CODES.INVALID_GOAL
    assert preempted.result.error_string == 'Current goal preempted by new incoming action.'
    graph.resume()
    assert graph.result(second).status == GoalStatus.STATUS_SUCCEEDED
    states = graph.states_until(switch_at + 6 * NANOSECONDS)
    # the second starts from the first's reference state at the switch: no jump
    assert_continues(states[switch_at], states[switch_at + 10_000_000])
    np.testing.assert_allclose(states[switch_at + 6 * NANOSECONDS].reference_position, back,
                               rtol=0, atol=1e-12)


def test_the_same_motion_on_the_joint_trajectory_topic(graph, robot):
    positions, velocities = motion_points(robot)
    graph.pause_at(SEND_AT)
    graph.topic.publish(trajectory(robot, positions, velocities))
    assert graph.arm.spin_until(
        lambda: graph.owners[-1].source == 'joint_trajectory', 30.0)
    graph.resume()
    end_ns = SEND_AT + 8 * NANOSECONDS
    states = graph.states_until(end_ns + NANOSECONDS)
    for point, time in zip(positions, POINT_TIMES, strict=True):
        stamp = SEND_AT + round(time * NANOSECONDS)
        assert states[stamp].source == 'joint_trajectory'
        np.testing.assert_allclose(states[stamp].reference_position, point, rtol=0, atol=1e-9)
    assert np.all(np.abs(states[end_ns + NANOSECONDS].position_error) <= 0.005)
    assert not graph.owners[-1].moving


def test_a_topic_trajectory_preempts_a_goal(graph, robot):
    positions, velocities = motion_points(robot)
    graph.pause_at(SEND_AT)
    handle = graph.send(motion_goal(robot))
    graph.topic.publish(trajectory(robot, positions[::-1][1:], np.zeros((3, 4)),
                                   times=(4.0, 8.0, 12.0)))
    response = graph.result(handle)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == CODES.INVALID_GOAL
    assert 'joint_trajectory topic' in response.result.error_string
    assert graph.owners[-1].source == 'joint_trajectory'


# -- a report scenario sent as a goal ------------------------------------------------------

def test_the_report_scenario_as_a_goal_meets_the_tracking_bounds(graph_with, robot):
    """sample_retrieval_to_sample_transfer's knots (the shortest report scenario, 71 s), as
    the planner would publish them, sent as a FollowJointTrajectory goal: 0.075 deg at every
    tick after 1 s, RMS 0.0125 deg."""
    graph = graph_with(start='sample_retrieval')
    plan = plan_between(robot, 'sample_retrieval', 'sample_transfer')
    times_ns, q, qd = knot_points(plan.trajectory)
    goal = FollowJointTrajectory.Goal(trajectory=trajectory(robot, q, qd,
                                                            times=times_ns / NANOSECONDS))
    response = graph.run(goal, at_ns=SEND_AT)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_string
    graph.wait_for_ticks(300)
    metrics = graph.arm.tracking_metrics(robot.configuration('sample_transfer').positions)
    for joint in metrics.joints:
        assert joint.max_error_deg <= 0.075, joint
        assert joint.rms_error_deg <= 0.0125, joint
        assert abs(joint.final_error_deg) < 0.01, joint
        assert joint.saturations == 0, joint
