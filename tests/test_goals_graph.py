"""Goals from anywhere on the real graph (issue 22): a stopped arm moves again, joint and
tool-pose goals, a sample site anywhere in reach, and bad goals refused without harm.

Lockstep graphs in this process through the commander (kapvik_bringup.commander and
kapvik_bringup.sim), one realtime graph. The tracking bounds are those of the report
scenarios: the true error at most 0.075 deg at every tick after 1 s, RMS at most 0.0125
deg. Nothing is timed: the assertions are on stamps, positions and messages.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from description_helpers import FETCH, NUDGE, nudge_description
from kapvik_bringup.commander import ArmCommander, GraphOptions
from kapvik_bringup.sim import GoalRun, SimOptions, run_goal, run_mission
from kapvik_description import RobotDescription, load_description
from kapvik_dynamics.kinematics import Kinematics
from kapvik_planner.planner_parameters import PLANNER_PARAMETERS
from kapvik_recording.bag_reader import bag_info

MAX_ERROR_DEG = 0.075
RMS_ERROR_DEG = 0.0125
TOOL_TOLERANCE = 1e-3                  # m, a pose goal's tool point at the end
PITCH_TOLERANCE = math.radians(0.1)
SITE_TOLERANCE = 5e-3                  # m, the scoop at the ground at the site


def within_bounds(metrics) -> bool:
    return all(joint.max_error_deg <= MAX_ERROR_DEG and joint.rms_error_deg <= RMS_ERROR_DEG
               and joint.saturations == 0 for joint in metrics.joints)


@pytest.fixture
def nudged(tmp_path, monkeypatch) -> RobotDescription:
    path = nudge_description(tmp_path / 'kapvik.yaml')
    monkeypatch.setenv('KAPVIK_DESCRIPTION', str(path))
    return load_description(path)


def cancel_half_way_then_stow(arm: ArmCommander, robot: RobotDescription) -> None:
    """Send the nudge slowly, cancel it half way, then send the arm to stowage: it starts
    from where the stop left the reference, which is no named configuration."""
    arm.wait_until_ready()
    arm.move_to_configuration(NUDGE, duration_scale=3.0)          # 12 s
    assert arm.spin_until(lambda: len(arm.log.trajectories) == 1, 30.0)
    start, end = arm.log.trajectories[0]
    assert arm.spin_until(lambda: arm.log.reached((start + end) // 2), 120.0)
    assert arm.cancel_task()
    result = arm.wait_for_result(120.0)
    assert result.status == 'CANCELED', result.message
    stopped = np.array(arm.log.trajectory_ends[-1])
    assert 0.0 < stopped[0] < robot.configuration(NUDGE).positions[0]   # on the way
    result = arm.run(lambda: arm.move_to_configuration('stowage'), 300.0)
    assert result.success, result.message
    # the motion to stowage started where the stop ended: the reference is continuous
    assert len(arm.log.trajectories) == 3
    stow_start = arm.log.trajectories[2][0]
    reference = arm.log.reference_by_stamp
    before = max(stamp for stamp in reference if stamp < stow_start)
    np.testing.assert_allclose(reference[before], stopped, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(arm.log.trajectory_ends[-1],
                               robot.configuration('stowage').positions, rtol=0.0, atol=1e-12)


def test_lockstep_a_cancelled_motion_then_stowage_from_where_it_stopped(nudged):
    with ArmCommander(nudged, GraphOptions(start='stowage', seed=4)) as arm:
        cancel_half_way_then_stow(arm, nudged)
        metrics = arm.tracking_metrics(nudged.configuration('stowage').positions)
    assert within_bounds(metrics), metrics


def settled_tolerance(robot: RobotDescription) -> float:
    """rad: how far from its goal the arm may truly rest once the planner says it has
    settled (the mean reading of its rest window within goal_tolerance): that, and 3 sigma
    of the window's mean reading. A realtime run ends there; a lockstep run is seeded, its
    final error held to 0.01 deg (in realtime 0.0104 deg failed that once)."""
    planner = PLANNER_PARAMETERS.defaults(robot)
    readings = planner['rest_window'] * robot.control.rate
    return float(planner['goal_tolerance']
                 + 3.0 * robot.encoder_noise_stddev / math.sqrt(readings))


def test_realtime_a_cancelled_motion_then_stowage_from_where_it_stopped(nudged):
    with ArmCommander(nudged, GraphOptions(mode='realtime', start='stowage', seed=4)) as arm:
        cancel_half_way_then_stow(arm, nudged)


# No named configuration: far from stowage in lockstep; in realtime (wall time) near it
INITIAL = {'lockstep': tuple(np.radians([25.0, 40.0, 30.0, -15.0])),
           'realtime': tuple(np.radians([6.0, 84.0, 4.0, -4.0]))}


@pytest.mark.parametrize('mode', sorted(INITIAL))
def test_from_initial_positions_a_goal_to_stowage_succeeds(robot, mode):
    initial = INITIAL[mode]
    with ArmCommander(robot, GraphOptions(mode=mode, start=initial, seed=5)) as arm:
        result = arm.run(lambda: arm.move_to_configuration('stowage'), 300.0)
        assert result.success, result.message
        first = np.array(arm.log.reference_by_stamp[min(arm.log.reference_by_stamp)])
        metrics = arm.tracking_metrics(robot.configuration('stowage').positions)
    np.testing.assert_allclose(first, initial, atol=math.radians(0.1))   # held where it was
    final_limit = 0.01 if mode == 'lockstep' else math.degrees(settled_tolerance(robot))
    assert all(abs(joint.final_error_deg) < final_limit for joint in metrics.joints), metrics
    if mode == 'lockstep':
        assert within_bounds(metrics), metrics


def test_after_a_watchdog_brake_and_a_restarted_controller_stowage_succeeds(nudged,
                                                                           tmp_path):
    """Realtime, the controller its own process: killed mid-motion, the plant's watchdog
    brakes the arm; the planner gives the motion up; a restarted controller holds the arm
    where it braked, and a goal to stowage starts from there."""
    options = GraphOptions(mode='realtime', start='stowage', seed=6,
                           processes=frozenset({'controller'}),
                           node_overrides={'planner': {'settle_timeout': 1.0}})
    with ArmCommander(nudged, options, log_dir=tmp_path) as arm:
        arm.wait_until_ready()
        arm.move_to_configuration(NUDGE, duration_scale=3.0)          # 12 s
        plant = arm.nodes['plant']
        assert arm.spin_until(lambda: plant.plant.positions[0] > math.radians(1.5), 60.0)
        arm.stop_node('controller', kill=True)
        assert arm.spin_until(lambda: plant.braking, 30.0)
        braked = plant.plant.positions.copy()
        result = arm.wait_for_result(120.0)
        assert not result.success and 'did not settle' in result.message
        arm.start_node('controller')
        assert arm.spin_until(lambda: not plant.braking, 60.0), arm.process_output('controller')
        result = arm.run(lambda: arm.move_to_configuration('stowage'), 300.0)
        assert result.success, result.message
        final = np.array(arm.log.true_by_stamp[max(arm.log.true_by_stamp)][0])
    assert 0.0 < braked[0] < nudged.configuration(NUDGE).positions[0]
    np.testing.assert_allclose(final, nudged.configuration('stowage').positions,
                               rtol=0.0, atol=settled_tolerance(nudged))


@pytest.mark.parametrize('run', [
    GoalRun(start=tuple(np.radians([20.0, 30.0, 40.0, -10.0])), kind='joints',
            target=tuple(np.radians([-30.0, 10.0, 60.0, -20.0]))),
    GoalRun(start='stowage', kind='pose', target=(0.45, 0.3, 0.1), pitch=math.radians(-36.0)),
    GoalRun(start='navigation', kind='pose', target=(0.3, -0.35, 0.05)),
], ids=['from_joints_to_joints', 'stowage_to_pose', 'navigation_to_free_pitch_pose'])
def test_kapvik_sim_goals_track_and_reach(robot, run):
    result = run_goal(robot, run, SimOptions(seed=3))
    assert result.success, result.message
    assert within_bounds(result.metrics), result.metrics
    assert all(abs(joint.final_error_deg) < 0.01 for joint in result.metrics.joints)
    if run.kind == 'pose':
        assert result.pose is not None
        assert result.pose.position_error <= TOOL_TOLERANCE
        assert result.pose.pitch_error <= PITCH_TOLERANCE
    else:
        np.testing.assert_allclose(result.goal_positions, run.target, rtol=0.0, atol=1e-12)


# Time-optimal, the motions nearer the motors' torques and minutes less of graph than the
# report's LSPB timing: every other graph test follows LSPB trajectories, and the LSPB site
# legs are planned in test_workspace and tracked on the cores in test_sortie.
SITES = [((0.62, 0.12), 'time_optimal'), ((0.45, 0.42), 'time_optimal'),
         ((0.55, -0.3), 'time_optimal')]


@pytest.mark.parametrize('site, timing', SITES)
def test_the_sample_legs_fetch_the_sample_at_a_site(nudged, site, timing, tmp_path):
    """The sortie's legs from the container to the sample and back (the test description's
    fetch_sample: sample_return's other legs are the described ones, run by test_sortie)."""
    result = run_mission(nudged, nudged.mission(FETCH),
                         SimOptions(seed=2, site=site, bag=tmp_path / 'bag', timing=timing))
    assert result.success, result.message
    for leg in result.legs:
        assert within_bounds(leg.metrics), (leg.name, leg.metrics)
    names = [leg.name for leg in result.legs]
    assert names == ['sample_transfer_to_site_retrieval', 'site_retrieval_to_site_scoop',
                     'site_scoop_to_site_retrieval', 'site_retrieval_to_sample_transfer']
    assert [leg.loads.payload_mass > 0.0 for leg in result.legs] == [False, False, True, True]
    # the scoop on the ground at the site when the retrieval leg ends
    tool = Kinematics(nudged).tool_position(np.array(result.legs[0].final_positions))
    assert np.hypot(tool[0] - site[0], tool[1] - site[1]) <= SITE_TOLERANCE
    assert abs(tool[2] - nudged.scene.ground.height) <= SITE_TOLERANCE
    counts = {topic.name: topic.message_count for topic in bag_info(tmp_path / 'bag').topics}
    assert counts['/sim/goal'] == 1


