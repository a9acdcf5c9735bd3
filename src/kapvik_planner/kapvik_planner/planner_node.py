"""planner_node: plans motions of the arm from wherever it rests, and runs missions.

Interface (docs/architecture.md, docs/planner.md, docs/nodes/planner_node.md):

- goals, each as a service (validate, plan, publish `/planned_trajectory`, answer accepted +
  planned duration + the trajectory, or accepted=false + the reason) and as an action (the
  same motion with feedback: progress, elapsed, remaining, tracking error; a result once the
  arm has settled at the goal; aborted on a refusal, a timeout or a preemption):
  `move_to_configuration` (a named configuration), `move_to_joints` (joint positions in
  rad, in any joint order) and `move_to_pose` (the tool point in arm_base and the tool
  pitch, or a free pitch: the closed-form IK branch within the limits, clear of the scene
  and nearest to where the arm is; out of reach, refused with the distance to the nearest
  reachable point). A cancel is accepted: the reference brings every joint to rest from
  where it is at the plan's (scaled) acceleration (kapvik_planner.stopping), holds it
  there, and the goal ends CANCELED once the arm has settled, its message saying where it
  stopped; a refused cancel answers ERROR_REJECTED (kapvik_planner.action_server);
- `run_mission` (action, and a service that starts it): a described mission (sample_return)
  with an optional sample site (x, y) on the ground whose retrieval and scoop poses the IK
  gives: every leg planned and checked before anything moves, then run one after another,
  each from rest at its start; the payload events of a leg (attach / release the described
  sample) go to the plant's `/plant/set_payload` when it has settled. A failing leg ends
  the mission (aborted) with a message naming it; cancel stops the arm as above;
- service `list_configurations`; topics `/planned_trajectory` (trajectory_msgs/
  JointTrajectory) and `/planner/status` (kapvik_interfaces/PlannerStatus), both reliable +
  transient local, depth 1;
- the torque model of the feasibility checks takes gravity from `/rover/imu`
  (sensor_msgs/Imu) with `gravity_source` 'imu' (default): the rover's attitude levelled
  from the last `imu_window` readings (kapvik_dynamics.attitude_estimator), the model
  rebuilt when it has turned by more than `attitude_threshold_deg`; the legs of a mission
  that carry the sample are checked with it in the scoop (kapvik_planner.missions).
- every plan passes the joint, speed and torque limits and the clearance check against the
  scene (with `check_clearance`), and is warned about near singularities.

A motion starts from rest anywhere within the joint limits: from the pose the controller
holds (its latched `/arm_controller/reference_owner`: the end of the last trajectory, where a
cancel stopped it, where a restarted controller holds a braked arm), so the reference is
continuous; not from the mean of noisy readings. Until the controller has said where it
holds, the planner takes the end of its own last motion, else the named configuration every
recent reading is at. The arm is at rest when every reading of the last rest_window s is
within at_rest_tolerance of that pose. A pair of named configurations with a described route
takes that route (the report's); every other motion is planned (kapvik_planner.motions:
direct where clear, else around the rover with OMPL). A trajectory another client gives the
controller (a FollowJointTrajectory goal) preempts the running motion.

/planned_trajectory carries only the knots of the motion (kapvik_planner.trajectory:
every via point and every blend start and end of any joint), with positions and
velocities: between two knots every joint has a constant acceleration, which a cubic
Hermite through the two points reproduces exactly, as the controller (and ros2_controllers'
joint_trajectory_controller) interpolates points with positions and velocities.

Preemption (preempt=true while a motion runs): the running reference goes on to its next
via point, where it is at rest by construction, and the new motion starts there; the
published trajectory holds both parts, so the reference stays continuous.

The node holds the ROS side; the decisions are pure modules: kapvik_planner.motions (goals
and plans), kapvik_planner.motion_monitor (the reading window, the rest check, feedback and
how a motion ends), kapvik_planner.missions (a mission's legs planned and checked, shared
with `kapvik plan --mission`) and kapvik_planner.mission_sequencer (running those legs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import math
from typing import Any

from builtin_interfaces.msg import Duration as DurationMsg
import numpy as np
import numpy.typing as npt
from rclpy.action import ActionClient, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory

from kapvik_common import intra_process
from kapvik_common.joint_state_io import read_joint_vector
from kapvik_common.node_main import destroy_waitables, run_node
from kapvik_common.parameters import declare_parameters
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS, SERVICE_QOS
from kapvik_common.stamps import NANOSECONDS, clock_reader
from kapvik_common.trajectory_io import TrajectoryArrays, trajectory_message
from kapvik_description import LEVEL, Attitude, RobotDescription, load_description
from kapvik_description.model import Payload
from kapvik_dynamics.attitude_estimator import AttitudeEstimator
from kapvik_interfaces import action, srv
from kapvik_interfaces.msg import ControllerReference, PlannerStatus
from kapvik_interfaces.msg import NamedConfiguration as NamedConfigurationMsg
from kapvik_interfaces.msg import Payload as PayloadMsg
from kapvik_planner.action_server import CoroutineActionServer, until
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.goals import OutOfReach
from kapvik_planner.mission_sequencer import MissionSequencer, check_mission_start
from kapvik_planner.missions import MissionPlan, PlannedLeg, carried_sample, plan_mission
from kapvik_planner.motion_monitor import MotionMonitor, Outcome, Rest, preempted, progress
from kapvik_planner.motions import Goal, MotionPlan, MotionPlanner
from kapvik_planner.planner_parameters import PLANNER_PARAMETERS
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    Plan,
    TorqueModel,
    dynamics_torque_model,
)
from kapvik_planner.stopping import StoppingTrajectory
from kapvik_planner.time_optimal import TimeOptimalTrajectory, knot_points_with_accelerations
from kapvik_planner.timing import Timing
from kapvik_planner.trajectory import (
    LspbTrajectory,
    SplicedTrajectory,
    Trajectory,
    knot_points,
    sample_at_rate,
)

FloatArray = npt.NDArray[np.float64]

MONITOR_PERIOD = 0.1    # s: feedback, settling checks
STATUS_PERIOD = 1.0     # s: status heartbeat
VIA_POINT_TOLERANCE = 1e-9  # s: a time this close to a via point is at it
SAME_POSITIONS = 1e-9   # rad: a prepared leg starting this close to where the arm rests fits
REFUSALS = (InfeasibleTrajectory, ValueError, KeyError)   # a goal or plan refused, with why
# goal kinds: the action and service types, and how a request becomes a goal
MOVE_KINDS = ('configuration', 'joints', 'pose')


@dataclass(eq=False)
class Waiter:
    """A condition the monitor checks until it holds (True) or its deadline passes."""

    condition: Any            # () -> bool
    deadline: Time
    done: Future = field(default_factory=Future)


@dataclass(eq=False)
class Request:
    """A motion asked for: how it went (motion None: refused, message says why)."""

    motion: Motion | None
    message: str
    trajectory: JointTrajectory | None = None
    goal: Goal | None = None
    out_of_reach: OutOfReach | None = None


@dataclass(eq=False)
class Motion:
    """The running motion: mutable node state, owned by the node's single executor thread."""

    goal: str                            # the goal's name (Goal.name)
    goal_positions: FloatArray
    reference: Trajectory
    start: Time                          # node clock time of reference time 0
    feedback_type: Any = None            # the action's Feedback type (None: a mission's)
    state: int = PlannerStatus.MOVING
    finished: Future = field(default_factory=Future)   # -> Outcome
    goal_handle: ServerGoalHandle | None = None
    mission: MissionSequencer | None = None
    accelerations: FloatArray | None = None   # rad/s^2 per joint: the plan's, for a stop
    stopping: bool = False                    # the reference brings a cancelled motion to rest

    def elapsed(self, now: Time) -> float:
        return (now - self.start).nanoseconds / NANOSECONDS


