"""The controller's one reference, who owns it, and how a goal on it ends: the goal
semantics of ros2_controllers' joint_trajectory_controller (Jazzy), per control tick.

Pure Python and numpy (no rclpy): the node feeds it trajectories that passed
kapvik_controller.trajectory_validation, the time and the estimate of each tick, and turns
the outcomes it returns into action results.

Sources. A trajectory comes from the planner ('planner'), a FollowJointTrajectory goal
('follow_joint_trajectory') or the joint_trajectory topic ('joint_trajectory'); whichever
comes last replaces the running one (JTC forgets the old trajectory). The follower itself
holds a point ('hold': where the arm rests at start-up, or where it was when a tolerance
was violated) or brings a cancelled goal to rest ('stopping').

Judging, after each tick's command is out, on the controller's state: the error is the
reference minus the estimate (q_hat, qd_hat), not the noisy reading. Only goals and topic
trajectories are judged; the planner watches its own motions.
- Before the trajectory's last point (and at its first tick in any case), the path
  tolerance: a joint whose position (or velocity) error exceeds its tolerance aborts the goal
  with PATH_TOLERANCE_VIOLATED and the arm holds where it is (JTC's set_hold_position: the
  estimate of now, at rest).
- From the last point on, the goal tolerance (positions, and the velocities against
  stopped_velocity_tolerance): met, the goal SUCCEEDS and the reference holds the last point;
  not met goal_time after the last point (goal_time > 0), the goal aborts with
  GOAL_TOLERANCE_VIOLATED and the arm holds where it is. A goal_time of 0 waits as long as
  it takes, as JTC does.
- A topic trajectory is judged the same way, against the node's default tolerances, with
  nobody to tell: a violation holds the arm (JTC's "Holding position due to state tolerance
  violation").
- Acceleration tolerances are taken and not checked: the estimate has no acceleration (as
  JTC without an acceleration state interface).
Tolerances as JointTolerance says: a goal's value > 0 replaces the node's default, 0 keeps
it, -1 erases it (no check); other negative values are illegal, and then the whole goal uses
the defaults (JTC logs the error and does the same).

A new trajectory, a topic one or the planner's, ends a running goal as JTC ends a goal
preempted by a new one: ABORTED, INVALID_GOAL, "Current goal preempted by ...". A cancel
brings the reference to rest from its current state at the plan's accelerations
(kapvik_planner.stopping) and holds there; the goal ends CANCELED once the stop is over and
the arm has stopped (|qd_hat| within stopped_velocity_tolerance), or STOP_SETTLE_TIME after
that at the latest. (JTC ends it CANCELED at once and holds, or decelerates with
decelerate_on_cancel; its result is empty, error code 0, and so is ours but for the text.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
import numpy.typing as npt

from kapvik_controller.reference import (
    SAMPLE_TIME_TOLERANCE,
    InterpolatedTrajectory,
    Reference,
    TrajectoryTimeline,
    hold,
)
from kapvik_controller.trajectory_validation import (
    GOAL_TOLERANCE_VIOLATED,
    INVALID_GOAL,
    PATH_TOLERANCE_VIOLATED,
    SUCCESSFUL,
)
from kapvik_description.arrays import read_only_array
from kapvik_planner.goal_outcomes import ABORTED, CANCELED, SUCCEEDED
from kapvik_planner.stopping import StoppingTrajectory

FloatArray = npt.NDArray[np.float64]

HOLD, PLANNER, FOLLOW_JOINT_TRAJECTORY, JOINT_TRAJECTORY, STOPPING = (
    'hold', 'planner', 'follow_joint_trajectory', 'joint_trajectory', 'stopping')
SOURCES = (HOLD, PLANNER, FOLLOW_JOINT_TRAJECTORY, JOINT_TRAJECTORY, STOPPING)
# JTC's tolerance values: -1 erases a default (float epsilon, as JTC compares it)
ERASE, ERASE_TOLERANCE = -1.0, float(np.finfo(np.float32).eps)
STOP_SETTLE_TIME = 1.0      # s after a stop's end: CANCELED even if the arm still creeps
PREEMPTED_BY = {
    FOLLOW_JOINT_TRAJECTORY: 'new incoming action',
    JOINT_TRAJECTORY: 'a trajectory on the joint_trajectory topic',
    PLANNER: "the planner's trajectory",
}


@dataclass(frozen=True)
class Tolerances:
    """Per joint (dof,) tolerances, 0 for no check, and the goal time (s, 0: no limit)."""

    path_position: FloatArray       # rad, while the trajectory runs
    path_velocity: FloatArray       # rad/s
    path_acceleration: FloatArray   # rad/s^2 (not checked: no acceleration estimate)
    goal_position: FloatArray       # rad, from the last point on
    goal_velocity: FloatArray       # rad/s (stopped_velocity_tolerance by default)
    goal_acceleration: FloatArray   # rad/s^2 (not checked)
    goal_time: float

    @classmethod
    def defaults(cls, path: Sequence[float], goal: Sequence[float],
                 stopped_velocity: float, goal_time: float) -> Tolerances:
        """The node's: constraints.<joint>.trajectory and .goal (positions),
        constraints.stopped_velocity_tolerance, constraints.goal_time."""
        zeros = read_only_array(np.zeros(len(path)))
        return cls(read_only_array(path), zeros, zeros, read_only_array(goal),
                   read_only_array(np.full(len(goal), float(stopped_velocity))), zeros,
                   float(goal_time))


# One JointTolerance of a goal: (joint name, position, velocity, acceleration).
JointTolerance = tuple[str, float, float, float]


def goal_tolerances(defaults: Tolerances, joint_names: Sequence[str],
                    path: Sequence[JointTolerance], goal: Sequence[JointTolerance],
                    goal_time: float) -> tuple[Tolerances, str]:
    """A goal's tolerances over the defaults (module docstring); and '' or, when the goal's
    values are illegal (an unknown joint, a negative value but -1), why the defaults are
    used instead."""
    def resolve(default: float, value: float, what: str) -> float:
        if value > 0.0:
            return value
        if abs(value - ERASE) < ERASE_TOLERANCE:
            return 0.0
        if value < 0.0 or not math.isfinite(value):
            raise ValueError(f'{what} is {value:g}')
        return default

    try:
        time_tolerance = resolve(defaults.goal_time, goal_time, 'goal_time_tolerance')
        fields = {name: np.array(getattr(defaults, name)) for name in (
            'path_position', 'path_velocity', 'path_acceleration', 'goal_position',
            'goal_velocity', 'goal_acceleration')}
        for kind, entries in (('path', path), ('goal', goal)):
            for name, *values in entries:
                if name not in joint_names:
                    raise ValueError(f'joint {name!r} of the {kind}_tolerance is not a joint '
                                     'of the arm')
                joint = list(joint_names).index(name)
                for quantity, value in zip(('position', 'velocity', 'acceleration'), values,
                                           strict=True):
                    array = fields[f'{kind}_{quantity}']
                    array[joint] = resolve(float(array[joint]), float(value),
                                           f'the {kind} {quantity} tolerance of {name}')
    except ValueError as error:
        return defaults, f'{error}: using the default tolerances'
    return Tolerances(**{name: read_only_array(array) for name, array in fields.items()},
                      goal_time=time_tolerance), ''


@dataclass(frozen=True)
class GoalOutcome:
    """How a judged trajectory ended. goal: the sender's handle (None: a topic trajectory,
    whose outcome is only logged)."""

    goal: object
    status: str         # SUCCEEDED, ABORTED or CANCELED
    error_code: int     # FollowJointTrajectory's
    error_string: str


@dataclass(eq=False)
class Motion:
    """The running trajectory and what judges it (mutable: owned by the follower)."""

    trajectory: InterpolatedTrajectory
    source: str
    goal: object = None                  # a FollowJointTrajectory goal's handle
    tolerances: Tolerances | None = None   # None: not judged (the planner's)
    stop_accelerations: FloatArray | None = None   # rad/s^2, what a cancel stops at
    judging: bool = True                 # False once the goal (or topic trajectory) ended
    moving: bool = True                  # before the last point
    first_tick: bool = True
    canceled: bool = False               # a cancel's stop (source STOPPING)


@dataclass(frozen=True)
class Owner:
    """Who owns the reference (kapvik_interfaces/ControllerReference)."""

    source: str
    hold_positions: FloatArray | None   # None: the law's own hold of the resting arm
    moving: bool
    trajectory_start: float | None      # s, node clock (None: no trajectory)
    trajectory_end: float | None


@dataclass(frozen=True)
class Sample:
    """The last judged tick: for the feedback of a running goal."""

    time: float
    reference: Reference
    positions: FloatArray       # q_hat
    velocities: FloatArray      # qd_hat


@dataclass
class TrajectoryFollower:
    """The one reference: a Motion, a held point, or the law's hold (neither)."""

    joint_names: tuple[str, ...]
    motion: Motion | None = None
    held: Reference | None = None
    revision: int = 0                   # counts the changes of owner()
    last: Sample | None = None
    _source: str = field(default=HOLD, repr=False)

    # -- per tick --------------------------------------------------------------------------
    def reference(self, time: float) -> Reference | None:
        """The reference at time (s, node clock); None: the control law holds the arm
        where it rests (before any trajectory)."""
        motion = self.motion
        if motion is not None:
            return motion.trajectory.sample(time)
        return self.held

    @property
    def source(self) -> str:
        return self._source

    @property
    def goal(self) -> object:
        """The handle of the goal on the reference (None: none)."""
        motion = self.motion
        return None if motion is None or not motion.judging else motion.goal

    def judge(self, time: float, reference: Reference, positions: FloatArray,
              velocities: FloatArray) -> list[GoalOutcome]:
        """After the tick at time that tracked reference, with the estimate (q_hat,
        qd_hat): the outcome of the goal or topic trajectory on it, if it ended."""
        motion = self.motion
        if motion is None or not (motion.moving or motion.judging):
            return []
        trajectory = motion.trajectory
        before_end = time < trajectory.end_time - SAMPLE_TIME_TOLERANCE
        if not before_end and motion.moving:
            motion.moving = False
            self.revision += 1
        if not motion.judging:
            return []
        tolerances = motion.tolerances
        assert tolerances is not None
        self.last = Sample(time, reference, positions, velocities)
        position_error = reference.positions - positions
        velocity_error = reference.velocities - velocities
        first, motion.first_tick = motion.first_tick, False
        if motion.canceled:
            return self._judge_stop(motion, time, velocities, tolerances)
        if before_end or first:
            broken = _violation(position_error, velocity_error, tolerances.path_position,
                                tolerances.path_velocity, self.joint_names)
            if broken:
                return self._hold_after(motion, positions, PATH_TOLERANCE_VIOLATED,
                                        f'Aborted due to path tolerance violation: {broken} '
                                        f'at t = {time:.3f} s')
        if before_end:
            return []
        missed = _violation(position_error, velocity_error, tolerances.goal_position,
                            tolerances.goal_velocity, self.joint_names)
        if not missed:
            motion.judging = False
            return [GoalOutcome(motion.goal, SUCCEEDED, SUCCESSFUL, 'Goal successfully reached!')]
        late = time - trajectory.end_time
        if tolerances.goal_time > 0.0 and late > tolerances.goal_time:
            return self._hold_after(motion, positions, GOAL_TOLERANCE_VIOLATED,
                                    f'Aborted due to goal_time_tolerance exceeding by '
                                    f'{late - tolerances.goal_time:.6f} seconds: {missed}')
        return []

    def _judge_stop(self, motion: Motion, time: float, velocities: FloatArray,
                    tolerances: Tolerances) -> list[GoalOutcome]:
        late = time - motion.trajectory.end_time
        if late < -SAMPLE_TIME_TOLERANCE:
            return []
        limit = tolerances.goal_velocity
        stopped = bool(np.all((limit <= 0.0) | (np.abs(velocities) <= limit)))
        if not stopped and late <= STOP_SETTLE_TIME:
            return []
        motion.judging = False
        rest = np.round(motion.trajectory.goal, 6).tolist()
        return [GoalOutcome(motion.goal, CANCELED, SUCCESSFUL,
                            f'Goal canceled: the arm stopped at {rest} rad'
                            + ('' if stopped else ' (still moving when it was let go)'))]

    def _hold_after(self, motion: Motion, positions: FloatArray, error_code: int,
                    error_string: str) -> list[GoalOutcome]:
        """End motion ABORTED and hold where the arm is (the estimate, at rest)."""
        motion.judging = False
        self.motion = None
        self.held = hold(positions)
        self._set_source(HOLD)
        return [GoalOutcome(motion.goal, ABORTED, error_code, error_string)]

    # -- changes ---------------------------------------------------------------------------
    def start(self, trajectory: InterpolatedTrajectory, source: str, *, goal: object = None,
              tolerances: Tolerances | None = None,
              stop_accelerations: FloatArray | None = None) -> list[GoalOutcome]:
        """Run trajectory from now on (source one of SOURCES but HOLD and STOPPING); goal
        and tolerances for a judged one. The outcome of the goal it preempts, if any."""
        if source not in PREEMPTED_BY:
            raise ValueError(f'a trajectory comes from one of {sorted(PREEMPTED_BY)}, '
                             f'not {source!r}')
        if (goal is not None or source == JOINT_TRAJECTORY) and tolerances is None:
            raise ValueError(f'a {source} trajectory is judged: it needs tolerances')
        ended = self._preempt(source)
        self.last = None
        self.motion = Motion(trajectory, source, goal, tolerances, stop_accelerations,
                             judging=tolerances is not None)
        self.held = None
        self._set_source(source)
        return ended

    def _preempt(self, source: str) -> list[GoalOutcome]:
        motion = self.motion
        if motion is None or not motion.judging or motion.goal is None:
            return []
        motion.judging = False
        if motion.canceled:
            return [GoalOutcome(motion.goal, CANCELED, SUCCESSFUL,
                                'Goal canceled: preempted while stopping')]
        return [GoalOutcome(motion.goal, ABORTED, INVALID_GOAL,
                            f'Current goal preempted by {PREEMPTED_BY[source]}.')]

    def cancel(self, goal: object, time: float) -> bool:
        """Bring goal's motion to rest from its reference state at time (s); False when
        goal is not the running one (or stops already)."""
        motion = self.motion
        if goal is None or motion is None or motion.goal is not goal or not motion.judging \
                or motion.canceled:
            return False
        assert motion.stop_accelerations is not None
        trajectory = motion.trajectory
        stop = StoppingTrajectory(TrajectoryTimeline(trajectory, self.joint_names),
                                  time - trajectory.start_time, motion.stop_accelerations)
        knots = stop.knot_times
        q, qd, _ = stop.sample(knots)
        start = max(time, trajectory.start_time)
        self.motion = Motion(InterpolatedTrajectory(start, knots, q, qd), STOPPING, goal,
                             motion.tolerances, motion.stop_accelerations, canceled=True)
        self._set_source(STOPPING)
        return True

    def _set_source(self, source: str) -> None:
        self._source = source
        self.revision += 1

    # -- what it tells -----------------------------------------------------------------------
    def owner(self) -> Owner:
        motion = self.motion
        if motion is None:
            return Owner(self._source, None if self.held is None else self.held.positions,
                         False, None, None)
        trajectory = motion.trajectory
        return Owner(self._source, trajectory.goal, motion.moving,
                     trajectory.start_time + float(trajectory.times_from_start[0]),
                     trajectory.end_time)

    def query(self, time: float) -> Reference | None:
        """The reference at time (s) if time lies within the running trajectory (JTC's
        query_state answers only there), else None."""
        motion = self.motion
        if motion is None:
            return None
        trajectory = motion.trajectory
        first = trajectory.start_time + float(trajectory.times_from_start[0])
        if not first - SAMPLE_TIME_TOLERANCE <= time < trajectory.end_time:
            return None
        return trajectory.sample(time)


def _violation(position_error: FloatArray, velocity_error: FloatArray,
               position_tolerance: FloatArray, velocity_tolerance: FloatArray,
               joint_names: Sequence[str]) -> str:
    """'' when every error is within its tolerance (0: not checked); else the first joint
    out of it, its error and tolerance."""
    for errors, tolerances, quantity, unit in (
            (position_error, position_tolerance, 'position', 'rad'),
            (velocity_error, velocity_tolerance, 'velocity', 'rad/s')):
        out = np.flatnonzero((tolerances > 0.0) & (np.abs(errors) > tolerances))
        if out.size:
            joint = int(out[0])
            return (f'joint {joint_names[joint]} {quantity} error {errors[joint]:+.6g} {unit}, '
                    f'tolerance {tolerances[joint]:g} {unit}')
    return ''
