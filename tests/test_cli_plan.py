"""`kapvik plan`: text, JSON and CSV output, and exit code 2 for bad requests."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from kapvik_bringup.cli import main
from kapvik_description import RobotDescription


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(['plan', *argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize('scenario, duration', [
    ('stowage_to_navigation', 110.0),
    ('stowage_to_sample_retrieval', 91.0),
    ('sample_retrieval_to_sample_transfer', 71.0),
])
def test_scenario_json(capsys: pytest.CaptureFixture[str], robot: RobotDescription,
                       scenario: str, duration: float) -> None:
    result = run_json(capsys, '--scenario', scenario)
    route = robot.scenario(scenario)
    assert result['duration'] == duration
    assert result['feasible'] is True
    assert [segment['duration'] for segment in result['segments']] == list(route.segment_times)
    assert len(result['segments'][0]['blend_times']) == robot.dof
    np.testing.assert_allclose([point['positions'] for point in result['via_points']],
                               route.via_points)
    assert [point['time'] for point in result['via_points']] == list(
        np.concatenate(([0.0], np.cumsum(route.segment_times))))
    peaks = result['peaks']
    assert np.all(np.array(peaks['velocity']) <= robot.velocity_limits)
    assert np.all(np.array(peaks['torque']) <= robot.torque_limits)
    np.testing.assert_allclose(
        np.array(peaks['acceleration'])[[1, 2]],
        robot.max_accelerations[[1, 2]] * route.acceleration_scale)


def test_pair_in_degrees_with_default_route(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_json(capsys, 'navigation', 'sample_transfer', '--deg')
    assert result['angle_unit'] == 'deg'
    assert result['route'] == 'navigation_to_sample_transfer'
    assert result['source'].startswith('default route')
    np.testing.assert_allclose(result['via_points'][-1]['positions'], [75.96, -24.76, 54.47, 0])
    assert result['duration'] == sum(segment['duration'] for segment in result['segments'])


def test_scales_change_the_plan(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_json(capsys, '--scenario', 'stowage_to_navigation', '--duration-scale', '2',
                      '--accel-scale', '0.004')
    assert result['duration'] == 220.0
    assert result['acceleration_scale'] == 0.004


def test_text_output_names_everything(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['plan', 'navigation', 'stowage', '--deg']) == 0
    out = capsys.readouterr().out
    for text in ('route navigation_to_stowage', 'via points (deg)', 'tf (s)',
                 'velocity (deg/s)', 'acceleration (deg/s^2)', 'torque (N m)', 'feasible'):
        assert text in out
    assert 'duration 110 s' in out


def test_csv_at_the_control_rate(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
                                 robot: RobotDescription) -> None:
    path = tmp_path / 'plan.csv'
    assert main(['plan', '--scenario', 'stowage_to_navigation', '--csv', str(path)]) == 0
    assert 'wrote 11001 samples' in capsys.readouterr().out
    lines = path.read_text().splitlines()
    header = lines[0].split(',')
    assert header[0] == 't' and len(header) == 1 + 3 * robot.dof
    assert 'qdd_wrist_joint' in header
    table = np.loadtxt(path, delimiter=',', skiprows=1)
    assert table.shape == (11001, 13)
    np.testing.assert_allclose(table[:, 0], np.arange(11001) / 100.0, atol=1e-9)
    np.testing.assert_allclose(table[0, 1:5], robot.configuration('stowage').positions)
    np.testing.assert_allclose(table[-1, 1:5], robot.configuration('navigation').positions)
    assert np.all(table[-1, 5:] == 0.0)


@pytest.mark.parametrize('argv, message', [
    (['stowage', 'nowhere'], "unknown configuration 'nowhere'"),
    (['--scenario', 'nowhere'], "unknown scenario 'nowhere'"),
    (['stowage'], 'give FROM and TO'),
    (['stowage', 'navigation', '--scenario', 'stowage_to_navigation'], 'not both'),
    (['stowage', 'navigation', '--duration-scale', '0.5'], 'shoulder_joint, segment 0'),
    (['stowage', 'navigation', '--duration-scale', 'nan'], 'duration scale'),
    (['stowage', 'navigation', '--accel-scale', '-1'], 'acceleration scale'),
    (['stowage', 'stowage'], 'nothing to plan'),
])
def test_bad_requests_exit_2_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                                           message: str) -> None:
    assert main(['plan', *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_unwritable_csv_exits_2(tmp_path: pathlib.Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'missing' / 'plan.csv'
    assert main(['plan', 'stowage', 'navigation', '--csv', str(path)]) == 2
    assert 'cannot write' in capsys.readouterr().err


# -- the path planner: --from/--to, --to-pose --------------------------------------------------

def test_from_to_named_pair_with_a_route_is_the_described_route(
        capsys: pytest.CaptureFixture[str], robot: RobotDescription) -> None:
    result = run_json(capsys, '--from', 'stowage', '--to', 'navigation')
    assert result['kind'] == 'described'
    np.testing.assert_allclose([point['positions'] for point in result['via_points']],
                               robot.scenario('stowage_to_navigation').via_points)
    assert result['clearance_ok'] is True and result['ompl_runs'] == 0


def test_from_to_joint_vectors_in_degrees(capsys: pytest.CaptureFixture[str],
                                          robot: RobotDescription) -> None:
    result = run_json(capsys, '--from', '0,30,-60,0', '--to', 'sample_transfer', '--deg')
    assert result['kind'] in ('direct', 'planned')
    np.testing.assert_allclose(result['via_points'][0]['positions'], [0, 30, -60, 0])
    np.testing.assert_allclose(result['via_points'][-1]['positions'],
                               np.degrees(robot.configuration('sample_transfer').positions))
    assert result['duration'] == pytest.approx(sum(result['segment_times']))
    assert [point['time'] for point in result['via_points']] == pytest.approx(
        np.concatenate(([0.0], np.cumsum(result['segment_times']))))


def test_to_pose_shows_the_ik_branch_and_ends_at_the_pose(
        capsys: pytest.CaptureFixture[str], robot: RobotDescription) -> None:
    from kapvik_dynamics.kinematics import Kinematics

    result = run_json(capsys, '--from', 'navigation', '--to-pose', '0.5,0.2,0.1,-120', '--deg')
    ik = result['ik']
    assert ik['branch'].startswith('azimuth_') and ik['pitch_free'] is False
    goal = np.radians(result['via_points'][-1]['positions'])
    kinematics = Kinematics(robot)
    np.testing.assert_allclose(kinematics.tool_position(goal), [0.5, 0.2, 0.1], atol=1e-9)
    assert math.degrees(float(kinematics.tool_pitch(goal))) == pytest.approx(-120.0, abs=1e-9)
    np.testing.assert_allclose(ik['positions'], result['via_points'][-1]['positions'])


def test_to_pose_text_with_a_free_pitch(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['plan', '--to-pose', '0.5,0.2,0.1']) == 0
    out = capsys.readouterr().out
    for text in ('IK branch azimuth_', '(free: nearest to the start)', 'stowage -> pose',
                 'via points (rad)', 'segment times (s)', 'clearance OK at 100 Hz',
                 'planning time'):
        assert text in out


@pytest.mark.parametrize('argv, message', [
    (['--from', 'stowage'], 'give --to B or --to-pose'),
    (['--to', 'stowage'], 'give --from A with --to B'),
    (['--from', 'stowage', '--to', 'nowhere'], "'nowhere' is neither a configuration name"),
    (['--from', 'stowage', '--to', '0,0,nan,0'], 'must be finite'),
    (['--from', 'stowage', '--to', '0,0,0'], 'needs 4 values'),
    (['--from', 'stowage', '--to', '0,0,0,0.5'], 'wrist_joint at 28.6479 deg is outside'),
    (['--from', 'stowage', '--to', '0,-1.5707963,1.9198621,0'], 'into the ground'),
    (['--from', 'stowage', '--to-pose', '2,0,0,0'], 'out of reach'),
    (['--from', 'stowage', '--to-pose', '2,0'], 'takes X,Y,Z or X,Y,Z,PITCH'),
    (['--from', 'stowage', '--to', 'navigation', '--to-pose', '0.5,0,0'], 'not both'),
    (['stowage', 'navigation', '--to', 'navigation'], 'instead of FROM TO'),
])
def test_bad_goal_requests_exit_2_with_one_line(capsys: pytest.CaptureFixture[str],
                                                argv: list[str], message: str) -> None:
    assert main(['plan', *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_a_missions_peak_torques_are_those_of_the_timing_it_follows(
        capsys: pytest.CaptureFixture[str], robot: RobotDescription) -> None:
    """Time-optimal drives some joint to (1 - margin) of its limit, the LSPB sortie to a
    fraction of it: each leg's peak torque is of the trajectory the controller follows."""
    def largest_fraction(*flags: str) -> float:
        result = run_json(capsys, '--mission', 'sample_return', *flags)
        return max(max(torque / limit for torque, limit in zip(
            leg['peak_torque_nm'].values(), robot.torque_limits, strict=True))
            for leg in result['legs'])

    fastest = largest_fraction('--timing', 'time_optimal', '--margin', '0.2')
    assert 0.75 <= fastest <= 0.8 + 1e-6
    assert largest_fraction() < 0.2
