"""The trajectory side of controller_node: joint_trajectory_controller's interface (Jazzy)
on the one reference of the computed-torque loop, and the planner's /planned_trajectory.

The decisions are pure modules: kapvik_controller.trajectory_validation (what may run) and
kapvik_controller.trajectory_follower (the reference, its owner, how a goal ends); this
class turns messages into their calls and their outcomes into messages. Names under the
`controller_name` parameter (`arm_controller`), as JTC's under its controller's name:

  action  <name>/follow_joint_trajectory (control_msgs/FollowJointTrajectory)
  topic   <name>/joint_trajectory (trajectory_msgs/JointTrajectory; reliable, volatile,
          depth 10: a trajectory is a command, not state a late joiner should get)
  topic   <name>/controller_state (control_msgs/JointTrajectoryControllerState) at
          `state_publish_rate`: reference, feedback (the estimate), error, output (effort)
  topic   <name>/reference_owner (kapvik_interfaces/ControllerReference; latched)
  service <name>/query_state (control_msgs/QueryTrajectoryState)
  topic   /planned_trajectory (the planner's, latched): run as it comes, see on_planned.

A goal that fails validation is accepted and ends at once ABORTED with the error code
(INVALID_JOINTS, INVALID_GOAL, OLD_HEADER_TIMESTAMP) and a text saying why, where ROS 2's
JTC refuses it at the goal response and gives no reason; a running motion is not touched.
In realtime the checks run beside the loop (kapvik_controller.check_thread), as JTC's run
in its action server's callbacks off the realtime update: a trajectory is taken up, and a
goal ends refused, between two ticks once they are through; one stamped 0 starts then, from
the reference there (TrajectoryValidator.restart). A goal canceled while they run ends
CANCELED when they are through. In lockstep they run in the callback that received it.
Feedback (desired, actual, error) goes out at `action_monitor_rate` from a timer; results
from the tick that decides them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTrajectoryControllerState
from control_msgs.srv import QueryTrajectoryState
import numpy as np
import numpy.typing as npt
from rclpy.action import CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from kapvik_common import intra_process
from kapvik_common.qos import LATCHED_QOS, SERVICE_QOS
from kapvik_common.stamps import NANOSECONDS, nanoseconds, time_msg
from kapvik_common.trajectory_io import TrajectoryArrays, trajectory_arrays
from kapvik_controller.check_thread import CheckThread, InlineChecks
from kapvik_controller.control_law import ControlOutput
from kapvik_controller.controller_parameters import (
    CONSTRAINT_SPECS,
    ControllerValues,
    default_tolerances,
)
from kapvik_controller.reference import Reference, hold
from kapvik_controller.trajectory_follower import (
    FOLLOW_JOINT_TRAJECTORY,
    JOINT_TRAJECTORY,
    PLANNER,
    GoalOutcome,
    JointTolerance,
    TrajectoryFollower,
    goal_tolerances,
)
from kapvik_controller.trajectory_validation import (
    INVALID_GOAL,
    INVALID_JOINTS,
    PreparedTrajectory,
    TrajectoryRefused,
    TrajectoryValidator,
    ValidationOptions,
)
from kapvik_description.model import RobotDescription
from kapvik_interfaces.msg import ControllerReference
from kapvik_planner.action_server import DeferredActionServer
from kapvik_planner.goal_outcomes import ABORTED, CANCELED, SUCCEEDED

FloatArray = npt.NDArray[np.float64]

COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)   # JTC's defaults
LOG_THROTTLE = 1.0       # s between repeated warnings
VALIDATION_OPTIONS = ('allow_partial_joints_goal', 'allow_nonzero_velocity_at_trajectory_end',
                      'reference_jump_tolerance')


class TrajectoryInterface:
    """The trajectory controller's topics, action and service on node, for robot.

    current_reference(time) is the reference the loop tracks at time when the follower has
    none of its own (the control law's hold), None before the first reading; reject(topic,
    error) counts and logs a refused topic trajectory."""

    def __init__(self, node: Node, robot: RobotDescription, values: ControllerValues,
                 parameter_values: Mapping[str, Any],
                 current_reference: Callable[[float], Reference | None],
                 reject: Callable[[str, str], None]) -> None:
        self.node = node
        self.joint_names = robot.joint_names
        self.validator = TrajectoryValidator(robot, ValidationOptions(
            rate=values.rate, allow_partial_joints_goal=values.allow_partial_joints_goal,
            allow_nonzero_velocity_at_trajectory_end=(
                values.allow_nonzero_velocity_at_trajectory_end),
            reference_jump_tolerance=values.reference_jump_tolerance))
        self.follower = TrajectoryFollower(self.joint_names)
        self.defaults = default_tolerances(parameter_values, self.joint_names)
        self.late_trajectory_tolerance = values.late_trajectory_tolerance
        self._current_reference = current_reference
        self._reject = reject
        # realtime: the checks beside the loop (kapvik_controller.check_thread)
        self._checks: CheckThread | InlineChecks = CheckThread(self._post) \
            if values.mode == 'realtime' else InlineChecks()
        self._checking: dict[bytes, bool] = {}   # goal id -> canceled meanwhile
        self._owner_revision = -1
        self._state_period = 0.0 if values.state_publish_rate == 0.0 \
            else 1.0 / values.state_publish_rate
        self._next_state_time = -np.inf
        name = values.controller_name
        self.server = DeferredActionServer(
            node, FollowJointTrajectory, f'{name}/follow_joint_trajectory',
            on_goal=self.on_goal, cancel_callback=self.on_cancel)
        self.owner_publisher = node.create_publisher(ControllerReference,
                                                     f'{name}/reference_owner', LATCHED_QOS)
        # over the bus in one process, as the loop's topics: the recorder beside it takes
        # the bytes serialized once, without a DDS write and take
        self.state_publisher = intra_process.create_publisher(
            node, JointTrajectoryControllerState, f'{name}/controller_state', COMMAND_QOS)
        node.create_subscription(JointTrajectory, f'{name}/joint_trajectory',
                                 self.on_topic_trajectory, COMMAND_QOS)
        node.create_subscription(JointTrajectory, 'planned_trajectory', self.on_planned,
                                 LATCHED_QOS)
        node.create_service(QueryTrajectoryState, f'{name}/query_state', self.on_query,
                            qos_profile=SERVICE_QOS)
        self._monitor_period = 1.0 / values.action_monitor_rate
        self._feedback_timer: Any = None     # while a goal runs, as JTC's goal_handle_timer_
        self.publish_owner()

    def _post(self, run: Callable[[], None]) -> None:
        """run on the node's executor (from the checks' thread)."""
        executor = self.node.executor
        if executor is not None:
            executor.create_task(run)

    def close(self) -> None:
        """End the checks' thread (the node is being destroyed)."""
        self._checks.close()

    # -- parameters ------------------------------------------------------------------------
    def apply_parameters(self, parameters: list[Parameter]) -> None:
        """The checks' options and the default tolerances may change while running."""
        names = {parameter.name for parameter in parameters}
        changes = {name: self.node.get_parameter(name).value
                   for name in VALIDATION_OPTIONS if name in names}
        if changes:
            self.validator.options = replace(self.validator.options, **changes)
        if names & {spec.name for spec in CONSTRAINT_SPECS}:
            self.defaults = default_tolerances(
                {spec.name: self.node.get_parameter(spec.name).value
                 for spec in CONSTRAINT_SPECS}, self.joint_names)

    # -- inputs ----------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return int(self.node.get_clock().now().nanoseconds)

    def _current(self, time: float) -> Reference | None:
        return self.follower.reference(time) or self._current_reference(time)

    def _check(self, msg: JointTrajectory, now_ns: int,
               then: Callable[[PreparedTrajectory | ValueError], None], *,
               takeover: bool = True, check_scene: bool = True) -> None:
        """msg's checks as received at now_ns (on the checks' thread in realtime: the
        message's arrays too, 10 us a point), then then(the trajectory to run) or
        then(the refusal) on the loop's thread."""
        current = self._current(now_ns * 1e-9)
        deferred = self._checks.deferred

        def check() -> tuple[TrajectoryArrays, PreparedTrajectory]:
            received = _received(msg)   # the message is ours alone once received
            return received, self.validator.prepare(
                received, now_ns=now_ns, current=current, takeover=takeover,
                check_scene=check_scene)

        def taken_up(received: TrajectoryArrays, prepared: PreparedTrajectory
                     ) -> PreparedTrajectory:
            if not deferred:
                return prepared
            now = self._now_ns()   # taken up now: "start now" means now
            return self.validator.restart(received, prepared, now_ns=now,
                                          current=self._current(now * 1e-9),
                                          takeover=takeover)

        def checked(outcome: tuple[TrajectoryArrays, PreparedTrajectory] | ValueError
                    ) -> None:
            if isinstance(outcome, ValueError):
                then(outcome)
                return
            try:
                prepared = taken_up(*outcome)
            except ValueError as error:
                then(error)
                return
            then(prepared)

        self._checks.submit(check, checked)

    def on_planned(self, msg: JointTrajectory) -> None:
        """The planner's trajectory, run as given: the planner starts it where the
        controller holds and has checked it against the scene with what it knows of the
        named configurations; the rest of the validation applies. A trajectory that started
        longer than late_trajectory_tolerance ago is refused (a restarted controller gets
        the planner's last one, latched)."""
        now_ns = self._now_ns()
        if msg.header.stamp.sec or msg.header.stamp.nanosec:
            late = (now_ns - nanoseconds(msg.header.stamp)) / NANOSECONDS
            if late > self.late_trajectory_tolerance and msg.points:
                self._reject('/planned_trajectory', f'it started {late:.2f} s ago (> late_'
                             f'trajectory_tolerance {self.late_trajectory_tolerance:g} s): '
                             'holding instead')
                return

        def checked(outcome: PreparedTrajectory | ValueError) -> None:
            if isinstance(outcome, ValueError):
                self._reject('/planned_trajectory', str(outcome))
            else:
                self._start(outcome, PLANNER)

        self._check(msg, now_ns, checked, takeover=False, check_scene=False)

    def on_topic_trajectory(self, msg: JointTrajectory) -> None:
        def checked(outcome: PreparedTrajectory | ValueError) -> None:
            if isinstance(outcome, ValueError):
                self._reject(self._topic_name(), str(outcome))
            else:
                self._start(outcome, JOINT_TRAJECTORY, tolerances=self.defaults)

        self._check(msg, self._now_ns(), checked)

    def on_goal(self, goal_handle: ServerGoalHandle) -> None:
        """An accepted FollowJointTrajectory goal: validated, then run or ended at once."""
        goal_handle.execute()
        goal = goal_handle.request
        if goal.multi_dof_trajectory.joint_names:
            self._refuse(goal_handle, TrajectoryRefused(
                INVALID_JOINTS, 'the arm has no multi-DOF joints: '
                f'{list(goal.multi_dof_trajectory.joint_names)}'))
            return
        goal_id = bytes(goal_handle.goal_id.uuid)   # a ServerGoalHandle is not hashable
        self._checking[goal_id] = False

        def checked(outcome: PreparedTrajectory | ValueError) -> None:
            if self._checking.pop(goal_id):   # canceled while its checks ran
                self.node.get_logger().warning('FollowJointTrajectory goal canceled before '
                                               'it started')
                self.server.finish(goal_handle, CANCELED, FollowJointTrajectory.Result(
                    error_code=FollowJointTrajectory.Result.SUCCESSFUL,
                    error_string='Goal canceled before it started'))
            elif isinstance(outcome, ValueError):
                self._refuse(goal_handle, outcome)
            else:
                tolerances, warning = goal_tolerances(
                    self.defaults, self.joint_names, _tolerances(goal.path_tolerance),
                    _tolerances(goal.goal_tolerance),
                    nanoseconds(goal.goal_time_tolerance) * 1e-9)
                if warning:
                    self.node.get_logger().error(f'FollowJointTrajectory goal: {warning}')
                self._start(outcome, FOLLOW_JOINT_TRAJECTORY, goal=goal_handle,
                            tolerances=tolerances)

        self._check(goal.trajectory, self._now_ns(), checked)

    def _refuse(self, goal_handle: ServerGoalHandle, error: ValueError) -> None:
        code = error.error_code if isinstance(error, TrajectoryRefused) else INVALID_GOAL
        self.node.get_logger().warning(f'FollowJointTrajectory goal refused: {error}')
        self.server.finish(goal_handle, ABORTED, FollowJointTrajectory.Result(
            error_code=code, error_string=str(error)))

    def _start(self, prepared: PreparedTrajectory, source: str, **goal: Any) -> None:
        trajectory = prepared.trajectory
        self.finish(self.follower.start(trajectory, source,
                                        stop_accelerations=prepared.stop_accelerations,
                                        **goal))
        if self.follower.goal is not None and self._feedback_timer is None:
            self._feedback_timer = self.node.create_timer(self._monitor_period,
                                                          self.publish_feedback)
        self.publish_owner()
        self.node.get_logger().info(
            f'{source}: tracking a trajectory of {trajectory.times_from_start.size} points '
            f'({trajectory.interpolation}), {trajectory.end_time - trajectory.start_time:.2f} '
            f's, from t = {trajectory.start_time:.3f} s'
            + (' (from the current reference)' if prepared.prepended else ''))

    def on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        """Accepted for the running goal: its reference comes to rest (the follower); and
        for a goal whose checks still run: it ends CANCELED when they are through."""
        goal_id = bytes(goal_handle.goal_id.uuid)
        if goal_id in self._checking:
            self._checking[goal_id] = True
            return CancelResponse.ACCEPT
        if not self.follower.cancel(goal_handle, self._now_ns() * 1e-9):
            return CancelResponse.REJECT
        self.publish_owner()
        self.node.get_logger().warning('FollowJointTrajectory goal canceled: bringing the arm '
                                       'to rest')
        return CancelResponse.ACCEPT

    def on_query(self, request: QueryTrajectoryState.Request,
                 response: QueryTrajectoryState.Response) -> QueryTrajectoryState.Response:
        """The reference at request.time: success only within the running trajectory, as
        JTC answers; otherwise the reference the controller holds then, and why."""
        time = nanoseconds(request.time) * 1e-9
        reference = self.follower.query(time)
        response.success = reference is not None
        if reference is None:
            response.message = (f'no trajectory runs at t = {time:.3f} s: the controller '
                                'holds the reference given')
            reference = self.follower.reference(time) or self._current_reference(time)
        response.name = list(self.joint_names)
        if reference is not None:
            response.position = reference.positions.tolist()
            response.velocity = reference.velocities.tolist()
            response.acceleration = reference.accelerations.tolist()
        return response

    def _topic_name(self) -> str:
        return f'{self.node.get_parameter("controller_name").value}/joint_trajectory'

    # -- after each tick -------------------------------------------------------------------
    def after_tick(self, stamp: Any, time: float, output: ControlOutput) -> None:
        """Judge the tick (outcomes, owner changes) and publish the controller state."""
        follower = self.follower
        if follower.motion is not None:
            outcomes = follower.judge(time, output.reference, output.q_hat, output.qd_hat)
            if outcomes:
                self.finish(outcomes)
        if follower.revision != self._owner_revision:
            self.publish_owner()
        if time >= self._next_state_time:
            self._next_state_time = time + self._state_period - 1e-9
            self.state_publisher.publish(self._state_message(stamp, output))

    def finish(self, outcomes: list[GoalOutcome]) -> None:
        """Results for the goals among outcomes; the topic trajectories' failures logged."""
        logger = self.node.get_logger()
        for outcome in outcomes:
            if outcome.goal is None:
                if outcome.error_code:
                    logger.error(f'{self._topic_name()}: holding position: '
                                 f'{outcome.error_string}')
                continue
            text = f'FollowJointTrajectory goal {outcome.status}: {outcome.error_string}'
            if outcome.status == SUCCEEDED:
                logger.info(text)
            else:
                logger.warning(text)
            assert isinstance(outcome.goal, ServerGoalHandle)
            self.server.finish(outcome.goal, outcome.status, FollowJointTrajectory.Result(
                error_code=outcome.error_code, error_string=outcome.error_string))

    # -- outputs ---------------------------------------------------------------------------
    def publish_owner(self) -> None:
        """The owner on reference_owner. hold_positions is empty while the control law holds
        the resting arm at its estimate (before any trajectory): no point of the
        controller's own, and a planner starts from the configuration it knows instead."""
        owner = self.follower.owner()
        self._owner_revision = self.follower.revision
        positions = owner.hold_positions
        msg = ControllerReference(source=owner.source, joint_names=list(self.joint_names),
                                  hold_positions=[] if positions is None else positions.tolist(),
                                  moving=owner.moving)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        for field, seconds in (('trajectory_start', owner.trajectory_start),
                               ('trajectory_end', owner.trajectory_end)):
            if seconds is not None:
                setattr(msg, field, time_msg(round(seconds * NANOSECONDS)))
        self.owner_publisher.publish(msg)

    def publish_feedback(self) -> None:
        """The running goal's feedback, from the last tick judged; the timer ends with the
        goal."""
        follower = self.follower
        goal, sample, motion = follower.goal, follower.last, follower.motion
        if goal is None and self._feedback_timer is not None:
            self.node.destroy_timer(self._feedback_timer)
            self._feedback_timer = None
        if goal is None or sample is None or motion is None:
            return
        assert isinstance(goal, ServerGoalHandle)
        since = _duration(sample.time - motion.trajectory.start_time)
        reference = sample.reference
        feedback = FollowJointTrajectory.Feedback(joint_names=list(self.joint_names))
        feedback.header.stamp = time_msg(round(sample.time * NANOSECONDS))
        feedback.desired = _point(reference.positions, reference.velocities,
                                  reference.accelerations, since)
        feedback.actual = _point(sample.positions, sample.velocities, None, since)
        feedback.error = _point(reference.positions - sample.positions,
                                reference.velocities - sample.velocities, None, since)
        goal.publish_feedback(feedback)

    def _state_message(self, stamp: Any, output: ControlOutput
                       ) -> JointTrajectoryControllerState:
        reference = output.reference
        msg = JointTrajectoryControllerState(joint_names=list(self.joint_names),
                                             speed_scaling_factor=1.0)
        msg.header.stamp = stamp
        msg.reference = _point(reference.positions, reference.velocities,
                               reference.accelerations)
        msg.feedback = _point(output.q_hat, output.qd_hat)
        msg.error = _point(output.position_error, output.velocity_error)
        msg.output = JointTrajectoryPoint(effort=output.torque.tolist())
        return msg


