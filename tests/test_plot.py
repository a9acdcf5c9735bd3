"""plot and `kapvik plot` / `kapvik bag info`: the report's figure set from a bag alone."""

from __future__ import annotations

import json
import math
import pathlib
import struct
from typing import Any

import numpy as np
import pytest

from bag_helpers import VOLATILE, serialize, stamp, typestore, write_synthetic_bag
from kapvik_bringup import cli
from kapvik_recording import plot
from kapvik_recording.bag_writer import BagWriter

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def png_size(path: pathlib.Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    return struct.unpack('>II', data[16:24])


def test_plot_bag_writes_the_figure_set(tmp_path: pathlib.Path, robot: Any) -> None:
    bag = tmp_path / 'stowage_to_navigation'
    write_synthetic_bag(bag, robot, ticks=60)
    written = plot.plot_bag(bag, tmp_path / 'plots', robot)
    names = [path.name for path in written]
    assert names == ['stowage_to_navigation_tracking_error.png',
                     'stowage_to_navigation_shoulder_joint.png',
                     'stowage_to_navigation_elbow_joint.png',
                     'stowage_to_navigation_torque.png']
    for path in written:
        width, height = png_size(path)
        assert width >= 1000 and height >= 400 and path.stat().st_size > 20_000


def test_run_data_from_the_bag(tmp_path: pathlib.Path, robot: Any) -> None:
    bag = tmp_path / 'run'
    write_synthetic_bag(bag, robot, ticks=60)
    run = plot.load_run(bag, robot)
    assert run.moving_joints() == [1, 2]
    assert run.reference_position is not None and run.true_position is not None
    np.testing.assert_allclose(run.reference_position.time, np.arange(60) * 0.01, atol=1e-12)
    # The synthetic run's true error is 2e-4 sin(3 t) on every joint.
    error = run.reference_position.values - run.true_position.values
    np.testing.assert_allclose(error[:, 1], 2e-4 * np.sin(3.0 * run.true_position.time),
                               atol=1e-12)
    assert run.saturated is not None
    saturated_elbow = run.saturated.values[:, 2] > 0.5
    assert 5 <= saturated_elbow.sum() <= 11 and not run.saturated.values[:, 1].any()
    assert run.torque_command is not None and run.true_effort is not None
    assert np.max(run.true_effort.values[:, 2]) == pytest.approx(robot.torque_limits[2])


def test_a_window_reads_that_span_of_the_run_on_its_time_axis(tmp_path: pathlib.Path,
                                                              robot: Any) -> None:
    bag = tmp_path / 'run'
    write_synthetic_bag(bag, robot, ticks=60)
    whole = plot.load_run(bag, robot)
    part = plot.load_run(bag, robot, window=(0.2, 0.4))
    assert part.origin == whole.origin and part.window == (0.2, 0.4)
    for name in ('reference_position', 'true_position', 'measured_position', 'saturated'):
        every, within = getattr(whole, name), getattr(part, name)
        rows = (every.time >= 0.2 - 1e-9) & (every.time <= 0.4 + 1e-9)
        assert rows.sum() == 21, name
        np.testing.assert_array_equal(within.time, every.time[rows])
        np.testing.assert_array_equal(within.values, every.values[rows])
    assert plot.load_run(bag, robot, window=(0.3, math.inf)).true_position.time[0] == \
        pytest.approx(0.3)


def test_reference_from_the_planned_trajectory(tmp_path: pathlib.Path, robot: Any) -> None:
    """Without /controller/state the desired curves come from /planned_trajectory, followed
    at the control rate as the controller follows it: two knots with positions and
    velocities give the straight line between them at every tick."""
    store = typestore()
    types = store.types
    bag = tmp_path / 'planned.mcap'
    names = list(robot.joint_names)
    duration = types['builtin_interfaces/msg/Duration']
    points = [types['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.array([0.0, 0.1 * k, 0.0, 0.0]), velocities=np.array([0.0, 10.0, 0, 0]),
        accelerations=np.array([], dtype=float), effort=np.array([], dtype=float),
        time_from_start=duration(sec=0, nanosec=k * 10_000_000)) for k in (0, 19)]
    with BagWriter(bag) as writer:
        writer.add_topic('/planned_trajectory', 'trajectory_msgs/msg/JointTrajectory', [VOLATILE])
        writer.add_topic('/plant/joint_states', 'sensor_msgs/msg/JointState', [VOLATILE])
        writer.write('/planned_trajectory', serialize(store, types[
            'trajectory_msgs/msg/JointTrajectory'](header=stamp(store, 2_000_000_000),
                                                   joint_names=names, points=points)), 10)
        for k in range(20):
            writer.write('/plant/joint_states', serialize(store, types[
                'sensor_msgs/msg/JointState'](header=stamp(store, 2_000_000_000 + k * 10_000_000),
                                              name=names, position=np.array([0, 0.1 * k, 0, 0]),
                                              velocity=np.zeros(4), effort=np.zeros(4))), 20 + k)
    run = plot.load_run(bag, robot)
    assert run.moving_joints() == [1] and run.torque_command is None
    np.testing.assert_allclose(run.reference_position.values[:, 1], 0.1 * np.arange(20))
    np.testing.assert_allclose(run.reference_velocity.values[:, 1], 10.0)
    np.testing.assert_allclose(run.reference_acceleration.values[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(run.reference_position.time, run.true_position.time)
    names = [path.name for path in plot.plot_bag(bag, tmp_path / 'out', robot)]
    assert names == ['planned_tracking_error.png', 'planned_shoulder_joint.png',
                     'planned_torque.png']


def test_cli_bag_info_and_plot_of_a_folder_of_bags(tmp_path: pathlib.Path, robot: Any,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    bags = tmp_path / 'bags'
    first = write_synthetic_bag(bags / 'first', robot, ticks=20)
    write_synthetic_bag(bags / 'second', robot, ticks=30)

    assert cli.main(['bag', 'info', str(bags / 'first'), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert {topic['name']: topic['count'] for topic in info['topics']} == first
    assert info['complete'] and info['compression'] == ['zstd']
    assert math.isclose(info['duration'], (info['end_ns'] - info['start_ns']) * 1e-9)

    assert cli.main(['bag', 'info', str(bags / 'second')]) == 0
    text = capsys.readouterr().out
    assert 'Topic: /controller/state' in text and '| Count: 30 |' in text
    assert 'Storage id:        mcap' in text

    assert cli.main(['plot', str(bags), '--out', str(tmp_path / 'plots')]) == 0
    printed = capsys.readouterr().out.split()
    assert len(printed) == 8 and all(pathlib.Path(path).is_file() for path in printed)
    assert {pathlib.Path(path).name.split('_')[0] for path in printed} == {'first', 'second'}

    window = ['--from', '0.05', '--to', '0.15']
    assert cli.main(['plot', str(bags / 'second'), '--out', str(tmp_path / 'part'),
                     *window]) == 0
    assert len(capsys.readouterr().out.split()) == 4
    for flags, message in ((['--from', '0.2', '--to', '0.1'], '--from must be less than --to'),
                           (['--from', '5'], 'nothing to plot between 5 s and inf s')):
        assert cli.main(['plot', str(bags / 'second'), '--out', str(tmp_path / 'none'),
                         *flags]) == 2
        assert message in capsys.readouterr().err


def test_cli_errors_are_one_line(tmp_path: pathlib.Path, robot: Any,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(['bag', 'info', str(tmp_path / 'nothing')]) == 2
    assert 'no bag at' in capsys.readouterr().err
    empty = tmp_path / 'empty.mcap'
    with BagWriter(empty) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
    assert cli.main(['plot', str(empty), '--out', str(tmp_path / 'plots')]) == 2
    error = capsys.readouterr().err
    assert 'nothing to plot' in error and len(error.strip().splitlines()) == 1
