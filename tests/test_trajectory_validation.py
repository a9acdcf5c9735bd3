"""kapvik_controller.trajectory_validation: joint_trajectory_controller's checks, the
takeover of the current reference, the arm's limits and its scene (pure: no ROS)."""

from __future__ import annotations

import math

from control_msgs.action import FollowJointTrajectory
import numpy as np
import pytest

from kapvik_common.trajectory_io import TrajectoryArrays
from kapvik_controller import trajectory_validation as validation
from kapvik_controller.reference import InterpolatedTrajectory, Reference, hold
from kapvik_controller.trajectory_validation import (
    INVALID_GOAL,
    INVALID_JOINTS,
    OLD_HEADER_TIMESTAMP,
    TrajectoryRefused,
    TrajectoryValidator,
    ValidationOptions,
)
from kapvik_description.arrays import read_only_array

NANOSECONDS = 1_000_000_000
NOW_NS = 100 * NANOSECONDS
TIMES = (2.0, 4.0, 6.0, 8.0)


@pytest.fixture(scope='module')
def validator(robot) -> TrajectoryValidator:
    return TrajectoryValidator(robot, ValidationOptions(rate=robot.control.rate))


def configuration(robot, name: str) -> np.ndarray:
    return np.array(robot.configuration(name).positions)


def received(robot, positions, velocities=None, accelerations=None, times=TIMES,
             names=None, stamp_ns: int = 0) -> TrajectoryArrays:
    return TrajectoryArrays(
        stamp_ns, '', tuple(robot.joint_names if names is None else names),
        np.round(np.asarray(times) * NANOSECONDS).astype(np.int64), np.asarray(positions, float),
        None if velocities is None else np.asarray(velocities, float),
        None if accelerations is None else np.asarray(accelerations, float))


def small_motion(robot) -> np.ndarray:
    """Four points from navigation, each joint a few degrees."""
    return configuration(robot, 'navigation') + np.radians(
        [[1.0, 1.0, -1.0, -1.0], [2.0, 2.0, -2.0, -2.0], [3.0, 2.0, -3.0, -2.0],
         [4.0, 2.0, -4.0, -2.0]])


def refusal(validator, trajectory: TrajectoryArrays, current=None, **options) -> TrajectoryRefused:
    current = hold(configuration(validator.robot, 'navigation')) if current is None else current
    with pytest.raises(TrajectoryRefused) as caught:
        validator.prepare(trajectory, now_ns=NOW_NS, current=current, **options)
    return caught.value


def test_error_codes_are_follow_joint_trajectorys():
    result = FollowJointTrajectory.Result
    for name in ('SUCCESSFUL', 'INVALID_GOAL', 'INVALID_JOINTS', 'OLD_HEADER_TIMESTAMP',
                 'PATH_TOLERANCE_VIOLATED', 'GOAL_TOLERANCE_VIOLATED'):
        assert getattr(validation, name) == getattr(result, name), name


# -- JTC's checks ----------------------------------------------------------------------------

def test_joint_names_in_any_order_are_put_in_the_arms(robot, validator):
    positions = small_motion(robot)
    order = [2, 0, 3, 1]
    names = [robot.joint_names[index] for index in order]
    prepared = validator.prepare(received(robot, positions[:, order], names=names),
                                 now_ns=NOW_NS, current=hold(configuration(robot, 'navigation')))
    np.testing.assert_array_equal(prepared.trajectory.positions[1:], positions)


@pytest.mark.parametrize('names, words', [
    (('azimuth_joint', 'shoulder_joint', 'elbow_joint'), 'joints wrist_joint are missing'),
    (('azimuth_joint', 'shoulder_joint', 'elbow_joint', 'gripper'), "'gripper' is not a joint"),
    (('azimuth_joint', 'azimuth_joint', 'elbow_joint', 'wrist_joint'), 'named twice'),
    ((), 'names no joints'),
])
def test_bad_joint_names_are_invalid_joints(robot, validator, names, words):
    positions = np.zeros((len(TIMES), len(names)))
    error = refusal(validator, received(robot, positions, names=names))
    assert error.error_code == INVALID_JOINTS and words in str(error)


