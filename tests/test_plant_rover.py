"""plant_node on a slope: the tilted gravity of its dynamics, the rover's IMU, its frames on
/tf_static, the gravity arrow and /plant/set_attitude."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Imu
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker

from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_common.stamps import nanoseconds
from kapvik_description import Attitude, gravity_vector
from kapvik_interfaces.srv import SetAttitude
from ros_helpers import spin_until, spin_until_future
from test_plant_node import make_graph

SLOPE = Attitude.from_degrees(-6.0, 12.0)


class RoverListener(Node):
    """Collects /rover/imu, /tf_static and /rover/gravity."""

    def __init__(self, context):
        super().__init__('rover_listener', context=context)
        self.imu: list[Imu] = []
        self.frames: list[TFMessage] = []
        self.markers: list[Marker] = []
        self.create_subscription(Imu, 'rover/imu', self.imu.append, LOOP_QOS)
        self.create_subscription(TFMessage, 'tf_static', self.frames.append, LATCHED_QOS)
        self.create_subscription(Marker, 'rover/gravity', self.markers.append, LATCHED_QOS)
        self.set_attitude = self.create_client(SetAttitude, 'plant/set_attitude')


def slope_graph(robot, ros_context, attitude=SLOPE, **parameters):
    plant, ring, executor = make_graph(robot, ros_context, initial_configuration='navigation',
                                       rover_roll=attitude.roll, rover_pitch=attitude.pitch,
                                       **parameters)
    listener = RoverListener(ros_context)
    executor.add_node(listener)
    return plant, ring, listener, executor


def forces(messages):
    return np.array([[message.linear_acceleration.x, message.linear_acceleration.y,
                      message.linear_acceleration.z] for message in messages])


def quaternion(message):
    rotation = message.transform.rotation if hasattr(message, 'transform') \
        else message.orientation
    return np.array([rotation.x, rotation.y, rotation.z, rotation.w])


def test_the_plant_dynamics_take_the_slopes_gravity(robot, ros_context):
    plant, ring, listener, executor = slope_graph(robot, ros_context, friction_scale=0.0)
    np.testing.assert_array_equal(plant.plant.dynamics.gravity_vector,
                                  gravity_vector(robot.gravity, SLOPE))
    # the ring answers with the level G(q): on the slope the frictionless arm does not hold
    assert spin_until(executor, lambda: len(ring.states) >= 101, 20.0)
    start = np.array(robot.configuration('navigation').positions)
    assert float(np.max(np.abs(np.array(ring.states[-1].position) - start))) > 1e-4


def test_the_imu_reads_the_slope_at_its_rate_with_its_noise(robot, ros_context):
    plant, ring, listener, executor = slope_graph(robot, ros_context, imu_rate=50.0)
    assert spin_until(executor, lambda: len(listener.imu) >= 300, 60.0)
    states = {nanoseconds(state.header.stamp) for state in ring.states}
    stamps = [nanoseconds(message.header.stamp) for message in listener.imu]
    assert stamps == list(range(0, 20_000_000 * len(stamps), 20_000_000))   # every 2nd tick
    # each with the stamp of a tick's joint state (published after it: the last may be due)
    assert set(stamps[:-1]) <= states
    first = listener.imu[0]
    assert first.header.frame_id == robot.imu.frame
    measured = forces(listener.imu)
    truth = -gravity_vector(robot.gravity, SLOPE)
    stddev = plant.imu.model.accelerometer_stddev
    assert stddev == pytest.approx(robot.imu.accelerometer_noise_density * math.sqrt(25.0))
    np.testing.assert_allclose(measured.mean(axis=0), truth, atol=5.0 * stddev / math.sqrt(300)
                               + 4.0 * robot.imu.accelerometer_bias)
    np.testing.assert_allclose(measured.std(axis=0), stddev, rtol=0.15)
    rates = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                      for m in listener.imu])
    assert float(np.abs(rates).max()) < 5.0 * plant.imu.model.gyro_stddev + 1e-4
    # covariances: the model's, on the diagonals
    np.testing.assert_allclose(np.reshape(first.linear_acceleration_covariance, (3, 3)),
                               np.diag([stddev ** 2] * 3), rtol=1e-12)
    np.testing.assert_allclose(np.reshape(first.angular_velocity_covariance, (3, 3)),
                               np.diag([plant.imu.model.gyro_variance] * 3), rtol=1e-12)
    variances = plant.imu.model.orientation_variances(robot.gravity)
    np.testing.assert_allclose(np.reshape(first.orientation_covariance, (3, 3)),
                               np.diag(variances), rtol=1e-12)
    # the orientation: the attitude the reading's accelerometer levels, yaw 0
    orientations = np.array([quaternion(message) for message in listener.imu])
    np.testing.assert_allclose(orientations.mean(axis=0), SLOPE.quaternion, atol=2e-4)


def test_no_imu_at_rate_zero(robot, ros_context):
    plant, ring, listener, executor = slope_graph(robot, ros_context, imu_rate=0.0)
    assert spin_until(executor, lambda: len(ring.states) >= 50, 20.0)
    assert plant.imu is None and not listener.imu


def test_the_rover_frames_and_the_gravity_arrow_are_latched(robot, ros_context):
    plant, ring, listener, executor = slope_graph(robot, ros_context)
    assert spin_until(executor, lambda: listener.frames and listener.markers, 10.0)
    (world, mount), = [message.transforms for message in listener.frames]
    assert (world.header.frame_id, world.child_frame_id) == ('world', 'base_link')
    np.testing.assert_allclose(quaternion(world), SLOPE.quaternion, atol=1e-15)
    assert (mount.header.frame_id, mount.child_frame_id) == ('base_link', robot.base_frame)
    assert quaternion(mount).tolist() == [0.0, 0.0, 0.0, 1.0]
    arrow = listener.markers[0]
    assert arrow.type == Marker.ARROW and arrow.header.frame_id == robot.base_frame
    start, end = (np.array([point.x, point.y, point.z]) for point in arrow.points)
    direction = (end - start) / np.linalg.norm(end - start)
    np.testing.assert_allclose(direction, gravity_vector(1.0, SLOPE), atol=1e-12)


def test_set_attitude_turns_gravity_imu_and_frames(robot, ros_context):
    plant, ring, listener, executor = slope_graph(robot, ros_context)
    assert spin_until(executor, lambda: listener.set_attitude.service_is_ready()
                      and len(listener.imu) >= 20 and listener.frames, 20.0)
    settled = Attitude.from_degrees(15.0, -5.0)
    response = spin_until_future(executor, listener.set_attitude.call_async(
        SetAttitude.Request(roll=settled.roll, pitch=settled.pitch)))
    assert response.success, response.message
    expected = gravity_vector(robot.gravity, settled)
    np.testing.assert_allclose([response.gravity.x, response.gravity.y, response.gravity.z],
                               expected, rtol=0.0, atol=1e-15)
    np.testing.assert_array_equal(plant.plant.dynamics.gravity_vector, expected)
    assert spin_until(executor, lambda: len(listener.frames) >= 2, 10.0)
    np.testing.assert_allclose(quaternion(listener.frames[-1].transforms[0]),
                               settled.quaternion, atol=1e-15)
    count = len(listener.imu)
    assert spin_until(executor, lambda: len(listener.imu) >= count + 100, 30.0)
    np.testing.assert_allclose(forces(listener.imu[count + 1:]).mean(axis=0), -expected,
                               atol=2e-3)
    # out of the plant's range: refused, nothing changed
    refused = spin_until_future(executor, listener.set_attitude.call_async(
        SetAttitude.Request(roll=2.0, pitch=0.0)))
    assert not refused.success and 'rover_roll' in refused.message
    np.testing.assert_array_equal(plant.plant.dynamics.gravity_vector, expected)
