"""The sample-return sortie: payload in the plant, its loads and power on ROS topics."""

from __future__ import annotations

from collections.abc import Iterator
import math
from typing import Any

from action_msgs.msg import GoalStatus
from action_msgs.srv import CancelGoal
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.action import ActionClient, CancelResponse
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from kapvik_common.executors import end_nodes
from kapvik_common.joint_state_io import joint_state_msg
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant_node import PlantNode
from kapvik_interfaces.action import RunMission
from kapvik_interfaces.msg import JointPower, PlannerStatus
from kapvik_interfaces.msg import Payload as PayloadMsg
from kapvik_interfaces.srv import SetPayload
from kapvik_planner.planning import plan_between
from ros_helpers import events_executor, spin_until, spin_until_future


def seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class HoldingRing(Node):
    """Encoder and controller stand-in: echoes the true state, answers tau = G(q) + drive
    of the empty arm."""

    def __init__(self, robot: RobotDescription, context: object,
                 drive: np.ndarray | None = None) -> None:
        super().__init__('holding_ring', context=context)
        self.dynamics = ArmDynamics(robot)
        self.drive = np.zeros(robot.dof) if drive is None else drive
        self.states: list[JointState] = []
        self.power: list[JointPower] = []
        self.wrenches: list[WrenchStamped] = []
        self.payloads: list[PayloadMsg] = []
        self.reading = self.create_publisher(JointState, 'joint_states', LOOP_QOS)
        self.command = self.create_publisher(JointState, 'effort_command', LOOP_QOS)
        self.create_subscription(JointState, 'plant/joint_states', self.on_state, LOOP_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_reading, LOOP_QOS)
        self.create_subscription(JointPower, 'plant/power', self.power.append, LOOP_QOS)
        self.create_subscription(WrenchStamped, 'arm/base_wrench', self.wrenches.append,
                                 LOOP_QOS)
        self.create_subscription(PayloadMsg, 'plant/payload', self.payloads.append,
                                 LATCHED_QOS)
        self.set_payload = self.create_client(SetPayload, 'plant/set_payload')

    def on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        self.reading.publish(joint_state_msg(msg.name, msg.header.stamp, position=msg.position))

    def on_reading(self, msg: JointState) -> None:
        torque = self.dynamics.gravity_torque(np.array(msg.position)) + self.drive
        self.command.publish(joint_state_msg(msg.name, msg.header.stamp, effort=torque))


def make_graph(robot: RobotDescription, ros_context: object, drive: np.ndarray | None = None,
               *, payload_mass: float = 0.0) -> tuple[PlantNode, HoldingRing, object]:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('initial_configuration', value='sample_transfer'),
        Parameter('publish_loads', value=True), Parameter('payload_mass', value=payload_mass)])
    ring = HoldingRing(robot, ros_context, drive)
    executor = events_executor(ros_context)
    executor.add_node(plant)
    executor.add_node(ring)
    return plant, ring, executor


def test_plant_carries_the_payload_from_set_payload_on(robot: RobotDescription,
                                                       ros_context: object) -> None:
    plant, ring, executor = make_graph(robot, ros_context)
    assert spin_until(executor, lambda: len(ring.wrenches) >= 20 and ring.payloads, 20.0)
    assert ring.payloads[-1].attached is False
    moving_mass = -ring.wrenches[-1].wrench.force.z / robot.gravity
    assert ring.wrenches[-1].header.frame_id == robot.base_frame
    sample = robot.sample
    assert sample is not None
    request = SetPayload.Request()
    request.payload = PayloadMsg(attached=True, name=sample.name, mass=sample.mass,
                                 center_of_mass=list(sample.center_of_mass),
                                 inertia_diagonal=list(sample.inertia_diagonal))
    response = spin_until_future(executor, ring.set_payload.call_async(request))
    assert response.success, response.message
    assert spin_until(executor, lambda: ring.payloads[-1].attached, 5.0)
    assert ring.payloads[-1].mass == pytest.approx(sample.mass)
    count = len(ring.wrenches)
    assert spin_until(executor, lambda: len(ring.wrenches) >= count + 5, 10.0)
    # at rest (friction holds the extra 0.5 N m): the base carries the sample's weight too
    loaded = -ring.wrenches[-1].wrench.force.z / robot.gravity
    assert loaded - moving_mass == pytest.approx(sample.mass, rel=1e-9)
    # at rest no power; the current holds the gravity torque
    last = ring.power[-1]
    assert list(last.joint_names) == list(robot.joint_names)
    assert np.allclose(last.power, 0.0) and last.total_net_work == pytest.approx(0.0, abs=1e-12)
    held = np.abs(ArmDynamics(robot).gravity_torque(
        np.array(ring.states[-1].position)))
    np.testing.assert_allclose(
        last.current, held / (robot.gear_ratios * robot.motor.torque_constant), rtol=1e-9)
    # a bad payload is refused with a reason and changes nothing
    request.payload.mass = -1.0
    response = spin_until_future(executor, ring.set_payload.call_async(request))
    assert not response.success and 'payload refused' in response.message
    assert plant.payload is not None and plant.payload.mass == pytest.approx(sample.mass)
    # release
    request.payload = PayloadMsg(attached=False)
    response = spin_until_future(executor, ring.set_payload.call_async(request))
    assert response.success and plant.payload is None