def test_a_partial_goal_holds_the_missing_joints_where_allowed(robot):
    partial = TrajectoryValidator(robot, ValidationOptions(rate=100.0,
                                                           allow_partial_joints_goal=True))
    current = configuration(robot, 'navigation')
    positions = small_motion(robot)
    prepared = partial.prepare(
        received(robot, positions[:, :3], np.zeros((4, 3)), names=robot.joint_names[:3]),
        now_ns=NOW_NS, current=hold(current))
    trajectory = prepared.trajectory
    np.testing.assert_array_equal(trajectory.positions[:, 3], current[3])
    np.testing.assert_array_equal(trajectory.velocities[:, 3], 0.0)
    np.testing.assert_array_equal(trajectory.positions[1:, :3], positions[:, :3])


@pytest.mark.parametrize('change, code, words', [
    (lambda t: {'times': (), 'positions': np.zeros((0, 4))}, INVALID_GOAL, 'no points'),
    (lambda t: {'accelerations': np.zeros((4, 4))}, INVALID_GOAL, 'need velocities'),
    (lambda t: {'positions': np.where(np.arange(4) == 2, math.nan, t)}, INVALID_GOAL,
     'positions of joint elbow_joint is nan'),
    (lambda t: {'times': (2.0, 4.0, 4.0, 8.0)}, INVALID_GOAL, 'point 2 at 4 s comes after'),
    (lambda t: {'times': (-1.0, 4.0, 6.0, 8.0)}, INVALID_GOAL, 'negative time_from_start'),
    (lambda t: {'velocities': np.where(np.arange(4) == 1, 0.01, 0.0) * np.ones((4, 1))},
     INVALID_GOAL, "joint shoulder_joint: the last point's velocity is 0.01 rad/s"),
    (lambda t: {'stamp_ns': 50 * NANOSECONDS}, OLD_HEADER_TIMESTAMP,
     'stamped 50.000 s ends at 58.000 s, before now (100.000 s)'),
])
def test_jtcs_checks(robot, validator, change, code, words):
    positions = small_motion(robot)
    fields = {'positions': positions, **change(positions)}
    error = refusal(validator, received(robot, **fields))
    assert error.error_code == code and words in str(error), str(error)


def test_a_moving_end_is_taken_where_allowed(robot):
    lenient = TrajectoryValidator(robot, ValidationOptions(
        rate=100.0, allow_nonzero_velocity_at_trajectory_end=True))
    positions = small_motion(robot)
    velocities = np.zeros_like(positions)
    velocities[-1, 0] = 0.001
    prepared = lenient.prepare(received(robot, positions, velocities), now_ns=NOW_NS,
                               current=hold(configuration(robot, 'navigation')))
    assert prepared.trajectory.velocities[-1, 0] == 0.001


def test_a_stamp_in_the_past_whose_end_is_ahead_is_not_old(robot, validator):
    """JTC refuses only a trajectory that ends before now; this one runs on from where it
    is now, which is where the arm holds."""
    positions = small_motion(robot)
    started = NOW_NS - 3 * NANOSECONDS        # 3 s into it: between points 0 and 1
    trajectory = InterpolatedTrajectory(started * 1e-9, TIMES, positions)
    current = trajectory.sample(NOW_NS * 1e-9)
    prepared = validator.prepare(received(robot, positions, stamp_ns=started), now_ns=NOW_NS,
                                 current=hold(current.positions))
    assert not prepared.prepended and prepared.trajectory.start_time == started * 1e-9


# -- the takeover ----------------------------------------------------------------------------

def test_a_trajectory_after_now_starts_from_the_current_reference_state(robot, validator):
    positions = small_motion(robot)
    velocities = np.gradient(positions, np.array(TIMES), axis=0)
    velocities[-1] = 0.0
    current = Reference(read_only_array(configuration(robot, 'navigation')),
                        read_only_array([0.001, 0.0, -0.002, 0.0]),
                        read_only_array([0.0, 0.0005, 0.0, 0.0]), tracking=True)
    prepared = validator.prepare(received(robot, positions, velocities, stamp_ns=NOW_NS + 10 ** 9),
                                 now_ns=NOW_NS, current=current)
    trajectory = prepared.trajectory
    assert prepared.prepended and trajectory.interpolation == 'cubic'
    assert trajectory.start_time == NOW_NS * 1e-9
    np.testing.assert_allclose(trajectory.times_from_start, (0.0, 3.0, 5.0, 7.0, 9.0))
    at_now = trajectory.sample(NOW_NS * 1e-9)
    np.testing.assert_array_equal(at_now.positions, current.positions)
    np.testing.assert_array_equal(at_now.velocities, current.velocities)
    np.testing.assert_array_equal(trajectory.positions[1:], positions)


