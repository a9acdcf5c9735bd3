"""Time-optimal timing of a route's path under the joint speed and motor torque limits.

An option beside the report's LSPB (trajectory.py): the same via points, the fastest timing
that the arm's joint speed limits and motor torques allow, computed by toppra (TOPP-RA,
time-optimal path parameterization by reachability analysis).

The path: the straight joint-space segments between consecutive via points, each timed on
its own from rest to rest. So the path is exactly the polyline of the route's via points
(the fold, the turn and the unfold of the described routes, each a move of a few joints):
a blend through a via point would cut the corner where the arm turns from folding to
turning, which is where the route keeps it clear of the deck and the ground, and a path
that leaves the polyline would need its own clearance check. The stops cost little: the
report's blends use 0.5 % of the motor-limited accelerations (acceleration_scale 5e-3),
this timing nearly all of them, so a stop takes a fraction of a second. Via points equal
to the one before are dropped (a segment that moves nothing has no timing).

A segment from a to b is q(s) = a + s (b - a), s in [0, 1], q' = b - a, q'' = 0. toppra
finds the largest path speed sd(s) on a grid of s under
- the joint speeds: |q'_j| sd <= the speed limit;
- the joint torques: |M(q) q' sdd + C(q, q') q' sd^2 + G(q) + F| <= (1 - margin) tau_max,
  with tau_max = robot.torque_limits (tau_m G efficiency), M, C, G from kapvik_dynamics
  (Pinocchio's rnea, the rotors' G^2 Jm included) for the robot with its payload and on its
  attitude (gravity turned by the slope), and F the Coulomb friction of eq. 17 at the sign of
  q'_j (the sense the joint moves in along the whole segment).
Between grid points sdd is constant (toppra's ParametrizeConstAccel): s(t) is piecewise
quadratic, with an acceleration that jumps where the limits switch.

Smoothing: the segment's s(t) is averaged over a sliding window of smoothing_time tau,
s~(t) = (1/tau) int_{t - tau}^{t} s. Its velocity and acceleration are the same averages of
the raw ones, so the acceleration (and the torque) ramps over tau instead of jumping, and
s~ is C2 and piecewise cubic in time, its pieces joined at the grid times t_i and t_i + tau.
A quintic Hermite through (q, qd, qdd) at those knots reproduces it exactly, which is how
joint_trajectory_controller (and kapvik_controller.reference) follows points that carry
accelerations: knot_points_with_accelerations. The average keeps what toppra guaranteed:
s~ is monotone from exactly 0 to exactly 1 (the path, never past a via point), its speeds
are means of speeds within the limits, and its torques means of torques within the bound up
to the change of M(q) and G(q) across one window. That remainder is checked on the smoothed
trajectory (at the control rate and at every knot); should it exceed the bound, toppra runs
again with the bound lowered by the excess. Each segment takes tau longer than toppra's.

Pure Python and numpy (toppra, kapvik_dynamics); SI units and radians.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array
from kapvik_description.attitude import LEVEL, Attitude
from kapvik_description.model import Payload, RobotDescription, Route
from kapvik_planner.lspb import ArrayLike
from kapvik_planner.trajectory import (
    InfeasibleTrajectory,
    NanosecondArray,
    Samples,
    Trajectory,
    ViaPointSegments,
    knot_points,
    sample_times,
)

FloatArray = npt.NDArray[np.float64]

DEFAULT_TORQUE_MARGIN = 0.1    # fraction of each motor's torque kept in reserve
# s: the torque ramps over ten control periods (at 100 Hz) instead of jumping within one
DEFAULT_SMOOTHING_TIME = 0.1
DEFAULT_GRID_INTERVALS = 100   # toppra's grid on each segment
# Relative: toppra's bounds are met to its solver's rounding; this keeps the result inside
LIMIT_HEADROOM = 1e-6
# toppra runs on a segment at most this often (the bound lowered by the excess each time)
MAX_RETIMINGS = 6


# -- one segment -------------------------------------------------------------------------

def path_grid(intervals: int) -> FloatArray:
    """toppra's grid on s in [0, 1]: Chebyshev points (1 - cos(pi k / N)) / 2, dense at both
    ends. There the arm speeds up and slows down within a few hundredths of the path, which
    a uniform grid would resolve with one or two intervals (and time too slowly); the
    cruise between needs few."""
    inner = (1.0 - np.cos(np.pi * np.arange(1, intervals) / intervals)) / 2.0
    return np.concatenate(([0.0], inner, [1.0]))


@dataclass(frozen=True, eq=False)
class SegmentTiming:
    """toppra's rest-to-rest timing of one straight segment, and its smoothed form.

    grid (N + 1,) the path positions s_i in [0, 1]; times (N + 1,) s, when the raw timing
    reaches them; speeds (N + 1,) sd_i, 1/s; accelerations (N,) the constant sdd between
    them, 1/s^2. duration = times[-1] + smoothing_time.
    """

    grid: FloatArray
    times: FloatArray
    speeds: FloatArray
    accelerations: FloatArray
    smoothing_time: float
    integrals: FloatArray = field(init=False)   # int_0^{t_i} s dt, s

    def __post_init__(self) -> None:
        steps = np.diff(self.times)
        pieces = self.grid[:-1] * steps + self.speeds[:-1] * steps ** 2 / 2.0 \
            + self.accelerations * steps ** 3 / 6.0
        object.__setattr__(self, 'integrals',
                           read_only_array(np.concatenate(([0.0], np.cumsum(pieces)))))

    @classmethod
    def from_speeds(cls, grid: FloatArray, speeds: FloatArray, smoothing_time: float
                    ) -> SegmentTiming:
        """The constant-acceleration timing of path speeds on a grid (ParametrizeConstAccel)."""
        steps = np.diff(grid)
        means = speeds[:-1] + speeds[1:]
        if np.any(means <= 0.0):
            raise ValueError('the path speed must not be 0 at two grid points in a row')
        accelerations = (speeds[1:] ** 2 - speeds[:-1] ** 2) / (2.0 * steps)
        times = np.concatenate(([0.0], np.cumsum(2.0 * steps / means)))
        return cls(read_only_array(grid), read_only_array(times), read_only_array(speeds),
                   read_only_array(accelerations), float(smoothing_time))

    @property
    def duration(self) -> float:
        return float(self.times[-1]) + self.smoothing_time

    @property
    def knot_times(self) -> FloatArray:
        """s from the segment's start: where the smoothed s~(t) changes its cubic, i.e. t_i
        and t_i + tau where the raw acceleration changes (the ends, and not in a cruise)."""
        rates = self.accelerations
        changes = np.concatenate(([True], rates[1:] != rates[:-1], [True]))
        breaks = self.times[changes]
        return np.unique(np.concatenate((breaks, breaks + self.smoothing_time)))

    def _raw(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(int_0^t s, s, sd) of the raw timing, at rest at 0 before it, at 1 after it."""
        last = self.accelerations.size
        index = np.clip(np.searchsorted(self.times, t, side='right') - 1, 0, last - 1)
        step = np.clip(t - self.times[index], 0.0, None)
        start, speed, rate = self.grid[index], self.speeds[index], self.accelerations[index]
        position = start + speed * step + rate * step ** 2 / 2.0
        velocity = speed + rate * step
        integral = self.integrals[index] + start * step + speed * step ** 2 / 2.0 \
            + rate * step ** 3 / 6.0
        after = t >= self.times[-1]
        integral = np.where(after, self.integrals[-1] + (t - self.times[-1]), integral)
        position = np.where(after, 1.0, position)
        velocity = np.where(after, 0.0, velocity)
        before = t <= 0.0
        return (np.where(before, 0.0, integral), np.where(before, 0.0, position),
                np.where(before, 0.0, velocity))

    def path_samples(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(s~, sd~, sdd~) at local times t (clamped: 0 at rest before, 1 at rest after)."""
        local = np.asarray(t, dtype=float)
        tau = self.smoothing_time
        now, earlier = self._raw(local), self._raw(local - tau)
        position = np.clip((now[0] - earlier[0]) / tau, 0.0, 1.0)
        velocity = (now[1] - earlier[1]) / tau
        acceleration = (now[2] - earlier[2]) / tau
        outside = (local <= 0.0) | (local >= self.duration)
        position = np.where(local >= self.duration, 1.0, np.where(local <= 0.0, 0.0, position))
        return (position, np.where(outside, 0.0, velocity) + 0.0,
                np.where(outside, 0.0, acceleration) + 0.0)

    @property
    def peak_speed(self) -> float:
        """The largest sd~, 1/s: at a knot, or where sdd~ (linear between knots) is 0."""
        knots = self.knot_times
        _, speeds, accelerations = self.path_samples(knots)
        before, after = accelerations[:-1], accelerations[1:]
        crossing = np.flatnonzero((before > 0.0) & (after < 0.0))
        share = before[crossing] / (before[crossing] - after[crossing])
        turns = knots[crossing] + share * (knots[crossing + 1] - knots[crossing])
        return float(max(speeds.max(), self.path_samples(turns)[1].max(initial=0.0)))


# -- the trajectory --------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class TimeOptimalTrajectory(ViaPointSegments):
    """Straight segments between via points (n_points, dof), each with its SegmentTiming.

    Samples like LspbTrajectory (trajectory.Trajectory, and what planning.check_feasibility
    reads); at rest at every via point. torque_margin: the fraction of the torque limits it
    was timed to keep in reserve; payload and attitude: what it was timed for.
    """

    via_points: FloatArray
    timings: tuple[SegmentTiming, ...]
    joint_names: tuple[str, ...]
    torque_margin: float
    payload: Payload | None = None
    attitude: Attitude = LEVEL
    segment_boundaries: FloatArray = field(init=False)   # s, (n_segments + 1,), from 0

    def __post_init__(self) -> None:
        via_points = read_only_array(self.via_points)
        if via_points.ndim != 2 or via_points.shape[0] != len(self.timings) + 1:
            raise ValueError(f'{len(self.timings)} timings need {len(self.timings) + 1} via '
                             f'points, got shape {via_points.shape}')
        object.__setattr__(self, 'via_points', via_points)
        durations = [timing.duration for timing in self.timings]
        object.__setattr__(self, 'segment_boundaries',
                           read_only_array(np.concatenate(([0.0], np.cumsum(durations)))))

    @property
    def segment_times(self) -> FloatArray:
        """s, one per segment."""
        return read_only_array(np.diff(self.segment_boundaries))

    @property
    def knot_times(self) -> FloatArray:
        """s: every segment's knots (where its cubic changes), the via points among them."""
        return read_only_array(np.unique(np.concatenate(
            [offset + timing.knot_times for offset, timing
             in zip(self.segment_boundaries[:-1], self.timings, strict=True)])))

    @property
    def segment_peak_velocities(self) -> FloatArray:
        """The largest speed of each joint in each segment, rad/s, (n_segments, dof)."""
        distances = np.abs(np.diff(self.via_points, axis=0))
        peaks = np.array([timing.peak_speed for timing in self.timings])
        return read_only_array(distances * peaks[:, None])

    @property
    def peak_velocities(self) -> FloatArray:
        """Largest speed of each joint over the trajectory, rad/s."""
        return read_only_array(self.segment_peak_velocities.max(axis=0))

    def sample(self, t: ArrayLike) -> Samples:
        """(q, qd, qdd) at time(s) t in s: (dof,) each for a scalar, (n, dof) for n times.

        Clamped: before 0 the start at rest, after the end the goal at rest.
        """
        times = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(times)):
            raise ValueError('sample times must be finite')
        flat = times.ravel()
        index = self.segment_index(flat)
        q = np.empty((flat.size, self.dof))
        qd, qdd = np.empty_like(q), np.empty_like(q)
        for segment, timing in enumerate(self.timings):
            rows = index == segment
            if not np.any(rows):
                continue
            local = flat[rows] - self.segment_boundaries[segment]
            s, sd, sdd = (values[:, None] for values in timing.path_samples(local))
            start, goal = self.via_points[segment], self.via_points[segment + 1]
            distance = goal - start
            # each end from its own via point: both are reached exactly
            q[rows] = np.where(s <= 0.5, start + s * distance, goal - (1.0 - s) * distance)
            qd[rows] = sd * distance + 0.0
            qdd[rows] = sdd * distance + 0.0
        after = flat >= self.duration   # the goal itself, whatever the rounding of the times
        q[after], qd[after], qdd[after] = self.goal, 0.0, 0.0
        shape = times.shape + (self.dof,)
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)