class PlannerNode(Node):
    """Service- and action-driven planner of the arm's motions and missions."""

    def __init__(self, *, robot: RobotDescription | None = None,
                 torque_model: TorqueModel | None = None, **kwargs: Any) -> None:
        super().__init__(PLANNER_PARAMETERS.node, **kwargs)
        self._robot = robot if robot is not None else load_description()
        self._declare_parameters()
        self.add_post_set_parameters_callback(self._cache_parameters)
        self._cache_parameters()
        self._given_torque_model = torque_model
        self._torque_model = torque_model if torque_model is not None \
            else dynamics_torque_model(self._robot)
        self.attitude: Attitude = LEVEL   # of the torque model's gravity
        if self.get_parameter('gravity_source').value == 'imu':
            self._attitude_estimator = AttitudeEstimator(
                self.get_parameter('imu_window').value,
                math.radians(self.get_parameter('attitude_threshold_deg').value))
            intra_process.create_subscription(self, Imu, 'rover/imu', self._on_imu, LOOP_QOS)
        self.rejected_readings = 0   # malformed /joint_states messages ignored
        self._motion: Motion | None = None
        self._waiters: list[Waiter] = []
        self._clearance = ClearanceChecker(self._robot) \
            if self._robot.scene is not None and self._robot.clearance is not None else None
        self._motions = MotionPlanner(self._robot, self._torque_model, self._clearance)
        self._carrying: Payload | None = None   # what the plant says the tool carries
        # where the controller holds the arm (its reference), when it has said; else the end
        # of this planner's last motion
        self._held: FloatArray | None = None
        self._accepted = 0
        self._rejected = 0

        topic = self.get_parameter('joint_state_topic').value
        self._stamp_clock = intra_process.StampClock(self) \
            if self.get_parameter('clock_from_stamps').value else None
        self._now_ns = clock_reader(self.get_clock())
        self._trajectory_publisher = self.create_publisher(
            JointTrajectory, 'planned_trajectory', LATCHED_QOS)
        self._status_publisher = self.create_publisher(PlannerStatus, 'planner/status',
                                                       LATCHED_QOS)
        # a (dis)connected encoder is news: a commander starts the clock once it is matched
        self._joint_state_subscription = intra_process.create_subscription(
            self, JointState, topic, self._on_joint_state, LOOP_QOS,
            event_callbacks=SubscriptionEventCallbacks(
                matched=lambda info: self._publish_status()))
        self._arm = MotionMonitor(self._robot, self._joint_state_subscription.topic_name)
        self.create_subscription(ControllerReference, 'arm_controller/reference_owner',
                                 self._on_reference_owner, LATCHED_QOS)
        self.create_subscription(PayloadMsg, 'plant/payload', self._on_payload, LATCHED_QOS)
        self._create_goal_interfaces()
        self._mission_client = ActionClient(self, action.RunMission, 'run_mission')
        self._payload_client = self.create_client(srv.SetPayload, 'plant/set_payload')
        self._monitor_timer = self.create_timer(MONITOR_PERIOD, self._monitor)
        self._status_timer = self.create_timer(STATUS_PERIOD, self._publish_status)
        self._publish_status()
        self.get_logger().info(
            f'planning between {", ".join(self._robot.configuration_names)}; '
            f'joint states from {topic}')

    def _create_goal_interfaces(self) -> None:
        """A service and an action per goal kind, run_mission's, list_configurations."""
        names = {'configuration': 'move_to_configuration', 'joints': 'move_to_joints',
                 'pose': 'move_to_pose'}
        types = {'configuration': 'MoveToConfiguration', 'joints': 'MoveToJoints',
                 'pose': 'MoveToPose'}
        self._servers = []
        for kind in MOVE_KINDS:
            service_type, action_type = getattr(srv, types[kind]), getattr(action, types[kind])
            self.create_service(service_type, names[kind],
                                functools.partial(self._on_move_request, kind),
                                qos_profile=SERVICE_QOS)
            self._servers.append(CoroutineActionServer(
                self, action_type, names[kind],
                functools.partial(self._execute_goal, kind, action_type),
                cancel_callback=self._on_cancel))
        self._servers.append(CoroutineActionServer(
            self, action.RunMission, 'run_mission', self._execute_mission,
            cancel_callback=self._on_cancel))
        self.create_service(srv.RunMission, 'run_mission', self._on_mission_request,
                            qos_profile=SERVICE_QOS)
        self.create_service(srv.ListConfigurations, 'list_configurations',
                            self._on_list_request, qos_profile=SERVICE_QOS)

    def destroy_node(self) -> None:
        destroy_waitables(self)    # the action servers, which rclpy's destroy_node leaves
        super().destroy_node()

    # -- parameters ------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        declare_parameters(self, PLANNER_PARAMETERS, self._robot)

    def _number(self, name: str) -> float:
        return float(self.get_parameter(name).value)

    def _cache_parameters(self, parameters: list[Parameter] | None = None) -> None:
        # read for every joint state (100 Hz): an attribute, not a parameter look-up
        del parameters
        self._rest_window_ns = round(self._number('rest_window') * NANOSECONDS)

    # -- measurements ----------------------------------------------------------------------
    def _on_joint_state(self, message: JointState) -> None:
        if self._stamp_clock is not None:
            self._stamp_clock.follow(message.header.stamp)
        if message.name and not message.position:
            return   # a lost reading (encoder dropout): nothing to learn from it
        try:
            positions = read_joint_vector(message, 'position', self._robot.joint_names)
        except ValueError as error:
            self.rejected_readings += 1
            self.get_logger().warning(f'ignoring a joint state: {error}',
                                      throttle_duration_sec=5.0)
            return
        self._arm.add_reading(self._now_ns(), positions,
                              self._rest_window_ns)

    def _on_reference_owner(self, message: ControllerReference) -> None:
        """The controller says who moves the arm and where it holds it (no pose: it holds its
        own estimate, as a controller does before its first trajectory, after a restart)."""
        if not message.hold_positions:
            self._held = None
            return
        try:
            held = read_joint_vector(message, 'hold_positions', self._robot.joint_names,
                                     names_field='joint_names')
        except ValueError as error:
            self.get_logger().warning(f'ignoring /arm_controller/reference_owner: {error}')
            return
        motion = self._motion
        if message.source != 'planner' and message.moving and motion is not None \
                and not motion.stopping:
            self._finish(Outcome(False, f'preempted: the controller follows a trajectory '
                                        f'from {message.source}', np.zeros(0)))
        if not message.moving:
            self._held = held

    def _on_imu(self, message: Imu) -> None:
        """gravity_source 'imu': the torque model's gravity follows the rover's attitude."""
        force = message.linear_acceleration
        try:
            attitude = self._attitude_estimator.add((force.x, force.y, force.z))
        except ValueError as error:
            self.get_logger().warning(f'ignoring /rover/imu: {error}', throttle_duration_sec=5.0)
            return
        if attitude is None:
            return
        self.attitude = attitude
        if self._given_torque_model is None:
            self._torque_model = dynamics_torque_model(self._robot.with_attitude(attitude))
            self._motions = MotionPlanner(self._robot, self._torque_model, self._clearance,
                                          attitude)
        self.get_logger().info(
            f'torque model attitude: roll {math.degrees(attitude.roll):.3f} deg, pitch '
            f'{math.degrees(attitude.pitch):.3f} deg (from /rover/imu)')

    def _on_payload(self, message: PayloadMsg) -> None:
        """What the tool carries: the torque checks and a time-optimal timing carry it too."""
        self._carrying = None if not message.attached else Payload(
            name=message.name, mass=float(message.mass),
            center_of_mass=_triple(message.center_of_mass),
            inertia_diagonal=_triple(message.inertia_diagonal), source='/plant/payload')

    def _rest(self) -> Rest:
        """Where the arm rests now (see the module docstring), or why it is not at rest."""
        return self._arm.rest(self.get_clock().now().nanoseconds,
                              rest_window=self._number('rest_window'),
                              tolerance=self._number('at_rest_tolerance'), held=self._held)

    # -- requests --------------------------------------------------------------------------
    def _goal_of(self, kind: str, request: Any) -> Goal:
        """The goal a request names (ValueError, GoalError, OutOfReach with the reason)."""
        if kind == 'configuration':
            return self._motions.configuration_goal(request.configuration)
        if kind == 'joints':
            return self._motions.joint_goal(list(request.joint_names), list(request.positions))
        position = request.position
        rest = self._rest()
        current = rest.positions if rest.positions is not None else self._arm.latest
        return self._motions.pose_goal(
            [position.x, position.y, position.z], None if request.free_pitch else request.pitch,
            np.zeros(self._robot.dof) if current is None else current)

    def _on_move_request(self, kind: str, request: Any, response: Any) -> Any:
        asked = self._request_motion(lambda: self._goal_of(kind, request),
                                     request.duration_scale, request.preempt)
        response.accepted = asked.motion is not None
        response.message = asked.message
        if asked.motion is not None and asked.trajectory is not None:
            response.planned_duration = asked.motion.reference.duration
            response.trajectory = asked.trajectory
        if kind != 'configuration' and asked.goal is not None:
            response.goal_positions = asked.goal.positions.tolist()
        if kind == 'pose' and asked.out_of_reach is not None:
            _fill_out_of_reach(response, asked.out_of_reach)
        return response

    def _request_motion(self, resolve: Any, duration_scale: float, preempt: bool,
                        prepared: PlannedLeg | None = None, feedback_type: Any = None
                        ) -> Request:
        """Resolve the goal (resolve(): a Goal), plan and start a motion; the Request says
        how it went. prepared: a plan made and checked before (a mission's leg), used when
        it starts where the arm rests."""
        goal = None
        try:
            goal = resolve()
            reference, summary, start = self._plan(goal, duration_scale, preempt, prepared)
        except REFUSALS as error:
            reason = error.args[0] if isinstance(error, KeyError) else str(error)
            self._rejected += 1
            what = f'move to {goal.name}' if goal else 'goal'   # unresolved: no name yet
            self.get_logger().warning(f'rejected {what}: {reason}')
            self._publish_status()
            return Request(None, f'rejected: {reason}', goal=goal,
                           out_of_reach=error if isinstance(error, OutOfReach) else None)
        trajectory = trajectory_message(self._knots(reference, start))
        if self._motion is not None:
            self._finish(preempted(goal.name), publish_status=False)
        motion = Motion(goal=goal.name, reference=reference, start=start,
                        goal_positions=goal.positions, feedback_type=feedback_type,
                        accelerations=self._plan_accelerations(reference))
        self._motion = motion
        self._trajectory_publisher.publish(trajectory)
        self._accepted += 1
        message = f'accepted: {summary}, {reference.duration:.6g} s'
        self.get_logger().info(message)
        self._publish_status()
        return Request(motion, message, trajectory, goal)

    def _plan(self, goal: Goal, duration_scale: float, preempt: bool,
              prepared: PlannedLeg | None = None) -> tuple[Trajectory, str, Time]:
        """The reference of a request, a one-line summary and its start time on the node clock.

        Raises ValueError (or InfeasibleTrajectory) with the reason of a rejection.
        """
        if not (math.isfinite(duration_scale) and duration_scale > 0.0):
            raise ValueError(f'duration_scale must be a positive finite number, got '
                             f'{duration_scale}')
        running = self._motion
        if running is not None:
            if not preempt:
                remaining = running.reference.duration - running.elapsed(
                    self.get_clock().now())
                raise ValueError(f'busy: moving to {running.goal!r} ({max(remaining, 0.0):.1f} s '
                                 f'of planned motion left); send preempt=true to replace it')
            if goal.name == running.goal:
                raise ValueError(f'a motion to {goal.name!r} is already running')
            return self._plan_preemption(running, goal, duration_scale)
        rest = self._rest()
        if rest.positions is None:
            raise ValueError(rest.reason)
        if prepared is not None and _starts_at(prepared.plan, rest.positions):
            route = prepared.plan.route
            reference, summary = prepared.trajectory, \
                f'{route.start} -> {route.goal} via route {route.name}'
        else:
            planned = self._plan_from(rest.positions, goal, duration_scale)
            for warning in planned.warnings:
                self.get_logger().warning(warning)
            reference, summary = planned.trajectory, planned.summary
        start_time = self.get_clock().now() + _seconds(self._number('start_delay'))
        return reference, summary, start_time

    def _timing(self) -> Timing:
        return Timing(self.get_parameter('timing').value, self._number('torque_margin'))

    def _plan_from(self, start: FloatArray, goal: Goal, duration_scale: float) -> MotionPlan:
        """The motion from rest at start, timed as the `timing` parameter says, with what the
        tool carries."""
        return self._motions.plan(start, goal, duration_scale=duration_scale,
                                  check_clearance=self.get_parameter('check_clearance').value,
                                  timing=self._timing(), payload=self._carrying)

    def _plan_preemption(self, running: Motion, goal: Goal, duration_scale: float
                         ) -> tuple[Trajectory, str, Time]:
        """Finish the running reference's current segment, then go to the new goal.

        The new trajectory starts now (or when the running one starts, if later) with the
        running reference itself, so the controller switches between identical values: no
        start_delay, which would make it hold a point ahead of a moving arm.
        """
        lead = running.reference
        start_time = max(self.get_clock().now(), running.start)
        lead_start = min(max(running.elapsed(start_time), 0.0), lead.duration)
        boundaries = lead.segment_boundaries
        lead_end = float(boundaries[np.searchsorted(boundaries, lead_start - VIA_POINT_TOLERANCE)])
        lead_start = min(lead_start, lead_end)   # at a via point up to rounding: start there
        via_point = lead.sample(lead_end)[0]
        follow = None
        if not np.allclose(via_point, goal.positions, rtol=0.0, atol=1e-12):
            follow = self._plan_from(via_point, goal, duration_scale).trajectory
        reference = SplicedTrajectory(lead=lead, lead_start=lead_start, lead_end=lead_end,
                                      follow=follow)
        return reference, (f'preempting the motion to {running.goal!r} at its via point in '
                           f'{lead_end - lead_start:.3g} s, then to {goal.name!r}'), start_time

    def _knots(self, reference: Trajectory, start: Time) -> TrajectoryArrays:
        """The reference's knots, as /planned_trajectory carries them: positions and
        velocities (an LSPB's constant accelerations between them, which a cubic reproduces);
        a time-optimal timing's (its pieces are cubics in time) with their accelerations too,
        which a quintic through them reproduces."""
        names = self._robot.joint_names
        if _has_time_optimal(reference):
            times, q, qd, qdd = knot_points_with_accelerations(reference)
            return TrajectoryArrays(start.nanoseconds, '', names, times, q, qd, qdd)
        times, q, qd = knot_points(reference)
        return TrajectoryArrays(start.nanoseconds, '', names, times, q, qd)

    def _on_list_request(self, request: srv.ListConfigurations.Request,
                         response: srv.ListConfigurations.Response
                         ) -> srv.ListConfigurations.Response:
        del request
        response.configurations = [
            NamedConfigurationMsg(name=config.name, description=config.description,
                                  joint_names=list(self._robot.joint_names),
                                  positions=list(config.positions))
            for config in self._robot.configurations]
        response.current_configuration = self._rest().configuration or ''
        return response

    # -- action ----------------------------------------------------------------------------
    async def _execute_goal(self, kind: str, action_type: Any,
                            goal_handle: ServerGoalHandle) -> Any:
        request = goal_handle.request
        asked = self._request_motion(lambda: self._goal_of(kind, request),
                                     request.duration_scale, request.preempt,
                                     feedback_type=action_type.Feedback)
        result = action_type.Result(joint_names=list(self._robot.joint_names))
        if kind != 'configuration' and asked.goal is not None:
            result.goal_positions = asked.goal.positions.tolist()
        motion = asked.motion
        if motion is None:
            goal_handle.abort()
            result.message = asked.message
            if kind == 'pose' and asked.out_of_reach is not None:
                _fill_out_of_reach(result, asked.out_of_reach)
            return result
        motion.goal_handle = goal_handle
        if goal_handle.is_cancel_requested:   # cancelled before its motion existed
            self._stop(motion)
        outcome: Outcome = await until(motion.finished)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif outcome.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        result.success = outcome.success
        result.message = outcome.message
        result.final_error = outcome.error.tolist()
        return result

    def _on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        """Accept: the running motion of that goal (or mission) is brought to rest."""
        motion = self._motion
        if motion is not None and motion.goal_handle is goal_handle:
            try:
                self._stop(motion)
            except ValueError as error:
                self.get_logger().error(f'cancel refused: cannot stop the motion: {error}')
                return CancelResponse.REJECT
        self.get_logger().warning('cancel accepted: bringing the arm to rest')
        return CancelResponse.ACCEPT

    def _plan_accelerations(self, reference: Trajectory) -> FloatArray:
        """rad/s^2 per joint the reference's plan allows (its blends): what a stop uses."""
        while isinstance(reference, SplicedTrajectory):
            reference = reference.follow if reference.follow is not None else reference.lead
        if isinstance(reference, LspbTrajectory):
            return np.asarray(reference.accelerations, dtype=float).max(axis=0)
        default = np.asarray(self._robot.max_accelerations) \
            * self._robot.planning.default_acceleration_scale
        if isinstance(reference, TimeOptimalTrajectory):   # as hard as it accelerates
            _, samples = sample_at_rate(reference, self._robot.control.rate)
            return np.maximum(np.abs(samples[2]).max(axis=0), default)
        return default

    def _stop(self, motion: Motion) -> None:
        """Replace the motion's reference by one that brings every joint to rest from its
        current reference state; the goal ends once the arm has settled there."""
        if motion.stopping:
            return
        now = self.get_clock().now()
        accelerations = motion.accelerations if motion.accelerations is not None \
            else self._plan_accelerations(motion.reference)
        stop = StoppingTrajectory(motion.reference, motion.elapsed(now), accelerations)
        start = max(now, motion.start)
        trajectory = trajectory_message(self._knots(stop, start))
        motion.reference = stop
        motion.start = start
        motion.goal_positions = np.array(stop.rest_positions)
        motion.state = PlannerStatus.MOVING
        motion.stopping = True
        self._trajectory_publisher.publish(trajectory)
        self.get_logger().warning(
            f'stopping the motion to {motion.goal!r}: at rest in {stop.duration:.3g} s at '
            f'{np.degrees(stop.rest_positions).round(3).tolist()} deg')
        self._publish_status()

    # -- missions --------------------------------------------------------------------------
    def _on_mission_request(self, request: srv.RunMission.Request,
                            response: srv.RunMission.Response) -> srv.RunMission.Response:
        """The service form: the mission planned and checked here, then run by the action."""
        try:
            plan = self._plan_mission(request.mission, request.duration_scale,
                                      list(request.site))
        except REFUSALS as error:
            reason = error.args[0] if isinstance(error, KeyError) else str(error)
            response.message = f'rejected: {reason}'
            self.get_logger().warning(f'mission {request.mission!r} {response.message}')
            return response
        self._mission_client.send_goal_async(action.RunMission.Goal(
            mission=request.mission, duration_scale=request.duration_scale,
            site=list(request.site)))
        response.accepted = True
        response.leg_names = [leg.name for leg in plan.legs]
        response.planned_duration = plan.duration
        response.message = (f'started: {len(plan.legs)} legs, {plan.duration:.6g} s planned; '
                            'follow /planner/status')
        return response

    async def _execute_mission(self, goal_handle: ServerGoalHandle
                               ) -> action.RunMission.Result:
        request = goal_handle.request
        run: MissionSequencer | None = None
        try:
            run = MissionSequencer(self._plan_mission(request.mission, request.duration_scale,
                                                      list(request.site)))
        except REFUSALS as error:
            reason = error.args[0] if isinstance(error, KeyError) else str(error)
            success, message = False, f'rejected: {reason}'
        else:
            success, message = await self._run_legs(goal_handle, run)
        result = action.RunMission.Result(joint_names=list(self._robot.joint_names),
                                          success=success, message=message)
        if run is not None:
            result.leg_names = [record.name for record in run.records]
            result.leg_durations = [record.duration for record in run.records]
            result.leg_final_errors = [record.final_error for record in run.records]
            if run.final_error is not None:
                result.final_error = run.final_error.tolist()
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        log = self.get_logger().info if success else self.get_logger().warning
        log(f'mission {request.mission!r}: {message}')
        return result

    async def _run_legs(self, goal_handle: ServerGoalHandle, run: MissionSequencer
                        ) -> tuple[bool, str]:
        """Run the legs one after another, each from rest at its start: (success, the
        mission's message)."""
        duration_scale = goal_handle.request.duration_scale
        while (leg := run.next_leg()) is not None:
            if goal_handle.is_cancel_requested:
                return False, run.canceled_before()
            if not await self._wait_for(lambda: run.may_start(self._rest().positions),
                                        self._number('settle_timeout')):
                return False, run.not_at_start(self._rest().reason)
            goal = Goal(name=leg.goal.goal, positions=leg.goal.goal_positions,
                        configuration=self._motions.configuration_at(leg.goal.goal_positions))
            asked = self._request_motion(lambda goal=goal: goal, duration_scale, False,
                                         prepared=leg)
            motion = asked.motion
            if motion is None:
                return False, run.start_failed(asked.message)
            motion.goal_handle = goal_handle
            motion.mission = run
            if goal_handle.is_cancel_requested:
                self._stop(motion)
            leg_start = self.get_clock().now()
            outcome: Outcome = await until(motion.finished)
            ending = run.leg_ended(
                success=outcome.success, message=outcome.message, error=outcome.error,
                duration=(self.get_clock().now() - leg_start).nanoseconds * 1e-9,
                canceled=goal_handle.is_cancel_requested)
            if ending is not None:
                return False, ending
            if run.payload_event is not None:
                failure = await self._payload_event(run.payload_event)
                if failure:
                    return False, run.payload_failed(failure)
        return True, run.final_message()

    def _plan_mission(self, name: str, duration_scale: float, site: list[float]
                      ) -> MissionPlan:
        """Every leg of the mission planned and checked (feasibility, clearance) before any
        motion; the arm must rest at the mission's start. site: (x, y) m of the sample's
        ground site, or empty."""
        rest = self._rest()
        mission = check_mission_start(
            self._robot, name, duration_scale,
            moving_to=None if self._motion is None else self._motion.goal,
            resting_at=rest.configuration, resting_reason=rest.reason,
            payload_service_ready=self._payload_client.service_is_ready())
        checker = self._clearance if self.get_parameter('check_clearance').value else None
        site_goal = None
        if site:
            if len(site) != 2 or self._motions.goals is None:
                raise ValueError(f'a sample site is (x, y) m on the ground of a described '
                                 f'scene, got {site}')
            site_goal = self._motions.goals.site_goal(site[0], site[1])
        plan = plan_mission(self._robot, mission, duration_scale=duration_scale,
                            timing=self._timing(), attitude=self.attitude,
                            torque_model=self._torque_model, checker=checker, site=site_goal,
                            paths=self._motions.paths if checker is not None else None)
        for leg in plan.legs:
            for warning in leg.warnings:
                self.get_logger().warning(warning)
        return plan

    async def _payload_event(self, event: str) -> str:
        """Attach or release the described sample at the plant; '' or why it failed."""
        payload = PayloadMsg(attached=event == 'attach')
        if payload.attached:
            carried = carried_sample(self._robot, self._number('sample_mass'))
            assert carried is not None   # check_mission_start: a mission with events has one
            payload.name = carried.name
            payload.mass = carried.mass
            payload.center_of_mass = list(carried.center_of_mass)
            payload.inertia_diagonal = list(carried.inertia_diagonal)
        if not self._payload_client.service_is_ready():
            return 'no /plant/set_payload service'
        response = await until(self._payload_client.call_async(
            srv.SetPayload.Request(payload=payload)))
        if response is None or not response.success:
            return 'no answer' if response is None else response.message
        self.get_logger().info(f'payload {event}: {response.message}')
        return ''

    async def _wait_for(self, condition: Any, timeout: float) -> bool:
        """True once condition() holds (checked by the monitor), False after timeout s."""
        if condition():
            return True
        waiter = Waiter(condition=condition, deadline=self.get_clock().now() + _seconds(timeout))
        self._waiters.append(waiter)
        return bool(await until(waiter.done))

    # -- monitoring ------------------------------------------------------------------------
    def _monitor(self) -> None:
        if self._waiters:
            now = self.get_clock().now()
            for waiter in list(self._waiters):
                held = bool(waiter.condition())
                if held or now > waiter.deadline:
                    self._waiters.remove(waiter)
                    waiter.done.set_result(held)
        motion = self._motion
        if motion is None:
            return
        elapsed = motion.elapsed(self.get_clock().now())
        if motion.goal_handle is not None and motion.goal_handle.is_active:
            motion.goal_handle.publish_feedback(self._feedback(motion, elapsed))
        duration = motion.reference.duration
        if elapsed < duration:
            return
        if motion.state == PlannerStatus.MOVING:
            motion.state = PlannerStatus.SETTLING
            self._publish_status()
        outcome = self._arm.outcome(
            motion.goal, motion.goal_positions, stopping=motion.stopping, elapsed=elapsed,
            duration=duration, goal_tolerance=self._number('goal_tolerance'),
            settle_timeout=self._number('settle_timeout'))
        if outcome is not None:
            self._finish(outcome)

    def _feedback(self, motion: Motion, elapsed: float) -> Any:
        """The feedback of the motion's goal: its mission's, or its own."""
        run = motion.mission
        if run is not None:
            leg_progress, mission_progress = run.progress(elapsed)
            return action.RunMission.Feedback(
                leg_index=run.index, leg_count=run.count, leg_name=run.leg.name,
                leg_progress=leg_progress, mission_progress=mission_progress)
        feedback = self._arm.feedback(motion.reference, elapsed)
        return motion.feedback_type(
            progress=feedback.progress, elapsed=_duration_message(feedback.elapsed),
            remaining=_duration_message(feedback.remaining),
            tracking_error=feedback.tracking_error.tolist())

    def _finish(self, outcome: Outcome, *, publish_status: bool = True) -> None:
        motion = self._motion
        if motion is None:
            return
        self._motion = None
        # settled (or stopped) where the motion ended: the controller holds its end; else
        # where is unknown until the controller says
        self._held = np.array(motion.goal_positions) if outcome.success or motion.stopping \
            else None
        if outcome.success:
            self.get_logger().info(outcome.message)
        else:
            self.get_logger().warning(outcome.message)
        if not motion.finished.done():
            motion.finished.set_result(outcome)
        if publish_status:
            self._publish_status()

    def _publish_status(self) -> None:
        motion = self._motion
        now = self.get_clock().now()
        status = PlannerStatus()
        status.header.stamp = now.to_msg()
        status.accepted_requests = self._accepted
        status.rejected_requests = self._rejected
        status.joint_state_publishers = self._joint_state_subscription.get_publisher_count()
        if motion is None:
            rest = self._rest()
            status.current_configuration = rest.configuration or ''
            status.at_rest = rest.positions is not None
            status.current_positions = [] if rest.positions is None else rest.positions.tolist()
            status.state = PlannerStatus.IDLE
            status.progress = 1.0
        else:
            status.state = motion.state
            status.goal_configuration = motion.goal
            status.progress, status.remaining = progress(motion.elapsed(now),
                                                         motion.reference.duration)
        self._status_publisher.publish(status)


