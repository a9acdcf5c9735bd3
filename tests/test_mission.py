"""The sample-return sortie: payload in the plant, its loads and power on ROS topics."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import events_executor, spin_until, spin_until_future
from sensor_msgs.msg import JointState

from kapvik_common.joint_state_io import joint_state_msg
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant_node import PlantNode
from kapvik_interfaces.msg import JointPower
from kapvik_interfaces.msg import Payload as PayloadMsg
from kapvik_interfaces.srv import SetPayload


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


def make_graph(robot: RobotDescription, ros_context: object, drive: np.ndarray | None = None
               ) -> tuple[PlantNode, HoldingRing, object]:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('initial_configuration', value='sample_transfer')])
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
