"""The planner's motion monitor: the reading window, the rest check, feedback and endings."""

from __future__ import annotations

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_planner.motion_monitor import (
    STALE_AFTER,
    MotionMonitor,
    preempted,
    progress,
)
from kapvik_planner.planning import plan_between

MS = 1_000_000          # ns
WINDOW = 250 * MS       # ns: the default rest_window, 0.25 s


def positions(robot: RobotDescription, name: str) -> np.ndarray:
    return np.array(robot.configuration(name).positions)


def filled(robot: RobotDescription, name: str, offset: object = 0.0,
           times_ms: range = range(0, 300, 10)) -> MotionMonitor:
    """A monitor that read the configuration (plus offset) every 10 ms up to 290 ms."""
    monitor = MotionMonitor(robot, '/joint_states')
    for time in times_ms:
        monitor.add_reading(time * MS, positions(robot, name) + offset, WINDOW)
    return monitor


def test_the_window_keeps_the_last_rest_window_and_survives_a_clock_reset(
        robot: RobotDescription) -> None:
    monitor = filled(robot, 'stowage')
    times = [time for time, _ in monitor.readings]
    assert times[0] == 40 * MS and times[-1] == 290 * MS    # 290 - 250 ms and later
    monitor.add_reading(5 * MS, positions(robot, 'navigation'), WINDOW)   # sim reset
    assert [time for time, _ in monitor.readings] == [5 * MS]
    np.testing.assert_array_equal(monitor.latest, positions(robot, 'navigation'))
    bounded = MotionMonitor(robot, '/joint_states', max_readings=3)
    for _ in range(5):       # a stalled clock: the time window alone would keep them all
        bounded.add_reading(0, positions(robot, 'stowage'), WINDOW)
    assert len(bounded.readings) == 3


def test_rest_at_a_named_configuration(robot: RobotDescription) -> None:
    noise = np.array([0.004, -0.003, 0.002, 0.0])
    rest = filled(robot, 'sample_transfer', noise).rest(300 * MS, rest_window=0.25,
                                                        tolerance=0.01)
    assert rest.configuration == 'sample_transfer' and rest.reason == ''
    assert rest.mean is not None
    np.testing.assert_allclose(rest.mean, positions(robot, 'sample_transfer') + noise)
    # one reading in the window off by more than the tolerance is enough to refuse
    monitor = filled(robot, 'sample_transfer')
    monitor.add_reading(295 * MS, positions(robot, 'sample_transfer') + [0, 0, 0.02, 0],
                        WINDOW)
    assert monitor.rest(300 * MS, rest_window=0.25, tolerance=0.01).configuration is None


def test_no_rest_says_why(robot: RobotDescription) -> None:
    empty = MotionMonitor(robot, '/arm/joint_states')
    rest = empty.rest(0, rest_window=0.25, tolerance=0.01)
    assert rest.configuration is None and rest.mean is None
    assert rest.reason == 'no joint state received on /arm/joint_states yet'

    monitor = filled(robot, 'stowage')
    stale = 290 * MS + round((0.25 + STALE_AFTER) * 1e9) + MS
    rest = monitor.rest(stale, rest_window=0.25, tolerance=0.01)
    assert rest.configuration is None and rest.mean is None
    assert rest.reason == 'the last joint state is 1.25 s old: is the encoder running?'
    assert monitor.rest(stale - 2 * MS, rest_window=0.25, tolerance=0.01).configuration \
        == 'stowage'

    rest = filled(robot, 'stowage', [0.0, 0.2, 0.0, 0.0]).rest(
        300 * MS, rest_window=0.25, tolerance=0.01)
    assert rest.configuration is None and rest.mean is not None and rest.positions is None
    assert rest.reason == ('the arm rests outside the joint limits: shoulder_joint at 101.5 '
                           'deg (limits [-90, 90] deg)')
    moving = filled(robot, 'navigation')
    moving.add_reading(295 * MS, positions(robot, 'navigation') + [0.0, 0.0, 0.05, 0.0],
                       WINDOW)
    rest = moving.rest(300 * MS, rest_window=0.25, tolerance=0.01)
    assert rest.positions is None and rest.reason.startswith('the arm is not at rest: its '
                                                             'readings of the last 0.25 s')
    assert 'elbow_joint' in rest.reason


def test_an_arm_at_rest_away_from_every_configuration_rests_at_its_mean(
        robot: RobotDescription) -> None:
    offset = np.array([0.1, -0.2, 0.05, 0.0])
    rest = filled(robot, 'navigation', offset).rest(300 * MS, rest_window=0.25, tolerance=0.01)
    assert rest.configuration is None and rest.reason == ''
    np.testing.assert_allclose(rest.positions, positions(robot, 'navigation') + offset)
    # a joint at its limit, half its readings beyond it: the pose is clipped to the limit
    at_limit = filled(robot, 'stowage', [0.5, 3e-4, 0.3, 0.0]).rest(
        300 * MS, rest_window=0.25, tolerance=5e-4)
    assert at_limit.positions is not None
    assert at_limit.positions[1] == robot.upper_limits[1]


