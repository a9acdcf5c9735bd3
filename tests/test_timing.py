"""How a planned path is timed (kapvik_planner.timing): LSPB as planned, or time-optimal
along the same via points, checked again; and the planner's motions and missions with it.
Pure, no ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description.attitude import Attitude
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.missions import plan_mission
from kapvik_planner.motions import MotionPlanner
from kapvik_planner.planning import check_feasibility, dynamics_torque_model, plan_route
from kapvik_planner.time_optimal import TimeOptimalTrajectory
from kapvik_planner.timing import LSPB, TIME_OPTIMAL, Timing, timed_reference
from kapvik_planner.trajectory import sample_at_rate


def test_lspb_keeps_the_plan_and_time_optimal_is_faster_within_the_margin(robot):
    plan = plan_route(robot, robot.scenario('stowage_to_navigation'))
    model = dynamics_torque_model(robot)
    assert timed_reference(robot, plan, Timing(LSPB), torque_model=model) is plan.trajectory
    timed = timed_reference(robot, plan, Timing(TIME_OPTIMAL, 0.2), torque_model=model,
                            checker=ClearanceChecker(robot))
    assert isinstance(timed, TimeOptimalTrajectory)
    assert timed.duration < plan.duration / 2
    violations, peaks = check_feasibility(robot, timed, model)
    assert not violations
    assert np.all(peaks <= 0.8 * np.asarray(robot.torque_limits) + 1e-6)
    np.testing.assert_array_equal(timed.via_points[[0, -1]], plan.trajectory.via_points[[0, -1]])


@pytest.mark.parametrize('kind, margin', [('fast', 0.1), (LSPB, 1.0)])
def test_a_timing_out_of_its_choices_or_range_is_refused(kind, margin):
    with pytest.raises(ValueError, match='timing must be one of|torque margin'):
        Timing(kind, margin)


def test_a_motion_from_rest_is_timed_as_asked(robot):
    motions = MotionPlanner(robot, dynamics_torque_model(robot), ClearanceChecker(robot))
    start = np.array(robot.configuration('navigation').positions) + [0.3, 0.0, 0.0, 0.0]
    goal = motions.configuration_goal('navigation')
    lspb = motions.plan(start, goal)
    fast = motions.plan(start, goal, timing=Timing(TIME_OPTIMAL))
    assert lspb.trajectory is lspb.plan.trajectory and lspb.timing == LSPB
    assert fast.timing == TIME_OPTIMAL and 'time-optimal' in fast.summary
    assert fast.trajectory.duration < lspb.trajectory.duration
    _, (q, _, _) = sample_at_rate(fast.trajectory, robot.control.rate)
    np.testing.assert_allclose(q[-1], goal.positions, atol=1e-12)


def test_the_sortie_on_a_slope_timed_time_optimally_carries_its_sample(robot):
    tilt = Attitude(0.0, math.radians(10.0))
    tilted = robot.with_attitude(tilt)
    plan = plan_mission(tilted, robot.mission('sample_return'), timing=Timing(TIME_OPTIMAL),
                        attitude=tilt, checker=ClearanceChecker(robot))
    lspb = plan_mission(tilted, robot.mission('sample_return'))
    assert plan.duration < lspb.duration / 3
    for leg in plan.legs:
        assert isinstance(leg.reference, TimeOptimalTrajectory)
        assert leg.reference.payload is leg.payload     # the sample while it is carried
        model = dynamics_torque_model(tilted.with_payload(leg.payload))
        violations, peaks = check_feasibility(tilted, leg.reference, model)
        assert not violations
        assert np.all(peaks <= 0.9 * np.asarray(robot.torque_limits) + 1e-6), leg.name