def test_a_trajectory_stamped_0_taken_up_later_starts_then_from_the_reference_there(
        robot, validator):
    """restart: the checks ran beside the loop, the controller takes the trajectory up a
    while after its receipt; "start now" is then, from the reference of then."""
    positions = small_motion(robot)
    velocities = np.gradient(positions, np.array(TIMES), axis=0)
    velocities[-1] = 0.0
    at_receipt = hold(configuration(robot, 'navigation'))
    prepared = validator.prepare(received(robot, positions, velocities), now_ns=NOW_NS,
                                 current=at_receipt)
    later_ns = NOW_NS + 150_000_000
    moved = Reference(read_only_array(configuration(robot, 'navigation') + 0.001),
                      read_only_array([0.002, 0.0, 0.0, 0.0]), read_only_array(np.zeros(4)),
                      tracking=True)
    restarted = validator.restart(received(robot, positions, velocities), prepared,
                                  now_ns=later_ns, current=moved)
    assert prepared.trajectory.start_time == NOW_NS * 1e-9
    assert restarted.trajectory.start_time == later_ns * 1e-9 and restarted.prepended
    np.testing.assert_allclose(restarted.trajectory.times_from_start,
                               prepared.trajectory.times_from_start)
    at_start = restarted.trajectory.sample(later_ns * 1e-9)
    np.testing.assert_array_equal(at_start.positions, moved.positions)
    np.testing.assert_array_equal(at_start.velocities, moved.velocities)
    np.testing.assert_array_equal(restarted.trajectory.positions[1:], positions)
    np.testing.assert_array_equal(restarted.stop_accelerations, prepared.stop_accelerations)
    # stamped: its time is its stamp's, whenever it is taken up
    stamped = received(robot, positions, stamp_ns=NOW_NS + 10 ** 9)
    prepared = validator.prepare(stamped, now_ns=NOW_NS, current=at_receipt)
    assert validator.restart(stamped, prepared, now_ns=later_ns, current=moved) is prepared
    # as given (the planner's): moved in time only
    as_given = validator.prepare(received(robot, positions), now_ns=NOW_NS, current=None,
                                 takeover=False)
    shifted = validator.restart(received(robot, positions), as_given, now_ns=later_ns,
                                current=None, takeover=False)
    assert shifted.trajectory.start_time == later_ns * 1e-9 and not shifted.prepended
    np.testing.assert_array_equal(shifted.trajectory.positions, positions)


def test_a_jump_of_the_reference_is_refused_beyond_its_tolerance(robot, validator):
    current = configuration(robot, 'navigation')
    now_point = current + np.array([0.0, 0.0, 0.02, 0.0])    # the first point is at now
    positions = np.vstack((now_point, small_motion(robot)[1:]))
    error = refusal(validator, received(robot, positions, times=(0.0, 4.0, 6.0, 8.0)))
    assert error.error_code == INVALID_GOAL
    assert str(error).startswith("joint elbow_joint: the trajectory's reference now is "
                                 '+0.02 rad from the current one')
    close = np.vstack((current + 0.002, small_motion(robot)[1:]))
    prepared = validator.prepare(received(robot, close, times=(0.0, 4.0, 6.0, 8.0)),
                                 now_ns=NOW_NS, current=hold(current))
    assert not prepared.prepended


def test_without_a_reading_only_a_trajectory_as_given_is_taken(robot, validator):
    positions = small_motion(robot)
    with pytest.raises(TrajectoryRefused, match='no encoder reading yet'):
        validator.prepare(received(robot, positions), now_ns=NOW_NS, current=None)
    prepared = validator.prepare(received(robot, positions), now_ns=NOW_NS, current=None,
                                 takeover=False)
    np.testing.assert_array_equal(prepared.trajectory.positions, positions)


# -- limits and the scene --------------------------------------------------------------------

def test_a_position_beyond_a_limit_is_refused(robot, validator):
    positions = small_motion(robot)
    positions[2:, 3] = math.radians(8.0)
    error = refusal(validator, received(robot, positions))
    assert error.error_code == INVALID_GOAL
    assert str(error).startswith('joint wrist_joint: position 0.139626 rad at t = ')
    assert str(error).endswith('is beyond its upper limit 0.0872665 rad')


