"""The LSPB segment of report sec. 6: tc formula, eq. 18, exact sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_planner.lspb import (
    InfeasibleSegment,
    LspbSegment,
    blend_time,
    duration_for_peak_velocity,
    minimum_acceleration,
    minimum_duration,
    sample_profile,
)

ACCELERATION = 5e-3 * 0.7168         # rad/s^2, the report's scaled shoulder acceleration
ELBOW_ACCELERATION = 5e-3 * 1.1360   # rad/s^2, and elbow


def report_blend_time(q0: float, qf: float, tf: float, a: float) -> float:
    """tc exactly as printed in report sec. 6 (valid for qf > q0 with a > 0)."""
    return tf / 2 - math.sqrt((tf ** 2 * a - 4 * (qf - q0)) / a) / 2


def test_blend_time_matches_the_report_formula_in_both_directions() -> None:
    distance = math.radians(83.58)   # report 5a, second segment: the elbow in 35 s
    expected = report_blend_time(0.0, distance, 35.0, ELBOW_ACCELERATION)
    assert LspbSegment(0.0, distance, 35.0, ELBOW_ACCELERATION).blend_time == pytest.approx(
        expected, rel=1e-14)
    assert LspbSegment(distance, 0.0, 35.0, ELBOW_ACCELERATION).blend_time == pytest.approx(
        expected, rel=1e-14)
    assert 0.0 < expected < 17.5


def test_motion_reaches_the_goal_at_rest_with_the_sign_of_the_direction() -> None:
    segment = LspbSegment(math.pi / 2, 0.0, 45.0, ACCELERATION)
    q, qd, qdd = segment.sample(np.array([0.0, 1.0, 22.5, 44.0, 45.0]))
    assert q[0] == math.pi / 2 and q[-1] == 0.0
    assert qd[0] == 0.0 and qd[-1] == 0.0
    assert qdd[1] == -ACCELERATION and qdd[2] == 0.0 and qdd[3] == ACCELERATION
    assert segment.signed_acceleration == -ACCELERATION
    assert segment.peak_velocity == pytest.approx(ACCELERATION * segment.blend_time)


def test_profile_is_continuous_in_position_and_velocity_at_the_blend_switches() -> None:
    segment = LspbSegment(0.2, 1.4, 40.0, 4e-3)
    tc = segment.blend_time
    for switch in (tc, segment.duration - tc):
        q, qd, qdd = segment.sample(np.array([switch - 1e-9, switch + 1e-9]))
        assert abs(q[1] - q[0]) < 1e-10
        assert abs(qd[1] - qd[0]) < 1e-10
        assert {abs(qdd[0]), abs(qdd[1])} == {0.0, 4e-3}


def test_velocity_is_the_derivative_of_position_and_acceleration_of_velocity() -> None:
    segment = LspbSegment(-0.3, 0.5, 25.0, 6e-3)
    times = np.linspace(0.05, 24.95, 400)
    step = 1e-5
    q_plus, qd_plus, _ = segment.sample(times + step)
    q_minus, qd_minus, _ = segment.sample(times - step)
    _, qd, qdd = segment.sample(times)
    np.testing.assert_allclose((q_plus - q_minus) / (2 * step), qd, atol=1e-8)
    switches = np.array([segment.blend_time, 25.0 - segment.blend_time])
    away_from_switches = np.min(np.abs(times[:, None] - switches), axis=1) > step
    np.testing.assert_allclose(((qd_plus - qd_minus) / (2 * step))[away_from_switches],
                               qdd[away_from_switches], atol=1e-8)


def test_eq18_boundary_is_a_triangle_and_just_below_it_is_refused() -> None:
    distance, duration = 0.8, 20.0
    limit = minimum_acceleration(distance, duration)
    assert limit == pytest.approx(4 * distance / duration ** 2)
    triangle = LspbSegment(0.0, distance, duration, limit)
    assert triangle.blend_time == pytest.approx(duration / 2)
    assert triangle.sample(duration / 2)[0] == pytest.approx(distance / 2)
    with pytest.raises(InfeasibleSegment, match='eq. 18') as error:
        LspbSegment(0.0, -distance, duration, limit * 0.99)
    assert error.value.needed == pytest.approx(limit)
    assert error.value.available == pytest.approx(limit * 0.99)
    assert minimum_duration(distance, limit) == pytest.approx(duration)


def test_a_joint_that_does_not_move_holds() -> None:
    segment = LspbSegment(0.7, 0.7, 1.0, ACCELERATION)
    q, qd, qdd = segment.sample(np.linspace(-1.0, 2.0, 13))
    assert segment.blend_time == 0.0 and segment.peak_velocity == 0.0
    assert np.all(q == 0.7) and np.all(qd == 0.0) and np.all(qdd == 0.0)


def test_sampling_is_vectorised_and_clamped_outside_the_segment() -> None:
    segment = LspbSegment(0.0, 1.0, 30.0, 6e-3)
    times = np.array([[-5.0, 0.0, 3.0], [15.0, 29.0, 40.0]])
    q, qd, qdd = segment.sample(times)
    assert q.shape == qd.shape == qdd.shape == (2, 3)
    for index, t in np.ndenumerate(times):
        single = segment.sample(float(t))
        assert (q[index], qd[index], qdd[index]) == tuple(float(part) for part in single)
    assert (q[0, 0], qd[0, 0]) == (0.0, 0.0)
    assert (q[1, 2], qd[1, 2], qdd[1, 2]) == (1.0, 0.0, 0.0)


def test_speed_limited_duration_caps_the_cruise_speed() -> None:
    distance, acceleration, limit = 1.0, 0.01, 0.05
    duration = duration_for_peak_velocity(distance, acceleration, limit)
    assert duration > minimum_duration(distance, acceleration)
    assert LspbSegment(0.0, distance, duration, acceleration).peak_velocity == pytest.approx(limit)
    assert duration_for_peak_velocity(distance, acceleration, 10.0) == pytest.approx(
        minimum_duration(distance, acceleration))


@pytest.mark.parametrize('arguments, message', [
    ((0.0, 1.0, 0.0, 1.0), 'segment duration'),
    ((0.0, 1.0, -2.0, 1.0), 'segment duration'),
    ((0.0, 1.0, 10.0, 0.0), 'acceleration'),
    ((0.0, 1.0, 10.0, math.nan), 'acceleration'),
    ((math.nan, 1.0, 10.0, 1.0), 'start'),
    ((0.0, math.inf, 10.0, 1.0), 'goal'),
])
def test_bad_numbers_are_refused_by_name(arguments: tuple[float, ...], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LspbSegment(*arguments)


def test_blend_time_refuses_nan_distance() -> None:
    with pytest.raises(ValueError, match='distance'):
        blend_time(math.nan, 1.0, 1.0)


def test_acceleration_is_right_continuous_at_every_blend_boundary():
    """At the instant a blend starts or ends, the acceleration is the one of the interval
    that starts there: the convention of the published trajectory's knots."""
    start, goal, duration, blend, acceleration = 0.0, 1.0, 10.0, 2.0, 1.0 / 16.0
    boundaries = np.array([0.0, blend, duration - blend])
    _, _, qdd = sample_profile(boundaries, start, goal, duration, blend, acceleration)
    assert qdd.tolist() == [acceleration, 0.0, -acceleration]
