"""The reference the controller tracks: a sampled joint trajectory, or a hold.

Pure Python (no rclpy): arrays in, the node converts trajectory_msgs/JointTrajectory.
The planner samples its LSPB trajectories at the control rate, so in lockstep every
control tick falls on a sample and the reference is that sample exactly; between samples
(realtime ticks) positions, velocities and accelerations are interpolated linearly.
Before the start the arm holds the first point, after the end the last one, both at rest.

Typical use::

    trajectory = SampledTrajectory(start_time, times, positions, velocities, accelerations)
    reference = trajectory.sample(t)       # Reference at time t (s, node clock)
    reference = hold(measured_positions)   # when no trajectory runs
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array

FloatArray = npt.NDArray[np.float64]

# A tick this close to a sample time (s) takes the sample itself: the node's clock is in
# integer nanoseconds, so a float time difference can miss a sample by a few ulps.
SAMPLE_TIME_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Reference:
    """Desired joint state at one instant (arrays of shape (dof,))."""

    positions: FloatArray       # rad, q_d
    velocities: FloatArray      # rad/s, qd_d
    accelerations: FloatArray   # rad/s^2, qdd_d
    tracking: bool              # a trajectory is running (False: holding a point)


def hold(positions: npt.ArrayLike) -> Reference:
    """Hold positions (rad) at rest."""
    q = read_only_array(positions)
    if q.ndim != 1 or q.size == 0 or not np.all(np.isfinite(q)):
        raise ValueError(f'hold positions must be a finite 1-D vector, got {q.tolist()}')
    zeros = read_only_array(np.zeros_like(q))
    return Reference(q, zeros, zeros, tracking=False)


class SampledTrajectory:
    """A joint trajectory given by samples, as in trajectory_msgs/JointTrajectory.

    start_time: s on the node clock at which times_from_start are counted.
    times_from_start: (n,) s, strictly increasing, >= 0.
    positions, velocities, accelerations: (n, dof) in rad, rad/s, rad/s^2.
    Raises ValueError naming the problem for non-finite values, wrong shapes or times.
    """

    def __init__(self, start_time: float, times_from_start: npt.ArrayLike,
                 positions: npt.ArrayLike, velocities: npt.ArrayLike,
                 accelerations: npt.ArrayLike) -> None:
        if not math.isfinite(start_time):
            raise ValueError(f'trajectory start time must be finite, got {start_time}')
        times = read_only_array(times_from_start)
        if times.ndim != 1 or times.size == 0:
            raise ValueError(f'trajectory needs at least one point, got times of shape '
                             f'{times.shape}')
        if not np.all(np.isfinite(times)) or times[0] < 0.0:
            raise ValueError(f'trajectory times must be finite and >= 0, got {times[0]} ...')
        steps = np.diff(times)
        if np.any(steps <= 0.0):
            index = int(np.argmax(steps <= 0.0))
            raise ValueError(f'trajectory times must increase strictly: point {index + 1} at '
                             f'{times[index + 1]} s follows {times[index]} s')
        arrays = []
        for name, values in (('positions', positions), ('velocities', velocities),
                             ('accelerations', accelerations)):
            array = read_only_array(values)
            if array.ndim != 2 or array.shape[0] != times.size or array.shape[1] == 0:
                raise ValueError(f'trajectory {name} must have shape ({times.size}, dof), '
                                 f'got {array.shape}')
            if not np.all(np.isfinite(array)):
                row = int(np.argmax(~np.all(np.isfinite(array), axis=1)))
                raise ValueError(f'trajectory {name} of point {row} are not finite: '
                                 f'{array[row].tolist()}')
            arrays.append(array)
        if len({array.shape[1] for array in arrays}) != 1:
            raise ValueError(f'trajectory positions, velocities and accelerations disagree on '
                             f'the joint count: {[array.shape[1] for array in arrays]}')
        self.start_time = float(start_time)
        self.times_from_start = times
        self.positions, self.velocities, self.accelerations = arrays
        self._times = times.tolist()   # Python floats: fast scalar comparisons per tick
        self._cursor = 0               # last segment used; ticks mostly move forward
        self._zeros = read_only_array(np.zeros(self.dof))
        self._initial = Reference(self.positions[0], self._zeros, self._zeros, tracking=False)
        self._final = Reference(self.positions[-1], self._zeros, self._zeros, tracking=False)

    @property
    def dof(self) -> int:
        return int(self.positions.shape[1])

    @property
    def end_time(self) -> float:
        """s on the node clock of the last point."""
        return self.start_time + self._times[-1]

    @property
    def goal(self) -> FloatArray:
        """rad, the last point's positions."""
        return self.positions[-1]

    def sample(self, time: float) -> Reference:
        """The reference at time (s, node clock)."""
        tau = time - self.start_time
        times = self._times
        if tau < times[0] - SAMPLE_TIME_TOLERANCE:
            return self._initial
        if tau > times[-1] + SAMPLE_TIME_TOLERANCE:
            return self._final
        index = self._segment(tau)
        if abs(tau - times[index]) <= SAMPLE_TIME_TOLERANCE:
            return self._point(index)
        if index + 1 < len(times) and abs(tau - times[index + 1]) <= SAMPLE_TIME_TOLERANCE:
            return self._point(index + 1)
        weight = (tau - times[index]) / (times[index + 1] - times[index])

        def between(values: FloatArray) -> FloatArray:
            return values[index] + weight * (values[index + 1] - values[index])
        return Reference(between(self.positions), between(self.velocities),
                         between(self.accelerations), tracking=True)

    def _point(self, index: int) -> Reference:
        return Reference(self.positions[index], self.velocities[index],
                         self.accelerations[index], tracking=True)

    def _segment(self, tau: float) -> int:
        """Index i with times[i] <= tau < times[i + 1] (the last index at the end)."""
        times = self._times
        cursor = self._cursor
        if not (times[cursor] <= tau and (cursor + 1 == len(times) or tau < times[cursor + 1])):
            if cursor + 2 < len(times) and times[cursor + 1] <= tau < times[cursor + 2]:
                cursor += 1   # the usual case: the next tick is in the next segment
            else:
                cursor = max(0, int(np.searchsorted(self.times_from_start, tau, 'right')) - 1)
            self._cursor = cursor
        return cursor