def test_a_start_a_hair_beyond_a_limit_may_move_back_not_further(robot, validator):
    stowage = configuration(robot, 'stowage')
    beyond = stowage + np.array([0.0, 1e-4, 0.0, 0.0])     # the estimate past q2's 90 deg
    inward = stowage - np.radians([[0.0, 1.0, 0.0, 0.0]])
    validator.prepare(received(robot, inward, np.zeros((1, 4)), times=(20.0,)),
                      now_ns=NOW_NS, current=hold(beyond))
    outward = stowage + np.array([[0.0, 2e-4, 0.0, 0.0]])
    error = refusal(validator, received(robot, outward, times=(20.0,)), current=hold(beyond))
    assert 'shoulder_joint: position' in str(error) and 'upper limit 1.5709' in str(error)


def test_too_fast_is_refused_with_the_points_and_times(robot, validator):
    positions = small_motion(robot)
    error = refusal(validator, received(robot, positions, times=(0.05, 0.1, 0.15, 0.2)))
    assert str(error).startswith('joint azimuth_joint: velocity ')
    assert 'needed from the current reference to point 0 (t = 0.000 to 0.050 s), limit ' \
        '0.128406 rad/s' in str(error)


def test_a_torque_beyond_the_actuator_is_refused(robot, validator):
    """0.01 rad out and back in 0.4 s: slow enough for the speed limit, but its
    acceleration needs more than tau_m G through the rotors' G^2 Jm."""
    current = configuration(robot, 'navigation')
    positions = np.vstack((current + [0.0, 0.01, 0.0, 0.0], current))
    error = refusal(validator, received(robot, positions, np.zeros((2, 4)), times=(0.2, 0.4)))
    assert str(error).startswith('joint shoulder_joint: torque ')
    assert 'limit 72.828 N m' in str(error)


def test_a_goal_into_the_deck_is_refused(robot, validator):
    into = configuration(robot, 'navigation') + np.radians([[0.0, 10.0, 0.0, 0.0],
                                                            [0.0, 20.0, 0.0, 0.0]])
    error = refusal(validator, received(robot, into, times=(20.0, 40.0)))
    assert str(error).startswith('clearance: ') and 'the deck' in str(error)
    # the planner's trajectories leave the scene to the planner
    validator.prepare(received(robot, into, times=(20.0, 40.0)), now_ns=NOW_NS,
                      current=hold(configuration(robot, 'navigation')), check_scene=False)


def test_the_scoop_may_touch_the_ground_when_a_point_puts_it_there(robot, validator):
    retrieval = configuration(robot, 'sample_retrieval')
    assert validator.scoop_touches_ground(retrieval[None])
    assert not validator.scoop_touches_ground(configuration(robot, 'sample_transfer')[None])
    # from sample_retrieval (the scoop on the ground), dragged a little along it, then lifted
    lift = retrieval + np.radians([[3.0, 0.0, 0.0, 0.0], [3.0, 5.0, -5.0, 0.0]])
    prepared = validator.prepare(received(robot, lift, np.zeros((2, 4)), times=(30.0, 60.0)),
                                 now_ns=NOW_NS, current=hold(retrieval))
    times = np.linspace(0.0, 60.0, 601)
    q, _, _ = prepared.trajectory.sample_arrays(times + prepared.trajectory.start_time)
    touching = validator.clearance.check(times, q, scoop_may_touch_ground=False)
    assert {(hit.body, hit.obstacle) for hit in touching.collisions} == {('scoop', 'ground')}
    # the way down to it, the other way round, ends on the ground: the same
    validator.prepare(received(robot, np.vstack((lift[::-1][1:], retrieval)), np.zeros((2, 4)),
                               times=(30.0, 60.0)), now_ns=NOW_NS, current=hold(lift[-1]))


def test_the_stop_decelerates_at_the_plans_acceleration_and_at_least_the_default(
        robot, validator):
    positions = small_motion(robot)
    prepared = validator.prepare(received(robot, positions), now_ns=NOW_NS,
                                 current=hold(configuration(robot, 'navigation')))
    times = np.linspace(0.0, 8.0, 8001)
    _, _, qdd = prepared.trajectory.sample_arrays(times + prepared.trajectory.start_time)
    minimum = robot.max_accelerations * robot.planning.default_acceleration_scale
    expected = np.maximum(np.abs(qdd).max(axis=0), minimum)
    np.testing.assert_allclose(prepared.stop_accelerations, expected, rtol=1e-3)
    still = validator.prepare(received(robot, configuration(robot, 'navigation')[None],
                                       times=(1.0,)), now_ns=NOW_NS,
                              current=hold(configuration(robot, 'navigation')))
    np.testing.assert_array_equal(still.stop_accelerations, minimum)