def test_payload_mass_puts_a_sample_in_the_scoop_from_the_start(
        robot: RobotDescription, ros_context: object) -> None:
    """`kapvik sim --sample-mass`: the plant starts with the described sample at that mass."""
    sample = robot.sample
    assert sample is not None
    empty_plant, empty_ring, executor = make_graph(robot, ros_context)
    assert spin_until(executor, lambda: len(empty_ring.wrenches) >= 5, 20.0)
    empty = -empty_ring.wrenches[-1].wrench.force.z / robot.gravity
    # out of the DDS graph, executor first: an EventsExecutor left standing keeps the empty
    # plant alive underneath, serving its latched /plant/payload (attached=False) to the ring
    # below (a clean clone's CI run got that one last)
    end_nodes([executor], [empty_plant, empty_ring])
    plant, ring, executor = make_graph(robot, ros_context, payload_mass=0.5)
    assert spin_until(executor, lambda: len(ring.wrenches) >= 5 and ring.payloads, 20.0)
    assert ring.payloads[-1].attached and ring.payloads[-1].name == sample.name
    assert ring.payloads[-1].mass == pytest.approx(0.5)
    np.testing.assert_allclose(ring.payloads[-1].inertia_diagonal,
                               np.array(sample.inertia_diagonal) * 0.5 / sample.mass)
    loaded = -ring.wrenches[-1].wrench.force.z / robot.gravity
    assert loaded - empty == pytest.approx(0.5, rel=1e-9)


def test_power_and_work_of_a_moving_arm(robot: RobotDescription, ros_context: object) -> None:
    drive = np.array([6.0, 0.0, 0.0, 0.0])   # beyond J1's friction: the azimuth turns
    plant, ring, executor = make_graph(robot, ros_context, drive)
    assert spin_until(executor, lambda: len(ring.power) >= 200, 30.0)
    last = ring.power[-1]
    assert last.power[0] > 0.0 and last.net_work[0] > 0.0
    assert last.positive_work[0] == pytest.approx(last.net_work[0], rel=1e-9)
    # power is tau qd of the true state at the same stamp
    state = next(s for s in ring.states if s.header.stamp == last.header.stamp)
    assert last.power[0] == pytest.approx(state.effort[0] * state.velocity[0], rel=1e-12)


# -- the planner: cancel, missions ---------------------------------------------------------

class PlannerRig:
    """test_planner_node's Rig (planner, fake encoder on sim time) plus a RunMission client,
    a fake /plant/set_payload and the latched /planned_trajectory."""

    def __init__(self, context: object, robot: RobotDescription, *, follow: bool) -> None:
        from test_planner_node import Rig

        self.rig = Rig(context, robot)
        self.robot = robot
        node = self.rig.client_node
        self.mission_client = ActionClient(node, RunMission, 'run_mission')
        self.payload_requests: list[SetPayload.Request] = []
        node.create_service(SetPayload, 'plant/set_payload', self.on_set_payload)
        self.trajectories: list[JointTrajectory] = []
        self.follow = follow
        node.create_subscription(JointTrajectory, '/planned_trajectory', self.on_trajectory,
                                 LATCHED_QOS)
        assert spin_until(self.rig.executor, self.mission_client.server_is_ready, 10.0)
        assert spin_until(self.rig.executor,
                          self.rig.planner._payload_client.service_is_ready, 10.0)

    def on_set_payload(self, request: SetPayload.Request, response: SetPayload.Response
                       ) -> SetPayload.Response:
        self.payload_requests.append(request)
        response.success = True
        response.message = 'ok'
        return response

    def on_trajectory(self, message: JointTrajectory) -> None:
        self.trajectories.append(message)
        if self.follow:   # the arm is where each motion ends (the planner waits its time)
            self.rig.encoder.positions = np.array(message.points[-1].positions)

    def close(self) -> None:
        self.mission_client.destroy()
        self.rig.close()


