"""Goal resolution: joint goals validated with reasons, tool poses through the closed-form IK
(round trips, the branch nearest to the current configuration, out of reach with the nearest
reachable pose), sample sites on the ground."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_planner import goals
from kapvik_planner.goals import GoalError, GoalResolver, OutOfReach
from scene_helpers import clear_configurations


@pytest.fixture(scope='module')
def resolver(robot: RobotDescription) -> GoalResolver:
    return GoalResolver(robot)


# -- joint goals ---------------------------------------------------------------------------

def test_a_clear_joint_goal_is_returned_as_it_is(resolver: GoalResolver,
                                                 robot: RobotDescription) -> None:
    q = robot.configuration('navigation').positions
    np.testing.assert_array_equal(resolver.joint_goal(q), q)


@pytest.mark.parametrize('positions, reason, text', [
    ([0.0, math.nan, 0.0, 0.0], goals.NOT_FINITE, 'finite'),
    ([0.0, math.inf, 0.0, 0.0], goals.NOT_FINITE, 'finite'),
    ([0.0, 0.0, 0.0], goals.WRONG_LENGTH, '4 joint positions needed'),
    (['a', 0.0, 0.0, 0.0], goals.NOT_NUMERIC, 'numbers'),
    ([0.0, 0.0, 0.0, 0.2], goals.BEYOND_LIMITS, 'wrist_joint at 11.4592 deg is outside'),
    ([0.0, -math.pi / 2, math.radians(110.0), 0.0], goals.IN_COLLISION, 'into the ground'),
    ([0.0, math.pi / 2, math.radians(-20.0), 0.0], goals.IN_COLLISION, 'into the deck'),
])
def test_bad_joint_goals_are_refused_with_the_reason(resolver: GoalResolver, positions: list,
                                                     reason: str, text: str) -> None:
    with pytest.raises(GoalError, match=text) as caught:
        resolver.joint_goal(positions)
    assert caught.value.reason == reason


def test_the_scoop_may_rest_on_the_ground_when_asked(resolver: GoalResolver,
                                                     robot: RobotDescription) -> None:
    retrieval = robot.configuration('sample_retrieval').positions
    with pytest.raises(GoalError, match='scoop reaches'):
        resolver.joint_goal(retrieval)
    np.testing.assert_array_equal(
        resolver.joint_goal(retrieval, scoop_may_touch_ground=True), retrieval)


# -- tool-pose goals -----------------------------------------------------------------------

def test_pose_goals_round_trip_through_the_forward_kinematics(resolver: GoalResolver) -> None:
    kinematics = resolver.kinematics
    for q in clear_configurations(resolver.robot, resolver.checker, 12, 5):
        position, pitch = kinematics.tool_position(q), float(kinematics.tool_pitch(q))
        solution = resolver.pose_goal(position, pitch, current=q)
        np.testing.assert_allclose(solution.positions, q, atol=1e-9)
        np.testing.assert_allclose(kinematics.tool_position(solution.positions), position,
                                   atol=1e-12)
        assert solution.distance < 1e-9


def test_a_free_pitch_is_the_one_nearest_to_the_current_configuration(
        resolver: GoalResolver) -> None:
    kinematics = resolver.kinematics
    for q in clear_configurations(resolver.robot, resolver.checker, 4, 6):
        solution = resolver.pose_goal(kinematics.tool_position(q), None, current=q)
        np.testing.assert_allclose(solution.positions, q, atol=1e-9)
        assert abs(solution.pose.pitch - float(kinematics.tool_pitch(q))) < 1e-9


def test_the_branch_nearest_to_the_current_configuration_wins(resolver: GoalResolver) -> None:
    kinematics = resolver.kinematics
    checked = 0
    for q in clear_configurations(resolver.robot, resolver.checker, 40, 7):
        position, pitch = kinematics.tool_position(q), float(kinematics.tool_pitch(q))
        branches = [solution for solution in kinematics.inverse(position, pitch)
                    if not resolver.collision(solution.q)]
        if len(branches) < 2:
            continue
        for branch in branches:
            # a current configuration near this branch (not on it) picks it
            current = branch.q + 0.05
            chosen = resolver.pose_goal(position, pitch, current=current)
            assert chosen.branch == branch.branch
            np.testing.assert_allclose(chosen.positions, branch.q, atol=1e-12)
        checked += 1
    assert checked >= 3


def test_a_target_out_of_reach_carries_the_nearest_reachable_pose(
        resolver: GoalResolver, robot: RobotDescription) -> None:
    kinematics = resolver.kinematics
    target = np.array([2.0, 0.0, 0.0])
    with pytest.raises(OutOfReach, match='out of reach') as caught:
        resolver.pose_goal(target, 0.0)
    error = caught.value
    assert error.reason == goals.OUT_OF_REACH
    reached = kinematics.tool_position(error.nearest_positions)
    np.testing.assert_allclose(error.nearest.position, reached, atol=1e-12)
    assert error.distance == pytest.approx(float(np.linalg.norm(reached - target)), abs=1e-12)
    assert robot.within_limits(error.nearest_positions)
    # no configuration of a dense sample within the limits comes nearer
    rng = np.random.default_rng(8)
    sample = rng.uniform(robot.lower_limits, robot.upper_limits, (20000, robot.dof))
    nearest_sampled = np.min(np.linalg.norm(kinematics.tool_position(sample) - target, axis=1))
    assert error.distance <= nearest_sampled + 1e-6


def test_a_point_reachable_only_at_another_pitch_names_that_pitch(
        resolver: GoalResolver) -> None:
    target = [0.5, 0.0, 0.2]
    with pytest.raises(OutOfReach, match='not at pitch 170.00 deg') as caught:
        resolver.pose_goal(target, math.radians(170.0))
    error = caught.value
    assert error.distance == 0.0
    np.testing.assert_allclose(error.nearest.position, target)
    # the pitch it names is reachable there
    solution = resolver.pose_goal(target, error.nearest.pitch)
    np.testing.assert_allclose(resolver.kinematics.tool_position(solution.positions), target,
                               atol=1e-12)


@pytest.mark.parametrize('position, pitch, reason', [
    ([0.5, math.nan, 0.0], 0.0, goals.NOT_FINITE),
    ([0.5, 0.0], 0.0, goals.WRONG_LENGTH),
    ([0.5, 0.0, 0.0], math.inf, goals.NOT_FINITE),
])
def test_bad_pose_goals_are_refused(resolver: GoalResolver, position: list, pitch: float,
                                    reason: str) -> None:
    with pytest.raises(GoalError) as caught:
        resolver.pose_goal(position, pitch)
    assert caught.value.reason == reason


# -- sample sites --------------------------------------------------------------------------

def test_the_described_site_recovers_the_described_poses(resolver: GoalResolver,
                                                         robot: RobotDescription) -> None:
    retrieval = np.array(robot.configuration('sample_retrieval').positions)
    scoop = np.array(robot.configuration('scoop').positions)
    site = resolver.site_goal(0.6, 0.0)
    assert site.described and (site.retrieval_name, site.scoop_name) == ('sample_retrieval',
                                                                          'scoop')
    np.testing.assert_allclose(site.retrieval, retrieval, atol=1e-9)
    np.testing.assert_allclose(site.scoop, scoop, atol=1e-9)
    # and the IK alone recovers them from the described pose's own tool point and pitch
    kinematics = resolver.kinematics
    solution = resolver.pose_goal(kinematics.tool_position(retrieval),
                                  float(kinematics.tool_pitch(retrieval)),
                                  current=robot.configuration('stowage').positions,
                                  scoop_may_touch_ground=True)
    np.testing.assert_allclose(solution.positions, retrieval, atol=1e-9)


@pytest.mark.parametrize('x, y', [(0.6, 0.15), (0.55, 0.25), (0.62, -0.1), (0.45, -0.4)])
def test_a_site_puts_the_scoop_on_the_ground_there(resolver: GoalResolver,
                                                   robot: RobotDescription, x: float,
                                                   y: float) -> None:
    kinematics = resolver.kinematics
    retrieval = np.array(robot.configuration('sample_retrieval').positions)
    scoop = np.array(robot.configuration('scoop').positions)
    site = resolver.site_goal(x, y)
    assert not site.described
    ground = robot.scene.ground.height
    for q in (site.retrieval, site.scoop):
        np.testing.assert_allclose(kinematics.tool_position(q), [x, y, ground], atol=1e-9)
        assert robot.within_limits(q)
        assert not resolver.collision(q, scoop_may_touch_ground=True)
    assert float(kinematics.tool_pitch(site.retrieval)) == pytest.approx(
        float(kinematics.tool_pitch(retrieval)), abs=1e-12)
    np.testing.assert_allclose(site.scoop - site.retrieval, scoop - retrieval, atol=1e-12)


@pytest.mark.parametrize('x, y, reason, text', [
    (0.0, 0.0, goals.ON_THE_ROVER, 'deck footprint'),
    (0.22, 0.0, goals.ON_THE_ROVER, 'within the scoop radius'),
    (0.1, 0.47, goals.ON_THE_ROVER, 'sample container footprint'),
    (1.5, 0.0, goals.OUT_OF_REACH, 'out of reach'),
    (0.3, 0.0, goals.OUT_OF_REACH, 'not at pitch -67.59 deg'),
    (math.nan, 0.0, goals.NOT_FINITE, 'finite'),
])
def test_bad_sites_are_refused_with_the_reason(resolver: GoalResolver, x: float, y: float,
                                               reason: str, text: str) -> None:
    with pytest.raises(GoalError, match=text) as caught:
        resolver.site_goal(x, y)
    assert caught.value.reason == reason
