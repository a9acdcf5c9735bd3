"""The controller's and the planner's gravity from the rover's IMU (gravity_source 'imu'),
or the description's level deck ('level'): in-process nodes fed by a stand-in IMU."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_controller.controller_node import ControllerNode
from kapvik_description import LEVEL, Attitude, gravity_vector
from kapvik_dynamics.attitude_estimator import FIRST_CHANGE_AFTER
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_encoder_sim.imu_model import ImuModel, specific_force_at_rest
from kapvik_interfaces.msg import Payload as PayloadMsg
from kapvik_planner.planner_node import PlannerNode
from ros_helpers import events_executor, spin_until

SLOPE = Attitude.from_degrees(7.0, -9.0)


class FakeImu(Node):
    """Publishes the described IMU's readings of a rover at rest on a slope."""

    def __init__(self, robot, context):
        super().__init__('fake_imu', context=context)
        self.robot = robot
        self.model = ImuModel(robot.imu, 100.0, seed=2)
        self.publisher = self.create_publisher(Imu, 'rover/imu', LOOP_QOS)
        self.payload = self.create_publisher(PayloadMsg, 'plant/payload', LATCHED_QOS)

    def feed(self, executor, estimator, attitude: Attitude, count: int) -> None:
        """count readings, each taken by the estimator before the next (a burst would
        overflow the subscription's depth)."""
        truth = specific_force_at_rest(gravity_vector(self.robot.gravity, attitude))
        for _ in range(count):
            reading = self.model.measure(truth)
            message = Imu()
            force = message.linear_acceleration
            force.x, force.y, force.z = (float(value) for value in reading.specific_force)
            expected = estimator.readings + 1
            self.publisher.publish(message)
            assert spin_until(executor, lambda wanted=expected: estimator.readings >= wanted,
                              10.0)


def graph(robot, ros_context, node_class, **parameters):
    node = node_class(context=ros_context, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])
    imu = FakeImu(robot, ros_context)
    executor = events_executor(ros_context)
    executor.add_node(node)
    executor.add_node(imu)
    assert spin_until(executor, lambda: imu.publisher.get_subscription_count() > 0
                      or parameters.get('gravity_source') == 'level', 10.0)
    return node, imu, executor


def test_the_controller_model_follows_the_imus_slope(robot, ros_context):
    node, imu, executor = graph(robot, ros_context, ControllerNode)
    level_dynamics = node.controller.dynamics
    assert node.controller.dynamics.gravity_vector.tolist() == [0.0, 0.0, -robot.gravity]
    imu.feed(executor, node.attitude, SLOPE, FIRST_CHANGE_AFTER - 1)
    assert node.controller.dynamics is level_dynamics   # too few readings to change it yet
    imu.feed(executor, node.attitude, SLOPE, 60)
    model = node.controller.dynamics.gravity_vector
    # the slope, within the noise of the mean of the first readings
    np.testing.assert_allclose(model, gravity_vector(robot.gravity, SLOPE), atol=2e-3)
    assert node.attitude.model.angle_to(SLOPE) < math.radians(0.05)
    assert node.model_robot.attitude is node.attitude.model


def test_the_controller_keeps_its_payload_when_the_slope_changes(robot, ros_context):
    node, imu, executor = graph(robot, ros_context, ControllerNode, payload_feedforward=True)
    sample = robot.sample.payload()
    message = PayloadMsg(attached=True, name=sample.name, mass=sample.mass,
                         center_of_mass=list(sample.center_of_mass),
                         inertia_diagonal=list(sample.inertia_diagonal))
    imu.payload.publish(message)
    assert spin_until(executor, lambda: node.model_payload is not None, 10.0)
    imu.feed(executor, node.attitude, SLOPE, 30)
    assert not node.model_robot.attitude.level
    q = np.array(robot.configuration('sample_transfer').positions)
    expected = node.model_robot.with_payload(sample)
    np.testing.assert_allclose(node.controller.dynamics.gravity_torque(q),
                               ArmDynamics(expected).gravity_torque(q), rtol=1e-12)


def test_a_level_controller_ignores_the_imu(robot, ros_context):
    node, imu, executor = graph(robot, ros_context, ControllerNode, gravity_source='level')
    assert imu.publisher.get_subscription_count() == 0
    assert not hasattr(node, 'attitude')
    assert node.model_robot.attitude is LEVEL


@pytest.mark.parametrize('threshold_deg, changes', [(0.1, True), (10.0, False)])
def test_the_planner_torque_model_follows_the_imu_past_its_threshold(
        robot, ros_context, threshold_deg, changes):
    """A 5 deg slope: past a 0.1 deg threshold, within a 10 deg one."""
    slope = Attitude.from_degrees(3.0, 4.0)
    node, imu, executor = graph(robot, ros_context, PlannerNode,
                                attitude_threshold_deg=threshold_deg)
    before = node._torque_model
    imu.feed(executor, node._attitude_estimator, slope, 40)
    assert (node._torque_model is not before) is changes
    if changes:   # the model of the tilted arm
        assert node.attitude.angle_to(slope) < math.radians(0.05)
        assert node._torque_model.robot.attitude is node.attitude
    else:
        assert node.attitude is LEVEL