@pytest.fixture
def planner_rig(ros_context: object, robot: RobotDescription, request: pytest.FixtureRequest
                ) -> Iterator[PlannerRig]:
    rig = PlannerRig(ros_context, robot, follow=getattr(request, 'param', True))
    try:
        yield rig
    finally:
        rig.close()


@pytest.mark.parametrize('planner_rig', [False], indirect=True)
def test_cancel_brings_the_arm_to_rest_and_ends_the_goal_canceled(
        planner_rig: PlannerRig, robot: RobotDescription) -> None:
    from test_planner_node import START_DELAY, send_goal

    rig = planner_rig.rig
    rig.wait_for_readings()
    handle = send_goal(rig, 'navigation')
    result_future = handle.get_result_async()
    started = rig.now() + START_DELAY
    rig.advance_to(rig.now() + 20.0)
    cancel = spin_until_future(rig.executor, handle.cancel_goal_async(), 10.0)
    assert cancel.return_code == CancelGoal.Response.ERROR_NONE
    assert len(cancel.goals_canceling) == 1
    assert spin_until(rig.executor, lambda: len(planner_rig.trajectories) == 2, 10.0)
    stop = planner_rig.trajectories[-1]
    # it starts where the reference was, at its velocity, and ends at rest
    elapsed = seconds(stop.header.stamp) - started
    plan = plan_between(robot, 'stowage', 'navigation')
    q, qd, _ = plan.trajectory.sample(elapsed)
    np.testing.assert_allclose(stop.points[0].positions, q, atol=1e-9)
    np.testing.assert_allclose(stop.points[0].velocities, qd, atol=1e-9)
    assert abs(qd[1]) > 0.01
    np.testing.assert_allclose(stop.points[-1].velocities, 0.0, atol=0.0)
    # decelerating at the plan's acceleration: qd^2 / (2 a) further on
    acceleration = robot.max_accelerations[1] * plan.acceleration_scale
    assert stop.points[-1].positions[1] == pytest.approx(
        q[1] + qd[1] * abs(qd[1]) / (2 * acceleration), abs=1e-9)
    assert seconds(stop.points[-1].time_from_start) == pytest.approx(
        abs(qd[1]) / acceleration, abs=1e-6)
    assert not result_future.done()   # not before the arm is at rest
    rig.encoder.positions = np.array(stop.points[-1].positions)
    rig.advance_to(rig.now() + 30.0)
    wrapped = spin_until_future(rig.executor, result_future, 10.0)
    assert wrapped.status == GoalStatus.STATUS_CANCELED
    assert not wrapped.result.success
    assert "canceled: stopped on the way to 'navigation'" in wrapped.result.message
    assert f'{math.degrees(stop.points[-1].positions[1]):.3f}'[:5] in wrapped.result.message
    # the arm holds there: no new trajectory, the planner idle
    assert len(planner_rig.trajectories) == 2
    assert spin_until(rig.executor, lambda: rig.statuses[-1].state == PlannerStatus.IDLE, 5.0)


def test_a_refused_cancel_says_so_in_its_return_code(planner_rig: PlannerRig) -> None:
    rig = planner_rig.rig
    rig.wait_for_readings()
    for server in rig.planner._servers:   # every server of the planner refuses
        server._cancel_callback = lambda goal_handle: CancelResponse.REJECT
    from test_planner_node import send_goal

    handle = send_goal(rig, 'navigation')
    cancel = spin_until_future(rig.executor, handle.cancel_goal_async(), 10.0)
    assert cancel.return_code == CancelGoal.Response.ERROR_REJECTED
    assert not cancel.goals_canceling


def run_mission(planner_rig: PlannerRig, feedback: list[Any]) -> Any:
    rig = planner_rig.rig
    future = planner_rig.mission_client.send_goal_async(
        RunMission.Goal(mission='sample_return'),
        feedback_callback=lambda message: feedback.append(message.feedback))
    handle = spin_until_future(rig.executor, future, 10.0)
    assert handle.accepted
    return handle


