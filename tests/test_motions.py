"""The planner node's motions from wherever the arm rests (kapvik_planner.motions): goals
resolved to joint positions and planned with the described route, directly or around the
rover; pure, no ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.goals import GoalError, OutOfReach
from kapvik_planner.motions import DEFAULT_ROUTE, MotionPlanner
from kapvik_planner.path_planning import DESCRIBED, DIRECT
from kapvik_planner.planning import check_surroundings, dynamics_torque_model


@pytest.fixture(scope='module')
def motions(robot):
    return MotionPlanner(robot, dynamics_torque_model(robot), ClearanceChecker(robot))


def positions(robot, name):
    return np.array(robot.configuration(name).positions)


def test_a_named_goal_is_its_configuration_and_unknown_names_are_refused(robot, motions):
    goal = motions.configuration_goal('navigation')
    assert goal.configuration == 'navigation' and goal.name == 'navigation'
    np.testing.assert_array_equal(goal.positions, positions(robot, 'navigation'))
    with pytest.raises(ValueError, match="unknown configuration 'nowhere'"):
        motions.configuration_goal('nowhere')
    with pytest.raises(ValueError, match='empty configuration name'):
        motions.configuration_goal('')


def test_joint_goals_in_any_order_and_their_refusals(robot, motions):
    names = list(robot.joint_names)
    target = np.radians([30.0, 20.0, 40.0, -10.0])
    goal = motions.joint_goal(names[::-1], target[::-1].tolist())
    np.testing.assert_array_equal(goal.positions, target)
    assert goal.configuration is None and goal.name.startswith('joints [30.0, 20.0')
    assert motions.joint_goal([], positions(robot, 'scoop').tolist()).configuration == 'scoop'
    for joint_names, values, reason in (
            (names[:3], target[:3], 'each joint'), ([], target[:3], 'positions'),
            ([], [math.nan, 0.0, 0.0, 0.0], 'finite'),
            ([], np.radians([0.0, 95.0, 0.0, 0.0]), 'outside its limits'),
            ([], np.radians([20.0, 30.0, -40.0, -10.0]), 'into the deck')):
        with pytest.raises(GoalError, match=reason):
            motions.joint_goal(joint_names, list(values))


def test_a_pose_goal_reaches_the_pose_and_one_out_of_reach_says_how_far(robot, motions):
    current = positions(robot, 'stowage')
    goal = motions.pose_goal([0.45, 0.3, 0.1], math.radians(-36.0), current)
    kinematics = motions.checker.kinematics
    np.testing.assert_allclose(kinematics.tool_position(goal.positions), [0.45, 0.3, 0.1],
                               atol=1e-9)
    assert kinematics.tool_pitch(goal.positions) == pytest.approx(math.radians(-36.0))
    with pytest.raises(OutOfReach) as refusal:
        motions.pose_goal([2.0, 0.0, 0.0], None, current)
    assert refusal.value.distance == pytest.approx(1.1842, abs=1e-3)
    with pytest.raises(GoalError, match='below the ground'):
        motions.pose_goal([0.6, 0.0, -0.35], None, current)


def test_a_named_pair_with_a_route_takes_it_and_other_motions_are_planned(robot, motions):
    described = motions.plan(positions(robot, 'stowage'), motions.configuration_goal(
        'navigation'))
    assert described.kind == DESCRIBED and described.start == 'stowage'
    assert described.plan.route.name == 'stowage_to_navigation'
    start = positions(robot, 'navigation') + [0.05, 0.0, 0.0, 0.0]   # no named configuration
    direct = motions.plan(start, motions.configuration_goal('navigation'))
    assert direct.kind == DIRECT and direct.start == 'rest'
    np.testing.assert_array_equal(direct.plan.trajectory.via_points[0], start)
    np.testing.assert_array_equal(direct.plan.trajectory.via_points[-1],
                                  positions(robot, 'navigation'))
    check_surroundings(robot, direct.plan, 'rest', 'navigation', motions.checker)   # clear
    with pytest.raises(ValueError, match='already at'):
        motions.plan(positions(robot, 'dump'), motions.configuration_goal('dump'))
    with pytest.raises(ValueError, match='duration_scale'):
        motions.plan(start, motions.configuration_goal('stowage'), duration_scale=math.nan)


def test_without_the_clearance_check_the_default_route_is_taken(robot, motions):
    plan = motions.plan(positions(robot, 'navigation'),
                        motions.configuration_goal('sample_transfer'), check_clearance=False)
    assert plan.kind == DEFAULT_ROUTE and not plan.warnings
    assert plan.plan.route.name == 'navigation_to_sample_transfer'


def test_the_scoop_may_touch_the_ground_where_either_end_rests_it_there(robot, motions):
    retrieval = positions(robot, 'sample_retrieval')
    site = motions.joint_goal([], (retrieval + [0.1, 0.0, 0.0, 0.0]).tolist())
    assert motions.scoop_may_touch_ground(retrieval, None, site)          # by the pose
    assert motions.scoop_may_touch_ground(positions(robot, 'stowage'), 'stowage',
                                          motions.configuration_goal('scoop'))  # by name
    assert not motions.scoop_may_touch_ground(positions(robot, 'stowage'), 'stowage',
                                              motions.configuration_goal('navigation'))