def knot_points_with_accelerations(trajectory: Trajectory
                                   ) -> tuple[NanosecondArray, FloatArray, FloatArray,
                                              FloatArray]:
    """(times in ns, q, qd, qdd) at the trajectory's knots: trajectory.knot_points' times,
    positions and velocities, with the accelerations at the same times. A quintic Hermite
    through consecutive points is a time-optimal timing itself (its pieces are cubics), and
    a stop or splice of one up to its knots."""
    times_ns, q, qd = knot_points(trajectory)
    _, _, qdd = trajectory.sample(times_ns / 1e9)
    return times_ns, q, qd, np.where(qd == 0.0, 0.0, qdd)


# -- timing a path ------------------------------------------------------------------------

TorqueRows = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


class _ArmModel:
    """What toppra's torque constraint needs of the arm: M qdd + C qd + G without friction
    (its custom term adds eq. 17's friction at the sign of q'), and rows of states checked
    as planning.check_feasibility checks them (friction at the sign of qd)."""

    def __init__(self, robot: RobotDescription) -> None:
        from kapvik_dynamics.dynamics import ArmDynamics

        dynamics = ArmDynamics(robot)
        self.inverse_dynamics = dynamics.kernel.inverse_dynamics
        self.rows: TorqueRows = dynamics.inverse_dynamics_rows
        self.friction_positive = np.array(dynamics.friction_positive)
        self.friction_negative = np.array(dynamics.friction_negative)

    def friction(self, direction: FloatArray) -> FloatArray:
        levels: FloatArray = (direction > 0.0) * self.friction_positive \
            + (direction < 0.0) * self.friction_negative
        return levels


