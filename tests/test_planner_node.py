"""planner_node in-process: services, action, latched topics, rejections, preemption.

The test plays the rest of the graph: a fake encoder publishes /joint_states (positions the
test sets) and /clock (sim time the test advances), so 110 s motions take well under a
second of wall time.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
from typing import Any

import numpy as np
import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from kapvik_description import RobotDescription
from kapvik_interfaces.action import MoveToConfiguration as MoveAction
from kapvik_interfaces.msg import PlannerStatus
from kapvik_interfaces.srv import ListConfigurations, MoveToConfiguration
from kapvik_planner.planner_node import PlannerNode
from kapvik_planner.planning import dynamics_torque_model, plan_between
from ros_helpers import events_executor, spin_until, spin_until_future

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
START_DELAY = 0.3      # s
SETTLE_TIMEOUT = 2.0   # s
TICK = 0.002           # s of wall time between fake encoder messages


class FakeEncoder:
    """/clock and /joint_states from a wall timer: sim time advances by `step` per tick."""

    def __init__(self, context: Any, robot: RobotDescription) -> None:
        self.node = rclpy.create_node('fake_encoder', context=context)
        self.robot = robot
        self.time = 1.0                     # s of sim time
        self.step = 0.0                     # s of sim time per tick (0: clock stopped)
        self.positions: np.ndarray | None = np.array(robot.configuration('stowage').positions)
        self.clock_publisher = self.node.create_publisher(Clock, '/clock', 10)
        self.joint_publisher = self.node.create_publisher(JointState, '/joint_states', 10)
        self.timer = self.node.create_timer(TICK, self.tick)

    def tick(self) -> None:
        self.time += self.step
        stamp = Time(nanoseconds=int(round(self.time * 1e9))).to_msg()
        self.clock_publisher.publish(Clock(clock=stamp))
        if self.positions is not None:
            message = JointState(name=list(self.robot.joint_names),
                                 position=self.positions.tolist())
            message.header.stamp = stamp
            self.joint_publisher.publish(message)


class Rig:
    """The planner under test, the fake encoder, and clients for everything it offers."""

    def __init__(self, context: Any, robot: RobotDescription) -> None:
        self.robot = robot
        self.planner = PlannerNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True),
            Parameter('start_delay', value=START_DELAY),
            Parameter('settle_timeout', value=SETTLE_TIMEOUT)])
        self.encoder = FakeEncoder(context, robot)
        self.client_node = rclpy.create_node('planner_test_client', context=context)
        self.executor = events_executor(context)
        for node in (self.planner, self.encoder.node, self.client_node):
            self.executor.add_node(node)
        self.move_client = self.client_node.create_client(MoveToConfiguration,
                                                          'move_to_configuration')
        self.list_client = self.client_node.create_client(ListConfigurations,
                                                          'list_configurations')
        self.action_client = ActionClient(self.client_node, MoveAction, 'move_to_configuration')
        self.statuses: list[PlannerStatus] = []
        self.client_node.create_subscription(PlannerStatus, '/planner/status',
                                             self.statuses.append, LATCHED)
        assert spin_until(self.executor, lambda: self.move_client.service_is_ready()
                          and self.list_client.service_is_ready()
                          and self.action_client.server_is_ready(), 10.0)

    def now(self) -> float:
        return self.planner.get_clock().now().nanoseconds * 1e-9

    def wait_for_readings(self) -> None:
        assert spin_until(self.executor, lambda: self.now() > 0.5
                          and self.list().current_configuration != '', 10.0)

    def move(self, configuration: str, duration_scale: float = 1.0,
             preempt: bool = False) -> MoveToConfiguration.Response:
        request = MoveToConfiguration.Request(configuration=configuration,
                                              duration_scale=duration_scale, preempt=preempt)
        return spin_until_future(self.executor, self.move_client.call_async(request), 20.0)

    def list(self) -> ListConfigurations.Response:
        return spin_until_future(self.executor,
                                 self.list_client.call_async(ListConfigurations.Request()), 10.0)

    def advance_to(self, seconds: float, step: float = 0.25) -> None:
        """Run sim time up to `seconds` on the planner clock, then stop the clock."""
        self.encoder.step = step
        assert spin_until(self.executor, lambda: self.now() >= seconds, 30.0)
        self.encoder.step = 0.0

    def latched(self, message_type: type, topic: str) -> list[Any]:
        received: list[Any] = []
        self.client_node.create_subscription(message_type, topic, received.append, LATCHED)
        return received

    def close(self) -> None:
        self.action_client.destroy()
        self.executor.shutdown()
        for node in (self.client_node, self.encoder.node, self.planner):
            node.destroy_node()


@pytest.fixture
def rig(ros_context: Any, robot: RobotDescription) -> Iterator[Rig]:
    test_rig = Rig(ros_context, robot)
    try:
        yield test_rig
    finally:
        test_rig.close()


def seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# -- services ------------------------------------------------------------------------------

def test_list_configurations_and_parameters(rig: Rig, robot: RobotDescription) -> None:
    rig.wait_for_readings()
    response = rig.list()
    assert [config.name for config in response.configurations] == list(
        robot.configuration_names)
    navigation = response.configurations[1]
    assert list(navigation.joint_names) == list(robot.joint_names)
    np.testing.assert_allclose(navigation.positions, robot.configuration('navigation').positions)
    assert response.current_configuration == 'stowage'
    assert rig.planner.get_parameter('configurations').value == list(robot.configuration_names)
    refused = rig.planner.set_parameters([Parameter('configurations', value=['stowage'])])[0]
    assert not refused.successful
    assert not rig.planner.has_parameter('rate')   # the points are the knots, not a rate


def test_a_known_configuration_is_accepted_and_the_trajectory_is_published(
        rig: Rig, robot: RobotDescription) -> None:
    rig.wait_for_readings()
    asked_at = rig.now()
    response = rig.move('navigation')
    assert response.accepted, response.message
    assert 'stowage -> navigation' in response.message
    assert response.planned_duration == 110.0
    trajectory = response.trajectory
    assert seconds(trajectory.header.stamp) == pytest.approx(asked_at + START_DELAY, abs=1e-6)
    assert list(trajectory.joint_names) == list(robot.joint_names)
    first, last = trajectory.points[0], trajectory.points[-1]
    np.testing.assert_allclose(first.positions, robot.configuration('stowage').positions)
    np.testing.assert_allclose(last.positions, robot.configuration('navigation').positions)
    assert seconds(last.time_from_start) == 110.0
    assert np.all(np.array(first.velocities) == 0.0) and np.all(np.array(last.velocities) == 0.0)
    # the knots only: via points and blend ends, positions and velocities (no accelerations)
    reference = plan_between(robot, 'stowage', 'navigation',
                             torque_model=dynamics_torque_model(robot)).trajectory
    times = np.array([seconds(point.time_from_start) for point in trajectory.points])
    np.testing.assert_allclose(times, reference.knot_times, rtol=0, atol=0.5e-9)
    assert len(trajectory.points) == 10 and 45.0 in times.tolist()
    for time, point in zip(times, trajectory.points, strict=True):
        q, qd, _ = reference.sample(time)
        np.testing.assert_allclose(point.positions, q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(point.velocities, qd, rtol=0, atol=1e-12)
        assert len(point.accelerations) == 0

    # a late subscriber still gets it (transient local), identical to the answer
    received = rig.latched(JointTrajectory, '/planned_trajectory')
    assert spin_until(rig.executor, lambda: len(received) == 1, 10.0)
    assert received[0].header.stamp == trajectory.header.stamp
    assert len(received[0].points) == len(trajectory.points)
    assert spin_until(rig.executor, lambda: rig.statuses and
                      rig.statuses[-1].state == PlannerStatus.MOVING, 10.0)
    assert rig.statuses[-1].goal_configuration == 'navigation'
    assert rig.statuses[-1].accepted_requests == 1


@pytest.mark.parametrize('configuration, scale, reason', [
    ('', 1.0, 'empty configuration name'),
    ('nowhere', 1.0, "unknown configuration 'nowhere'"),
    ('navigation', 0.0, 'duration_scale must be a positive finite number'),
    ('navigation', -2.0, 'duration_scale must be a positive finite number'),
    ('navigation', math.nan, 'duration_scale must be a positive finite number'),
    ('navigation', 0.5, 'shoulder_joint, segment 0: acceleration'),
    ('stowage', 1.0, "already at 'stowage'"),
])
def test_bad_requests_get_a_clear_answer_and_the_node_keeps_serving(
        rig: Rig, configuration: str, scale: float, reason: str) -> None:
    rig.wait_for_readings()
    response = rig.move(configuration, duration_scale=scale)
    assert not response.accepted
    assert reason in response.message
    assert len(response.trajectory.points) == 0
    assert rig.list().current_configuration == 'stowage'
    assert rig.move('navigation').accepted
    assert spin_until(rig.executor, lambda: rig.statuses and
                      rig.statuses[-1].rejected_requests == 1, 10.0)


def test_a_request_while_moving_is_rejected_with_the_reason(rig: Rig) -> None:
    rig.wait_for_readings()
    assert rig.move('navigation').accepted
    busy = rig.move('sample_retrieval')
    assert not busy.accepted
    assert "busy: moving to 'navigation'" in busy.message and 'preempt' in busy.message
    same = rig.move('navigation', preempt=True)
    assert not same.accepted and 'already running' in same.message
    assert rig.list().configurations


def test_requests_need_a_measurement_and_an_arm_at_rest_within_the_limits(
        rig: Rig, robot: RobotDescription) -> None:
    rig.encoder.positions = None
    response = rig.move('navigation')
    assert not response.accepted and 'no joint state received on /joint_states' in \
        response.message
    rig.encoder.positions = np.array(robot.configuration('stowage').positions) + [0, 0.2, 0, 0]
    assert spin_until(rig.executor, lambda: rig.planner._arm.latest is not None, 10.0)
    response = rig.move('navigation')
    assert not response.accepted
    assert 'the arm rests outside the joint limits: shoulder_joint' in response.message
    assert rig.list().current_configuration == ''


def test_an_arm_at_rest_away_from_every_configuration_moves_from_where_it_rests(
        rig: Rig, robot: RobotDescription) -> None:
    resting = np.array(robot.configuration('navigation').positions) + [0.2, -0.1, 0.1, 0.0]
    rig.encoder.positions = resting
    assert spin_until(rig.executor, lambda: rig.planner._arm.latest is not None
                      and np.allclose(rig.planner._arm.latest, resting), 10.0)
    rig.advance_to(rig.now() + 0.5)   # a rest window of these readings
    response = rig.move('navigation')
    assert response.accepted, response.message
    assert 'rest -> navigation via direct route' in response.message
    np.testing.assert_allclose(response.trajectory.points[0].positions, resting, atol=1e-12)


def test_preempt_finishes_the_segment_then_goes_to_the_new_goal(
        rig: Rig, robot: RobotDescription) -> None:
    rig.wait_for_readings()
    first = rig.move('navigation')
    assert first.accepted
    old_start = seconds(first.trajectory.header.stamp)
    rig.advance_to(old_start + 50.0)        # in segment 1: the elbow unfolding
    response = rig.move('stowage', preempt=True)
    assert response.accepted, response.message
    assert 'preempting' in response.message
    trajectory = response.trajectory
    offset = seconds(trajectory.header.stamp) - old_start
    assert offset == pytest.approx(50.0, abs=0.3)
    old = plan_between(robot, 'stowage', 'navigation',
                       torque_model=dynamics_torque_model(robot)).trajectory
    # continuous with the running reference where the controller switches
    q, qd, qdd = old.sample(offset)
    np.testing.assert_allclose(trajectory.points[0].positions, q, atol=1e-12)
    np.testing.assert_allclose(trajectory.points[0].velocities, qd, atol=1e-12)
    # it reaches the running motion's next via point at rest, then heads for stowage
    times = np.array([seconds(point.time_from_start) for point in trajectory.points])
    at_via_point = int(np.argmin(np.abs(times - (80.0 - offset))))
    np.testing.assert_allclose(trajectory.points[at_via_point].positions,
                               old.via_points[2], atol=1e-6)
    np.testing.assert_allclose(trajectory.points[-1].positions,
                               robot.configuration('stowage').positions, atol=1e-12)
    assert response.planned_duration == pytest.approx(times[-1])
    assert spin_until(rig.executor, lambda: rig.statuses[-1].goal_configuration == 'stowage', 10.0)


# -- action --------------------------------------------------------------------------------

def send_goal(rig: Rig, configuration: str, feedback: list[Any] | None = None) -> Any:
    goal = MoveAction.Goal(configuration=configuration, duration_scale=1.0)
    future = rig.action_client.send_goal_async(
        goal, feedback_callback=None if feedback is None
        else lambda message: feedback.append(message.feedback))
    handle = spin_until_future(rig.executor, future, 10.0)
    assert handle.accepted
    return handle


def test_action_gives_feedback_and_succeeds_when_the_arm_settles(
        rig: Rig, robot: RobotDescription) -> None:
    rig.wait_for_readings()
    feedback: list[Any] = []
    handle = send_goal(rig, 'navigation', feedback)
    result_future = handle.get_result_async()
    rig.advance_to(rig.now() + 30.0)
    assert spin_until(rig.executor, lambda: len(feedback) > 0, 10.0)
    latest = feedback[-1]
    assert 0.0 < latest.progress < 1.0
    assert seconds(latest.elapsed) + seconds(latest.remaining) == pytest.approx(110.0, abs=1e-6)
    assert len(latest.tracking_error) == 4
    assert latest.tracking_error[1] < 0.0     # the reference has left stowage, the arm not
    assert not result_future.done()
    rig.encoder.positions = np.array(robot.configuration('navigation').positions) + 1e-4
    rig.advance_to(rig.now() + 85.0, step=0.5)
    wrapped = spin_until_future(rig.executor, result_future, 10.0)
    assert wrapped.result.success, wrapped.result.message
    assert "settled at 'navigation'" in wrapped.result.message
    np.testing.assert_allclose(wrapped.result.final_error, -1e-4, atol=1e-9)
    assert spin_until(rig.executor, lambda: rig.statuses[-1].state == PlannerStatus.IDLE
                      and rig.statuses[-1].current_configuration == 'navigation', 10.0)


def test_action_aborts_when_the_arm_does_not_settle(rig: Rig) -> None:
    rig.wait_for_readings()
    handle = send_goal(rig, 'sample_retrieval')
    result_future = handle.get_result_async()
    rig.advance_to(rig.now() + 91.0 + START_DELAY + SETTLE_TIMEOUT + 1.0, step=0.5)
    wrapped = spin_until_future(rig.executor, result_future, 10.0)
    assert not wrapped.result.success
    assert "did not settle at 'sample_retrieval'" in wrapped.result.message
    assert len(wrapped.result.final_error) == 4


def test_action_rejections_and_preemption_end_the_goal_with_the_reason(rig: Rig) -> None:
    rig.wait_for_readings()
    rejected = send_goal(rig, 'nowhere')
    wrapped = spin_until_future(rig.executor, rejected.get_result_async(), 10.0)
    assert not wrapped.result.success
    assert "unknown configuration 'nowhere'" in wrapped.result.message
    running = send_goal(rig, 'navigation')
    result_future = running.get_result_async()
    rig.advance_to(rig.now() + 5.0)
    assert rig.move('sample_retrieval', preempt=True).accepted
    wrapped = spin_until_future(rig.executor, result_future, 10.0)
    assert not wrapped.result.success
    assert "preempted by a request to 'sample_retrieval'" in wrapped.result.message
