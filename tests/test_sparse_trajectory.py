"""Sparse trajectories: the planner's knots, followed as joint_trajectory_controller would.

Pure (no ROS context): the planner's LspbTrajectory, its knots (kapvik_planner.trajectory),
the message conversion (kapvik_common.trajectory_io, message objects only) and the
controller's follower (kapvik_controller.reference), compared at every 100 Hz control tick.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_common.trajectory_io import TrajectoryArrays, trajectory_arrays, trajectory_message
from kapvik_controller.reference import InterpolatedTrajectory
from kapvik_description import RobotDescription
from kapvik_planner.planning import Plan, plan_route, plan_to_configuration
from kapvik_planner.trajectory import LspbTrajectory, SplicedTrajectory, Trajectory, knot_points

SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval',
             'sample_retrieval_to_sample_transfer')
PERIOD_NS = 10_000_000           # the 100 Hz control period
START_NS = 1_234_567_890_123     # a trajectory start stamp off the control grid's second
HALF_NS = 0.5e-9                 # s: the most a knot's time moves when rounded to whole ns


@pytest.fixture(scope='module')
def plans(robot: RobotDescription) -> dict[str, Plan]:
    return {name: plan_route(robot, robot.scenario(name)) for name in SCENARIOS}


def ticks(duration: float) -> np.ndarray:
    """Every control tick of the motion, as ns from its start (both ends included)."""
    return np.arange(round(duration * 1e9) // PERIOD_NS + 1, dtype=np.int64) * PERIOD_NS


def follow(trajectory: InterpolatedTrajectory, times: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    samples = [trajectory.sample(float(time)) for time in times]
    return (np.array([sample.positions for sample in samples]),
            np.array([sample.velocities for sample in samples]),
            np.array([sample.accelerations for sample in samples]))


def published(trajectory: Trajectory, names: tuple[str, ...]) -> InterpolatedTrajectory:
    """What the controller builds from /planned_trajectory: knots -> message -> arrays."""
    times, q, qd = knot_points(trajectory)
    received = trajectory_arrays(trajectory_message(
        TrajectoryArrays(START_NS, '', names, times, q, qd)))
    assert received.accelerations is None
    return InterpolatedTrajectory(received.stamp_ns * 1e-9, received.times, received.positions,
                                  received.velocities, received.accelerations)


@pytest.mark.parametrize('name', SCENARIOS)
def test_the_cubic_through_the_knots_is_the_lspb_at_every_tick(plans: dict[str, Plan],
                                                                name: str) -> None:
    """Between knots every joint's motion is a quadratic, which the cubic Hermite through
    (q, qd) at both ends reproduces; its second derivative is the interval's acceleration.
    Tolerances: the rounding of positions (~1e-16 rad) divided by the shortest interval
    (1 s) and its square stays far below 1e-12 in rad/s and rad/s^2 too."""
    lspb = plans[name].trajectory
    knots = lspb.knot_times
    q, qd, _ = lspb.sample(knots)
    follower = InterpolatedTrajectory(0.0, knots, q, qd)
    assert follower.interpolation == 'cubic'
    times = ticks(lspb.duration) * 1e-9
    expected = lspb.sample(times)
    for got, want in zip(follow(follower, times), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('name', SCENARIOS)
def test_the_published_trajectory_is_the_lspb_at_every_tick(plans: dict[str, Plan],
                                                             name: str) -> None:
    """The same through the message: knot times rounded to whole ns (time_from_start) and
    the state sampled at the rounded times. A point then lies up to 0.5 ns off its knot, so
    one of its two intervals sees a velocity off by (acceleration jump) * 0.5 ns, which the
    cubic spreads over the interval: bounds jump * 0.5 ns * (interval, 1, 6 / interval)."""
    lspb = plans[name].trajectory
    follower = published(lspb, lspb.joint_names)
    tick_ns = ticks(lspb.duration)
    jump = 2.0 * float(np.max(lspb.accelerations))
    intervals = np.diff(lspb.knot_times)
    got = follow(follower, (START_NS + tick_ns) * 1e-9)
    expected = lspb.sample(tick_ns * 1e-9)
    for value, want, tolerance in zip(got, expected, (
            jump * HALF_NS * intervals.max(), 6.0 * jump * HALF_NS,
            6.0 * jump * HALF_NS / intervals.min()), strict=True):
        assert tolerance < 1e-9   # rad, rad/s, rad/s^2: far below anything measurable
        np.testing.assert_allclose(value, want, rtol=0.0, atol=tolerance)
    # the end is the goal at rest (velocity and acceleration zero), and so is after it
    for time in (lspb.duration, lspb.duration + 5.0):
        end = follower.sample(START_NS * 1e-9 + time)
        np.testing.assert_allclose(end.positions, lspb.goal, rtol=0.0, atol=1e-15)
        assert np.all(end.velocities == 0.0) and np.all(end.accelerations == 0.0)


@pytest.mark.parametrize('duration_scale', [1.0, 1.0000000003])   # via points off the ns grid
@pytest.mark.parametrize('name', SCENARIOS)
def test_where_the_lspb_rests_the_published_reference_rests_exactly(
        robot: RobotDescription, name: str, duration_scale: float) -> None:
    """The control law tells a resting joint by a reference velocity of exactly 0 (friction
    direction, held or moving): a hold must not creep at 1e-17 rad/s, even where a via point's
    time is rounded to whole ns."""
    lspb = plan_route(robot, robot.scenario(name), duration_scale=duration_scale).trajectory
    follower = published(lspb, lspb.joint_names)
    tick_ns = ticks(lspb.duration)
    q, qd, qdd = follow(follower, (START_NS + tick_ns) * 1e-9)
    want_q, want_qd, want_qdd = lspb.sample(tick_ns * 1e-9)
    resting = want_qd == 0.0
    assert resting.sum() > tick_ns.size     # the joints that hold, the hold segments
    assert np.all(qd[resting] == 0.0) and np.all(q[resting] == want_q[resting])
    still = resting & (want_qdd == 0.0)
    assert np.all(qdd[still] == 0.0)


def test_stowage_to_navigation_is_ten_points(plans: dict[str, Plan]) -> None:
    """One joint moves per segment: the start, then its blend end, its blend start and the
    via point for each of the three segments; the other scenarios are as sparse."""
    times, q, qd = knot_points(plans['stowage_to_navigation'].trajectory)
    assert times.tolist()[:1] + times.tolist()[-1:] == [0, 110_000_000_000]
    assert len(times) == 10 and {45_000_000_000, 80_000_000_000} <= set(times.tolist())
    assert q.shape == qd.shape == (10, 4)
    assert np.all(qd[[0, 3, 6, 9]] == 0.0)   # at rest at every via point
    for plan in plans.values():
        assert len(knot_points(plan.trajectory)[0]) <= 24


@pytest.mark.parametrize('name', SCENARIOS)
def test_the_acceleration_is_constant_between_knots(plans: dict[str, Plan], name: str) -> None:
    lspb = plans[name].trajectory
    knots = lspb.knot_times
    inside = knots[:-1, None] + np.diff(knots)[:, None] * np.array([0.01, 0.3, 0.7, 0.99])
    _, _, qdd = lspb.sample(inside)
    assert np.all(qdd == qdd[:, :1])


def test_at_a_knot_the_interval_that_starts_there_counts(plans: dict[str, Plan]) -> None:
    lspb = plans['stowage_to_navigation'].trajectory
    follower = published(lspb, lspb.joint_names)
    at_via_point = follower.sample(START_NS * 1e-9 + 45.0)     # the elbow starts its blend
    np.testing.assert_allclose(at_via_point.accelerations, lspb.sample(45.0)[2], rtol=0.0,
                               atol=1e-15)
    assert at_via_point.accelerations[2] < 0.0 and at_via_point.tracking


def test_a_preempting_splice_is_followed_from_its_knots(robot: RobotDescription,
                                                        plans: dict[str, Plan]) -> None:
    """The planner's preemption: the running motion from mid-segment on to its via point,
    then a new motion; the knots of both parts, shifted, reproduce it."""
    lead = plans['stowage_to_navigation'].trajectory
    follow_plan = plan_to_configuration(robot, lead.via_points[2], 'stowage')
    splice = SplicedTrajectory(lead=lead, lead_start=50.123456789, lead_end=80.0,
                               follow=follow_plan.trajectory)
    follower = published(splice, lead.joint_names)
    tick_ns = ticks(splice.duration)
    got = follow(follower, (START_NS + tick_ns) * 1e-9)
    for value, want in zip(got, splice.sample(tick_ns * 1e-9), strict=True):
        np.testing.assert_allclose(value, want, rtol=0.0, atol=1e-10)
    ahead = lead.knot_times[(lead.knot_times > 50.123456789) & (lead.knot_times <= 80.0)]
    np.testing.assert_array_equal(splice.knot_times[:4],
                                  np.concatenate(([0.0], ahead - 50.123456789)))


def test_a_triangle_profile_has_one_knot_in_the_middle() -> None:
    """At eq. 18's limit the blend end and the next blend start coincide: one knot."""
    duration, distance = 1.005, 0.2
    lspb = LspbTrajectory(np.array([[0.0], [distance]]), np.array([duration]),
                          np.array([4.0 * distance / duration ** 2]))
    times, _, _ = knot_points(lspb)
    assert times.tolist() == [0, 502_500_000, 1_005_000_000]
    follower = published(lspb, lspb.joint_names)
    tick_ns = ticks(duration)
    got = follow(follower, (START_NS + tick_ns) * 1e-9)
    for value, want in zip(got, lspb.sample(tick_ns * 1e-9), strict=True):
        np.testing.assert_allclose(value, want, rtol=0.0, atol=1e-10)