def _toppra_speeds(model: _ArmModel, start: FloatArray, goal: FloatArray,
                   torque_bound: FloatArray, speed_limits: FloatArray, intervals: int
                   ) -> tuple[FloatArray, FloatArray] | None:
    """toppra's largest path speeds sd_i on a uniform grid of the segment, or None when no
    timing exists (the bound cannot even hold the arm somewhere along it)."""
    # Imported here: toppra imports scipy.interpolate and matplotlib.pyplot, most of a planner
    # process's start-up, and only a time-optimal plan needs it.
    import toppra
    import toppra.algorithm
    import toppra.constraint

    distance = goal - start
    dof = start.size
    path = toppra.PolynomialPath(np.column_stack((start, distance)))   # a + s (b - a)
    grid = path_grid(intervals)
    speed = toppra.constraint.JointVelocityConstraint(
        np.column_stack((-speed_limits, speed_limits)))
    selector = np.vstack((np.eye(dof), -np.eye(dof)))
    bounds = np.concatenate((torque_bound, torque_bound))
    friction = model.friction(distance)
    torque = toppra.constraint.SecondOrderConstraint(
        model.inverse_dynamics, lambda _: selector, lambda _: bounds, dof,
        custom_term=lambda _path, _s: friction,
        discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)
    algorithm = toppra.algorithm.TOPPRA([speed, torque], path, gridpoints=grid,
                                        solver_wrapper='seidel',
                                        parametrizer='ParametrizeConstAccel')
    algorithm.compute_parameterization(0.0, 0.0)
    data = algorithm.problem_data
    if data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok:
        return None
    speeds = np.clip(np.asarray(data.sd_vec, dtype=float), 0.0, None)
    speeds[0] = speeds[-1] = 0.0   # from rest to rest
    return grid, speeds


