"""kapvik_controller.trajectory_follower: the one reference, its owner, and how goals on it
end as joint_trajectory_controller's do (pure: no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_controller.reference import InterpolatedTrajectory, hold
from kapvik_controller.trajectory_follower import (
    ABORTED,
    CANCELED,
    FOLLOW_JOINT_TRAJECTORY,
    HOLD,
    JOINT_TRAJECTORY,
    PLANNER,
    STOP_SETTLE_TIME,
    STOPPING,
    SUCCEEDED,
    Tolerances,
    TrajectoryFollower,
    goal_tolerances,
)
from kapvik_controller.trajectory_validation import (
    GOAL_TOLERANCE_VIOLATED,
    INVALID_GOAL,
    PATH_TOLERANCE_VIOLATED,
    SUCCESSFUL,
)

NAMES = ('a', 'b')
START = 10.0
PERIOD = 0.01
DEFAULTS = Tolerances.defaults([0.01, 0.01], [0.005, 0.005], 0.01, 1.0)
ACCELERATIONS = np.array([0.05, 0.05])


def motion(start: float = START) -> InterpolatedTrajectory:
    """Both joints from 0 to 0.1 rad in 4 s, a cubic through a midpoint at 0.05 rad/s."""
    return InterpolatedTrajectory(start, [0.0, 2.0, 4.0], [[0.0, 0.0], [0.05, -0.05],
                                                            [0.1, -0.1]],
                                  [[0.0, 0.0], [0.05, -0.05], [0.0, 0.0]])


def same(left, right) -> bool:
    """Two References with equal values."""
    return left.tracking == right.tracking and all(
        np.array_equal(getattr(left, field), getattr(right, field))
        for field in ('positions', 'velocities', 'accelerations'))


def follow(follower: TrajectoryFollower, until: float, offset=(0.0, 0.0), since=None,
           velocity_offset=(0.0, 0.0)) -> tuple[float, list]:
    """Ticks from since (default: the motion's start) to until with the estimate at the
    reference plus offset; (the last tick's time, every outcome)."""
    time = START if since is None else since
    outcomes = []
    while time <= until + 1e-9:
        reference = follower.reference(time)
        outcomes += follower.judge(time, reference, reference.positions + np.array(offset),
                                   reference.velocities + np.array(velocity_offset))
        if outcomes:
            break
        time = round(time + PERIOD, 9)
    return time, outcomes


def goal_follower(goal='goal', tolerances=DEFAULTS) -> TrajectoryFollower:
    follower = TrajectoryFollower(NAMES)
    assert follower.start(motion(), FOLLOW_JOINT_TRAJECTORY, goal=goal, tolerances=tolerances,
                          stop_accelerations=ACCELERATIONS) == []
    return follower


def test_before_any_trajectory_the_law_holds_and_the_owner_is_hold():
    follower = TrajectoryFollower(NAMES)
    assert follower.reference(0.0) is None and follower.source == HOLD
    owner = follower.owner()
    assert owner.source == HOLD and owner.hold_positions is None and not owner.moving


def test_a_planners_trajectory_runs_as_given_and_is_not_judged():
    follower = TrajectoryFollower(NAMES)
    trajectory = motion()
    follower.start(trajectory, PLANNER)
    for time in (9.0, 11.0, 13.5, 20.0):
        assert same(follower.reference(time), trajectory.sample(time))
    revision = follower.revision
    # even far off the reference, no outcome; the end is told once
    _, outcomes = follow(follower, START + 6.0, offset=(0.5, 0.5))
    assert outcomes == [] and follower.revision == revision + 1
    owner = follower.owner()
    assert (owner.source, owner.moving) == (PLANNER, False)
    assert owner.trajectory_start == START and owner.trajectory_end == START + 4.0
    np.testing.assert_array_equal(owner.hold_positions, [0.1, -0.1])


def test_a_goal_within_its_tolerance_succeeds_at_the_last_point():
    follower = goal_follower()
    time, outcomes = follow(follower, START + 10.0, offset=(0.002, -0.002))
    assert time == pytest.approx(START + 4.0)
    (outcome,) = outcomes
    assert (outcome.goal, outcome.status, outcome.error_code) == ('goal', SUCCEEDED, SUCCESSFUL)
    assert outcome.error_string == 'Goal successfully reached!'
    assert follower.goal is None and follower.source == FOLLOW_JOINT_TRAJECTORY
    reference = follower.reference(START + 100.0)
    np.testing.assert_array_equal(reference.positions, [0.1, -0.1])   # holds the last point


def test_a_path_violation_aborts_and_holds_where_the_arm_is():
    follower = goal_follower()
    time, outcomes = follow(follower, START + 10.0, offset=(0.0, 0.0))
    assert outcomes[0].status == SUCCEEDED   # the same goal on the reference itself
    follower = goal_follower()
    offset = (0.0, 0.011)
    time, (outcome,) = follow(follower, START + 10.0, offset=offset)
    assert time == START                     # judged from the first tick
    assert (outcome.status, outcome.error_code) == (ABORTED, PATH_TOLERANCE_VIOLATED)
    assert outcome.error_string == ('Aborted due to path tolerance violation: joint b position '
                                    'error -0.011 rad, tolerance 0.01 rad at t = 10.000 s')
    assert follower.source == HOLD and follower.motion is None
    held = follower.reference(START + 5.0)
    np.testing.assert_array_equal(held.positions, [0.0, 0.011])
    assert not held.tracking and not np.any(held.velocities)
    owner = follower.owner()
    assert owner.source == HOLD and owner.trajectory_start is None
    np.testing.assert_array_equal(owner.hold_positions, [0.0, 0.011])


def test_a_velocity_path_tolerance_is_checked_too():
    tolerances, warning = goal_tolerances(DEFAULTS, NAMES, [('a', 0.0, 0.001, 0.0)], [], 0.0)
    assert warning == '' and list(tolerances.path_velocity) == [0.001, 0.0]
    follower = goal_follower(tolerances=tolerances)
    _, (outcome,) = follow(follower, START + 10.0, velocity_offset=(0.002, 0.0))
    assert outcome.error_code == PATH_TOLERANCE_VIOLATED and 'joint a velocity' in \
        outcome.error_string


def test_a_goal_missed_past_its_goal_time_is_goal_tolerance_violated():
    follower = goal_follower()
    # on the path within 0.01, at the end off the goal's 0.005: 1 s (goal_time) to make it
    time, (outcome,) = follow(follower, START + 10.0, offset=(0.008, 0.0))
    assert time == pytest.approx(START + 4.0 + 1.0 + PERIOD)
    assert (outcome.status, outcome.error_code) == (ABORTED, GOAL_TOLERANCE_VIOLATED)
    assert outcome.error_string.startswith(
        'Aborted due to goal_time_tolerance exceeding by 0.0100')
    assert outcome.error_string.endswith('joint a position error -0.008 rad, tolerance 0.005 rad')
    np.testing.assert_allclose(follower.reference(START + 20.0).positions, [0.108, -0.1])


def test_a_goal_time_of_zero_waits_as_long_as_it_takes():
    tolerances, _ = goal_tolerances(DEFAULTS, NAMES, [], [], 0.0)
    no_limit = Tolerances(**{**tolerances.__dict__, 'goal_time': 0.0})
    follower = goal_follower(tolerances=no_limit)
    _, outcomes = follow(follower, START + 60.0, offset=(0.008, 0.0))
    assert outcomes == [] and follower.goal == 'goal'
    _, (outcome,) = follow(follower, START + 61.0, since=START + 60.0, offset=(0.001, 0.0))
    assert outcome.status == SUCCEEDED


def test_a_topic_trajectory_is_judged_with_nobody_to_tell():
    follower = TrajectoryFollower(NAMES)
    follower.start(motion(), JOINT_TRAJECTORY, tolerances=DEFAULTS)
    _, (outcome,) = follow(follower, START + 10.0, offset=(0.02, 0.0))
    assert outcome.goal is None and outcome.error_code == PATH_TOLERANCE_VIOLATED
    assert follower.source == HOLD
    with pytest.raises(ValueError, match='needs tolerances'):
        follower.start(motion(), JOINT_TRAJECTORY)


@pytest.mark.parametrize('source, words', [
    (FOLLOW_JOINT_TRAJECTORY, 'Current goal preempted by new incoming action.'),
    (JOINT_TRAJECTORY, 'Current goal preempted by a trajectory on the joint_trajectory topic.'),
    (PLANNER, "Current goal preempted by the planner's trajectory."),
])
def test_a_new_trajectory_preempts_the_goal_as_jtc_does(source, words):
    follower = goal_follower()
    follow(follower, START + 1.0)
    revision = follower.revision
    tolerances = None if source == PLANNER else DEFAULTS
    (outcome,) = follower.start(motion(START + 1.0), source, goal='second'
                                if source == FOLLOW_JOINT_TRAJECTORY else None,
                                tolerances=tolerances)
    assert (outcome.goal, outcome.status, outcome.error_code) == ('goal', ABORTED, INVALID_GOAL)
    assert outcome.error_string == words
    assert follower.source == source and follower.revision > revision


def test_cancel_stops_from_the_reference_state_and_ends_canceled_at_rest():
    follower = goal_follower()
    follow(follower, START + 1.5)
    time = START + 1.5
    before = follower.reference(time)
    assert follower.cancel('goal', time)
    assert not follower.cancel('goal', time)            # already stopping
    assert not follower.cancel('another', time)
    assert follower.source == STOPPING
    after = follower.reference(time)
    np.testing.assert_allclose(after.positions, before.positions, atol=1e-15)
    np.testing.assert_allclose(after.velocities, before.velocities, atol=1e-15)
    stop = follower.motion.trajectory
    stop_time = np.abs(before.velocities) / ACCELERATIONS
    assert stop.end_time == pytest.approx(time + stop_time.max())
    rest = before.positions + before.velocities * stop_time / 2
    np.testing.assert_allclose(stop.goal, rest, atol=1e-15)
    # far off on the way down: no path tolerance while stopping; moving at the end: waits
    end, outcomes = follow(follower, stop.end_time + STOP_SETTLE_TIME / 2, since=time + PERIOD,
                           offset=(0.05, 0.0), velocity_offset=(0.02, 0.0))
    assert outcomes == []
    end, (outcome,) = follow(follower, stop.end_time + STOP_SETTLE_TIME, since=end)
    assert (outcome.goal, outcome.status, outcome.error_code) == ('goal', CANCELED, SUCCESSFUL)
    assert outcome.error_string.startswith('Goal canceled: the arm stopped at')
    owner = follower.owner()
    assert (owner.source, owner.moving) == (STOPPING, False)
    np.testing.assert_allclose(owner.hold_positions, rest, atol=1e-15)


def test_a_stop_let_go_after_the_settle_time_says_so():
    follower = goal_follower()
    follow(follower, START + 1.0)
    follower.cancel('goal', START + 1.0)
    end = follower.motion.trajectory.end_time
    time, (outcome,) = follow(follower, end + 2 * STOP_SETTLE_TIME, since=START + 1.01,
                              velocity_offset=(0.05, 0.0))
    assert time > end + STOP_SETTLE_TIME and outcome.status == CANCELED
    assert outcome.error_string.endswith('(still moving when it was let go)')


def test_query_answers_only_within_the_running_trajectory():
    follower = goal_follower()
    assert follower.query(START - 0.5) is None and follower.query(START + 4.0) is None
    assert same(follower.query(START + 2.0), motion().sample(START + 2.0))
    assert TrajectoryFollower(NAMES).query(START) is None


def test_goal_tolerances_resolve_as_jointtolerance_says():
    tolerances, warning = goal_tolerances(
        DEFAULTS, NAMES, [('b', 0.02, 0.0, -1.0)], [('a', -1.0, 0.0, 0.0), ('b', 0.0, 0.3, 0.0)],
        2.5)
    assert warning == ''
    assert list(tolerances.path_position) == [0.01, 0.02]      # > 0 replaces, 0 keeps
    assert list(tolerances.goal_position) == [0.0, 0.005]      # -1 erases
    assert list(tolerances.goal_velocity) == [0.01, 0.3]
    assert tolerances.goal_time == 2.5
    erased, _ = goal_tolerances(DEFAULTS, NAMES, [], [], -1.0)
    assert erased.goal_time == 0.0


@pytest.mark.parametrize('path, goal, time, words', [
    ([('c', 0.1, 0.0, 0.0)], [], 0.0, "joint 'c' of the path_tolerance is not a joint"),
    ([], [('a', -0.5, 0.0, 0.0)], 0.0, 'the goal position tolerance of a is -0.5'),
    ([], [], -2.0, 'goal_time_tolerance is -2'),
    ([('a', math.nan, 0.0, 0.0)], [], 0.0, 'the path position tolerance of a is nan'),
])
def test_illegal_goal_tolerances_fall_back_to_the_defaults(path, goal, time, words):
    tolerances, warning = goal_tolerances(DEFAULTS, NAMES, path, goal, time)
    assert tolerances is DEFAULTS
    assert warning.startswith(words) and warning.endswith('using the default tolerances')


def test_the_hold_reference_is_a_copy_at_rest():
    follower = goal_follower()
    estimate = np.array([0.0, 0.02])
    reference = follower.reference(START)
    follower.judge(START, reference, estimate, np.zeros(2))
    estimate[1] = 5.0
    assert follower.reference(START + 1.0).positions[1] == 0.02
    assert same(follower.reference(START + 1.0), hold([0.0, 0.02]))
