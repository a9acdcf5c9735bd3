"""The messages of the rover the arm stands on: its IMU, its frames and its gravity arrow.

The plant publishes them (kapvik_dynamics.plant_node); the numbers come from pure modules
(kapvik_encoder_sim.imu_model, kapvik_description.attitude), this module only fills the
ROS messages.

Frames (REP 105): `world` -> the rover's base frame (the `imu` record's frame, base_link),
turned by the rover's attitude (yaw 0, no translation: the rover stands still) -> the arm
base (robot.base_frame, the root of the URDF and of the /tf the recorder derives from the
joint states), bolted to the deck: no offset, no turn, since the description places the deck
and the scene in the arm base's axes.
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, TransformStamped
import numpy as np
import numpy.typing as npt
from sensor_msgs.msg import Imu
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker

from kapvik_description import Attitude, RobotDescription
from kapvik_encoder_sim.imu_model import ImuModel, specific_force_at_rest

WORLD_FRAME = 'world'
DEFAULT_ROVER_FRAME = 'base_link'   # without the description's `imu` record
ARROW_FROM, ARROW_TO = 0.45, 0.2     # m above the arm base along the vertical (drawing only)
ARROW_SHAFT, ARROW_HEAD = 0.012, 0.03   # m, diameters (drawing only)


def rover_frame(robot: RobotDescription) -> str:
    return DEFAULT_ROVER_FRAME if robot.imu is None else robot.imu.frame


def _diagonal(x: float, y: float, z: float) -> npt.NDArray[np.float64]:
    """A 3x3 covariance row by row, as the float64[9] arrays of sensor_msgs/Imu take without
    a conversion (shared by every message: nobody changes a published message)."""
    diagonal = np.diag([x, y, z]).ravel()
    diagonal.flags.writeable = False
    return diagonal


class RoverImu:
    """The IMU's readings as sensor_msgs/Imu, for a rover at rest under a gravity vector."""

    def __init__(self, robot: RobotDescription, model: ImuModel, gravity_vector: Any) -> None:
        self.model = model
        self.frame = rover_frame(robot)
        self.specific_force = specific_force_at_rest(gravity_vector)
        gravity = float(np.linalg.norm(self.specific_force))
        self._orientation_covariance = _diagonal(*model.orientation_variances(gravity))
        self._angular_velocity_covariance = _diagonal(*[model.gyro_variance] * 3)
        self._linear_acceleration_covariance = _diagonal(*[model.accelerometer_variance] * 3)

    def set_gravity(self, gravity_vector: Any) -> None:
        """The rover settled: its accelerometer reads this gravity from now on (m/s^2)."""
        self.specific_force = specific_force_at_rest(gravity_vector)

    def message(self, stamp: TimeMsg) -> Imu:
        """One reading, stamped."""
        reading = self.model.measure(self.specific_force)
        message = Imu()
        message.header.stamp = stamp
        message.header.frame_id = self.frame
        orientation = message.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = reading.attitude.quaternion
        rate, force = message.angular_velocity, message.linear_acceleration
        rate.x, rate.y, rate.z = (float(value) for value in reading.angular_velocity)
        force.x, force.y, force.z = (float(value) for value in reading.specific_force)
        message.orientation_covariance = self._orientation_covariance
        message.angular_velocity_covariance = self._angular_velocity_covariance
        message.linear_acceleration_covariance = self._linear_acceleration_covariance
        return message


def rover_frames(robot: RobotDescription, attitude: Attitude, stamp: TimeMsg) -> TFMessage:
    """world -> rover base (the attitude) -> arm base (fixed), for /tf_static."""
    world = TransformStamped()
    world.header.stamp = stamp
    world.header.frame_id = WORLD_FRAME
    world.child_frame_id = rover_frame(robot)
    rotation = world.transform.rotation
    rotation.x, rotation.y, rotation.z, rotation.w = attitude.quaternion
    mount = TransformStamped()
    mount.header.stamp = stamp
    mount.header.frame_id = rover_frame(robot)
    mount.child_frame_id = robot.base_frame
    mount.transform.rotation.w = 1.0
    return TFMessage(transforms=[world, mount])


def gravity_marker(robot: RobotDescription, attitude: Attitude, stamp: TimeMsg) -> Marker:
    """An arrow along gravity above the arm base, in the arm base's frame (its direction is
    robot.with_attitude(attitude).gravity_vector), for the live 3D view."""
    up = attitude.up
    marker = Marker(ns='gravity', id=0, type=Marker.ARROW, action=Marker.ADD,
                    frame_locked=True)
    marker.header.stamp = stamp
    marker.header.frame_id = robot.base_frame
    marker.points = [Point(x=float(up[0] * height), y=float(up[1] * height),
                           z=float(up[2] * height)) for height in (ARROW_FROM, ARROW_TO)]
    marker.scale.x, marker.scale.y, marker.scale.z = ARROW_SHAFT, ARROW_HEAD, 0.0
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.55, 0.2, 0.75, 1.0
    marker.pose.orientation.w = 1.0
    return marker
