"""`kapvik dynamics`: JSON keys, SI output, the tau convention, units and errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kapvik_bringup.cli import main
from kapvik_description import Attitude, gravity_vector
from kapvik_dynamics.dynamics import ArmDynamics

STATE_DEG = {'--q': ['0', '40.37', '-83.58', '0'], '--qd': ['1', '-2', '3', '0.5'],
             '--qdd': ['0.1', '0.1', '-0.1', '0.1']}


def arguments(state: dict[str, list[str]]) -> list[str]:
    return [item for flag, values in state.items() for item in (flag, *values)]


def run_json(capsys, *argv: str) -> dict:
    assert main(['dynamics', *argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_json_terms_follow_the_convention(capsys, robot) -> None:
    result = run_json(capsys, '--deg', *arguments(STATE_DEG))
    assert {'M', 'C', 'c_qd', 'G', 'F', 'tau'} <= set(result)
    q, qd, qdd = (np.radians([float(value) for value in STATE_DEG[flag]])
                  for flag in ('--q', '--qd', '--qdd'))
    mass, coriolis = np.array(result['M']), np.array(result['C'])
    assert mass.shape == coriolis.shape == (4, 4)
    np.testing.assert_allclose(coriolis @ qd, result['c_qd'], rtol=1e-12, atol=1e-15)
    total = mass @ qdd + np.array(result['c_qd']) + result['G'] + np.array(result['F'])
    np.testing.assert_allclose(result['tau'], total, rtol=1e-12, atol=1e-12)
    dynamics = ArmDynamics(robot)
    np.testing.assert_allclose(result['tau'], dynamics.inverse_dynamics(q, qd, qdd), rtol=1e-12)
    np.testing.assert_allclose(result['G'], dynamics.gravity_torque(q), rtol=1e-12)
    assert result['F'] == pytest.approx([1.26, -4.2, 0.795, 1.005])
    assert result['convention'] == 'tau = M qdd + C qd + G + F'
    assert result['q'] == pytest.approx([float(value) for value in STATE_DEG['--q']])


def test_radians_and_degrees_agree(capsys) -> None:
    in_degrees = run_json(capsys, '--deg', *arguments(STATE_DEG))
    in_radians = run_json(capsys, *arguments({
        flag: [repr(math.radians(float(value))) for value in values]
        for flag, values in STATE_DEG.items()}))
    for key in ('M', 'C', 'c_qd', 'G', 'F', 'tau'):
        np.testing.assert_allclose(in_radians[key], in_degrees[key], rtol=1e-12, atol=1e-15)


def test_velocity_and_acceleration_default_to_zero(capsys, robot) -> None:
    result = run_json(capsys, '--q', '0', '0.5', '-1', '0')
    assert result['tau'] == pytest.approx(result['G'], abs=1e-15)
    assert result['F'] == [0.0, 0.0, 0.0, 0.0]
    assert np.array(result['M']) == pytest.approx(
        ArmDynamics(robot).mass_matrix([0.0, 0.5, -1.0, 0.0]))


def test_gravity_option(capsys) -> None:
    mars = run_json(capsys, '--q', '0', '0.5', '-1', '0')
    earth = run_json(capsys, '--q', '0', '0.5', '-1', '0', '--gravity', '9.81')
    np.testing.assert_allclose(earth['G'], np.array(mars['G']) * 9.81 / 3.71, rtol=1e-12,
                               atol=1e-15)


def test_tilt_option_turns_gravity(capsys, robot) -> None:
    """--tilt ROLL,PITCH: G, M, C and F under that attitude; the azimuth carries a load."""
    q = [0.3, 0.5, -1.0, 0.2]
    qd = [0.01, -0.02, 0.03, 0.0]
    state = ['--q', *map(repr, q), '--qd', *map(repr, qd)]
    tilted = run_json(capsys, *state, '--tilt=-0.1,0.2')
    dynamics = ArmDynamics(robot.with_attitude(Attitude(-0.1, 0.2)))
    np.testing.assert_allclose(tilted['G'], dynamics.gravity_torque(q), rtol=1e-12)
    np.testing.assert_allclose(tilted['M'], dynamics.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(tilted['C'], dynamics.coriolis_matrix(q, qd), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(tilted['F'], dynamics.friction_torque(qd))
    np.testing.assert_allclose(tilted['gravity_vector'], gravity_vector(3.71, Attitude(-0.1, 0.2)))
    assert tilted['attitude'] == {'roll': -0.1, 'pitch': 0.2}
    assert abs(tilted['G'][0]) > 0.1   # the azimuth joint carries a gravity load
    level = run_json(capsys, *state)
    assert level['attitude'] == {'roll': 0.0, 'pitch': 0.0}
    assert level['gravity_vector'] == [0.0, 0.0, -3.71]
    assert abs(level['G'][0]) < 1e-12
    np.testing.assert_array_equal(tilted['M'], level['M'])
    in_degrees = run_json(capsys, '--q', *(repr(math.degrees(value)) for value in q),
                          '--qd', *(repr(math.degrees(value)) for value in qd),
                          '--tilt', '5,10', '--deg')
    in_radians = run_json(capsys, *state, '--tilt', f'{math.radians(5)!r},{math.radians(10)!r}')
    np.testing.assert_allclose(in_degrees['G'], in_radians['G'], rtol=1e-12)
    assert in_degrees['attitude']['pitch'] == pytest.approx(10.0)
    earth = run_json(capsys, *state, '--tilt', '0,0.2', '--gravity', '9.81')
    np.testing.assert_allclose(earth['G'], ArmDynamics(
        robot.with_attitude(Attitude(0.0, 0.2)), gravity=9.81).gravity_torque(q), rtol=1e-12)
    assert main(['dynamics', *state, '--tilt', '0,0.2']) == 0
    assert 'tilt roll 0 rad, pitch 0.2 rad' in capsys.readouterr().out


def test_text_output_names_every_term(capsys) -> None:
    assert main(['dynamics', *arguments(STATE_DEG), '--deg']) == 0
    out = capsys.readouterr().out
    for label in ('M =', 'C =', 'C qd =', 'G    =', 'F    =', 'tau  =', 'deg/s'):
        assert label in out


@pytest.mark.parametrize('argv, message', [
    (['--q', '0', '0', '0', 'nan'], 'q[3] must be finite'),
    (['--q', '0', '0', '0', '0', '--qd', '0', 'x', '0', '0'], 'qd[1] is not a number'),
    (['--q', '0', '0', '0', '0', '--gravity', '-1'], 'gravity'),
    (['--q', '0', '0', '0', '0', '--tilt', '0.1'], 'tilt needs 2 values'),
    (['--q', '0', '0', '0', '0', '--tilt', '0.1,x'], 'tilt[1] is not a number'),
    (['--q', '0', '0', '0', '0', '--tilt', 'inf,0'], 'tilt[0] must be finite'),
])
def test_bad_input_exits_2_with_one_line(capsys, argv: list[str], message: str) -> None:
    assert main(['dynamics', *argv]) == 2
    error = capsys.readouterr().err
    assert message in error and error.count('\n') == 1


def test_wrong_count_is_an_argparse_error(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(['dynamics', '--q', '0', '0', '0'])
    assert exit_info.value.code == 2
