"""Clearance of the links and the scoop against the ground, the deck and the container."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription, Route
from kapvik_planner.clearance import CONTACT_TOLERANCE, ClearanceChecker, ClearanceError
from kapvik_planner.planning import plan_between, plan_route

RATE = 100.0   # Hz: the control rate the planner validates at


@pytest.fixture(scope='module')
def checker(robot: RobotDescription) -> ClearanceChecker:
    return ClearanceChecker(robot)


def sampled(robot: RobotDescription, start: str, goal: str
            ) -> tuple[np.ndarray, np.ndarray]:
    times, q, _, _ = plan_between(robot, start, goal).sample_at_rate(RATE)
    return times, q


def test_the_reports_routes_and_the_sortie_are_clear(robot: RobotDescription,
                                                     checker: ClearanceChecker) -> None:
    pairs = [(route.start, route.goal) for route in robot.scenarios]
    pairs += [(leg.start, leg.goal) for leg in robot.mission('sample_return').legs]
    for start, goal in pairs:
        times, q = sampled(robot, start, goal)
        report = checker.require_clear(
            times, q, scoop_may_touch_ground=checker.scoop_may_touch_ground(start, goal),
            what=f'{start} -> {goal}')
        assert report.clear
        assert report.minimum > 0.005, f'{start} -> {goal}: {report.clearances}'


def test_a_route_through_the_deck_is_rejected_naming_link_time_and_obstacle(
        robot: RobotDescription, checker: ClearanceChecker) -> None:
    navigation = robot.configuration('navigation').positions
    # from the navigation pose, open the elbow: the locked tip swings down into the deck
    into_deck = (navigation[0], navigation[1], math.radians(-60.0), navigation[3])
    route = Route(name='navigation_into_deck', start='navigation', goal='into_deck',
                  via_points=(navigation, into_deck), segment_times=(40.0,),
                  acceleration_scale=5e-3, source='test')
    times, q, _, _ = plan_route(robot, route).sample_at_rate(RATE)
    with pytest.raises(ClearanceError) as error:
        checker.require_clear(times, q, what=route.name)
    collision = error.value.collision
    assert collision.obstacle == 'deck'
    assert collision.body in ('scoop', 'forearm_link')
    assert 0.0 < collision.time < 40.0
    message = str(error.value)
    assert message.startswith('navigation_into_deck: ')
    assert collision.body in message and 'the deck' in message
    assert f't = {collision.time:.2f} s' in message
    # the tip ends 8 mm into the deck top (its ball of 0.04 m)
    assert collision.depth == pytest.approx(
        robot.scene.deck.upper[2] - (-0.098) + 0.04, abs=2e-3)


def test_only_the_scoop_and_only_on_the_retrieval_legs_may_touch_the_ground(
        robot: RobotDescription, checker: ClearanceChecker) -> None:
    assert checker.scoop_may_touch_ground('stowage', 'sample_retrieval')
    assert checker.scoop_may_touch_ground('scoop', 'sample_retrieval')
    assert not checker.scoop_may_touch_ground('sample_transfer', 'dump')
    times, q = sampled(robot, 'sample_retrieval', 'scoop')
    assert checker.check(times, q, scoop_may_touch_ground=True).clear
    report = checker.check(times, q, scoop_may_touch_ground=False)
    assert [(c.body, c.obstacle, c.time) for c in report.collisions] == [
        ('scoop', 'ground', 0.0)]
    # a link reaching the ground is refused whatever the leg: the upper arm level, the
    # forearm straight down 0.46 m from the elbow, 0.15 m past the ground
    down = np.radians([[0.0, -90.0, 90.0, 0.0]] * 2)
    report = checker.check([0.0, 1.0], down, scoop_may_touch_ground=True)
    assert any(c.body == 'forearm_link' and c.obstacle == 'ground' for c in report.collisions)


def test_resting_on_a_surface_is_contact_not_collision(robot: RobotDescription,
                                                       checker: ClearanceChecker) -> None:
    retrieval = np.array([robot.configuration('sample_retrieval').positions])
    report = checker.check([0.0], retrieval, scoop_may_touch_ground=True)
    assert report.clear
    assert CONTACT_TOLERANCE <= 1e-3


def test_bad_input_is_refused(robot: RobotDescription, checker: ClearanceChecker) -> None:
    with pytest.raises(ValueError, match=r'positions must be \(N, 4\)'):
        checker.check([0.0], np.zeros((1, 3)))
    with pytest.raises(ValueError, match='finite'):
        checker.check([0.0], np.full((1, 4), np.nan))
