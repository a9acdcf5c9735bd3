"""Time-optimal timing (toppra) of a route's straight segments: limits, path, knots, slopes."""

from __future__ import annotations

import math

import numpy as np
import pinocchio
import pytest

from kapvik_common.trajectory_io import TrajectoryArrays, trajectory_arrays, trajectory_message
from kapvik_controller.reference import InterpolatedTrajectory
from kapvik_description import Attitude, RobotDescription
from kapvik_description.model import Payload
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.pinocchio_model import build_pinocchio_model, tool_frame_id
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    check_feasibility,
    dynamics_torque_model,
    plan_between,
    plan_route,
)
from kapvik_planner.time_optimal import (
    TimeOptimalTrajectory,
    knot_points_with_accelerations,
    path_grid,
    time_optimal_route,
    time_optimal_trajectory,
)
from kapvik_planner.trajectory import sample_times

SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval',
             'sample_retrieval_to_sample_transfer')
TORQUE_TOLERANCE = 1e-9   # N m, planning.LIMIT_TOLERANCE
PITCH_10 = Attitude.from_degrees(0.0, 10.0)
START_NS = 1_234_567_890_123   # a trajectory start stamp off the control grid's second


def sample(robot: RobotDescription) -> Payload:
    assert robot.sample is not None
    return robot.sample.payload()


def assert_within_limits(robot: RobotDescription, trajectory: TimeOptimalTrajectory,
                         margin: float) -> np.ndarray:
    """planning.check_feasibility on the trajectory sampled at the control rate, for the arm
    it was timed for; no torque above (1 - margin) tau_m G. Returns the peak |tau| / bound."""
    timed_for = robot.with_payload(trajectory.payload).with_attitude(trajectory.attitude)
    violations, peaks = check_feasibility(timed_for, trajectory,
                                          dynamics_torque_model(timed_for))
    assert not violations, violations
    bound = (1.0 - margin) * robot.torque_limits
    assert np.all(peaks <= bound + TORQUE_TOLERANCE), peaks / bound
    assert np.all(trajectory.peak_velocities <= robot.velocity_limits)
    return np.asarray(peaks / bound)


@pytest.fixture(scope='module')
def timed(robot: RobotDescription) -> dict[str, TimeOptimalTrajectory]:
    return {name: time_optimal_route(robot, robot.scenario(name)) for name in SCENARIOS}


@pytest.mark.parametrize('name', SCENARIOS)
def test_faster_than_the_lspb_within_every_limit(robot: RobotDescription,
                                                 timed: dict[str, TimeOptimalTrajectory],
                                                 name: str) -> None:
    trajectory = timed[name]
    lspb = plan_route(robot, robot.scenario(name))
    assert trajectory.duration < 0.5 * lspb.duration
    # the same via points, the report's pause (a via point repeated) left out
    via_points = lspb.trajectory.via_points
    moves = np.concatenate(([True], np.any(np.diff(via_points, axis=0) != 0.0, axis=1)))
    np.testing.assert_array_equal(trajectory.via_points, via_points[moves])
    assert trajectory.torque_margin == 0.1
    assert_within_limits(robot, trajectory, 0.1)


@pytest.mark.parametrize('name', SCENARIOS)
def test_every_segment_runs_at_a_limit(robot: RobotDescription,
                                       timed: dict[str, TimeOptimalTrajectory],
                                       name: str) -> None:
    """Time-optimal: in every segment some joint reaches its speed limit or its torque bound
    (it could not go faster), and the speed-up is torque-limited (the bound is reached)."""
    trajectory = timed[name]
    times = sample_times(trajectory.duration, 1000.0)
    q, qd, qdd = trajectory.sample(times)
    torques = ArmDynamics(robot).inverse_dynamics_rows(q, qd, qdd)
    torque_share = np.abs(torques) / (0.9 * robot.torque_limits)
    speed_share = np.abs(qd) / robot.velocity_limits
    segments = trajectory.segment_index(times)
    for segment in range(trajectory.segment_count):
        rows = segments == segment
        assert max(torque_share[rows].max(), speed_share[rows].max()) > 0.9999
        assert torque_share[rows].max() > 0.999