def _triple(values: Any) -> tuple[float, float, float]:
    x, y, z = (float(value) for value in values)
    return x, y, z


def _has_time_optimal(reference: Trajectory) -> bool:
    """A time-optimal timing, or a splice or stop of one."""
    if isinstance(reference, TimeOptimalTrajectory):
        return True
    parts = [getattr(reference, name, None) for name in ('lead', 'follow', 'reference')]
    return any(part is not None and _has_time_optimal(part) for part in parts)


def _starts_at(plan: Plan, positions: FloatArray) -> bool:
    return bool(np.allclose(plan.trajectory.via_points[0], positions, rtol=0.0,
                            atol=SAME_POSITIONS))


def _fill_out_of_reach(answer: Any, refusal: OutOfReach) -> None:
    """A pose goal's result or response: how far out of reach, and the nearest pose."""
    answer.distance_to_reach = float(refusal.distance)
    x, y, z = refusal.nearest.position
    answer.nearest_position.x, answer.nearest_position.y, answer.nearest_position.z = x, y, z
    answer.nearest_pitch = float(refusal.nearest.pitch)


def _seconds(value: float) -> Duration:
    return Duration(nanoseconds=int(round(value * NANOSECONDS)))


def _duration_message(seconds: float) -> DurationMsg:
    sec, nanosec = divmod(int(round(seconds * NANOSECONDS)), NANOSECONDS)
    return DurationMsg(sec=sec, nanosec=nanosec)


def main(args: list[str] | None = None) -> int:
    # its action goals wait for the end of a motion (see node_main)
    return run_node(PlannerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
