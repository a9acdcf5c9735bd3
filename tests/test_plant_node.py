"""plant_node in-process: lockstep ring, bad commands, the realtime watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kapvik_common.joint_state_io import joint_state_msg
from kapvik_common.qos import LOOP_QOS
from kapvik_common.stamps import nanoseconds
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant_node import PlantNode
from kapvik_interfaces.msg import PlantStatus
from ros_helpers import events_executor, spin_until


class FakeRing(Node):
    """Encoder and controller stand-in: echoes the true state, answers with tau = G(q)."""

    def __init__(self, robot, context, *, answer=True, deaf_to_first=0):
        super().__init__('fake_ring', context=context)
        self.robot = robot
        self.dynamics = ArmDynamics(robot)
        self.answer = answer
        self.deaf_to_first = deaf_to_first   # true states not heard, as before a match
        self.last_answered_ns = 0   # stamp of the last state answered with a command
        self.states: list[JointState] = []
        self.statuses: list[PlantStatus] = []
        self.clock: list[int] = []
        self.reading = self.create_publisher(JointState, 'joint_states', LOOP_QOS)
        self.command = self.create_publisher(JointState, 'effort_command', LOOP_QOS)
        self.create_subscription(JointState, 'plant/joint_states', self.on_state, LOOP_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_reading, LOOP_QOS)
        self.create_subscription(PlantStatus, 'plant/status', self.statuses.append, LOOP_QOS)
        self.create_subscription(Clock, 'clock', lambda msg: self.clock.append(
            msg.clock.sec * 10**9 + msg.clock.nanosec), LOOP_QOS)

    def on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if len(self.states) <= self.deaf_to_first:
            return
        self.reading.publish(joint_state_msg(msg.name, msg.header.stamp, position=msg.position))

    def on_reading(self, msg: JointState) -> None:
        if self.answer:
            torque = self.dynamics.gravity_torque(np.array(msg.position))
            self.command.publish(joint_state_msg(msg.name, msg.header.stamp, effort=torque))
            self.last_answered_ns = nanoseconds(msg.header.stamp)

    def send(self, names, effort, stamp=None):
        stamp = self.states[-1].header.stamp if stamp is None else stamp
        msg = JointState(name=list(names), effort=list(effort))
        msg.header.stamp = stamp
        self.command.publish(msg)


def make_graph(robot, ros_context, mode='lockstep', answer=True, deaf_to_first=0,
               **parameters):
    overrides = [Parameter('mode', value=mode)] + [
        Parameter(name, value=value) for name, value in parameters.items()]
    plant = PlantNode(context=ros_context, parameter_overrides=overrides)
    ring = FakeRing(robot, ros_context, answer=answer, deaf_to_first=deaf_to_first)
    executor = events_executor(ros_context)
    executor.add_node(plant)
    executor.add_node(ring)
    return plant, ring, executor


def test_an_unknown_mode_is_refused_naming_the_choices(ros_context):
    with pytest.raises(ValueError, match="mode must be one of 'lockstep', 'realtime', got "
                       "'fast'"):
        PlantNode(context=ros_context, parameter_overrides=[Parameter('mode', value='fast')])


def test_lockstep_advances_one_period_per_command_and_holds(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, initial_configuration='navigation')
    assert spin_until(executor, lambda: len(ring.states) >= 201, 20.0)
    assert len(ring.statuses) < 50   # /plant/status at 10 Hz while nothing happens
    # /clock advanced by exactly one control period per answered tick.
    assert np.all(np.diff(ring.clock[:200]) == 10_000_000)
    first, last = np.array(ring.states[0].position), np.array(ring.states[200].position)
    assert last == pytest.approx(first, abs=1e-9)   # tau = G holds the pose
    assert first == pytest.approx(robot.configuration('navigation').positions)
    assert ring.statuses[-1].saturation_count == 0
    assert len(ring.states[-1].effort) == robot.dof


def test_lockstep_time_stops_without_the_controller(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, answer=False)
    assert spin_until(executor, lambda: len(ring.states) >= 1, 20.0)
    spin_until(executor, lambda: False, 0.5)
    assert ring.clock == [0]                             # nobody answered: time stopped
    assert {nanoseconds(state.header.stamp) for state in ring.states} == {0}
    ring.send(robot.joint_names, [0.0] * 4)              # the late answer arrives
    assert spin_until(executor, lambda: nanoseconds(ring.states[-1].header.stamp)
                      == 10_000_000 and ring.clock[-1] == 10_000_000, 5.0)


def test_lockstep_sends_the_unanswered_first_tick_again(robot, ros_context):
    """A ring whose links match after the first true state went out (each process
    discovers the others on its own) gets it again, and time goes on; the first tick only:
    a later tick answered late is not sent twice."""
    plant, ring, executor = make_graph(robot, ros_context, deaf_to_first=1)
    assert spin_until(executor, lambda: len(ring.clock) >= 50, 20.0)
    stamps = [nanoseconds(state.header.stamp) for state in ring.states]
    assert stamps[:2] == [0, 0] and len(set(stamps)) == len(stamps) - 1
    assert ring.clock[:3] == [0, 10_000_000, 20_000_000]
    assert plant.rejected_commands == 0


@pytest.mark.parametrize('names, effort, problem', [
    (None, [math.nan, 0.0, 0.0, 0.0], 'NaN'),
    (None, [math.inf, 0.0, 0.0, 0.0], 'inf'),
    (None, [0.0, 0.0, 0.0], 'wrong length'),
    (['azimuth_joint', 'shoulder_joint', 'elbow_joint', 'gripper'], [0.0] * 4, 'unknown name'),
])
def test_bad_commands_are_rejected_and_counted(robot, ros_context, names, effort, problem):
    plant, ring, executor = make_graph(robot, ros_context, answer=False)
    assert spin_until(executor, lambda: len(ring.states) >= 1, 20.0)
    ring.send(robot.joint_names if names is None else names, effort)
    assert spin_until(executor, lambda: plant.rejected_commands == 1, 5.0), problem
    ring.send(robot.joint_names, [0.0] * 4, stamp=ring.states[0].header.stamp)
    assert spin_until(executor, lambda: len(ring.statuses) == 2, 5.0)   # still serving
    assert ring.statuses[-1].rejected_commands == 1


def test_stale_command_is_not_taken_for_this_tick(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, answer=False)
    assert spin_until(executor, lambda: len(ring.states) >= 1, 20.0)
    future = ring.states[0].header.stamp
    future.sec += 5
    ring.send(robot.joint_names, [0.0] * 4, stamp=future)
    assert spin_until(executor, lambda: plant.rejected_commands == 1, 5.0)
    assert len(ring.states) == 1


def test_torque_saturation_is_reported(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, answer=False)
    assert spin_until(executor, lambda: len(ring.states) >= 1, 20.0)
    ring.send(robot.joint_names, [0.0, 500.0, 0.0, 0.0])
    assert spin_until(executor, lambda: len(ring.states) >= 2 and len(ring.statuses) >= 2, 5.0)
    status = ring.statuses[-1]
    assert list(status.saturated) == [False, True, False, False]
    assert status.saturation_count == 1
    assert status.commanded_effort[1] == 500.0
    assert ring.states[-1].effort[1] == pytest.approx(robot.torque_limits[1])


def test_realtime_watchdog_brakes_and_releases(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, mode='realtime', answer=False,
                                       initial_configuration='navigation',
                                       command_timeout=0.05)
    navigation = robot.configuration('navigation').positions
    # Brakes hold the arm until the first command (navigation falls without them).
    assert spin_until(executor, lambda: len(ring.statuses) >= 10, 5.0)
    assert all(status.braking for status in ring.statuses)
    assert np.array(ring.states[-1].position) == pytest.approx(navigation, abs=1e-12)
    ring.answer = True   # commands (tau = G): brakes released
    assert spin_until(executor, lambda: not ring.statuses[-1].braking, 5.0)
    ring.answer = False  # commands stop: the watchdog brakes, never before its timeout
    assert spin_until(executor, lambda: ring.statuses[-1].braking, 5.0)
    first_braking = next(status for status in ring.statuses
                         if status.braking and nanoseconds(status.header.stamp)
                         > ring.last_answered_ns)
    # the last command answered a state stamped last_answered_ns and arrived after it
    assert nanoseconds(first_braking.header.stamp) - ring.last_answered_ns >= 50_000_000
    held = np.array(ring.states[-1].position)
    spin_until(executor, lambda: False, 0.3)
    assert np.array(ring.states[-1].position) == pytest.approx(held, abs=1e-12)


def _run(executor, node, pause_at_ns):
    from kapvik_common.stamps import time_msg
    from kapvik_interfaces.srv import RunSimulation
    from ros_helpers import spin_until_future

    client = node.create_client(RunSimulation, 'plant/run')
    assert spin_until(executor, client.service_is_ready, 10.0)
    response = spin_until_future(executor, client.call_async(RunSimulation.Request(
        pause_at=time_msg(pause_at_ns))))
    node.destroy_client(client)
    return response


def test_lockstep_pauses_at_the_requested_time_and_resumes(robot, ros_context):
    plant, ring, executor = make_graph(robot, ros_context, start_on_request=True)
    spin_until(executor, lambda: False, 0.3)
    assert ring.states == []                          # waits for a start request
    response = _run(executor, ring, 250_000_000)      # 0.25 s: the tick at 0.25 s is the last
    assert response.success and 'pausing at 0.250' in response.message
    assert spin_until(executor, lambda: len(ring.states) == 26, 20.0)
    spin_until(executor, lambda: False, 0.5)
    assert len(ring.states) == 26 and ring.clock[-1] == 250_000_000   # paused
    response = _run(executor, ring, 0)                # run on: the held answer advances
    assert response.now.nanosec == 260_000_000 and response.message == 'running on'
    assert spin_until(executor, lambda: len(ring.states) >= 60, 20.0)
    assert np.all(np.diff(ring.clock[:60]) == 10_000_000)   # no tick lost or repeated
    response = _run(executor, ring, 1)                # a time already past: pause now
    count = len(ring.states)
    spin_until(executor, lambda: False, 0.5)
    assert len(ring.states) <= count + 1


def _request_start(executor, node):
    client = node.create_client(Trigger, 'plant/start')
    assert spin_until(executor, client.service_is_ready, 10.0)
    future = client.call_async(Trigger.Request())
    assert spin_until(executor, future.done, 10.0)
    node.destroy_client(client)
    return future.result()


def test_realtime_start_request_waits_for_the_ring_before_the_first_tick(robot, ros_context):
    """The first tick only once the encoder and the controller are connected: a bag or a
    runner sees the loop answer every state from the first one."""
    overrides = [Parameter('mode', value='realtime'), Parameter('start_on_request', value=True)]
    plant = PlantNode(context=ros_context, parameter_overrides=overrides)
    watcher = Node('start_watcher', context=ros_context)
    states: list[JointState] = []
    watcher.create_subscription(JointState, 'plant/joint_states', states.append, LOOP_QOS)
    executor = events_executor(ros_context)
    executor.add_node(plant)
    executor.add_node(watcher)
    assert _request_start(executor, watcher).success
    spin_until(executor, lambda: False, 0.5)
    assert states == [] and not plant.started       # requested, but no ring to answer
    ring = FakeRing(robot, ros_context)
    executor.add_node(ring)
    assert spin_until(executor, lambda: len(ring.states) >= 5, 20.0)
    first = nanoseconds(ring.states[0].header.stamp)
    assert nanoseconds(states[0].header.stamp) == first   # the ring had the first tick
    assert spin_until(executor, lambda: ring.last_answered_ns >= first, 10.0)
