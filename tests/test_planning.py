"""Trajectories through via points and plans between named configurations (report sec. 6)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kapvik_description import RobotDescription, Route
from kapvik_planner.lspb import minimum_duration
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    Plan,
    TorqueModel,
    check_feasibility,
    default_route,
    dynamics_torque_model,
    plan_between,
    plan_route,
    plan_to_configuration,
)
from kapvik_planner.trajectory import LspbTrajectory, SplicedTrajectory, sample_at_rate

SCENARIO_DURATIONS = {
    'stowage_to_navigation': 110.0,
    'stowage_to_sample_retrieval': 91.0,
    'sample_retrieval_to_sample_transfer': 71.0,
}
FINE_STEP = 1e-3   # s


@pytest.fixture(scope='module')
def torque_model(robot: RobotDescription) -> TorqueModel:
    return dynamics_torque_model(robot)


@pytest.fixture(scope='module')
def scenario_plans(robot: RobotDescription, torque_model: TorqueModel) -> dict[str, Plan]:
    return {name: plan_route(robot, robot.scenario(name), torque_model=torque_model)
            for name in SCENARIO_DURATIONS}


def blend_accelerations(robot: RobotDescription, route: Route) -> np.ndarray:
    return robot.max_accelerations * route.acceleration_scale


# -- the report's scenarios ---------------------------------------------------------------

@pytest.mark.parametrize('name, duration', SCENARIO_DURATIONS.items())
def test_scenario_duration_start_and_end_at_rest(scenario_plans: dict[str, Plan], name: str,
                                                 duration: float) -> None:
    plan = scenario_plans[name]
    assert plan.duration == duration
    assert plan.feasible
    q, qd, qdd = plan.trajectory.sample(np.array([0.0, duration]))
    np.testing.assert_array_equal(q[0], plan.route.via_points[0])
    np.testing.assert_array_equal(q[1], plan.route.via_points[-1])
    assert np.all(qd == 0.0) and np.all(qdd[1] == 0.0)
    after = plan.trajectory.sample(np.array([-3.0, duration + 5.0]))
    np.testing.assert_array_equal(after[0], q)
    assert np.all(after[1] == 0.0) and np.all(after[2] == 0.0)


@pytest.mark.parametrize('name', SCENARIO_DURATIONS)
def test_scenario_passes_every_via_point_at_rest_at_the_segment_boundaries(
        scenario_plans: dict[str, Plan], name: str) -> None:
    plan = scenario_plans[name]
    boundaries = plan.trajectory.segment_boundaries
    np.testing.assert_allclose(np.diff(boundaries), plan.route.segment_times, rtol=0, atol=0)
    q, qd, _ = plan.trajectory.sample(boundaries)
    np.testing.assert_allclose(q, np.array(plan.route.via_points), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, rtol=0, atol=1e-12)
    # approached from the left as well: the arm arrives at rest
    q_left, qd_left, _ = plan.trajectory.sample(boundaries[1:] - 1e-9)
    np.testing.assert_allclose(q_left, np.array(plan.route.via_points[1:]), atol=1e-12)
    np.testing.assert_allclose(qd_left, 0.0, atol=1e-10)


@pytest.mark.parametrize('name', SCENARIO_DURATIONS)
def test_scenario_acceleration_is_the_scaled_maximum_in_blends_and_zero_in_linear_parts(
        robot: RobotDescription, scenario_plans: dict[str, Plan], name: str) -> None:
    plan = scenario_plans[name]
    accelerations = blend_accelerations(robot, plan.route)
    np.testing.assert_allclose(plan.accelerations, accelerations, rtol=1e-15)
    times = np.arange(0.0, plan.duration, FINE_STEP)
    _, qd, qdd = plan.trajectory.sample(times)
    magnitude = np.abs(qdd)
    in_blend = magnitude > 0.0
    # only two values ever: the scaled maximum (in a blend) or exactly zero
    np.testing.assert_allclose(magnitude[in_blend], np.broadcast_to(accelerations, qdd.shape)
                               [in_blend], rtol=1e-15)
    # where qdd = 0 the joint is in a linear part: constant speed |a| tc of its segment (or 0)
    segments = plan.trajectory.segment_index(times)
    cruise = accelerations * plan.blend_times[segments]
    np.testing.assert_allclose(np.abs(qd)[~in_blend], cruise[~in_blend], rtol=1e-12, atol=1e-15)
    # each blend lasts tc: the time at full acceleration is 2 tc per moving joint and segment
    blend_seconds = in_blend.sum(axis=0) * FINE_STEP
    np.testing.assert_allclose(blend_seconds, 2.0 * plan.blend_times.sum(axis=0),
                               atol=4 * plan.trajectory.segment_count * FINE_STEP)
    assert np.all(plan.peak_accelerations[plan.peak_velocities > 0.0]
                  == accelerations[plan.peak_velocities > 0.0])


@pytest.mark.parametrize('name', SCENARIO_DURATIONS)
def test_scenario_is_continuous_in_position_and_velocity(
        robot: RobotDescription, scenario_plans: dict[str, Plan], name: str) -> None:
    plan = scenario_plans[name]
    accelerations = blend_accelerations(robot, plan.route)
    times = np.arange(0.0, plan.duration + FINE_STEP / 2, FINE_STEP)
    q, qd, _ = plan.trajectory.sample(times)
    assert np.all(np.abs(np.diff(q, axis=0)) <= plan.peak_velocities * FINE_STEP + 1e-12)
    assert np.all(np.abs(np.diff(qd, axis=0)) <= accelerations * FINE_STEP + 1e-12)
    # and exactly at every switch: segment boundaries and both blend ends of every segment
    starts = plan.trajectory.segment_boundaries[:-1, None]
    switches = np.concatenate([plan.trajectory.segment_boundaries,
                               (starts + plan.blend_times).ravel(),
                               (starts + plan.segment_times[:, None] - plan.blend_times).ravel()])
    left = plan.trajectory.sample(switches - 1e-9)
    right = plan.trajectory.sample(switches + 1e-9)
    np.testing.assert_allclose(left[0], right[0], atol=1e-9)
    np.testing.assert_allclose(left[1], right[1], atol=1e-9)


def test_scenario_blend_times_follow_the_report_formula(scenario_plans: dict[str, Plan],
                                                        robot: RobotDescription) -> None:
    plan = scenario_plans['stowage_to_navigation']
    a = blend_accelerations(robot, plan.route)
    # shoulder 90 -> 0 deg in 45 s: tc = tf/2 - sqrt((tf^2 a - 4 |qf - q0|) / a) / 2
    expected = 45.0 / 2 - math.sqrt((45.0 ** 2 * a[1] - 4 * math.pi / 2) / a[1]) / 2
    assert plan.blend_times[0, 1] == pytest.approx(expected, rel=1e-14)
    assert plan.blend_times[0, 0] == plan.blend_times[0, 2] == plan.blend_times[0, 3] == 0.0


def test_scenarios_stay_inside_speed_and_torque_limits(robot: RobotDescription,
                                                       scenario_plans: dict[str, Plan]) -> None:
    for plan in scenario_plans.values():
        assert np.all(plan.peak_velocities < robot.velocity_limits)
        assert np.all(plan.peak_torques < robot.torque_limits)
        # gravity holds the shoulder: it needs torque even where it does not accelerate
        assert plan.peak_torques[1] > 1.0


# -- rejections ---------------------------------------------------------------------------

def test_shortening_a_segment_until_eq18_fails_names_joint_and_segment(
        robot: RobotDescription, torque_model: TorqueModel) -> None:
    route = robot.scenario('stowage_to_navigation')
    acceleration = blend_accelerations(robot, route)[1]
    shortest = minimum_duration(math.pi / 2, acceleration)     # shoulder 90 -> 0 deg
    assert 41.0 < shortest < 45.0
    feasible = dataclasses.replace(route, segment_times=(shortest + 1e-6, 35.0, 30.0))
    assert plan_route(robot, feasible, torque_model=torque_model).feasible
    too_short = dataclasses.replace(route, segment_times=(shortest - 0.5, 35.0, 30.0))
    with pytest.raises(InfeasibleTrajectory, match='shoulder_joint, segment 0') as error:
        plan_route(robot, too_short, torque_model=torque_model)
    assert (error.value.joint, error.value.segment, error.value.quantity) == (
        'shoulder_joint', 0, 'acceleration')
    assert error.value.needed == pytest.approx(4 * (math.pi / 2) / (shortest - 0.5) ** 2)
    assert error.value.available == pytest.approx(acceleration)
    assert isinstance(error.value, ValueError)


def test_a_duration_scale_below_the_eq18_limit_is_rejected(
        robot: RobotDescription, torque_model: TorqueModel) -> None:
    route = robot.scenario('sample_retrieval_to_sample_transfer')
    with pytest.raises(InfeasibleTrajectory, match='eq. 18') as error:
        plan_route(robot, route, duration_scale=0.5, torque_model=torque_model)
    assert error.value.quantity == 'acceleration' and error.value.segment == 0
    stretched = plan_route(robot, route, duration_scale=2.0, torque_model=torque_model)
    assert stretched.duration == 142.0


def test_joint_limits_are_checked_along_the_path(robot: RobotDescription,
                                                 torque_model: TorqueModel) -> None:
    beyond = math.radians(115.0)          # elbow limit: 110 deg
    route = Route(name='over_the_limit', start='stowage', goal='stowage',
                  via_points=((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, beyond, 0.0),
                              (0.0, 0.0, 0.0, 0.0)),
                  segment_times=(60.0, 60.0), acceleration_scale=5e-3, source='test')
    with pytest.raises(InfeasibleTrajectory, match='elbow_joint, segment 0: position') as error:
        plan_route(robot, route, torque_model=torque_model)
    assert error.value.needed == pytest.approx(beyond)
    assert error.value.available == pytest.approx(robot.upper_limits[2])
    plan = plan_route(robot, route, torque_model=torque_model, require_feasible=False)
    assert not plan.feasible
    # one entry per joint and limit: the first segment that crosses it
    assert [(v.joint, v.segment, v.quantity) for v in plan.violations] == [
        ('elbow_joint', 0, 'position')]


def test_speed_limit_is_checked(robot: RobotDescription, torque_model: TorqueModel) -> None:
    # a slow blend over a short segment: nearly a triangle with a peak of about 2 d / tf
    route = dataclasses.replace(robot.scenario('stowage_to_navigation'),
                                segment_times=(20.0, 35.0, 30.0), acceleration_scale=0.0225)
    with pytest.raises(InfeasibleTrajectory, match='shoulder_joint, segment 0: velocity') as error:
        plan_route(robot, route, torque_model=torque_model)
    assert error.value.needed > error.value.available == pytest.approx(robot.velocity_limits[1])


def test_torque_needed_along_the_path_is_checked(robot: RobotDescription) -> None:
    calls = []

    def stiff_model(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        calls.append(q)
        return 3e4 * qdd          # a very heavy arm: 3e4 kg m^2 on every joint

    route = robot.scenario('stowage_to_navigation')
    with pytest.raises(InfeasibleTrajectory, match='shoulder_joint, segment 0: torque') as error:
        plan_route(robot, route, torque_model=stiff_model)
    assert error.value.needed == pytest.approx(3e4 * blend_accelerations(robot, route)[1])
    assert error.value.available == pytest.approx(robot.torque_limits[1])
    assert len(calls) >= 110 * robot.control.rate       # the whole path, at the control rate
    plan = plan_route(robot, route, torque_model=stiff_model, require_feasible=False)
    assert {(v.joint, v.quantity) for v in plan.violations} == {
        ('shoulder_joint', 'torque'), ('elbow_joint', 'torque')}


def test_a_torque_model_returning_garbage_is_an_error(robot: RobotDescription) -> None:
    route = robot.scenario('stowage_to_navigation')
    with pytest.raises(ValueError, match='finite torques'):
        plan_route(robot, route, torque_model=lambda q, qd, qdd: np.full(4, math.nan))
    with pytest.raises(ValueError, match='4 finite torques'):
        plan_route(robot, route, torque_model=lambda q, qd, qdd: np.zeros(3))


def test_a_rows_torque_model_checks_the_same_as_one_call_per_state(
        robot: RobotDescription, scenario_plans: dict[str, Plan]) -> None:
    batched = dynamics_torque_model(robot)
    assert hasattr(batched, 'rows')
    plan = scenario_plans['stowage_to_navigation']

    def one_at_a_time(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return batched(q, qd, qdd)
    rows_violations, rows_peaks = check_feasibility(robot, plan.trajectory, batched)
    one_violations, one_peaks = check_feasibility(robot, plan.trajectory, one_at_a_time)
    assert rows_violations == one_violations == []
    np.testing.assert_allclose(rows_peaks, one_peaks, rtol=1e-12, atol=1e-12)

    class Garbage:
        def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return np.zeros(4)

        def rows(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return np.zeros((len(q), 3))
    with pytest.raises(ValueError, match='finite torques, got shape'):
        check_feasibility(robot, plan.trajectory, Garbage())


@pytest.mark.parametrize('scale', [0.0, -1.0, math.nan, math.inf])
def test_bad_scales_are_refused(robot: RobotDescription, torque_model: TorqueModel,
                                scale: float) -> None:
    route = robot.scenario('stowage_to_navigation')
    with pytest.raises(ValueError, match='duration scale'):
        plan_route(robot, route, duration_scale=scale, torque_model=torque_model)
    with pytest.raises(ValueError, match='acceleration scale'):
        plan_route(robot, route, acceleration_scale=scale, torque_model=torque_model)


def test_unknown_and_identical_configurations_are_refused(robot: RobotDescription,
                                                          torque_model: TorqueModel) -> None:
    with pytest.raises(KeyError, match="unknown configuration 'nowhere'"):
        plan_between(robot, 'stowage', 'nowhere', torque_model=torque_model)
    with pytest.raises(ValueError, match='nothing to plan'):
        plan_between(robot, 'navigation', 'navigation', torque_model=torque_model)


# -- planning between any two named configurations -----------------------------------------

def test_every_ordered_pair_has_a_feasible_plan(robot: RobotDescription,
                                                torque_model: TorqueModel) -> None:
    transit_joints = [index for index, value in enumerate(robot.planning.transit_configuration)
                      if value is not None]
    for start in robot.configuration_names:
        for goal in robot.configuration_names:
            if start == goal:
                continue
            plan = plan_between(robot, start, goal, torque_model=torque_model)
            assert plan.feasible
            np.testing.assert_array_equal(plan.trajectory.start,
                                          robot.configuration(start).positions)
            np.testing.assert_array_equal(plan.trajectory.goal,
                                          robot.configuration(goal).positions)
            described = robot.route(start, goal)
            if described is not None:
                assert plan.route == described
                continue
            # the default route goes through the transit pose, in whole seconds
            via = np.array(plan.route.via_points)
            at_transit = np.all(via[:, transit_joints] == 0.0, axis=1)
            assert at_transit.any(), (start, goal)
            assert all(time == int(time) for time in plan.route.segment_times)
            assert plan.acceleration_scale == robot.planning.default_acceleration_scale


def test_default_route_reproduces_the_report_route_5a(robot: RobotDescription) -> None:
    described = robot.scenario('stowage_to_navigation')
    route = default_route(robot, robot.configuration('stowage').positions,
                          robot.configuration('navigation').positions)
    np.testing.assert_allclose(route.via_points, described.via_points, atol=1e-15)


def test_default_segment_times_are_the_margin_over_the_shortest_rounded_up(
        robot: RobotDescription) -> None:
    route = default_route(robot, robot.configuration('stowage').positions,
                          robot.configuration('sample_transfer').positions)
    accelerations = robot.max_accelerations * route.acceleration_scale
    margin = robot.planning.segment_time_margin
    via = np.array(route.via_points)
    for index, time in enumerate(route.segment_times):
        shortest = max(minimum_duration(distance, acceleration) for distance, acceleration
                       in zip(via[index + 1] - via[index], accelerations, strict=True))
        assert margin * shortest <= time < margin * shortest + 1.0
    # fold (shoulder), turn (azimuth), unfold elbow, unfold shoulder
    assert len(route.segment_times) == 4
    moving = [tuple(np.flatnonzero(step)) for step in np.diff(via, axis=0)]
    assert moving == [(1,), (0,), (2,), (1,)]


def test_plan_from_measured_start_positions(robot: RobotDescription,
                                            torque_model: TorqueModel) -> None:
    measured = np.array(robot.configuration('stowage').positions) + [1e-4, -2e-4, 3e-4, 0.0]
    plan = plan_between(robot, 'stowage', 'navigation', start_positions=measured,
                        torque_model=torque_model)
    np.testing.assert_array_equal(plan.trajectory.sample(0.0)[0], measured)
    assert plan.duration == 110.0
    with pytest.raises(ValueError, match='start positions'):
        plan_between(robot, 'stowage', 'navigation', start_positions=[0.0, math.nan, 0, 0],
                     torque_model=torque_model)


def test_plan_to_configuration_from_a_via_point(robot: RobotDescription,
                                                torque_model: TorqueModel) -> None:
    via_point = robot.scenario('stowage_to_navigation').via_points[2]    # elbow unfolded
    plan = plan_to_configuration(robot, via_point, 'sample_transfer', torque_model=torque_model)
    np.testing.assert_array_equal(plan.trajectory.start, via_point)
    np.testing.assert_array_equal(plan.trajectory.goal,
                                  robot.configuration('sample_transfer').positions)
    named = plan_to_configuration(robot, robot.configuration('navigation').positions, 'stowage',
                                  torque_model=torque_model)
    assert named.route == robot.route('navigation', 'stowage')


# -- sampling ------------------------------------------------------------------------------

def test_sample_at_rate_includes_the_end(scenario_plans: dict[str, Plan],
                                         robot: RobotDescription) -> None:
    plan = scenario_plans['stowage_to_navigation']
    times, q, qd, qdd = plan.sample_at_rate(robot.control.rate)
    assert times.shape == (11001,) and q.shape == qd.shape == qdd.shape == (11001, 4)
    assert times[-1] == 110.0 and np.all(np.diff(times) > 0.0)
    odd = LspbTrajectory(np.array([[0.0], [1.0]]), np.array([10.005]), np.array([0.05]))
    assert odd.duration == 10.005
    stretched = np.append(np.arange(1001) / 100.0, 10.005)
    times, _ = sample_at_rate(odd, 100.0)
    np.testing.assert_array_equal(times, stretched)
    with pytest.raises(ValueError, match='sample rate'):
        plan.sample_at_rate(0.0)


def test_scalar_and_array_sampling_agree(scenario_plans: dict[str, Plan]) -> None:
    trajectory = scenario_plans['sample_retrieval_to_sample_transfer'].trajectory
    times = np.array([0.0, 5.5, 30.0, 30.5, 31.0, 50.0, 71.0])
    q, qd, qdd = trajectory.sample(times)
    for index, t in enumerate(times):
        single = trajectory.sample(float(t))
        assert single[0].shape == (4,)
        np.testing.assert_array_equal(single[0], q[index])
        np.testing.assert_array_equal(single[1], qd[index])
        np.testing.assert_array_equal(single[2], qdd[index])
    with pytest.raises(ValueError, match='finite'):
        trajectory.sample(math.nan)


def test_trajectory_construction_refuses_bad_shapes() -> None:
    with pytest.raises(ValueError, match='segment times'):
        LspbTrajectory(np.zeros((3, 2)), np.array([1.0]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match='via points'):
        LspbTrajectory(np.zeros((1, 2)), np.array([]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match='accelerations'):
        LspbTrajectory(np.zeros((2, 2)), np.array([1.0]), np.array([1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match='segment time 0'):
        LspbTrajectory(np.zeros((2, 2)), np.array([0.0]), np.array([1.0, 1.0]))


def test_check_feasibility_reports_peak_torques(robot: RobotDescription,
                                                scenario_plans: dict[str, Plan],
                                                torque_model: TorqueModel) -> None:
    plan = scenario_plans['stowage_to_sample_retrieval']
    violations, peaks = check_feasibility(robot, plan.trajectory, torque_model, rate=10.0)
    assert violations == []
    assert np.all(peaks <= plan.peak_torques + 1e-12)   # a coarser grid finds no larger peak


# -- splicing (preemption) -----------------------------------------------------------------

def test_splice_continues_the_lead_to_its_via_point_then_follows(
        robot: RobotDescription, scenario_plans: dict[str, Plan],
        torque_model: TorqueModel) -> None:
    lead = scenario_plans['stowage_to_navigation'].trajectory
    via_point = lead.via_points[2]
    follow = plan_to_configuration(robot, via_point, 'stowage',
                                   torque_model=torque_model).trajectory
    splice = SplicedTrajectory(lead=lead, lead_start=50.0, lead_end=80.0, follow=follow)
    assert splice.duration == pytest.approx(30.0 + follow.duration)
    np.testing.assert_allclose(splice.segment_boundaries[:2], [0.0, 30.0])
    times = np.array([0.0, 12.0, 29.999])
    for part, expected in zip(splice.sample(times), lead.sample(times + 50.0), strict=True):
        np.testing.assert_array_equal(part, expected)
    left = splice.sample(30.0 - 1e-9)
    right = splice.sample(30.0 + 1e-9)
    np.testing.assert_allclose(left[0], right[0], atol=1e-9)
    np.testing.assert_allclose(left[1], right[1], atol=1e-9)
    np.testing.assert_allclose(splice.goal, robot.configuration('stowage').positions)
    stop = SplicedTrajectory(lead=lead, lead_start=50.0, lead_end=80.0)
    q, qd, qdd = stop.sample(np.array([30.0, 100.0]))
    np.testing.assert_allclose(q, [via_point, via_point], atol=1e-12)
    assert np.all(qd == 0.0) and np.all(qdd == 0.0)


def test_splice_refuses_a_join_off_a_via_point(robot: RobotDescription,
                                               scenario_plans: dict[str, Plan]) -> None:
    lead = scenario_plans['stowage_to_navigation'].trajectory
    with pytest.raises(ValueError, match='not a via point'):
        SplicedTrajectory(lead=lead, lead_start=10.0, lead_end=60.0)
    elsewhere = scenario_plans['sample_retrieval_to_sample_transfer'].trajectory
    with pytest.raises(ValueError, match='must start where lead rests'):
        SplicedTrajectory(lead=lead, lead_start=10.0, lead_end=45.0, follow=elsewhere)
