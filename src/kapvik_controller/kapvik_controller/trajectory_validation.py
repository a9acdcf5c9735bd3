"""What the controller checks before a trajectory moves the arm, and the reference it runs.

Pure Python and numpy (no rclpy): the node reads the message into arrays
(kapvik_common.trajectory_io) and this module decides, raising TrajectoryRefused with the
FollowJointTrajectory error code and a message that says why (joint, time, quantity,
value against limit). The checks, in order:

1. ros2_controllers' joint_trajectory_controller (Jazzy, validate_trajectory_msg): joint
   names in any order, each joint of the arm once, all of them unless
   allow_partial_joints_goal (INVALID_JOINTS); at least one point; positions in every point,
   velocities and accelerations in all points or none (INVALID_GOAL); no effort (the
   computed-torque law makes its own); a last point at rest unless
   allow_nonzero_velocity_at_trajectory_end; a non-zero header stamp whose trajectory ends
   before now is OLD_HEADER_TIMESTAMP; times increasing strictly from >= 0; finite values.
2. The takeover, as JTC samples a new trajectory: the missing joints of a partial goal hold
   their current reference (JTC's fill_partial_goal), the joints are put in the arm's order
   (sort_to_local_joint_order), a stamp of zero starts now. When the first point lies after
   now, the current reference state (position, and velocity and acceleration where the
   points give them) becomes a point at now and the controller interpolates from it, which
   is JTC's set_point_before_trajectory_msg with interpolate_from_desired_state. When the
   first point is at or before now, JTC jumps to the trajectory's state of now; here that
   jump is refused beyond reference_jump_tolerance (the computed-torque law would saturate
   on it, and nothing checked the path of the jump).
3. The arm's limits, on the reference sampled at the control rate and at every point: the
   joint limits (widened to where the current reference holds, which the noisy estimate of
   an arm resting on a limit may put a hair beyond it), the joint speed limits and the
   joint torques by inverse dynamics against tau_m G (kapvik_planner.planning's
   check_feasibility, on the description's arm).
4. The scene (kapvik_planner.clearance): no link on the ground, the deck or the container,
   the scoop off the deck and the container. The scoop may touch the ground when it reaches
   the ground at a point of the trajectory (the current reference put first included): the
   planner's rule, the scoop may touch on a leg from or to a configuration with the scoop on
   the ground, for trajectories that name no configurations.

The stop of a cancelled goal decelerates at the plan's accelerations: the largest |qdd| of
the reference per joint, and at least the description's default fraction of the joint's
maximum acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from kapvik_controller.reference import InterpolatedTrajectory, Reference, TrajectoryTimeline
from kapvik_description.arrays import read_only_array
from kapvik_description.model import RobotDescription
from kapvik_planner.clearance import CONTACT_TOLERANCE, ClearanceChecker
from kapvik_planner.planning import (
    LIMIT_TOLERANCE,
    TorqueModel,
    check_feasibility,
    dynamics_torque_model,
)
from kapvik_planner.trajectory import UNITS, InfeasibleTrajectory, sample_times

if TYPE_CHECKING:
    from kapvik_common.trajectory_io import TrajectoryArrays

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

# control_msgs/action/FollowJointTrajectory Result codes (Jazzy); a test checks them.
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5

NANOSECONDS = 1_000_000_000
# JTC refuses a last point whose speed exceeds float's epsilon (rad/s).
END_VELOCITY_TOLERANCE = float(np.finfo(np.float32).eps)
# rad: MoveIt's default trajectory_execution.allowed_start_tolerance, the same idea.
DEFAULT_REFERENCE_JUMP_TOLERANCE = 0.01
NO_READING = 'no encoder reading yet: the controller does not know where the arm is'


class TrajectoryRefused(ValueError):
    """A trajectory the controller will not run: error_code is FollowJointTrajectory's."""

    def __init__(self, error_code: int, message: str) -> None:
        super().__init__(message)
        self.error_code = error_code