def _received(msg: JointTrajectory) -> TrajectoryArrays:
    """The arrays of a trajectory message; TrajectoryRefused (INVALID_GOAL) for fields of
    the wrong size and for efforts (the computed-torque law makes its own torque)."""
    if any(len(point.effort) for point in msg.points):
        raise TrajectoryRefused(INVALID_GOAL, 'points with effort are not followed: the '
                                'computed-torque law computes the torque from its model')
    try:
        return trajectory_arrays(msg)
    except ValueError as error:
        raise TrajectoryRefused(INVALID_GOAL, str(error)) from None


def _tolerances(entries: Any) -> list[JointTolerance]:
    return [(entry.name, entry.position, entry.velocity, entry.acceleration)
            for entry in entries]


def _duration(seconds: float) -> Duration:
    sec, nanosec = divmod(round(seconds * NANOSECONDS), NANOSECONDS)
    return Duration(sec=sec, nanosec=nanosec)


def _point(positions: FloatArray, velocities: FloatArray | None = None,
           accelerations: FloatArray | None = None,
           time_from_start: Duration | None = None) -> JointTrajectoryPoint:
    point = JointTrajectoryPoint(positions=positions.tolist())
    if velocities is not None:
        point.velocities = velocities.tolist()
    if accelerations is not None:
        point.accelerations = accelerations.tolist()
    if time_from_start is not None:
        point.time_from_start = time_from_start
    return point


def fallback_hold(target: FloatArray | None) -> Reference | None:
    """The control law's hold as a reference (None before the first reading)."""
    return None if target is None else hold(target)
