"""`kapvik sim --tilt`: the sortie on a slope, the controller's gravity from the rover's IMU.

The acceptance runs (issue 24): the sample-return sortie in lockstep at 10 deg of pitch and
at 10 deg of roll, the controller and the planner taking gravity from /rover/imu and the
sample unknown to the controller (no payload feedforward): every leg within the tracking
bounds of tests/test_sortie.py (0.075 deg at every tick from 1 s after the leg's start, RMS
0.0125 deg), and no saturation. The sorties are timed time-optimally within 10 % of the
motor torques (the planner's toppra timing, with the sample it carries and the slope): the
hardest motions the planner makes, in under a third of the LSPB sortie's time on the same
slope. The LSPB sortie's tracking is tests/test_sortie.py's (on the cores, level and
perturbed) and the reference bag's.

The level model on the slope (--gravity-source level) is reported with its errors in the
JSON, not asserted within bounds. It runs on the report's scenario stowage_to_sample_retrieval
timed as the sortie's first leg (the same route from the same start): what it shows (a
model that ignores the slope, its errors in the JSON next to those of the IMU's model on the
same motion) needs no sortie of its own.
"""

from __future__ import annotations

import json
import math

import pytest

from kapvik_bringup.graph import GraphOptions, node_parameters
from kapvik_bringup.sim import SimOptions, run_mission, run_parameters
from kapvik_description import Attitude
from kapvik_planner.missions import plan_mission

MAX_ERROR_DEG = 0.075
RMS_ERROR_DEG = 0.0125
MARGIN = 0.1
SLOPES = {'pitch': Attitude.from_degrees(0.0, 10.0), 'roll': Attitude.from_degrees(10.0, 0.0)}


# -- the flags and the parameters they become ---------------------------------------------------

def test_the_slope_reaches_the_plant_and_the_gravity_source_the_controller_and_planner():
    options = GraphOptions(rover_roll=0.1, rover_pitch=-0.2, gravity_source='level',
                           timing='time_optimal', torque_margin=0.25, seed=7)
    plant = node_parameters('plant', options)
    assert (plant['rover_roll'], plant['rover_pitch'], plant['imu_seed']) == (0.1, -0.2, 7)
    assert node_parameters('controller', options)['gravity_source'] == 'level'
    planner = node_parameters('planner', options)
    assert (planner['gravity_source'], planner['timing'], planner['torque_margin']) == \
        ('level', 'time_optimal', 0.25)
    level = GraphOptions()
    assert 'rover_roll' not in node_parameters('plant', level)   # a level run as before
    for role in ('controller', 'planner'):
        assert not {'gravity_source', 'timing', 'torque_margin'} & set(
            node_parameters(role, level))


def test_run_parameters_record_the_attitude_and_the_planners_defaults(robot):
    on_slope = run_parameters(robot, SimOptions(rover_roll=0.05, rover_pitch=0.1),
                              mission=True)
    assert (on_slope['rover_roll'], on_slope['rover_pitch']) == (0.05, 0.1)
    assert (on_slope['gravity_source'], on_slope['timing'], on_slope['torque_margin']) == \
        ('imu', 'lspb', 0.1)
    given = run_parameters(robot, SimOptions(gravity_source='level', timing='time_optimal',
                                             torque_margin=0.3), mission=False)
    assert (given['gravity_source'], given['timing'], given['torque_margin']) == \
        ('level', 'time_optimal', 0.3)


@pytest.mark.parametrize('arguments, problem', [
    (['--tilt', '2,0'], '--tilt: rover_roll must be'),
    (['--tilt', '0,80', '--deg'], '--tilt: rover_pitch must be'),
    (['--tilt', '0.1'], 'tilt needs 2 values'),
    (['--margin', '0.95'], '--margin: torque_margin must be'),
])
def test_bad_slope_and_timing_flags_are_refused_before_any_graph(capsys, arguments, problem):
    from kapvik_bringup.cli import main

    assert main(['sim', 'stowage_to_navigation', *arguments]) == 2
    assert problem in capsys.readouterr().err


# -- the acceptance runs -------------------------------------------------------------------------

@pytest.fixture(scope='module')
def sorties(robot):
    """The time-optimal sortie once per slope, lockstep, gravity from the IMU (the default)."""
    mission = robot.mission('sample_return')
    return {name: run_mission(robot, mission, SimOptions(
        seed=3, rover_roll=attitude.roll, rover_pitch=attitude.pitch,
        timing='time_optimal', torque_margin=MARGIN))
        for name, attitude in SLOPES.items()}


@pytest.mark.parametrize('slope', sorted(SLOPES))
def test_the_sortie_tracks_on_a_10_deg_slope_with_gravity_from_the_imu(robot, sorties, slope):
    result = sorties[slope]
    assert result.success, result.message
    assert [leg.name for leg in result.legs] == [
        leg.name for leg in robot.mission('sample_return').legs]
    attitude = SLOPES[slope]
    assert (result.parameters['rover_roll'], result.parameters['rover_pitch']) == \
        (attitude.roll, attitude.pitch)
    assert result.parameters['gravity_source'] == 'imu'
    assert (result.parameters['timing'], result.parameters['torque_margin']) == \
        ('time_optimal', MARGIN)
    lspb = plan_mission(robot.with_attitude(attitude), robot.mission('sample_return'))
    assert result.metrics.sim_duration < lspb.duration / 3
    worst = max(joint.max_error_deg for leg in result.legs for joint in leg.metrics.joints)
    print(f'sortie at 10 deg of {slope}: worst error {worst:.4f} deg over the legs')
    for leg in result.legs:
        assert leg.metrics.settle_time == pytest.approx(1.0)
        for joint in leg.metrics.joints:
            assert joint.max_error_deg <= MAX_ERROR_DEG, (leg.name, joint)
            assert joint.rms_error_deg <= RMS_ERROR_DEG, (leg.name, joint)
            assert joint.saturations == 0, (leg.name, joint)
    # the sample rides in the scoop on the carrying legs, unknown to the controller
    assert [leg.loads.payload_mass > 0.0 for leg in result.legs] == \
        [False, False, True, True, True, False, False]


def test_a_level_model_on_the_slope_is_reported_with_its_errors(robot, sorties, capfd):
    from kapvik_bringup.cli import main

    code = main(['sim', 'stowage_to_sample_retrieval', '--tilt', '0,10', '--deg',
                 '--gravity-source', 'level', '--timing', 'time_optimal',
                 '--margin', str(MARGIN), '--seed', '3', '--json'])
    report = json.loads(capfd.readouterr().out)
    assert code in (0, 1) and (code == 0) == report['success']
    assert report['parameters']['gravity_source'] == 'level'
    assert report['parameters']['rover_pitch'] == pytest.approx(math.radians(10.0))
    errors = {name: joint['max_error_deg'] for name, joint in report['joints'].items()}
    assert set(errors) == set(robot.joint_names)
    assert all(math.isfinite(error) for error in errors.values())
    # beside the IMU's model on the same motion (the pitch sortie's first leg)
    first_leg = sorties['pitch'].legs[0]
    imu_errors = {joint.name: joint.max_error_deg for joint in first_leg.metrics.joints}
    print('stowage -> sample_retrieval at 10 deg of pitch, max error (deg): level model',
          errors, 'IMU model', imu_errors)
    assert max(errors.values()) > max(imu_errors.values())
