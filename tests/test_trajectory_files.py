"""Trajectory files for FollowJointTrajectory goals (kapvik_bringup.trajectory_files):
YAML and CSV read into arrays, units, and the refusals; pure, no ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_bringup.trajectory_files import TrajectoryFileError, read_trajectory_file

NAMES = ['azimuth_joint', 'shoulder_joint', 'elbow_joint', 'wrist_joint']


def test_a_yaml_trajectory_in_degrees_with_its_tolerances(tmp_path):
    path = tmp_path / 'wave.yaml'
    path.write_text(
        'joint_names: [shoulder_joint, azimuth_joint, elbow_joint, wrist_joint]\n'
        'points:\n'
        '  - {time_from_start: 0.0, positions: [90, 0, 0, 0], velocities: [0, 0, 0, 0]}\n'
        '  - {time_from_start: 12.5, positions: [60, 10, 20, -5], velocities: [0, 0, 0, 0]}\n'
        'goal_time_tolerance: 1.5\n'
        'path_tolerance: {shoulder_joint: 1.0}\n')
    trajectory = read_trajectory_file(path, degrees=True)
    assert trajectory.joint_names[0] == 'shoulder_joint' and trajectory.duration == 12.5
    np.testing.assert_allclose(trajectory.goal_in(NAMES),
                               np.radians([10.0, 60.0, 20.0, -5.0]))
    assert trajectory.velocities is not None and trajectory.accelerations is None
    assert trajectory.goal_time_tolerance == 1.5
    assert trajectory.path_tolerance == {'shoulder_joint': pytest.approx(math.radians(1.0))}


def test_the_csv_kapvik_plan_writes_is_read_back(tmp_path):
    path = tmp_path / 'plan.csv'
    header = ['t'] + [f'q_{name}' for name in NAMES] + [f'qd_{name}' for name in NAMES]
    rows = [[0.0, 0, 1.5, 0, 0, 0, 0, 0, 0], [2.0, 0.1, 1.4, 0, 0, 0.05, -0.05, 0, 0]]
    path.write_text('\n'.join(','.join(str(value) for value in row)
                              for row in [header, *rows]) + '\n')
    trajectory = read_trajectory_file(path)
    assert trajectory.joint_names == tuple(NAMES)
    np.testing.assert_array_equal(trajectory.times, [0.0, 2.0])
    np.testing.assert_array_equal(trajectory.positions[1], [0.1, 1.4, 0.0, 0.0])
    assert trajectory.velocities is not None and trajectory.velocities[1, 1] == -0.05


@pytest.mark.parametrize('text, reason', [
    ('points: []\n', 'must not be empty'),
    ('joint_names: [a, b]\npoints:\n  - {time_from_start: 0, positions: [0]}\n', '2 values'),
    ('joint_names: [a]\npoints:\n  - {time_from_start: 1, positions: [0], velocities: [0]}\n'
     '  - {time_from_start: 2, positions: [1]}\n', 'has no velocities'),
    ('joint_names: [a]\npoints:\n  - {time_from_start: 2, positions: [0]}\n'
     '  - {time_from_start: 1, positions: [1]}\n', 'increase'),
    ('joint_names: [a]\npoints:\n  - {time_from_start: 0, positions: [.nan]}\n', 'finite'),
    ('joint_names: [a]\npoints:\n  - {positions: [0]}\n', 'time_from_start'),
])
def test_a_bad_file_is_refused_with_the_reason(tmp_path, text, reason):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(TrajectoryFileError, match=reason):
        read_trajectory_file(path)


def test_only_yaml_and_csv_files_are_trajectories(tmp_path):
    with pytest.raises(TrajectoryFileError, match='no such file'):
        read_trajectory_file(tmp_path / 'none.yaml')
    (tmp_path / 'x.txt').write_text('')
    with pytest.raises(TrajectoryFileError, match='.yaml or a .csv'):
        read_trajectory_file(tmp_path / 'x.txt')
