"""The planner's view of the arm: recent joint readings and what a motion's monitor decides.

The planner node keeps the readings of its joint-state topic here and asks, every monitor
period, what they mean: whether the arm rests at a named configuration (every reading of
the last rest_window seconds within at_rest_tolerance of it), the feedback of a running
motion, and, once the planned motion has run its course, whether it has settled at its goal
(the mean of the window within goal_tolerance on every joint), was brought to rest by a
cancel, or has missed its settle_timeout. Each ending comes with the message the goal's
result and the log carry.

Pure Python and numpy (no rclpy): node clock times in integer nanoseconds, seconds as
floats, radians.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_planner.trajectory import Trajectory

NANOSECONDS = 1_000_000_000   # the node clock's unit

FloatArray = npt.NDArray[np.float64]

MAX_READINGS = 1000     # readings kept for the rest and settle checks
STALE_AFTER = 1.0       # s beyond rest_window after which the last reading is too old
SAME_POSITIONS = 1e-9   # rad: a held pose this close to a named configuration is at it

__all__ = ['MAX_READINGS', 'STALE_AFTER', 'MotionMonitor', 'MoveFeedback', 'Outcome', 'Rest',
           'preempted', 'progress']


@dataclass(frozen=True, eq=False)
class Rest:
    """Where the arm rests, a motion's start: the pose held (None and the reason when the
    arm is not at rest), and the named configuration that pose is, if any."""

    configuration: str | None
    reason: str                   # '' when at rest
    mean: FloatArray | None       # rad, mean of the readings in the window (None: none fresh)
    positions: FloatArray | None = None   # rad, the pose held (None: not at rest)


@dataclass(frozen=True, eq=False)
class MoveFeedback:
    """The feedback values of a running motion."""

    progress: float               # 0..1 of the planned duration
    elapsed: float                # s since the reference started, >= 0
    remaining: float              # s of planned motion left
    tracking_error: FloatArray    # rad, reference - latest reading (empty: no reading)


@dataclass(frozen=True, eq=False)
class Outcome:
    """How a motion ended: success, the message of its result, the final error per joint."""

    success: bool
    message: str
    error: FloatArray             # rad, goal - mean reading (empty: none measured)


def progress(elapsed: float, duration: float) -> tuple[float, float]:
    """(fraction done, s remaining) of a planned duration, elapsed clamped to it."""
    done = min(max(elapsed, 0.0), duration)
    return (done / duration if duration > 0.0 else 1.0), duration - done


def preempted(goal: str) -> Outcome:
    """The end of a motion that a request to goal replaced."""
    return Outcome(False, f'preempted by a request to {goal!r}', np.zeros(0))


class MotionMonitor:
    """The recent readings of the arm (node clock time, positions in description order) and
    the decisions made from them."""

    def __init__(self, robot: RobotDescription, topic: str,
                 max_readings: int = MAX_READINGS) -> None:
        self.robot = robot
        self.topic = topic
        # bounded: under a stalled sim clock the time window alone would never prune
        self.readings: collections.deque[tuple[int, FloatArray]] = collections.deque(
            maxlen=max_readings)

    def add_reading(self, now: int, positions: FloatArray, window: int) -> None:
        """A reading received at node clock time now (ns); keeps those of the last window ns."""
        readings = self.readings
        readings.append((now, positions))
        # keep at least the newest reading; a clock that jumps back (sim reset) clears all
        while len(readings) > 1 and (now - readings[0][0] > window or readings[0][0] > now):
            readings.popleft()

    @property
    def latest(self) -> FloatArray | None:
        """rad: the newest reading, None before the first."""
        return self.readings[-1][1] if self.readings else None

    def _positions(self) -> FloatArray:
        return np.array([positions for _, positions in self.readings])

    def rest(self, now: int, *, rest_window: float, tolerance: float,
             held: FloatArray | None = None) -> Rest:
        """Where the arm rests (now: node clock time, ns). held: the pose the controller
        holds (rad), when known: the arm rests there if every reading of the window is within
        tolerance of it. Unknown (a controller that holds its own estimate, before any
        trajectory): at the named configuration every reading is that near, else at the mean
        of the readings (within the joint limits) if every one is that near it."""
        if not self.readings:
            return Rest(None, f'no joint state received on {self.topic} yet', None)
        age = (now - self.readings[-1][0]) / NANOSECONDS
        if age > rest_window + STALE_AFTER:
            return Rest(None, f'the last joint state is {age:.3g} s old: is the encoder '
                              'running?', None)
        readings = self._positions()
        mean = readings.mean(axis=0)
        if held is not None:
            return self._rest_at(readings, mean, np.asarray(held, dtype=float), tolerance)
        distances = {config.name: np.abs(readings - np.asarray(config.positions)).max(axis=0)
                     for config in self.robot.configurations}
        nearest = min(distances, key=lambda name: float(distances[name].max()))
        if float(distances[nearest].max()) <= tolerance:
            return Rest(nearest, '', mean,
                        np.array(self.robot.configuration(nearest).positions))
        # no pose held and no named configuration: the arm rests where its readings stay
        spread = np.abs(readings - mean).max(axis=0)
        worst = int(np.argmax(spread))
        if spread[worst] > tolerance:
            return Rest(None, f'the arm is not at rest: its readings of the last '
                              f'{rest_window:g} s spread {spread[worst]:.4g} rad from their '
                              f'mean on {self.robot.joint_names[worst]} (at_rest_tolerance '
                              f'{tolerance:g} rad)', mean)
        robot = self.robot
        beyond = np.maximum(robot.lower_limits - mean, mean - robot.upper_limits)
        worst = int(np.argmax(beyond))
        if beyond[worst] > tolerance:
            return Rest(None, f'the arm rests outside the joint limits: '
                              f'{robot.joint_names[worst]} at {math.degrees(mean[worst]):.4g} '
                              f'deg (limits [{math.degrees(robot.lower_limits[worst]):.4g}, '
                              f'{math.degrees(robot.upper_limits[worst]):.4g}] deg)', mean)
        # a joint at its limit: noise puts half the readings beyond it
        return Rest(None, '', mean, np.clip(mean, robot.lower_limits, robot.upper_limits))

    def _rest_at(self, readings: FloatArray, mean: FloatArray, held: FloatArray,
                 tolerance: float) -> Rest:
        gaps = np.abs(readings - held).max(axis=0)
        worst = int(np.argmax(gaps))
        if gaps[worst] > tolerance:
            return Rest(None, f'the arm is not at rest where the controller holds it: '
                              f'{gaps[worst]:.4g} rad away on {self.robot.joint_names[worst]} '
                              f'(at_rest_tolerance {tolerance:g} rad)', mean)
        named = next((config.name for config in self.robot.configurations
                      if np.allclose(held, config.positions, rtol=0.0, atol=SAME_POSITIONS)),
                     None)
        return Rest(named, '', mean, held)

    def feedback(self, reference: Trajectory, elapsed: float) -> MoveFeedback:
        """The feedback of a motion elapsed s after its reference started."""
        duration = reference.duration
        done, remaining = progress(elapsed, duration)
        measured = self.latest
        expected = reference.sample(min(max(elapsed, 0.0), duration))[0]
        return MoveFeedback(
            progress=done, elapsed=max(elapsed, 0.0), remaining=remaining,
            tracking_error=np.zeros(0) if measured is None else expected - measured)

    def outcome(self, goal: str, goal_positions: FloatArray, *, stopping: bool,
                elapsed: float, duration: float, goal_tolerance: float,
                settle_timeout: float) -> Outcome | None:
        """After the planned end of a motion to goal (elapsed >= duration): how it ended, or
        None while it is still settling. stopping: a cancel brings it to rest."""
        if self.readings:
            error = goal_positions - self._positions().mean(axis=0)
        else:
            error = np.full(self.robot.dof, np.inf)
        worst = int(np.argmax(np.abs(error)))
        joint = self.robot.joint_names[worst]
        if np.all(np.abs(error) <= goal_tolerance):
            if stopping:
                stopped = np.degrees(goal_positions).round(3).tolist()
                return Outcome(False, f'canceled: stopped on the way to {goal!r} at '
                                      f'{stopped} deg', error)
            return Outcome(True, f'settled at {goal!r}: largest error '
                                 f'{abs(error[worst]):.3g} rad on {joint}', error)
        if elapsed > duration + settle_timeout:
            return Outcome(False, f'did not settle at {goal!r} within {settle_timeout:g} s of '
                                  f'the planned end: error {abs(error[worst]):.3g} rad on '
                                  f'{joint} (goal_tolerance {goal_tolerance:g} rad)', error)
        return None