@pytest.mark.parametrize('sample_mass', [0.0, 0.3])   # 0: the described sample's mass
def test_the_mission_runs_its_legs_with_the_payload_events(
        planner_rig: PlannerRig, robot: RobotDescription, sample_mass: float) -> None:
    rig = planner_rig.rig
    rig.planner.set_parameters([Parameter('sample_mass', value=sample_mass)])
    rig.wait_for_readings()
    feedback: list[Any] = []
    handle = run_mission(planner_rig, feedback)
    result_future = handle.get_result_async()
    rig.encoder.step = 0.5
    wrapped = spin_until_future(rig.executor, result_future, 60.0)
    rig.encoder.step = 0.0
    result = wrapped.result
    assert wrapped.status == GoalStatus.STATUS_SUCCEEDED, result.message
    legs = robot.mission('sample_return').legs
    assert list(result.leg_names) == [leg.name for leg in legs]
    planned = [plan_between(robot, leg.start, leg.goal).duration for leg in legs]
    for duration, plan_duration in zip(result.leg_durations, planned, strict=True):
        assert plan_duration < duration < plan_duration + 5.0
    assert max(result.leg_final_errors) < 1e-9
    # attached when the scoop leg ended, released when the dump leg ended
    events = [request.payload for request in planner_rig.payload_requests]
    assert [event.attached for event in events] == [True, False]
    sample = robot.sample
    assert sample is not None
    assert events[0].mass == pytest.approx(sample_mass or sample.mass)
    assert events[0].center_of_mass == pytest.approx(sample.center_of_mass)
    # feedback: every leg in order, the mission's progress never going back
    seen = [message.leg_index for message in feedback]
    assert sorted(set(seen)) == list(range(len(legs))) and seen == sorted(seen)
    progress = [message.mission_progress for message in feedback]
    assert all(b >= a - 1e-12 for a, b in zip(progress, progress[1:], strict=False))
    assert feedback[-1].leg_name == legs[-1].name and progress[-1] > 0.99


@pytest.mark.parametrize('planner_rig', [False], indirect=True)
def test_a_failing_leg_ends_the_mission_naming_it(planner_rig: PlannerRig) -> None:
    rig = planner_rig.rig
    rig.wait_for_readings()
    handle = run_mission(planner_rig, [])
    result_future = handle.get_result_async()
    rig.encoder.step = 0.5   # the arm never moves: the first leg cannot settle
    wrapped = spin_until_future(rig.executor, result_future, 60.0)
    rig.encoder.step = 0.0
    assert wrapped.status == GoalStatus.STATUS_ABORTED
    message = wrapped.result.message
    assert 'leg 1/7 (stowage -> sample_retrieval) failed' in message
    assert "did not settle at 'sample_retrieval'" in message
    assert not planner_rig.payload_requests


def test_a_mission_from_the_wrong_place_or_unknown_is_rejected(planner_rig: PlannerRig
                                                               ) -> None:
    rig = planner_rig.rig
    rig.wait_for_readings()
    future = planner_rig.mission_client.send_goal_async(RunMission.Goal(mission='moon'))
    handle = spin_until_future(rig.executor, future, 10.0)
    wrapped = spin_until_future(rig.executor, handle.get_result_async(), 10.0)
    assert wrapped.status == GoalStatus.STATUS_ABORTED
    assert "unknown mission 'moon'" in wrapped.result.message
    rig.encoder.positions = np.array(rig.robot.configuration('navigation').positions)
    rig.advance_to(rig.now() + 1.0)
    handle = run_mission(planner_rig, [])
    wrapped = spin_until_future(rig.executor, handle.get_result_async(), 10.0)
    assert "the mission starts at 'stowage'; the arm is at 'navigation'" \
        in wrapped.result.message


@pytest.mark.parametrize('planner_rig', [False], indirect=True)
def test_cancel_stops_a_mission_and_ends_it_canceled(planner_rig: PlannerRig) -> None:
    rig = planner_rig.rig
    rig.wait_for_readings()
    handle = run_mission(planner_rig, [])
    result_future = handle.get_result_async()
    assert spin_until(rig.executor, lambda: len(planner_rig.trajectories) == 1, 10.0)
    rig.advance_to(rig.now() + 20.0)
    cancel = spin_until_future(rig.executor, handle.cancel_goal_async(), 10.0)
    assert cancel.return_code == CancelGoal.Response.ERROR_NONE
    assert spin_until(rig.executor, lambda: len(planner_rig.trajectories) == 2, 10.0)
    stop = planner_rig.trajectories[-1]
    np.testing.assert_allclose(stop.points[-1].velocities, 0.0, atol=0.0)
    rig.encoder.positions = np.array(stop.points[-1].positions)
    rig.advance_to(rig.now() + 30.0)
    wrapped = spin_until_future(rig.executor, result_future, 10.0)
    assert wrapped.status == GoalStatus.STATUS_CANCELED
    assert 'canceled during leg 1/7 (stowage -> sample_retrieval)' in wrapped.result.message
    assert 'stopped on the way' in wrapped.result.message
    assert list(wrapped.result.leg_names) == ['stowage_to_sample_retrieval']
    assert not planner_rig.payload_requests
    assert len(planner_rig.trajectories) == 2   # no further leg