@pytest.mark.parametrize('site, reason', [
    ((2.0, 0.0), 'out of reach'), ((-0.2, 0.1), 'on the rover')])
def test_a_site_out_of_reach_or_on_the_rover_is_refused(robot, site, reason):
    result = run_mission(robot, robot.mission('sample_return'), SimOptions(seed=2, site=site))
    assert not result.success and reason in result.message, result.message


def test_bad_goals_are_refused_and_leave_the_graph_and_the_bag_untouched(robot, tmp_path):
    bag = tmp_path / 'bag'
    with ArmCommander(robot, GraphOptions(start='navigation', bag=bag)) as arm:
        arm.wait_until_ready()
        nan, far = [math.nan, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        refusals = [
            (lambda: arm.move_to_joints(nan), 'finite'),
            (lambda: arm.move_to_joints([0.0, 0.1]), 'joint'),
            (lambda: arm.move_to_joints([0.0, math.radians(95.0), 0.0, 0.0]), 'limits'),
            (lambda: arm.move_to_joints(list(np.radians([20.0, 30.0, -40.0, -10.0]))),
             'into the deck'),
            (lambda: arm.move_to_pose([2.0, 0.0, 0.0]), 'out of reach'),
            (lambda: arm.move_to_pose(far, math.nan), 'finite'),
            (lambda: arm.move_to_configuration('nowhere'), 'unknown configuration'),
        ]
        ticks = arm.log.ticks
        for send, reason in refusals:
            result = arm.run(send)
            assert result.status == 'ABORTED' and reason in result.message, result.message
        assert arm.log.ticks == ticks and not arm.log.trajectories   # nothing moved
        nudged = np.array(robot.configuration('navigation').positions) + [0.05, 0.0, 0.0, 0.0]
        result = arm.run(lambda: arm.move_to_joints(nudged.tolist()))
        assert result.success, result.message
    counts = {topic.name: topic.message_count for topic in bag_info(bag).topics}
    assert counts['/planned_trajectory'] == 1
    assert counts['/sim/goal'] == len(refusals) + 1
    assert abs(counts['/controller/state'] - counts['/plant/joint_states']) <= 1


def test_kapvik_sim_follows_a_trajectory_file_within_the_report_bounds(nudged, tmp_path):
    """A scenario as the CSV `kapvik plan --csv` writes, sent by `kapvik sim --follow` as a
    FollowJointTrajectory goal to the controller (the report scenario's knots sent so are
    tests/test_trajectory_controller.py's)."""
    from kapvik_bringup.commands.plan import write_csv
    from kapvik_bringup.trajectory_files import read_trajectory_file
    from kapvik_planner.planning import plan_route

    path = tmp_path / 'nudge.csv'
    write_csv(str(path), nudged, plan_route(nudged, nudged.scenario(f'stowage_to_{NUDGE}')),
              False)
    trajectory = read_trajectory_file(path)
    result = run_goal(nudged, GoalRun(start='stowage', kind='follow', target=str(path),
                                      trajectory=trajectory), SimOptions(seed=1))
    assert result.success, result.message
    assert within_bounds(result.metrics), result.metrics
    np.testing.assert_allclose(result.goal_positions,
                               nudged.configuration(NUDGE).positions, atol=1e-9)