def test_knots_closer_than_a_microsecond_are_one_and_the_end_stays() -> None:
    # two joints whose blends end 0.2 us apart, and a segment that ends 0.2 us after a knot
    lspb = LspbTrajectory(np.array([[0.0, 0.0], [1.0, 1.0 - 1e-7]]), np.array([4.0]),
                          np.array([0.5, 0.5]))
    assert lspb.knot_times.size == 6
    times, q, _ = knot_points(lspb)
    assert times.size == 4 and times[-1] == 4_000_000_000 and times[0] == 0
    assert np.all(np.diff(times) >= 1000)
    np.testing.assert_array_equal(q[-1], lspb.goal)


# -- trajectories from other publishers ---------------------------------------------------

# irregular times, 3 joints; polynomials of degree 5 per joint, coefficients rad/s^k
TIMES = np.array([0.0, 0.013, 0.4, 0.41, 1.7])
COEFFICIENTS = np.array([[0.3, -1.0, 2.0], [0.5, 0.2, -0.7], [-0.4, 1.1, 0.3],
                         [0.9, -0.6, 0.05], [-0.3, 0.25, 0.8], [0.12, -0.07, 0.2]])


def polynomial(t: np.ndarray, degree: int, derivative: int = 0) -> np.ndarray:
    """Sum c_k t^k for k <= degree, differentiated `derivative` times, (n, 3)."""
    t = np.asarray(t, dtype=float)[:, None]
    total = np.zeros((t.shape[0], COEFFICIENTS.shape[1]))
    for power in range(derivative, degree + 1):
        factor = math.factorial(power) / math.factorial(power - derivative)
        total += factor * COEFFICIENTS[power] * t ** (power - derivative)
    return total