@dataclass(frozen=True)
class ValidationOptions:
    """The node's parameters that the checks read."""

    rate: float                                   # Hz: the reference is checked at this rate
    allow_partial_joints_goal: bool = False
    allow_nonzero_velocity_at_trajectory_end: bool = False
    reference_jump_tolerance: float = DEFAULT_REFERENCE_JUMP_TOLERANCE   # rad


@dataclass(frozen=True)
class PreparedTrajectory:
    """A trajectory that passed: the reference to run and what a stop of it may use."""

    trajectory: InterpolatedTrajectory
    stop_accelerations: FloatArray   # rad/s^2 per joint
    prepended: bool                  # the current reference state was put first, at now


class _SampledView(TrajectoryTimeline):
    """A trajectory as kapvik_planner's SegmentedTrajectory, for check_feasibility: one
    segment between two points, and speeds judged on the samples at the validation rate
    (and at every point), as positions and torques are."""

    def __init__(self, trajectory: InterpolatedTrajectory, joint_names: tuple[str, ...],
                 times: FloatArray, velocities: FloatArray) -> None:
        super().__init__(trajectory, joint_names)
        peaks = np.zeros((self.segment_count, trajectory.dof))
        np.maximum.at(peaks, self.segment_index(times), np.abs(velocities))
        self.segment_peak_velocities = peaks

    @property
    def segment_count(self) -> int:
        return max(int(self.segment_boundaries.size) - 1, 1)

    def segment_index(self, t: npt.ArrayLike) -> IntArray:
        index = np.searchsorted(self.segment_boundaries, np.asarray(t, dtype=float),
                                side='right') - 1
        clipped: IntArray = np.clip(index, 0, self.segment_count - 1)
        return clipped


