"""`kapvik fk`, `kapvik ik`, `kapvik jacobian`: output, units, JSON keys and errors."""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from kapvik_bringup.cli import main
from kapvik_dynamics.kinematics import Kinematics

NAVIGATION_DEG = ['0', '40.37', '-83.58', '0']


def rotation_from_rpy(rpy):
    """URDF's fixed-axis roll, pitch, yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    roll = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return yaw @ pitch @ roll


def run_json(capsys, *argv: str) -> dict:
    assert main([*argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_fk_json_gives_the_navigation_target_and_every_frame(capsys, robot):
    result = run_json(capsys, 'fk', '--deg', *NAVIGATION_DEG)
    assert np.abs(np.array(result['position']) - [-0.6, 0.0, 0.0]).max() < 1e-3
    assert result['pitch'] == pytest.approx(40.37 - 83.58 + 270.0 - 360.0)
    assert [frame['name'] for frame in result['frames']] == [
        'azimuth_link', 'upper_arm_link', 'forearm_link', 'scoop_link', 'tool0']
    poses = Kinematics(robot).frame_poses(np.radians([float(value) for value in NAVIGATION_DEG]))
    for frame, pose in zip(result['frames'], poses, strict=True):
        np.testing.assert_allclose(frame['matrix'], pose, atol=1e-12)
        assert frame['position'] == pytest.approx(pose[:3, 3].tolist(), abs=1e-12)
        np.testing.assert_allclose(rotation_from_rpy(np.radians(frame['rpy'])), pose[:3, :3],
                                   atol=1e-9)
    # the tool's rpy, in URDF's convention, is the rotation of its FK pose
    np.testing.assert_allclose(rotation_from_rpy(np.radians(result['rpy'])), poses[-1][:3, :3],
                               atol=1e-9)
    assert result['angle_unit'] == 'deg'


def test_fk_radians_and_degrees_agree(capsys):
    in_degrees = run_json(capsys, 'fk', '--deg', '10', '20', '30', '-40')
    in_radians = run_json(capsys, 'fk', *[str(math.radians(value)) for value in (10, 20, 30, -40)])
    assert in_radians['position'] == pytest.approx(in_degrees['position'], abs=1e-12)
    assert in_radians['rpy'] == pytest.approx(np.radians(in_degrees['rpy']).tolist())
    assert in_radians['pitch'] == pytest.approx(math.radians(in_degrees['pitch']))


def test_fk_text_output(capsys):
    assert main(['fk', '--deg', '0', '90', '0', '0']) == 0
    out = capsys.readouterr().out
    assert 'tool0 position (m): [0.02, 0, ' in out
    assert 'singular: elbow_folded' in out
    assert 'upper_arm_link' in out


def test_ik_json_lists_the_report_solution_first_for_its_seed(capsys, robot):
    q = np.array(robot.configuration('sample_retrieval').positions)
    pitch = math.degrees(Kinematics(robot).tool_pitch(q))
    result = run_json(capsys, 'ik', '--deg', '0.6', '0', '-0.31', str(pitch),
                      '--seed', *[str(value) for value in np.degrees(q)])
    assert [solution['branch'] for solution in result['solutions']] == [
        'azimuth_forward/elbow_up']
    best = result['solutions'][0]
    assert best['within_limits'] is True
    assert best['q'] == pytest.approx([0.0, -74.81, 97.22, 0.0], abs=0.05)
    assert best['distance'] < 0.05
    everything = run_json(capsys, 'ik', '--deg', '0.6', '0', '-0.31', str(pitch), '--all')
    assert len(everything['solutions']) == 4
    assert [solution['within_limits'] for solution in everything['solutions']].count(True) == 1
    assert set(everything['solutions'][0]) == {'q', 'branch', 'within_limits', 'distance'}


def test_ik_text_output_in_radians(capsys):
    assert main(['ik', '0.5', '0.1', '0.2', '-0.5', '--all']) == 0
    out = capsys.readouterr().out
    assert out.startswith('4 solution(s) for position [0.5, 0.1, 0.2] m, pitch -0.5 rad')
    assert 'azimuth_forward/elbow_up' in out and 'OUTSIDE the limits' in out


def test_jacobian_json(capsys, robot):
    q = [0.1, 0.2, 0.3, 0.4]
    result = run_json(capsys, 'jacobian', *map(str, q))
    kinematics = Kinematics(robot)
    np.testing.assert_allclose(result['J'], kinematics.jacobian(np.array(q)), atol=1e-15)
    assert np.shape(result['J']) == (6, 4) and np.shape(result['J_reduced']) == (4, 4)
    assert result['det'] == pytest.approx(np.linalg.det(kinematics.reduced_jacobian(np.array(q))))
    assert result['manipulability'] == pytest.approx(abs(result['det']))
    assert result['frame'] == 'base' and result['singularities'] == []
    in_tool = run_json(capsys, 'jacobian', *map(str, q), '--frame', 'tool')
    np.testing.assert_allclose(in_tool['J'], kinematics.jacobian(np.array(q), 'tool'),
                               atol=1e-15)
    assert in_tool['J_reduced'] == result['J_reduced']


def test_jacobian_text_names_the_singularity(capsys):
    assert main(['jacobian', '--deg', '0', '90', '0', '0']) == 0
    assert 'singular: elbow_folded' in capsys.readouterr().out


@pytest.mark.parametrize('argv, message', [
    (['fk', '0', '0', '0'], 'q needs 4 values, got 3'),
    (['fk', '0', '0', 'nan', '0'], 'q[2] must be finite'),
    (['fk', '0', 'x', '0', '0'], "q[1] is not a number: 'x'"),
    (['jacobian', '0', '0', '0', 'inf'], 'q[3] must be finite'),
    (['ik', '3', '0', '0', '0'], 'out of reach'),
    (['ik', '0', '0', '0.5', '0'], 'on the azimuth axis'),
    (['ik', '0.01', '0', '0', '0'], 'inside the inner workspace boundary'),
    (['ik', '0.6', '0', '-0.31', '1'], 'reachable only outside the joint limits'),
    (['ik', '0.5', '0', '0', 'nan'], 'pitch[0] must be finite'),
    (['ik', '0.5', '0', '0', '0', '--seed', '0', '0', 'inf', '0'], 'seed[2] must be finite'),
    (['fk', '0', '0', '0', '0', '--description', '/nonexistent.yaml'],
     'description file not found'),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert captured.err.count('\n') == 1 and message in captured.err
    assert captured.err.startswith(f'kapvik {argv[0]}: error: ')


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as raised:
        main(['jacobian', '0', '0', '0', '0', '--frame', 'world'])
    assert raised.value.code == 2
    assert capsys.readouterr().err.count('\n') == 1


def test_installed_entry_point():
    kapvik = pathlib.Path(sys.executable).parent / 'kapvik'
    completed = subprocess.run([str(kapvik), 'fk', '--deg', '--json', *NAVIGATION_DEG],
                               capture_output=True, text=True, timeout=60, check=False)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout)['position'] == pytest.approx([-0.6, 0, 0], abs=1e-3)
    failed = subprocess.run([str(kapvik), 'ik', '5', '0', '0', '0'],
                            capture_output=True, text=True, timeout=60, check=False)
    assert failed.returncode == 2
    assert failed.stderr.startswith('kapvik ik: error: ') and failed.stderr.count('\n') == 1