def test_the_pose_the_controller_holds_is_where_the_arm_rests(robot: RobotDescription
                                                             ) -> None:
    held = positions(robot, 'navigation') + [0.0, 0.0, 0.004, 0.0]
    monitor = filled(robot, 'navigation')
    rest = monitor.rest(300 * MS, rest_window=0.25, tolerance=0.01, held=held)
    assert rest.configuration is None and rest.positions is held
    rest = monitor.rest(300 * MS, rest_window=0.25, tolerance=0.001, held=held)
    assert rest.positions is None and 'where the controller holds it' in rest.reason
    exact = monitor.rest(300 * MS, rest_window=0.25, tolerance=0.01,
                         held=positions(robot, 'navigation'))
    assert exact.configuration == 'navigation'


def test_progress_and_preemption() -> None:
    assert progress(-1.0, 10.0) == (0.0, 10.0)
    assert progress(2.5, 10.0) == (0.25, 7.5)
    assert progress(12.0, 10.0) == (1.0, 0.0)
    assert progress(0.0, 0.0) == (1.0, 0.0)
    outcome = preempted('navigation')
    assert not outcome.success and outcome.error.size == 0
    assert outcome.message == "preempted by a request to 'navigation'"


def test_feedback_before_during_and_after_the_motion(robot: RobotDescription) -> None:
    reference = plan_between(robot, 'stowage', 'navigation').trajectory
    duration = reference.duration
    monitor = filled(robot, 'stowage', [0.0, 0.001, 0.0, 0.0])
    before = monitor.feedback(reference, -0.2)       # within the start delay
    assert (before.progress, before.elapsed, before.remaining) == (0.0, 0.0, duration)
    np.testing.assert_allclose(before.tracking_error, [0.0, -0.001, 0.0, 0.0], atol=1e-15)

    during = monitor.feedback(reference, 30.0)
    assert during.progress == pytest.approx(30.0 / duration)
    assert (during.elapsed, during.remaining) == (30.0, duration - 30.0)
    np.testing.assert_allclose(during.tracking_error,
                               reference.sample(30.0)[0] - monitor.latest)

    after = monitor.feedback(reference, duration + 3.0)
    assert (after.progress, after.remaining) == (1.0, 0.0)
    np.testing.assert_allclose(after.tracking_error,
                               positions(robot, 'navigation') - monitor.latest, atol=1e-12)
    unmeasured = MotionMonitor(robot, '/joint_states').feedback(reference, 30.0)
    assert unmeasured.tracking_error.size == 0


def test_the_endings_of_a_motion(robot: RobotDescription) -> None:
    goal = positions(robot, 'navigation')
    settings = {'duration': 100.0, 'goal_tolerance': 0.0005, 'settle_timeout': 10.0}
    near = filled(robot, 'navigation', [0.0, 0.0003, -0.0001, 0.0])
    settled = near.outcome('navigation', goal, stopping=False, elapsed=101.0, **settings)
    assert settled is not None and settled.success
    assert settled.message == "settled at 'navigation': largest error 0.0003 rad on " \
                              'shoulder_joint'
    np.testing.assert_allclose(settled.error, [0.0, -0.0003, 0.0001, 0.0], atol=1e-15)

    # a cancel's stop settles where the stop put its rest: canceled, not a success
    stop = goal + [0.0, 0.0003, -0.0001, 0.0]
    canceled = near.outcome('navigation', stop, stopping=True, elapsed=101.0, **settings)
    assert canceled is not None and not canceled.success
    assert canceled.message == ("canceled: stopped on the way to 'navigation' at "
                                f'{np.degrees(stop).round(3).tolist()} deg')

    far = filled(robot, 'navigation', [0.0, 0.0, 0.002, 0.0])
    assert far.outcome('navigation', goal, stopping=False, elapsed=109.9, **settings) is None
    late = far.outcome('navigation', goal, stopping=False, elapsed=110.1, **settings)
    assert late is not None and not late.success
    assert late.message == ("did not settle at 'navigation' within 10 s of the planned end: "
                            'error 0.002 rad on elbow_joint (goal_tolerance 0.0005 rad)')
    # the window's mean settles, not the latest reading
    noisy = filled(robot, 'navigation')
    noisy.add_reading(295 * MS, goal + [0.0, 0.0, 0.004, 0.0], WINDOW)
    outcome = noisy.outcome('navigation', goal, stopping=False, elapsed=101.0, **settings)
    assert outcome is not None and outcome.success
    assert np.abs(outcome.error[2]) == pytest.approx(0.004 / len(noisy.readings))

    unmeasured = MotionMonitor(robot, '/joint_states')
    assert unmeasured.outcome('navigation', goal, stopping=False, elapsed=101.0,
                              **settings) is None
    never = unmeasured.outcome('navigation', goal, stopping=True, elapsed=111.0, **settings)
    assert never is not None and not never.success and np.all(np.isinf(never.error))
    assert 'did not settle' in never.message