def test_torques_agree_with_pinocchios_rnea_on_a_slope_with_the_sample(
        robot: RobotDescription) -> None:
    """The bound holds by an independent model: Pinocchio's rnea on the URDF with the sample
    appended to the wrist and gravity rotated by hand, plus the friction of eq. 17."""
    payload = sample(robot)
    trajectory = time_optimal_route(robot, robot.scenario('sample_retrieval_to_sample_transfer'),
                                    payload=payload, attitude=PITCH_10, torque_margin=0.2)
    model = build_pinocchio_model(robot)
    tool = model.frames[tool_frame_id(model, robot.tool_frame)]
    model.appendBodyToJoint(tool.parentJoint, pinocchio.Inertia(
        payload.mass, np.array(payload.center_of_mass), np.diag(payload.inertia_diagonal)),
        tool.placement)
    rotation = pinocchio.rpy.rpyToMatrix(PITCH_10.roll, PITCH_10.pitch, 0.0)
    model.gravity.linear = rotation.T @ np.array([0.0, 0.0, -robot.gravity])
    data = model.createData()
    friction = ArmDynamics(robot).friction_torque
    q, qd, qdd = trajectory.sample(sample_times(trajectory.duration, 100.0))
    bound = 0.8 * robot.torque_limits
    worst = 0.0
    for state in zip(q, qd, qdd, strict=True):
        tau = pinocchio.rnea(model, data, *state) + friction(state[1])
        worst = max(worst, float(np.max(np.abs(tau) / bound)))
    assert 0.999 < worst <= 1.0 + 1e-9


def test_the_path_is_the_polyline_of_the_via_points(robot: RobotDescription,
                                                    timed: dict[str, TimeOptimalTrajectory]
                                                    ) -> None:
    """Every sample lies on the straight segment between its via points, never past them;
    at every via point the arm rests exactly there (velocity and acceleration exactly 0)."""
    for trajectory in timed.values():
        times = sample_times(trajectory.duration, 100.0)
        q, _, _ = trajectory.sample(times)
        segments = trajectory.segment_index(times)
        start = trajectory.via_points[segments]
        distance = trajectory.via_points[segments + 1] - start
        share = np.sum((q - start) * distance, axis=1) / np.sum(distance ** 2, axis=1)
        assert np.all((share >= 0.0) & (share <= 1.0))
        np.testing.assert_allclose(q, start + share[:, None] * distance, rtol=0.0, atol=1e-12)
        q, qd, qdd = trajectory.sample(trajectory.segment_boundaries)
        np.testing.assert_array_equal(q, trajectory.via_points)
        assert np.all(qd == 0.0) and np.all(qdd == 0.0)


def test_acceleration_is_continuous_and_the_ends_rest(robot: RobotDescription,
                                                      timed: dict[str, TimeOptimalTrajectory]
                                                      ) -> None:
    """C2: across every knot the acceleration moves by no more than the jerk allows; before
    the start and after the end the arm rests at the start and the goal."""
    trajectory = timed['stowage_to_navigation']
    knots = trajectory.knot_times
    step = 1e-7
    _, qd_before, qdd_before = trajectory.sample(knots - step)
    _, qd_after, qdd_after = trajectory.sample(knots + step)
    _, _, qdd = trajectory.sample(sample_times(trajectory.duration, 1000.0))
    peak = 1.01 * np.abs(qdd).max(axis=0)   # 1.01: the samples may miss the peak itself
    moving = np.any(np.diff(trajectory.via_points, axis=0) != 0.0, axis=0)
    assert np.all(peak[moving] > 0.5 * robot.max_accelerations[moving])   # the motors' own
    # the acceleration ramps between its extremes over one window at the most
    jerk = 2.0 * peak / trajectory.timings[0].smoothing_time
    assert np.all(np.abs(qdd_after - qdd_before) <= 2.0 * step * jerk)
    assert np.all(np.abs(qd_after - qd_before) <= 2.0 * step * peak)
    for time, point in ((-1.0, trajectory.start), (trajectory.duration + 1.0, trajectory.goal)):
        q, qd, qdd = trajectory.sample(time)
        np.testing.assert_array_equal(q, point)
        assert np.all(qd == 0.0) and np.all(qdd == 0.0)


