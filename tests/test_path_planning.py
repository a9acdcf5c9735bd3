"""The path planner: every plan clear at the control rate and feasible, straight synchronised
segments, described routes first, deterministic for a seed, refusals with reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.path_planning import (
    DESCRIBED,
    DIRECT,
    PLANNED,
    PathPlanner,
    PathPlanningError,
    synchronized_trajectory,
)
from kapvik_planner.planning import check_feasibility, dynamics_torque_model
from scene_helpers import clear_configurations

PAIRS = 20
PAIR_SEED = 3


@pytest.fixture(scope='module')
def planner(robot: RobotDescription) -> PathPlanner:
    return PathPlanner(robot)


@pytest.fixture(scope='module')
def seeded_plans(planner: PathPlanner) -> list[tuple[np.ndarray, np.ndarray, object]]:
    points = clear_configurations(planner.robot, planner.checker, 2 * PAIRS, PAIR_SEED)
    return [(start, goal, planner.plan(start, goal))
            for start, goal in zip(points[0::2], points[1::2], strict=True)]


def test_every_seeded_plan_is_clear_and_feasible(robot: RobotDescription, planner: PathPlanner,
                                                  seeded_plans: list) -> None:
    checker = ClearanceChecker(robot)
    model = dynamics_torque_model(robot)
    kinds = set()
    for start, goal, result in seeded_plans:
        kinds.add(result.kind)
        times, q, _, _ = result.plan.sample_at_rate(robot.control.rate)
        assert checker.check(times, q).clear, result.route.name
        violations, _ = check_feasibility(robot, result.plan.trajectory, model)
        assert violations == []
        np.testing.assert_array_equal(result.via_points[0], start)
        np.testing.assert_array_equal(result.via_points[-1], goal)
        assert np.all(q >= robot.lower_limits - 1e-9) and np.all(q <= robot.upper_limits + 1e-9)
        assert result.kind in (DIRECT, PLANNED)
        assert (result.kind == DIRECT) == (len(result.via_points) == 2)
    assert kinds == {DIRECT, PLANNED}   # both strategies are exercised by these pairs


def test_a_planned_pair_is_one_whose_direct_motion_collides(robot: RobotDescription,
                                                            planner: PathPlanner,
                                                            seeded_plans: list) -> None:
    checker = ClearanceChecker(robot)
    for start, goal, result in seeded_plans:
        if result.kind != PLANNED:
            continue
        direct = synchronized_trajectory(robot, np.stack([start, goal]),
                                         acceleration_scale=planner.acceleration_scale)
        times = np.arange(0.0, direct.duration, 1.0 / robot.control.rate)
        assert not checker.check(times, direct.sample(times)[0]).clear


def test_segments_are_straight_whole_seconds_and_within_speed_limits(
        robot: RobotDescription, seeded_plans: list) -> None:
    margin = robot.planning.segment_time_margin
    for _, _, result in seeded_plans:
        trajectory = result.plan.trajectory
        assert np.all(trajectory.segment_times == np.round(trajectory.segment_times))
        assert np.all(trajectory.segment_peak_velocities <= robot.velocity_limits + 1e-9)
        assert np.all(trajectory.accelerations
                      <= robot.max_accelerations * result.plan.acceleration_scale * (1 + 1e-12))
        for index in range(trajectory.segment_count):
            begin, end = trajectory.segment_boundaries[index:index + 2]
            times = np.linspace(begin, end, 41)
            q = trajectory.sample(times)[0]
            before, after = trajectory.via_points[index:index + 2]
            progress = (q - before) / np.where(after != before, after - before, 1.0)
            moving = after != before
            # every moving joint at the same fraction of its way: a straight joint-space edge
            np.testing.assert_allclose(progress[:, moving],
                                       np.repeat(progress[:, moving][:, :1], moving.sum(), 1),
                                       atol=1e-9)
        # no segment could be a whole second shorter at the margin (as default_route)
        distances = np.abs(np.diff(trajectory.via_points, axis=0))
        limits = robot.max_accelerations * result.plan.acceleration_scale
        shortest = np.max(np.maximum(2.0 * np.sqrt(distances / limits),
                                     distances / robot.velocity_limits), axis=1)
        assert np.all(trajectory.segment_times >= margin * shortest - 1e-9)


def test_the_same_seed_gives_the_same_planned_path(planner: PathPlanner,
                                                   seeded_plans: list) -> None:
    start, goal, result = next(item for item in seeded_plans if item[2].kind == PLANNED)
    again = PathPlanner(planner.robot, checker=planner.checker).plan(start, goal)
    np.testing.assert_array_equal(again.via_points, result.via_points)
    assert again.seed == result.seed


def test_described_pairs_keep_their_routes(robot: RobotDescription,
                                           planner: PathPlanner) -> None:
    result = planner.plan_named('stowage', 'navigation')
    assert result.kind == DESCRIBED
    np.testing.assert_array_equal(result.via_points,
                                  robot.scenario('stowage_to_navigation').via_points)
    reverse = planner.plan_named('sample_transfer', 'sample_retrieval')
    assert reverse.kind == DESCRIBED and reverse.route.source.startswith('reverse of')


def test_a_named_pair_without_a_route_is_planned_and_clear(robot: RobotDescription,
                                                           planner: PathPlanner) -> None:
    result = planner.plan_named('navigation', 'sample_transfer')
    assert result.kind in (DIRECT, PLANNED)
    times, q, _, _ = result.plan.sample_at_rate(robot.control.rate)
    assert ClearanceChecker(robot).check(times, q).clear
    default = sum(planner.robot.route('stowage', 'navigation').segment_times)
    assert result.duration < default


@pytest.mark.parametrize('start, message', [
    ([0.0, math.nan, 0.0, 0.0], 'finite'),
    ([0.0, 0.0, 0.0], '4 joint positions'),
    ([0.0, 2.0, 0.0, 0.0], 'shoulder_joint at 114.592 deg is outside its limits'),
    ([0.0, -math.pi / 2, math.radians(110.0), 0.0], 'into the ground'),
])
def test_bad_ends_are_refused_with_the_reason(planner: PathPlanner, start: list,
                                              message: str) -> None:
    with pytest.raises(ValueError, match=message):
        planner.plan(start, planner.robot.configuration('navigation').positions)


def test_the_same_start_and_goal_is_nothing_to_plan(planner: PathPlanner) -> None:
    q = planner.robot.configuration('navigation').positions
    with pytest.raises(ValueError, match='nothing to plan'):
        planner.plan(q, q)


def test_no_path_within_the_iterations_is_refused_with_the_reason(
        planner: PathPlanner, seeded_plans: list) -> None:
    hurried = PathPlanner(planner.robot, checker=planner.checker, attempts=2, max_iterations=1)
    refusals = []
    for start, goal, result in seeded_plans:
        if result.kind != PLANNED:
            continue
        try:
            hurried.plan(start, goal)
        except PathPlanningError as error:
            refusals.append(str(error))
    # one RRTConnect iteration joins the two trees only where one random state sees both ends
    assert refusals
    assert all('no clear plan after 2 OMPL runs' in text and 'in 1 iterations' in text
               for text in refusals)