class TrajectoryValidator:
    """The checks of the module docstring for one robot; options may be replaced."""

    def __init__(self, robot: RobotDescription, options: ValidationOptions, *,
                 torque_model: TorqueModel | None = None,
                 clearance: ClearanceChecker | None = None) -> None:
        self.robot = robot
        self.options = options
        self.torque_model = dynamics_torque_model(robot) if torque_model is None \
            else torque_model
        if clearance is None and robot.scene is not None and robot.clearance is not None:
            clearance = ClearanceChecker(robot)
        self.clearance = clearance
        self.minimum_stop_accelerations = read_only_array(
            robot.max_accelerations * robot.planning.default_acceleration_scale)

    # -- 1. what JTC checks ----------------------------------------------------------------
    def check_joint_names(self, names: tuple[str, ...] | list[str]) -> None:
        """INVALID_JOINTS unless names are joints of the arm, each once, all of them unless
        partial goals are allowed."""
        arm = self.robot.joint_names
        if not names:
            raise TrajectoryRefused(INVALID_JOINTS, 'the trajectory names no joints')
        for name in names:
            if name not in arm:
                raise TrajectoryRefused(INVALID_JOINTS, f'joint {name!r} is not a joint of '
                                        f'the arm ({", ".join(arm)})')
            if list(names).count(name) > 1:
                raise TrajectoryRefused(INVALID_JOINTS, f'joint {name!r} is named twice')
        missing = [name for name in arm if name not in names]
        if missing and not self.options.allow_partial_joints_goal:
            raise TrajectoryRefused(
                INVALID_JOINTS, f'joints {", ".join(missing)} are missing (the arm has '
                f'{", ".join(arm)}); allow_partial_joints_goal is false')

    def _check_points(self, received: TrajectoryArrays, now_ns: int) -> int:
        """INVALID_GOAL / OLD_HEADER_TIMESTAMP for the points as given; the start (ns)."""
        times_ns = received.times_ns
        if times_ns.size == 0:
            raise TrajectoryRefused(INVALID_GOAL, 'the trajectory has no points')
        if received.accelerations is not None and received.velocities is None:
            raise TrajectoryRefused(INVALID_GOAL, 'points with accelerations need velocities '
                                    'too (positions, velocities and accelerations: quintic)')
        for field in ('positions', 'velocities', 'accelerations'):
            values = getattr(received, field)
            if values is not None and not np.all(np.isfinite(values)):
                row, column = np.argwhere(~np.isfinite(values))[0]
                raise TrajectoryRefused(INVALID_GOAL, f'point {row}: {field} of joint '
                                        f'{received.joint_names[column]} is {values[row, column]}')
        if received.velocities is not None \
                and not self.options.allow_nonzero_velocity_at_trajectory_end:
            last = received.velocities[-1]
            moving = np.flatnonzero(np.abs(last) > END_VELOCITY_TOLERANCE)
            if moving.size:
                joint = int(moving[0])
                raise TrajectoryRefused(
                    INVALID_GOAL, f"joint {received.joint_names[joint]}: the last point's "
                    f'velocity is {last[joint]:.6g} rad/s, not 0 '
                    '(allow_nonzero_velocity_at_trajectory_end is false)')
        start_ns = received.stamp_ns or now_ns
        end_ns = start_ns + int(times_ns[-1])
        if received.stamp_ns != 0 and end_ns < now_ns:
            raise TrajectoryRefused(
                OLD_HEADER_TIMESTAMP, f'the trajectory stamped {start_ns * 1e-9:.3f} s ends '
                f'at {end_ns * 1e-9:.3f} s, before now ({now_ns * 1e-9:.3f} s)')
        if times_ns[0] < 0:
            raise TrajectoryRefused(INVALID_GOAL, f'point 0 has a negative time_from_start '
                                    f'{times_ns[0] * 1e-9:.6g} s')
        steps = np.diff(times_ns)
        if np.any(steps <= 0):
            index = int(np.argmax(steps <= 0)) + 1
            raise TrajectoryRefused(
                INVALID_GOAL, f'times must increase strictly: point {index} at '
                f'{times_ns[index] * 1e-9:.6g} s comes after point {index - 1} at '
                f'{times_ns[index - 1] * 1e-9:.6g} s')
        return start_ns

    # -- 2. the takeover -------------------------------------------------------------------
    def _in_arm_order(self, received: TrajectoryArrays, current: Reference | None
                      ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(positions, velocities, accelerations) in the arm's joint order, the missing
        joints holding the current reference (velocity and acceleration 0)."""
        given = list(received.joint_names)
        if current is None and len(given) < self.robot.dof:
            raise TrajectoryRefused(INVALID_GOAL, NO_READING)
        fill = None if current is None else current.positions
        count = received.times_ns.size
        arrays: list[FloatArray | None] = []
        for field, missing in (('positions', fill), ('velocities', None),
                               ('accelerations', None)):
            values = getattr(received, field)
            if values is None:
                arrays.append(None)
                continue
            ordered = np.empty((count, self.robot.dof))
            for joint, name in enumerate(self.robot.joint_names):
                ordered[:, joint] = values[:, given.index(name)] if name in given \
                    else (0.0 if missing is None else missing[joint])
            arrays.append(ordered)
        positions, velocities, accelerations = arrays
        assert positions is not None
        return positions, velocities, accelerations

    def _take_over(self, received: TrajectoryArrays, start_ns: int, now_ns: int,
                   current: Reference) -> tuple[InterpolatedTrajectory, bool]:
        """The reference to run from now on (module docstring, 2.) and whether the current
        reference state was put first."""
        positions, velocities, accelerations = self._in_arm_order(received, current)
        offset_ns = start_ns - now_ns
        if offset_ns + int(received.times_ns[0]) > 0:
            times = np.concatenate(([0.0], _seconds(received.times_ns + offset_ns)))
            first = (current.positions, current.velocities, current.accelerations)
            rows = [None if values is None else np.vstack((head, values))
                    for head, values in zip(first, (positions, velocities, accelerations),
                                            strict=True)]
            assert rows[0] is not None
            return InterpolatedTrajectory(now_ns * 1e-9, times, rows[0], rows[1],
                                          rows[2]), True
        trajectory = InterpolatedTrajectory(start_ns * 1e-9, received.times, positions,
                                            velocities, accelerations)
        jump = trajectory.sample(now_ns * 1e-9).positions - current.positions
        joint = int(np.argmax(np.abs(jump)))
        tolerance = self.options.reference_jump_tolerance
        if abs(jump[joint]) > tolerance:
            raise TrajectoryRefused(
                INVALID_GOAL, f"joint {self.robot.joint_names[joint]}: the trajectory's "
                f'reference now is {jump[joint]:+.6g} rad from the current one (more than '
                f'reference_jump_tolerance {tolerance:g} rad): give its first point a later '
                'time so that the controller interpolates from where it is')
        return trajectory, False

    # -- the whole check -------------------------------------------------------------------
    def prepare(self, received: TrajectoryArrays, *, now_ns: int, current: Reference | None,
                takeover: bool = True, check_scene: bool = True) -> PreparedTrajectory:
        """The reference to run for a received trajectory, or TrajectoryRefused.

        now_ns: the node clock; current: the reference the controller tracks now (where
        a partial goal's missing joints hold, what is put first; None before the first
        reading, when only a trajectory run as given can be taken). takeover False runs the
        trajectory as given (the planner's: it starts where the controller holds, by
        construction); check_scene False leaves the clearance to the sender (the planner,
        which knows the named configurations)."""
        self.check_joint_names(received.joint_names)
        start_ns = self._check_points(received, now_ns)
        trajectory, prepended = self._reference(received, start_ns, now_ns, current, takeover)
        times = np.union1d(sample_times(float(trajectory.times_from_start[-1]),
                                        self.options.rate), trajectory.times_from_start)
        q, qd, qdd = trajectory.sample_arrays(times + trajectory.start_time)
        self._check_limits(trajectory, times, q, qd, current, prepended)
        if check_scene and self.clearance is not None:
            self._check_scene(trajectory, times, q)
        stop = np.maximum(np.abs(qdd).max(axis=0), self.minimum_stop_accelerations)
        return PreparedTrajectory(trajectory, read_only_array(stop), prepended)

    def _reference(self, received: TrajectoryArrays, start_ns: int, now_ns: int,
                   current: Reference | None, takeover: bool
                   ) -> tuple[InterpolatedTrajectory, bool]:
        """The reference to run from start_ns and whether the current one was put first."""
        if takeover:
            if current is None:
                raise TrajectoryRefused(INVALID_GOAL, NO_READING)
            return self._take_over(received, start_ns, now_ns, current)
        positions, velocities, accelerations = self._in_arm_order(received, current)
        # as the controller always built the planner's: start and times as a reader of the
        # stamps computes them
        return InterpolatedTrajectory(start_ns * 1e-9, received.times, positions, velocities,
                                      accelerations), False

    def restart(self, received: TrajectoryArrays, prepared: PreparedTrajectory, *,
                now_ns: int, current: Reference | None, takeover: bool = True
                ) -> PreparedTrajectory:
        """A trajectory stamped 0 ("start now") that prepare checked as received, started
        at now_ns instead: the controller took it up later than it came (its checks ran
        beside the loop, kapvik_controller.check_thread), and JTC too starts such a
        trajectory at the first update that samples it, from the reference state there.
        The takeover again, from current, the reference of now_ns (TrajectoryRefused if it
        would jump); the points are the ones prepare checked. A stamped trajectory is
        returned as it was: its time is its stamp's."""
        if received.stamp_ns != 0:
            return prepared
        trajectory, prepended = self._reference(received, now_ns, now_ns, current, takeover)
        return PreparedTrajectory(trajectory, prepared.stop_accelerations, prepended)

    # -- 3. limits -------------------------------------------------------------------------
    def _check_limits(self, trajectory: InterpolatedTrajectory, times: FloatArray,
                      q: FloatArray, qd: FloatArray, current: Reference | None,
                      prepended: bool) -> None:
        robot, names = self.robot, self.robot.joint_names
        lower, upper = robot.lower_limits, robot.upper_limits
        if current is not None:
            lower = np.minimum(lower, current.positions)
            upper = np.maximum(upper, current.positions)
        for joint, name in enumerate(names):
            for side, limit, excess in (('lower', lower[joint], lower[joint] - q[:, joint]),
                                        ('upper', upper[joint], q[:, joint] - upper[joint])):
                bad = np.flatnonzero(excess > LIMIT_TOLERANCE)
                if bad.size:
                    worst = int(bad[np.argmax(excess[bad])])
                    raise TrajectoryRefused(
                        INVALID_GOAL, f'joint {name}: position {q[worst, joint]:.6g} rad at '
                        f't = {times[worst]:.3f} s is beyond its {side} limit {limit:.6g} rad')
        if trajectory.times_from_start.size < 2:
            return   # one point: nothing moves
        view = _SampledView(trajectory, names, times, qd)
        violations, _ = check_feasibility(robot, view, self.torque_model,
                                          rate=self.options.rate)
        for violation in violations:
            if violation.quantity != 'position':   # checked above, against widened limits
                raise TrajectoryRefused(INVALID_GOAL, _describe(violation, view, prepended))

    # -- 4. the scene ----------------------------------------------------------------------
    def _check_scene(self, trajectory: InterpolatedTrajectory, times: FloatArray,
                     q: FloatArray) -> None:
        checker = self.clearance
        assert checker is not None
        touch = self.scoop_touches_ground(trajectory.positions)
        report = checker.check(times, q, scoop_may_touch_ground=touch)
        if not report.clear:
            raise TrajectoryRefused(INVALID_GOAL, f'clearance: {report.collisions[0].message} '
                                    "(t from the trajectory's start)")

    def scoop_touches_ground(self, positions: FloatArray) -> bool:
        """True when the scoop reaches the ground at one of the positions (n, dof): its
        ball within CONTACT_TOLERANCE of the terrain or into it, as at sample_retrieval,
        whose tool point is on the terrain."""
        checker, robot = self.clearance, self.robot
        if checker is None or robot.scene is None or robot.clearance is None:
            return False
        tool_height = checker.kinematics.frame_poses(np.atleast_2d(positions))[:, -1, 2, 3]
        gap = tool_height - robot.clearance.scoop_radius - robot.scene.ground.height
        return bool(np.any(gap <= CONTACT_TOLERANCE))


def _describe(violation: InfeasibleTrajectory, view: _SampledView, prepended: bool) -> str:
    """A check_feasibility violation in the terms of the trajectory as sent: which points
    (the current reference put first is 'the current reference'), when, needed vs limit."""
    segment = violation.segment
    start, end = view.segment_boundaries[segment], view.segment_boundaries[segment + 1]
    if prepended:
        where = 'from the current reference to point 0' if segment == 0 \
            else f'between points {segment - 1} and {segment}'
    else:
        where = f'between points {segment} and {segment + 1}'
    unit = UNITS.get(violation.quantity, '')
    return (f'joint {violation.joint}: {violation.quantity} {violation.needed:.6g} {unit} '
            f'needed {where} (t = {start:.3f} to {end:.3f} s), limit {violation.available:.6g} '
            f'{unit}')


def _seconds(nanoseconds: npt.ArrayLike) -> FloatArray:
    """s of ns, as sec + nanosec * 1e-9 (kapvik_common.trajectory_io's TrajectoryArrays.times)."""
    sec, nanosec = np.divmod(np.asarray(nanoseconds, dtype=np.int64), NANOSECONDS)
    seconds: FloatArray = sec + nanosec * 1e-9
    return seconds