def _holding_violation(model: _ArmModel, robot: RobotDescription, start: FloatArray,
                       goal: FloatArray, bound: FloatArray, segment: int
                       ) -> InfeasibleTrajectory:
    """Why a segment has no timing: the joint whose G + F exceeds the bound most along it."""
    s = np.linspace(0.0, 1.0, 101)[:, None]
    q = start + s * (goal - start)
    zeros = np.zeros_like(q)
    needed = np.abs(model.rows(q, zeros, zeros) + model.friction(goal - start))
    ratio = needed / bound
    row, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return InfeasibleTrajectory(
        robot.joint_names[joint], segment, 'torque', float(needed[row, joint]),
        float(bound[joint]), f'gravity and friction alone at {float(s[row, 0]):.2f} of the '
        f'segment exceed (1 - margin) tau_m G: no timing holds the arm there')


def _time_segment(model: _ArmModel, robot: RobotDescription, start: FloatArray,
                  goal: FloatArray, segment: int, bound: FloatArray, smoothing_time: float,
                  intervals: int) -> SegmentTiming:
    """The segment timed within the bound (checked on the smoothed timing, see above)."""
    speed_limits = np.asarray(robot.velocity_limits) * (1.0 - LIMIT_HEADROOM)
    target = bound * (1.0 - LIMIT_HEADROOM)
    for _ in range(MAX_RETIMINGS):
        result = _toppra_speeds(model, start, goal, target, speed_limits, intervals)
        if result is None:
            raise _holding_violation(model, robot, start, goal, bound, segment)
        timing = SegmentTiming.from_speeds(*result, smoothing_time)
        excess = _torque_excess(model, robot, timing, start, goal, bound)
        if excess <= 1.0:
            return timing
        target = target / excess * (1.0 - LIMIT_HEADROOM)
    raise RuntimeError(f'segment {segment}: the smoothed timing still exceeds the torque '
                       f'bound after {MAX_RETIMINGS} runs of toppra')


