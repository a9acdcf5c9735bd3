"""kapvik_common.trajectory_io: JointTrajectory messages <-> arrays, optional fields."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from kapvik_common.trajectory_io import (  # noqa: E402
    TrajectoryArrays,
    times_ns,
    trajectory_arrays,
    trajectory_message,
)

NAMES = ('azimuth_joint', 'shoulder_joint', 'elbow_joint', 'wrist_joint')
FIELDS = ('times_ns', 'positions', 'velocities', 'accelerations')


def arrays(count: int, *, velocities: bool = True, accelerations: bool = True,
           names: tuple[str, ...] = NAMES) -> TrajectoryArrays:
    rng = np.random.default_rng(count)
    shape = (count, len(names))
    return TrajectoryArrays(
        12_345_678_901, 'base_link', names, times_ns(np.arange(count) * 0.37 + 1e-10),
        rng.normal(size=shape), rng.normal(size=shape) if velocities else None,
        rng.normal(size=shape) if accelerations else None)


def same(left: TrajectoryArrays, right: TrajectoryArrays) -> bool:
    def equal(a: np.ndarray | None, b: np.ndarray | None) -> bool:
        return (a is None) == (b is None) and (a is None or np.array_equal(a, b))
    return (left.stamp_ns == right.stamp_ns and left.frame_id == right.frame_id
            and left.joint_names == right.joint_names
            and all(equal(getattr(left, field), getattr(right, field)) for field in FIELDS))


@pytest.mark.parametrize('velocities, accelerations', [(False, False), (True, False),
                                                       (True, True)])
@pytest.mark.parametrize('count', [0, 1, 12])
def test_arrays_survive_the_message_and_its_cdr(count, velocities, accelerations):
    expected = arrays(count, velocities=velocities, accelerations=accelerations)
    msg = trajectory_message(expected)
    assert len(msg.points) == count
    if count:
        assert len(msg.points[0].velocities) == (4 if velocities else 0)
        assert len(msg.points[0].accelerations) == (4 if accelerations else 0)
    wire = deserialize_message(serialize_message(msg), JointTrajectory)
    received = trajectory_arrays(wire)
    if count == 0:   # no point gives a field: every optional field is absent
        assert received.positions.shape == (0, 4) and received.velocities is None
        assert received.accelerations is None
        return
    assert same(received, expected)


def test_times_round_like_the_message_builders_did():
    seconds = np.arange(11001) * 0.01
    assert times_ns(seconds).tolist() == [int(round(value * 1e9)) for value in seconds]
    msg = trajectory_message(arrays(5))
    assert trajectory_arrays(msg).times.tolist() == [
        point.time_from_start.sec + point.time_from_start.nanosec * 1e-9 for point in msg.points]


def _point(*, positions=(0.1,) * 4, velocities=(0.0,) * 4, accelerations=(), sec=0):
    return JointTrajectoryPoint(positions=list(positions), velocities=list(velocities),
                                accelerations=list(accelerations),
                                time_from_start=Duration(sec=sec))


@pytest.mark.parametrize('points, message', [
    ([_point(), _point(velocities=[], sec=1)], 'point 1 has 0 velocities for 4 joints'),
    ([_point(velocities=[]), _point(sec=1)], 'point 0 has 0 velocities for 4 joints'),
    ([_point(), _point(positions=[0.0] * 3, sec=1)], 'point 1 has 3 positions for 4 joints'),
    ([_point(accelerations=[0.0] * 5)], 'point 0 has 5 accelerations for 4 joints'),
    ([_point(positions=[])], 'point 0 has 0 positions for 4 joints'),
])
def test_a_field_given_in_some_points_only_is_named(points, message):
    with pytest.raises(ValueError, match=message):
        trajectory_arrays(JointTrajectory(joint_names=list(NAMES), points=points))


def test_effort_is_ignored_and_non_finite_values_pass_through_for_the_consumer():
    point = _point()
    point.effort = [1.0] * 4
    point.positions[2] = float('nan')
    received = trajectory_arrays(JointTrajectory(joint_names=list(NAMES), points=[point]))
    assert np.isnan(received.positions[0, 2]) and received.accelerations is None