@pytest.mark.parametrize('name', SCENARIOS)
def test_the_quintic_through_the_published_knots_is_the_trajectory(
        robot: RobotDescription, timed: dict[str, TimeOptimalTrajectory], name: str) -> None:
    """The knots with positions, velocities and accelerations, through the JointTrajectory
    message (times in whole ns) and followed by quintic Hermite interpolation as
    joint_trajectory_controller does: the trajectory at every control tick."""
    trajectory = timed[name]
    times_ns, q, qd, qdd = knot_points_with_accelerations(trajectory)
    received = trajectory_arrays(trajectory_message(
        TrajectoryArrays(START_NS, '', robot.joint_names, times_ns, q, qd, qdd)))
    follower = InterpolatedTrajectory(received.stamp_ns * 1e-9, received.times,
                                      received.positions, received.velocities,
                                      received.accelerations)
    assert follower.interpolation == 'quintic'
    tick_ns = np.arange(round(trajectory.duration * 1e9) // 10_000_000 + 1) * 10_000_000
    expected = trajectory.sample(tick_ns * 1e-9)
    samples = [follower.sample((START_NS + tick) * 1e-9) for tick in tick_ns]
    got = (np.array([value.positions for value in samples]),
           np.array([value.velocities for value in samples]),
           np.array([value.accelerations for value in samples]))
    for value, want in zip(got, expected, strict=True):
        np.testing.assert_allclose(value, want, rtol=0.0, atol=1e-8)
    end = follower.sample(START_NS * 1e-9 + trajectory.duration + 1.0)
    np.testing.assert_array_equal(end.positions, trajectory.goal)
    assert np.all(end.velocities == 0.0) and np.all(end.accelerations == 0.0)


def test_peak_velocities_are_the_sampled_maxima(timed: dict[str, TimeOptimalTrajectory]
                                                ) -> None:
    for trajectory in timed.values():
        times = sample_times(trajectory.duration, 2000.0)
        _, qd, _ = trajectory.sample(times)
        segments = trajectory.segment_index(times)
        for segment in range(trajectory.segment_count):
            sampled = np.abs(qd[segments == segment]).max(axis=0)
            peaks = trajectory.segment_peak_velocities[segment]
            assert np.all(peaks >= sampled * (1.0 - 1e-12))   # to the rounding of |d| sd
            np.testing.assert_allclose(peaks, sampled, rtol=1e-6, atol=1e-15)


def test_a_larger_margin_is_slower(robot: RobotDescription) -> None:
    route = robot.scenario('stowage_to_navigation')
    durations = []
    for margin in (0.0, 0.1, 0.2, 0.5):
        trajectory = time_optimal_route(robot, route, torque_margin=margin)
        assert_within_limits(robot, trajectory, margin)
        durations.append(trajectory.duration)
    assert durations == sorted(durations) and durations[0] < durations[-1]


@pytest.mark.parametrize('attitude', [Attitude(), PITCH_10, Attitude.from_degrees(10.0, 0.0)])
def test_the_sortie_is_feasible_level_and_on_a_10_deg_slope(robot: RobotDescription,
                                                            attitude: Attitude) -> None:
    """Every leg of sample_return, with the sample from its attach to its release, timed at
    margins 0.1 and 0.2: within the limits, faster than the LSPB legs."""
    mission = robot.mission('sample_return')
    carrying = False
    for leg in mission.legs:
        plan = plan_between(robot, leg.start, leg.goal)
        for margin in (0.1, 0.2):
            trajectory = time_optimal_route(
                robot, plan.route, torque_margin=margin, attitude=attitude,
                payload=sample(robot) if carrying else None)
            assert trajectory.attitude == attitude
            assert_within_limits(robot, trajectory, margin)
            assert trajectory.duration < 0.5 * plan.duration
        if leg.payload_event is not None:
            carrying = leg.payload_event == 'attach'


def test_the_slope_loads_the_azimuth(robot: RobotDescription) -> None:
    route = robot.scenario('sample_retrieval_to_sample_transfer')
    level = time_optimal_route(robot, route)
    tilted = time_optimal_route(robot, route, attitude=Attitude.from_degrees(10.0, 0.0))
    times = sample_times(level.duration, 100.0)
    q, _, _ = level.sample(times)
    zeros = np.zeros_like(q)
    on_slope = ArmDynamics(robot.with_attitude(Attitude.from_degrees(10.0, 0.0)))
    assert np.max(np.abs(on_slope.inverse_dynamics_rows(q, zeros, zeros)[:, 0])) > 0.5
    assert np.max(np.abs(ArmDynamics(robot).inverse_dynamics_rows(q, zeros, zeros)[:, 0])) \
        < 1e-12
    assert_within_limits(robot, tilted, 0.1)
    assert tilted.duration != level.duration


def test_duplicate_via_points_are_dropped(robot: RobotDescription) -> None:
    route = robot.scenario('stowage_to_navigation')
    points = np.array(route.via_points)
    doubled = np.repeat(points, [2, 1, 3, 2][:len(points)], axis=0)
    once = time_optimal_trajectory(robot, points)
    trajectory = time_optimal_trajectory(robot, doubled)
    np.testing.assert_array_equal(trajectory.via_points, points)
    assert trajectory.duration == once.duration
    times = sample_times(once.duration, 100.0)
    for got, want in zip(trajectory.sample(times), once.sample(times), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize('points', [
    [[0.1, 0.2, 0.3, 0.4]], [[0.1, 0.2, 0.3, 0.4]] * 3])
def test_a_path_that_moves_nothing_is_refused(robot: RobotDescription, points: list) -> None:
    with pytest.raises(ValueError, match='nothing to time'):
        time_optimal_trajectory(robot, points)


def test_a_payload_too_heavy_to_hold_names_the_joint(robot: RobotDescription) -> None:
    heavy = Payload('rock', 40.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 'test')
    route = robot.scenario('sample_retrieval_to_sample_transfer')
    with pytest.raises(InfeasibleTrajectory) as raised:
        time_optimal_route(robot, route, payload=heavy)
    error = raised.value
    assert error.quantity == 'torque' and error.joint == 'shoulder_joint'
    assert error.needed > error.available == pytest.approx(0.9 * robot.torque_limits[1])


@pytest.mark.parametrize('keyword, value', [
    ('torque_margin', 1.0), ('torque_margin', -0.1), ('smoothing_time', 0.0),
    ('smoothing_time', math.inf), ('grid_intervals', 1), ('grid_intervals', 10.0)])
def test_bad_options(robot: RobotDescription, keyword: str, value: float) -> None:
    with pytest.raises(ValueError, match=keyword):
        time_optimal_route(robot, robot.scenario('stowage_to_navigation'), **{keyword: value})


def test_bad_via_points(robot: RobotDescription) -> None:
    with pytest.raises(ValueError, match='via points'):
        time_optimal_trajectory(robot, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match='finite'):
        time_optimal_trajectory(robot, [[0.0] * 4, [math.nan, 0.0, 0.0, 0.0]])


def test_the_grid_is_dense_at_both_ends() -> None:
    grid = path_grid(100)
    assert grid[0] == 0.0 and grid[-1] == 1.0 and np.all(np.diff(grid) > 0.0)
    np.testing.assert_allclose(grid, 1.0 - grid[::-1], atol=1e-15)
    assert np.diff(grid)[0] < 0.02 * np.diff(grid)[50]
