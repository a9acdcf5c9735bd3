"""The reference the controller tracks: a joint trajectory's points interpolated, or a hold.

Pure Python (no rclpy): arrays in, the node converts trajectory_msgs/JointTrajectory.
Between two points the reference is interpolated the way ros2_controllers'
joint_trajectory_controller does, from the fields the points give:

    positions only                            linear: constant velocity, no acceleration
    positions and velocities                  cubic Hermite
    positions, velocities and accelerations   quintic Hermite

So any valid trajectory is followed, from any publisher. The planner publishes only its
knots, with positions and velocities (kapvik_planner.trajectory.knot_points): between two
knots its LSPB moves every joint with a constant acceleration, which the cubic reproduces
exactly, its second derivative being that acceleration. At a point's time the reference is
the point itself, with the acceleration of the interval that starts there; at the last
point its given velocity and acceleration (zero when not given). Before the first point
the arm holds the first point, after the last the last one, both at rest.

Typical use::

    trajectory = InterpolatedTrajectory(start_time, times, positions, velocities)
    reference = trajectory.sample(t)       # Reference at time t (s, node clock)
    q, qd, qdd = trajectory.sample_arrays(times)   # the same at many times at once
    reference = hold(measured_positions)   # when no trajectory runs
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array

FloatArray = npt.NDArray[np.float64]

# A tick this close to a point's time (s) is at the point: the node's clock is in integer
# nanoseconds, so a float time difference can miss a point's time by a few ulps.
SAMPLE_TIME_TOLERANCE = 1e-9
INTERPOLATIONS = ('linear', 'cubic', 'quintic')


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


class InterpolatedTrajectory:
    """A joint trajectory given by points, as in trajectory_msgs/JointTrajectory.

    start_time: s on the node clock at which times_from_start are counted.
    times_from_start: (n,) s, strictly increasing, >= 0.
    positions: (n, dof) rad; velocities: (n, dof) rad/s or None; accelerations: (n, dof)
    rad/s^2 or None (only with velocities). Which are given selects the interpolation.
    Raises ValueError naming the problem for non-finite values, wrong shapes or times.
    """

    def __init__(self, start_time: float, times_from_start: npt.ArrayLike,
                 positions: npt.ArrayLike, velocities: npt.ArrayLike | None = None,
                 accelerations: npt.ArrayLike | None = None) -> None:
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
        if accelerations is not None and velocities is None:
            raise ValueError('trajectory accelerations need velocities too (the quintic '
                             'interpolation takes both)')
        fields = {'positions': positions, 'velocities': velocities,
                  'accelerations': accelerations}
        arrays: dict[str, FloatArray] = {}
        for name, values in fields.items():
            if values is None:
                continue
            array = read_only_array(values)
            if array.ndim != 2 or array.shape[0] != times.size or array.shape[1] == 0:
                raise ValueError(f'trajectory {name} must have shape ({times.size}, dof), '
                                 f'got {array.shape}')
            if not np.all(np.isfinite(array)):
                row = int(np.argmax(~np.all(np.isfinite(array), axis=1)))
                raise ValueError(f'trajectory {name} of point {row} are not finite: '
                                 f'{array[row].tolist()}')
            arrays[name] = array
        if len({array.shape[1] for array in arrays.values()}) != 1:
            raise ValueError(f'trajectory {", ".join(arrays)} disagree on the joint count: '
                             f'{[array.shape[1] for array in arrays.values()]}')
        self.start_time = float(start_time)
        self.times_from_start = times
        self.positions = arrays['positions']
        self.velocities: FloatArray | None = arrays.get('velocities')
        self.accelerations: FloatArray | None = arrays.get('accelerations')
        self.interpolation = INTERPOLATIONS[len(arrays) - 1]
        self._times = times.tolist()   # Python floats: fast scalar look-ups per tick
        self._table = self._polynomials()
        self._degree = 2 * len(arrays) - 1
        self._state_shape = (3, self.dof)
        self._state_matrices = list(_state_matrices(self._table, self._degree))
        zeros = read_only_array(np.zeros(self.dof))
        self._initial = Reference(self.positions[0], zeros, zeros, tracking=False)
        self._final = Reference(self.positions[-1], zeros, zeros, tracking=False)
        self._last_point = Reference(
            self.positions[-1], zeros if self.velocities is None else self.velocities[-1],
            zeros if self.accelerations is None else self.accelerations[-1], tracking=True)

    @property
    def dof(self) -> int:
        return int(self.positions.shape[1])

    @property
    def end_time(self) -> float:
        """s on the node clock of the last point."""
        return self.start_time + float(self._times[-1])

    @property
    def goal(self) -> FloatArray:
        """rad, the last point's positions."""
        last: FloatArray = self.positions[-1]
        return last

    def sample(self, time: float) -> Reference:
        """The reference at time (s, node clock)."""
        tau = time - self.start_time
        times = self._times
        if tau < times[0] - SAMPLE_TIME_TOLERANCE:
            return self._initial
        if tau > times[-1] + SAMPLE_TIME_TOLERANCE:
            return self._final
        if tau >= times[-1] - SAMPLE_TIME_TOLERANCE:
            return self._last_point
        # the interval that starts at (or within the tolerance after) tau
        index = min(bisect.bisect_right(times, tau + SAMPLE_TIME_TOLERANCE) - 1,
                    len(times) - 2)
        s = max(tau - times[index], 0.0)
        # (q, qd, qdd) stacked = the interval's matrix times (1, s, ..., s^degree): one
        # product instead of a Horner scheme of small array operations
        powers = [1.0, s]
        for _ in range(self._degree - 1):
            powers.append(powers[-1] * s)
        state = self._state_matrices[index].dot(np.array(powers)).reshape(
            self._state_shape)
        state.flags.writeable = False
        return Reference(state[0], state[1], state[2], tracking=True)

    def sample_arrays(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q, qd, qdd), each (n, dof): what sample() gives at each of times (n,) s on the
        node clock, computed for all of them at once (a validation samples thousands)."""
        tau = np.asarray(times, dtype=float).reshape(-1) - self.start_time
        knots = self.times_from_start
        q = np.empty((tau.size, self.dof))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        before = tau < knots[0] - SAMPLE_TIME_TOLERANCE
        after = tau > knots[-1] + SAMPLE_TIME_TOLERANCE
        at_end = ~after & (tau >= knots[-1] - SAMPLE_TIME_TOLERANCE)
        inside = ~(before | after | at_end)
        q[before] = self.positions[0]
        q[after | at_end] = self.positions[-1]
        for values, last in ((qd, self._last_point.velocities),
                             (qdd, self._last_point.accelerations)):
            values[at_end] = last
        if np.any(inside):
            local = tau[inside]
            index = np.minimum(np.searchsorted(knots, local + SAMPLE_TIME_TOLERANCE,
                                               side='right') - 1, knots.size - 2)
            s = np.maximum(local - knots[index], 0.0)[:, None]
            c = np.moveaxis(self._table[index], 1, 0)   # (6, m, dof)
            q[inside] = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
            qd[inside] = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4]
                                                                      + s * 5.0 * c[5])))
            qdd[inside] = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
        return q, qd, qdd

    def _polynomials(self) -> FloatArray:
        """Per interval, (6, dof) coefficients of the polynomial in the time since its start:
        the Hermite interpolant of the fields given (linear, cubic or quintic)."""
        p0, p1 = self.positions[:-1], self.positions[1:]
        h = np.diff(self.times_from_start)[:, None]
        delta = p1 - p0
        zeros = np.zeros_like(p0)
        c = [p0, delta / h, zeros, zeros, zeros, zeros]
        if self.velocities is not None:
            v0, v1 = self.velocities[:-1], self.velocities[1:]
            if self.accelerations is None:
                slope = delta / h
                c[1] = v0
                c[2] = (3.0 * slope - 2.0 * v0 - v1) / h
                c[3] = (v0 + v1 - 2.0 * slope) / h ** 2
            else:
                a0, a1 = self.accelerations[:-1], self.accelerations[1:]
                c[1] = v0
                c[2] = 0.5 * a0
                c[3] = (20.0 * delta - (8.0 * v1 + 12.0 * v0) * h
                        - (3.0 * a0 - a1) * h ** 2) / (2.0 * h ** 3)
                c[4] = (-30.0 * delta + (14.0 * v1 + 16.0 * v0) * h
                        + (3.0 * a0 - 2.0 * a1) * h ** 2) / (2.0 * h ** 4)
                c[5] = (12.0 * delta - 6.0 * (v1 + v0) * h
                        - (a0 - a1) * h ** 2) / (2.0 * h ** 5)
        table = np.stack(c, axis=1)   # (n - 1, 6, dof)
        table.flags.writeable = False
        return table


def _state_matrices(table: FloatArray, degree: int) -> FloatArray:
    """Per interval, the (3 dof, degree + 1) matrix that maps (1, s, ..., s^degree) to
    (q, qd, qdd) stacked, from the (6, dof) coefficients of q in s (table: (n - 1, 6, dof)).
    Row blocks: q = sum c[k] s^k, qd = sum k c[k] s^(k-1), qdd = sum k (k-1) c[k] s^(k-2)."""
    intervals, _, dof = table.shape
    matrices = np.zeros((intervals, 3, dof, degree + 1))
    for power in range(degree + 1):
        matrices[:, 0, :, power] = table[:, power]
        if power + 1 <= degree:
            matrices[:, 1, :, power] = (power + 1) * table[:, power + 1]
        if power + 2 <= degree:
            matrices[:, 2, :, power] = (power + 1) * (power + 2) * table[:, power + 2]
    return matrices.reshape(intervals, 3 * dof, degree + 1)


class TrajectoryTimeline:
    """An InterpolatedTrajectory in its own time (0 at its start_time), shaped as
    kapvik_planner.trajectory.Trajectory: what kapvik_planner's checks and stops take.
    Its segments run between the points."""

    def __init__(self, trajectory: InterpolatedTrajectory, joint_names: tuple[str, ...]
                 ) -> None:
        if len(joint_names) != trajectory.dof:
            raise ValueError(f'{trajectory.dof} joints need {trajectory.dof} names, got '
                             f'{list(joint_names)}')
        self.trajectory = trajectory
        self.joint_names = tuple(joint_names)
        self.segment_boundaries = trajectory.times_from_start
        self.knot_times = trajectory.times_from_start

    @property
    def dof(self) -> int:
        return self.trajectory.dof

    @property
    def duration(self) -> float:
        return float(self.segment_boundaries[-1])

    def sample(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q, qd, qdd) at local time(s) t (s), shaped t's shape + (dof,)."""
        times = np.asarray(t, dtype=float)
        shape = times.shape + (self.dof,)
        q, qd, qdd = self.trajectory.sample_arrays(times + self.trajectory.start_time)
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)