def _torque_excess(model: _ArmModel, robot: RobotDescription, timing: SegmentTiming,
                   start: FloatArray, goal: FloatArray, bound: FloatArray) -> float:
    """max |tau| / bound of the smoothed timing, at the control rate and at every knot."""
    times = np.union1d(sample_times(timing.duration, robot.control.rate), timing.knot_times)
    s, sd, sdd = (values[:, None] for values in timing.path_samples(times))
    distance = goal - start
    torques = model.rows(start + s * distance, sd * distance, sdd * distance)
    return float(np.max(np.abs(torques) / bound))


def time_optimal_trajectory(robot: RobotDescription, via_points: Any, *,
                            torque_margin: float = DEFAULT_TORQUE_MARGIN,
                            payload: Payload | None = None, attitude: Attitude | None = None,
                            smoothing_time: float = DEFAULT_SMOOTHING_TIME,
                            grid_intervals: int = DEFAULT_GRID_INTERVALS
                            ) -> TimeOptimalTrajectory:
    """The fastest rest-to-rest timing of the straight segments between via points (rad,
    (n_points, dof)) within the joint speed limits and (1 - torque_margin) tau_m G.

    payload, attitude: what the arm carries and the rover's roll and pitch (None: the
    robot's own, robot.payload and robot.attitude). Via points equal to the one before are
    dropped. Raises ValueError for bad arguments or a path that moves nothing, and
    InfeasibleTrajectory (quantity 'torque', the segment of the deduplicated via points)
    where gravity and friction alone need more than the bound.
    """
    points = _distinct_via_points(robot, via_points)
    if not (isinstance(torque_margin, (int, float)) and 0.0 <= torque_margin < 1.0):
        raise ValueError(f'torque_margin must be in [0, 1), got {torque_margin!r}')
    if not (isinstance(smoothing_time, (int, float)) and math.isfinite(smoothing_time)
            and smoothing_time > 0.0):
        raise ValueError(f'smoothing_time must be a positive number of seconds, got '
                         f'{smoothing_time!r}')
    if isinstance(grid_intervals, bool) or not isinstance(grid_intervals, int) \
            or grid_intervals < 2:
        raise ValueError(f'grid_intervals must be an integer >= 2, got {grid_intervals!r}')
    carried = robot.payload if payload is None else payload
    tilt = robot.attitude if attitude is None else attitude
    model = _ArmModel(robot.with_payload(carried).with_attitude(tilt))
    bound = np.asarray(robot.torque_limits) * (1.0 - torque_margin)
    timings = tuple(
        _time_segment(model, robot, points[index], points[index + 1], index, bound,
                      float(smoothing_time), grid_intervals)
        for index in range(points.shape[0] - 1))
    return TimeOptimalTrajectory(points, timings, robot.joint_names, float(torque_margin),
                                 carried, tilt)


def time_optimal_route(robot: RobotDescription, route: Route, **options: Any
                       ) -> TimeOptimalTrajectory:
    """time_optimal_trajectory along a route's via points (its segment times are not used)."""
    return time_optimal_trajectory(robot, route.via_points, **options)


def _distinct_via_points(robot: RobotDescription, via_points: Sequence[Sequence[float]] | Any
                         ) -> FloatArray:
    points = np.array(via_points, dtype=float)
    if points.ndim != 2 or points.shape[1] != robot.dof or points.shape[0] < 1:
        raise ValueError(f'via points must be an (n, {robot.dof}) array, got shape '
                         f'{points.shape}')
    if not np.all(np.isfinite(points)):
        raise ValueError('via points must be finite')
    keep = np.concatenate(([True], np.any(np.diff(points, axis=0) != 0.0, axis=1)))
    distinct = points[keep]
    if distinct.shape[0] < 2:
        raise ValueError('the via points are all the same joint positions: nothing to time')
    return distinct
