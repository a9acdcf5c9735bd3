"""The parameters of a node whose model takes gravity from the rover's IMU (the controller
and the planner share them; kapvik_dynamics.attitude_estimator does the estimating). No
rclpy here, so the table loads without ROS."""

from __future__ import annotations

from kapvik_common.parameters import ParameterSpec
from kapvik_dynamics.attitude_estimator import (
    DEFAULT_THRESHOLD_DEG,
    DEFAULT_WINDOW,
    GRAVITY_SOURCES,
)

GRAVITY_PARAMETERS = (
    ParameterSpec('gravity_source', 'string', 'imu',
                  "where the model's gravity comes from: 'imu': the rover's attitude "
                  "levelled from /rover/imu (sensor_msgs/Imu); 'level': the description's "
                  'level deck (on a slope, a model mismatch)', choices=GRAVITY_SOURCES),
    ParameterSpec('imu_window', 'integer', DEFAULT_WINDOW,
                  'IMU readings averaged for the attitude', (1, 100000)),
    ParameterSpec('attitude_threshold_deg', 'double', DEFAULT_THRESHOLD_DEG,
                  'the model is rebuilt when the estimated vertical turns by more than this '
                  "(deg) from the model's", (0.0, 10.0)),
)
