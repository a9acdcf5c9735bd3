"""kapvik_common.trajectory_io: JointTrajectory as arrays, to and from CDR without rclpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from kapvik_common.trajectory_io import (  # noqa: E402
    TrajectoryArrays, parse_trajectory, read_trajectory, serialize_trajectory, times_ns,
    trajectory_arrays, trajectory_message)

NAMES = ('azimuth_joint', 'shoulder_joint', 'elbow_joint', 'wrist_joint')


def arrays(count: int, names=NAMES, frame_id: str = '', stamp_ns: int = 12_345_678_901
           ) -> TrajectoryArrays:
    rng = np.random.default_rng(count)
    dof = len(names)
    return TrajectoryArrays(stamp_ns, frame_id, tuple(names),
                            times_ns(np.arange(count) * 0.01 + 1e-10), rng.normal(size=(count, dof)),
                            rng.normal(size=(count, dof)), rng.normal(size=(count, dof)))


def same(left: TrajectoryArrays, right: TrajectoryArrays) -> bool:
    return (left.stamp_ns == right.stamp_ns and left.frame_id == right.frame_id
            and left.joint_names == right.joint_names
            and all(np.array_equal(getattr(left, field), getattr(right, field))
                    for field in ('times_ns', 'positions', 'velocities', 'accelerations')))


# frame_id lengths 0-3 and 9 and joint counts 1, 3, 4 put the points at either 8-byte phase
FORMS = [(count, names, frame) for count in (1, 2, 3, 11)
         for names in (NAMES, NAMES[:3], ('x',)) for frame in ('', 'a', 'ab', 'abc', 'base_link')]


@pytest.mark.parametrize('count, names, frame', FORMS)
def test_our_bytes_are_what_rclpy_reads_and_we_read_rclpys(count, names, frame):
    expected = arrays(count, names, frame)
    msg = deserialize_message(serialize_trajectory(expected), JointTrajectory)
    assert msg == trajectory_message(expected)
    assert same(trajectory_arrays(msg), expected)
    parsed = parse_trajectory(bytes(serialize_message(msg)))
    assert parsed is not None and same(parsed, expected)


def test_times_round_like_the_message_builders_did():
    seconds = np.arange(11001) * 0.01
    assert times_ns(seconds).tolist() == [int(round(value * 1e9)) for value in seconds]
    received = trajectory_arrays(trajectory_message(arrays(5)))
    assert received.times.tolist() == [
        point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        for point in trajectory_message(arrays(5)).points]


def _message(points) -> JointTrajectory:
    return JointTrajectory(joint_names=list(NAMES), points=points)


def _point(*, effort=(), velocities=(0.0,) * 4, sec=0):
    return JointTrajectoryPoint(positions=[0.1] * 4, velocities=list(velocities),
                                accelerations=[0.0] * 4, effort=list(effort),
                                time_from_start=Duration(sec=sec))


def test_other_forms_take_the_general_path_with_the_same_result():
    with_effort = _message([_point(sec=0), _point(effort=[1.0] * 4, sec=1)])
    data = bytes(serialize_message(with_effort))
    assert parse_trajectory(data) is None
    assert same(read_trajectory(data), trajectory_arrays(with_effort))
    assert parse_trajectory(bytes(serialize_message(_message([])))) is None   # no points
    assert read_trajectory(bytes(serialize_message(_message([])))).times_ns.size == 0


def test_a_point_without_values_is_named():
    data = bytes(serialize_message(_message([_point(), _point(velocities=[])])))
    assert parse_trajectory(data) is None
    with pytest.raises(ValueError, match='point 1 has 0 velocities for 4 joints'):
        read_trajectory(data)


@pytest.mark.parametrize('damage', [
    lambda data: data[:len(data) // 2],           # truncated
    lambda data: b'\x00\x01\x00\x00' + b'\xff' * 40,  # counts far beyond the bytes
    lambda data: b'junk',
])
def test_malformed_bytes_are_a_value_error(damage):
    data = damage(serialize_trajectory(arrays(20)))
    assert parse_trajectory(data) is None
    with pytest.raises(ValueError, match='malformed JointTrajectory'):
        read_trajectory(data)


def test_non_finite_values_pass_through_for_the_consumer_to_judge():
    values = arrays(3)
    values.positions[1, 2] = math.nan
    parsed = parse_trajectory(serialize_trajectory(values))
    assert parsed is not None and math.isnan(parsed.positions[1, 2])