@pytest.mark.parametrize('fields, interpolation, degree', [
    (0, 'linear', 1), (1, 'cubic', 3), (2, 'quintic', 5)])
def test_each_interpolation_reproduces_a_polynomial_of_its_degree(fields: int,
                                                                  interpolation: str,
                                                                  degree: int) -> None:
    """Linear from positions, cubic with velocities, quintic with accelerations too, as
    joint_trajectory_controller picks them: each is exact on polynomials of its degree."""
    given = [polynomial(TIMES, degree, derivative) for derivative in range(fields + 1)]
    trajectory = InterpolatedTrajectory(3.0, TIMES, *given)
    assert trajectory.interpolation == interpolation
    times = np.linspace(0.0, TIMES[-1], 347)[:-1]
    q, qd, qdd = follow(trajectory, 3.0 + times)
    np.testing.assert_allclose(q, polynomial(times, degree), rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(qd, polynomial(times, degree, 1), rtol=0.0, atol=1e-10)
    np.testing.assert_allclose(qdd, polynomial(times, degree, 2), rtol=0.0, atol=1e-8)


def test_a_linear_trajectory_moves_at_constant_speed_between_points() -> None:
    positions = np.array([[0.0, 1.0], [0.5, 1.0], [0.5, 0.0]])
    trajectory = InterpolatedTrajectory(10.0, [1.0, 2.0, 4.0], positions)
    before = trajectory.sample(10.5)
    assert not before.tracking and before.positions.tolist() == [0.0, 1.0]
    middle = trajectory.sample(13.0)
    np.testing.assert_allclose(middle.positions, [0.5, 0.5])
    np.testing.assert_allclose(middle.velocities, [0.0, -0.5])
    assert np.all(middle.accelerations == 0.0) and middle.tracking
    after = trajectory.sample(20.0)
    assert not after.tracking and after.positions.tolist() == [0.5, 0.0]
    assert np.all(after.velocities == 0.0)


def test_a_quintic_trajectory_keeps_its_given_end_state_at_the_last_point() -> None:
    positions = np.array([[0.0], [1.0]])
    velocities = np.array([[0.0], [0.3]])
    accelerations = np.array([[0.0], [-0.2]])
    trajectory = InterpolatedTrajectory(0.0, [0.0, 2.0], positions, velocities, accelerations)
    end = trajectory.sample(2.0)
    assert end.tracking
    np.testing.assert_allclose([end.positions[0], end.velocities[0], end.accelerations[0]],
                               [1.0, 0.3, -0.2], atol=1e-15)
    rest = trajectory.sample(2.5)
    assert not rest.tracking and rest.velocities[0] == 0.0 and rest.accelerations[0] == 0.0
