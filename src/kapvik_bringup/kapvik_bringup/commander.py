"""ArmCommander: start the Kapvik graph (or join one that runs), drive it with goals, measure
what it did, and stop it, all in one place.

In the spirit of nav2_simple_commander's BasicNavigator: the one class that scripts, the
`kapvik` CLI, the sweeps and the integration tests drive the stack through::

    robot = load_description()
    with ArmCommander(robot, GraphOptions(start='stowage', bag=pathlib.Path('run1'))) as arm:
        arm.wait_until_ready()
        arm.move_to_configuration('navigation')
        while not arm.is_task_complete():
            print(arm.feedback())
        result = arm.result()            # TaskResult: status, success, message
        arm.settle()                     # hold the goal a little longer
        print(arm.tracking_metrics(robot.configuration('navigation').positions))

A launched graph is the real one (kapvik_bringup.graph: description, plant, encoder,
controller, planner, optionally recorder and Foxglove bridge), in this process on one
EventsExecutor or each node as its own process from its installed executable, as
`ros2 run` starts it. `ArmCommander(robot, options, launch=False)` joins a graph started
elsewhere (by hand, on other hosts) and drives it the same way.

Lockstep runs are reproducible because the commander acts at fixed simulated times: the
plant's clock starts and pauses at READY_TIME (half a second of readings at rest for the
planner); every goal is sent and accepted while the plant is paused, which runs again once
the controller reports following the goal's first trajectory (a controller in a process of
its own may match the planner's publisher later than the commander does); a motion's run
then pauses HOLD_AFTER_TRAJECTORY after its planned trajectory ends (the planner reports the
goal reached about 1 s after the end; the hold assist breaks a joint out of stiction
within about 2 s, so the final error is that of an arm at rest), a mission's runs on; a
cancel is sent with the plant paused too. In realtime the graph runs on the wall clock and
the commander only watches.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import importlib
import math
import pathlib
import subprocess
import sys
import time
from typing import Any

from kapvik_bringup.domain_lock import DomainBusy, DomainLock
from kapvik_bringup.graph import (
    NODES,
    GraphOptions,
    node_command,
    node_overrides,
    node_parameters,
)
from kapvik_bringup.tick_log import TickLog
from kapvik_bringup.tracking_metrics import RunMetrics
from kapvik_bringup.trajectory_files import TrajectoryFile
from kapvik_common.executors import end_nodes, spin_until
from kapvik_description import RobotDescription, load_description
from kapvik_description.moveit_config import ACTION_NS, CONTROLLER

__all__ = ['ArmCommander', 'CommanderError', 'GoalRejected', 'GraphOptions', 'TaskResult',
           'READY_TIME_NS', 'HOLD_AFTER_TRAJECTORY', 'SETTLE_HOLD_TICKS']

NANOSECONDS = 1_000_000_000
READY_TIME_NS = 500_000_000   # lockstep: the plant pauses here until the first goal
HOLD_AFTER_TRAJECTORY = 4.0   # s of simulated time a paced motion runs past its trajectory
SETTLE_HOLD_TICKS = 300       # control ticks (3 s) held after a result that came unpaced
RUN_PARAMETERS_TOPIC = '/sim/run_parameters'
# Topics the recorder must be connected to before the first tick, so the bag has them all.
RECORDED_LOOP_TOPICS = ('/plant/joint_states', '/joint_states', '/effort_command',
                        '/controller/state', '/plant/status')
GRAPH_TIMEOUT = 60.0          # wall s for the graph to come up, a server to answer
PROCESS_STOP_TIMEOUT = 10.0   # wall s for a node process to end after SIGINT
REALTIME_READY_TICKS = 50     # realtime: controller ticks seen before the first goal
# realtime: wall s the graph (nodes, topics, the loop's endpoints) must stay unchanged before
# the plant starts. The graph is what this process has discovered; each pair of the other
# processes matches its writer and reader on its own, a little later (without the hold the
# bag's /effort_command began 180-230 ms after the first tick in 2 of 5 bench runs).
DISCOVERY_QUIET = 0.5
PROCESS_CHECK_PERIOD = 0.5    # wall s between the checks that the node processes still run


class CommanderError(RuntimeError):
    """The graph could not do what was asked: a node missing, a timeout, no tick."""


class GoalRejected(CommanderError):
    """The action server refused the goal."""


class QuietPeriod:
    """True once what it observes has stayed the same for `seconds` (a wall clock's s)."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self._last: Any = object()   # equal to nothing: the first sight is a change
        self._since = 0.0

    def observe(self, value: Any, now: float) -> bool:
        if value != self._last:
            self._last, self._since = value, now
        return now - self._since >= self.seconds


@dataclass(frozen=True)
class TaskResult:
    """How a goal ended: status is SUCCEEDED, ABORTED or CANCELED; result the action's."""

    status: str
    success: bool
    message: str
    result: Any


@dataclass(frozen=True)
class _GoalKind:
    """An action the commander sends goals to, and how a lockstep run paces it."""

    action: str        # the action server's name
    module: str        # the action type's module and class
    type_name: str
    runs_on: bool      # True: the plant runs on once it starts (a mission's many legs)
    planner: bool = True   # the planner's (it publishes the trajectory), else the controller's


GOAL_KINDS: dict[str, _GoalKind] = {
    'configuration': _GoalKind('move_to_configuration', 'kapvik_interfaces.action',
                               'MoveToConfiguration', runs_on=False),
    'joints': _GoalKind('move_to_joints', 'kapvik_interfaces.action', 'MoveToJoints',
                        runs_on=False),
    'pose': _GoalKind('move_to_pose', 'kapvik_interfaces.action', 'MoveToPose',
                      runs_on=False),
    'mission': _GoalKind('run_mission', 'kapvik_interfaces.action', 'RunMission',
                         runs_on=True),
    # joint_trajectory_controller's contract, served by the controller
    'follow': _GoalKind(f'{CONTROLLER}/{ACTION_NS}', 'control_msgs.action',
                        'FollowJointTrajectory', runs_on=False, planner=False),
}
GOAL_TOPIC = '/sim/goal'   # every goal sent, latched: the bag holds what the run was asked
# The loop's messages the commander's subscriptions hold until it takes them: 10 s at 100 Hz,
# as the recorder's queue_depth. A commander held up (a goal of 7101 points written to
# /sim/goal took 1.6 s) then takes them late, and its loop figures miss none (depth 100 lost
# 580 periods' commands in `kapvik sim --follow` of a 71 s CSV in realtime).
LOOP_HISTORY = 1000


@dataclass
class _Task:
    kind: str
    description: str
    goal: Any                      # the Goal message sent
    goal_handle: Any
    result_future: Any
    first_trajectory: int          # index in the log of the task's first trajectory
    sent_wall: float
    pause_at: int | None = None    # lockstep: the plant pauses at this stamp (ns)
    feedback: Any = None
    reported: float = -1.0         # progress already said


def _point(trajectory: TrajectoryFile, index: int) -> Any:
    from trajectory_msgs.msg import JointTrajectoryPoint

    point = JointTrajectoryPoint(positions=trajectory.positions[index].tolist())
    if trajectory.velocities is not None:
        point.velocities = trajectory.velocities[index].tolist()
    if trajectory.accelerations is not None:
        point.accelerations = trajectory.accelerations[index].tolist()
    sec, nanosec = divmod(round(float(trajectory.times[index]) * NANOSECONDS), NANOSECONDS)
    point.time_from_start.sec, point.time_from_start.nanosec = sec, nanosec
    return point


def _tolerances(by_joint: Mapping[str, float]) -> list[Any]:
    """control_msgs/JointTolerance per joint: the position tolerance (rad); velocity and
    acceleration 0, the controller's default."""
    from control_msgs.msg import JointTolerance

    return [JointTolerance(name=name, position=float(value))
            for name, value in by_joint.items()]


def _fields(message: Any) -> dict[str, Any]:
    """A ROS message's fields as plain values (nested messages as dicts)."""
    return {name: _plain(getattr(message, name))
            for name in message.get_fields_and_field_types()}


def _plain(value: Any) -> Any:
    if hasattr(value, 'get_fields_and_field_types'):
        return _fields(value)
    if isinstance(value, (str, bool, int, float)):
        return value
    return [item if isinstance(item, str) else _plain(item) if hasattr(
        item, 'get_fields_and_field_types') else float(item) for item in value]


def _status_name(status: int) -> str:
    from action_msgs.msg import GoalStatus

    names = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_ABORTED: 'ABORTED',
             GoalStatus.STATUS_CANCELED: 'CANCELED'}
    return names.get(status, f'STATUS_{status}')


class ArmCommander:
    """Starts (or joins) a graph, sends it goals, watches it tick by tick, ends it."""

    def __init__(self, robot: RobotDescription | None = None,
                 options: GraphOptions | None = None, *, launch: bool = True,
                 progress: Callable[[str], None] | None = None,
                 node_name: str = 'kapvik_commander', context: Any = None,
                 log_dir: pathlib.Path | None = None) -> None:
        self.robot = robot if robot is not None else load_description()
        self.options = options if options is not None else GraphOptions()
        self.launch = launch
        self.say = progress or (lambda text: None)
        self.log = TickLog(self.robot.joint_names, self.robot.control.rate)
        self._node_name = node_name
        self._paced = launch and self.options.lockstep
        # a context of the caller's is used and left to the caller; else one of our own
        self.context: Any = context
        self._owns_context = context is None
        self.executor: Any = None
        self.node: Any = None
        self.nodes: dict[str, Any] = {}           # role -> node in this process
        self._processes: dict[str, subprocess.Popen[bytes]] = {}
        # the node processes' output, <role>.log each (None: this process's terminal)
        self.log_dir = log_dir
        self._clients: dict[str, Any] = {}
        self._task: _Task | None = None
        # lockstep: where the plant pauses (None: it runs on); 0 before its clock starts
        self._pause_point: int | None = 0
        self._ready = False
        self._heap_started = False
        self._goal_publisher: Any = None
        self._started_wall = 0.0
        self.planner_status: Any = None
        self._domain_lock: DomainLock | None = None   # a launched graph's, while it runs
        self._next_process_check = 0.0

    # -- the graph --------------------------------------------------------------------------
    def __enter__(self) -> ArmCommander:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()

    def start(self) -> None:
        """Start the graph's nodes and the commander's own node; wait until they connect."""
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        from kapvik_common.intra_process import IntraProcessBus

        if self.launch:   # before any node: a second graph on the domain is refused whole
            self._domain_lock = DomainLock()   # the domain the environment selects now
            try:
                self._domain_lock.acquire()
            except DomainBusy as error:
                raise CommanderError(str(error)) from None
        if self._owns_context:
            self.context = Context()
            rclpy.init(context=self.context)
        self.executor = EventsExecutor(context=self.context)
        options = self.options
        if options.intra_process and self.launch and options.processes is not True:
            IntraProcessBus(self.context)
        if not options.lockstep:
            # no collector pauses in the observer that times the loop (in one process, the loop)
            from kapvik_common.realtime import HEAP
            HEAP.start()
            self._heap_started = True
        self._started_wall = time.monotonic()
        try:
            if self.launch:
                self._start_nodes()
            self.node = rclpy.create_node(self._node_name, context=self.context)
            self._apply_realtime_priority()
            for node in [*self.nodes.values(), self.node]:
                self.executor.add_node(node)
            self._subscribe()
            self._wait_for_connections()
        except BaseException:
            self.shutdown()
            raise

    def _start_nodes(self) -> None:
        for role in self.options.selected_roles():
            self.start_node(role)

    def start_node(self, role: str) -> None:
        """Start the node of role as the options say, here or as a process; again after
        stop_node(role)."""
        options = self.options
        parameters = node_parameters(role, options)
        arguments = options.node_arguments.get(role, ())
        if options.in_own_process(role):
            command = node_command(role, parameters, options.params_files, arguments)
            if self.log_dir is None:
                self._processes[role] = subprocess.Popen(command, stdin=subprocess.DEVNULL)
                return
            self.log_dir.mkdir(parents=True, exist_ok=True)
            with (self.log_dir / f'{role}.log').open('ab') as output:   # the child keeps it
                self._processes[role] = subprocess.Popen(
                    command, stdin=subprocess.DEVNULL, stdout=output, stderr=subprocess.STDOUT)
            return
        entry = NODES[role]
        node_class = getattr(importlib.import_module(entry.module), entry.class_name)
        node = node_class(context=self.context, cli_args=['--ros-args', *arguments]
                          if arguments else None, parameter_overrides=node_overrides(
                              role, parameters, options.params_files))
        self.nodes[role] = node
        if self.executor is not None and self.node is not None:   # started after start()
            self.executor.add_node(node)

    def stop_node(self, role: str, *, kill: bool = False) -> None:
        """Stop the process of role: SIGINT, or SIGKILL with kill (no goodbye to the graph,
        as a crash)."""
        import signal

        process = self._processes.pop(role)
        if kill:
            process.kill()
        else:
            process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=PROCESS_STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()

    def process_id(self, role: str) -> int | None:
        """The pid of role's node process (None: in this process, or not started)."""
        process = self._processes.get(role)
        return None if process is None else process.pid

    def process_output(self, role: str, characters: int = 3000) -> str:
        """The end of what the node process of role printed (with log_dir)."""
        if self.log_dir is None or not (self.log_dir / f'{role}.log').is_file():
            return ''
        return (self.log_dir / f'{role}.log').read_text(errors='replace')[-characters:]

    def add_node(self, node: Any) -> None:
        """Spin a node of the caller's (on self.context) with the graph; it ends with it."""
        self.nodes[f'extra:{node.get_name()}:{id(node)}'] = node
        self.executor.add_node(node)

    def _apply_realtime_priority(self) -> None:
        options = self.options
        if options.lockstep or options.realtime_priority <= 0:
            return
        from kapvik_common.realtime import RealtimeSettings, apply_realtime

        # An observer one priority below the loop it times; in one process it is the loop.
        in_process_loop = any(role in self.nodes for role in ('plant', 'controller'))
        priority = options.realtime_priority if in_process_loop \
            else max(options.realtime_priority - 1, 1)
        for warning in apply_realtime(RealtimeSettings(priority)).warnings:
            print(f'kapvik: {warning}', file=sys.stderr)

    def _subscribe(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from kapvik_common.intra_process import create_subscription
        from kapvik_common.qos import LATCHED_QOS
        from kapvik_interfaces.msg import (
            ControllerReference,
            ControllerState,
            JointPower,
            Payload,
            PlannerStatus,
            PlantStatus,
        )

        node, log = self.node, self.log
        qos = QoSProfile(depth=LOOP_HISTORY, reliability=ReliabilityPolicy.RELIABLE)
        self._loop_subscriptions = (
            create_subscription(node, JointState, 'plant/joint_states', log.on_true_state, qos),
            create_subscription(node, ControllerState, 'controller/state',
                                log.on_controller_state, qos),
            create_subscription(node, PlantStatus, 'plant/status', log.on_plant_status, qos))
        # Their arrival times are the realtime loop's timing. A lockstep commander with the
        # loop in this process keeps them too: they are part of the bus's delivery rounds,
        # which set where the executor runs its other work (the planner's monitor timer), and
        # so of a mission's figures.
        if not self.options.lockstep or not self._loop_in_other_processes():
            create_subscription(node, JointState, 'joint_states', log.on_reading, qos)
            create_subscription(node, JointState, 'effort_command', log.on_command, qos)
        if self.options.publish_loads:
            create_subscription(node, JointPower, 'plant/power', log.on_power, qos)
            create_subscription(node, WrenchStamped, 'arm/base_wrench', log.on_wrench, qos)
        node.create_subscription(Payload, 'plant/payload', log.on_payload, LATCHED_QOS)
        node.create_subscription(JointTrajectory, 'planned_trajectory', log.on_trajectory,
                                 LATCHED_QOS)
        node.create_subscription(ControllerReference, f'{CONTROLLER}/reference_owner',
                                 log.on_reference_owner, LATCHED_QOS)
        node.create_subscription(PlannerStatus, 'planner/status', self._on_planner_status,
                                 LATCHED_QOS)
        if self.options.run_parameters is not None:
            self._publish_run_parameters(self.options.run_parameters)
        from std_msgs.msg import String

        # made before the recorder is waited for, so that the bag has every goal
        self._goal_publisher = node.create_publisher(String, GOAL_TOPIC, LATCHED_QOS)

    def _loop_in_other_processes(self) -> bool:
        """The encoder and the controller run elsewhere (their own processes, or a graph
        this commander joined)."""
        return not self.launch or all(self.options.in_own_process(role)
                                      for role in ('encoder', 'controller'))

    def _on_planner_status(self, msg: Any) -> None:
        self.planner_status = msg

    def _publish_run_parameters(self, parameters: Mapping[str, Any]) -> None:
        from std_msgs.msg import String

        from kapvik_common.qos import LATCHED_QOS
        from kapvik_description.yaml_io import safe_dump

        publisher = self.node.create_publisher(String, RUN_PARAMETERS_TOPIC, LATCHED_QOS)
        publisher.publish(String(data=safe_dump(dict(parameters), sort_keys=False)))

    def _wait_for_connections(self) -> None:
        roles = self.options.selected_roles()
        if 'recorder' in roles and self.launch:
            self._wait(self._recorder_connected,
                       'the recorder to subscribe to the control loop')
        if self._paced:
            # the lockstep plant pauses after a few ticks: a late match would miss them
            self._wait(lambda: all(subscription.get_publisher_count() > 0
                                   for subscription in self._loop_subscriptions),
                       'the plant and the controller to connect to the commander')
        elif self.launch and 'plant' in roles:
            self._start_realtime_plant()

    def _start_realtime_plant(self) -> None:
        """The launched realtime plant waits braked (start_on_request) until the recorder
        has every loop topic: its first tick is then the bag's first."""
        from std_srvs.srv import Trigger

        client = self._client('plant/start', Trigger)
        self._wait(client.service_is_ready, 'the plant')
        quiet = QuietPeriod(DISCOVERY_QUIET)
        self._wait(lambda: quiet.observe(self._graph_signature(), time.monotonic()),
                   f'the graph to stay unchanged for {DISCOVERY_QUIET:g} s')
        future = client.call_async(Trigger.Request())
        self._wait(future.done, 'the plant to answer /plant/start')

    def _graph_signature(self) -> tuple[Any, ...]:
        """What this process sees of the graph: nodes, topics and the loop's endpoints."""
        node = self.node
        return (tuple(sorted(node.get_node_names_and_namespaces())),
                tuple(sorted((name, tuple(types))
                             for name, types in node.get_topic_names_and_types())),
                tuple((node.count_publishers(topic), node.count_subscribers(topic))
                      for topic in RECORDED_LOOP_TOPICS))

    def _recorder_connected(self) -> bool:
        topics = RECORDED_LOOP_TOPICS + (GOAL_TOPIC,) + ((RUN_PARAMETERS_TOPIC,)
                                                         if self.options.run_parameters
                                                         is not None else ())
        return all(any(info.node_name == 'recorder_node'
                       for info in self.node.get_subscriptions_info_by_topic(topic))
                   for topic in topics)

    def shutdown(self) -> None:
        """End everything this commander started, in one place (kapvik_common.executors)."""
        import signal

        for process in self._processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self._processes.values():
            try:
                process.wait(timeout=PROCESS_STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
        self._processes.clear()
        recorder = self.nodes.get('recorder')
        if recorder is not None and self.executor is not None:
            from kapvik_recording.recorder_node import drain
            drain(self.executor, recorder)
        nodes = [*self.nodes.values(), *([self.node] if self.node is not None else [])]
        end_nodes([self.executor] if self.executor is not None else [], nodes,
                  self.context if self._owns_context else None)
        self.nodes.clear()
        self.node = self.executor = None
        if self._owns_context:
            self.context = None
        if self._heap_started:
            from kapvik_common.realtime import HEAP
            HEAP.stop()
            self._heap_started = False
        if self._domain_lock is not None:
            self._domain_lock.release()

    # -- waiting ----------------------------------------------------------------------------
    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin the graph (in this process) and the commander until condition() holds;
        CommanderError as soon as a node process it launched has exited."""
        def checked() -> bool:
            self._check_processes()
            return condition()
        return spin_until(self.executor, checked, timeout)

    def _check_processes(self) -> None:
        """Every node process launched (and not stopped by stop_node) still runs: a crashed
        node would otherwise leave each wait to its timeout, a task's 900 s."""
        now = time.monotonic()
        if now < self._next_process_check:
            return
        self._next_process_check = now + PROCESS_CHECK_PERIOD
        for role, process in self._processes.items():
            code = process.poll()
            if code is not None:
                output = self.process_output(role, 1500)
                raise CommanderError(f'the {role} node process exited with code {code}'
                                     + (f'; its output ends:\n{output}' if output
                                        else ' (its output is above)'))

    def _wait(self, condition: Callable[[], bool], what: str,
              timeout: float = GRAPH_TIMEOUT) -> None:
        if not self.spin_until(condition, timeout):
            raise CommanderError(f'timed out after {timeout:.0f} s waiting for {what}')

    def wait_until_ready(self, timeout: float = GRAPH_TIMEOUT) -> None:
        """Until the planner serves goals and has seen the arm at rest: lockstep, the clock
        started and paused at READY_TIME_NS; realtime, REALTIME_READY_TICKS ticks seen."""
        for kind, entry in GOAL_KINDS.items():
            if entry.planner:
                self._wait(self._client(kind).server_is_ready,
                           f'the {entry.action} action server', timeout)
        if self._paced:
            if 'planner' in self.options.selected_roles():   # else it sees no tick
                self._wait(lambda: self.planner_status is not None
                           and self.planner_status.joint_state_publishers > 0,
                           'the planner to connect to /joint_states', timeout)
            self.run_plant(READY_TIME_NS)
            self._wait(lambda: self.log.reached(READY_TIME_NS), 'the first control ticks',
                       timeout)
        else:
            if self.options.lockstep:   # joined: a plant waiting for /plant/run starts on
                self.run_plant(0)
            start = self.options.start \
                if self.launch and isinstance(self.options.start, str) else None
            self._wait(lambda: self._at_rest(start), 'the planner to see the arm at rest'
                       + (f' at {start!r}' if start else ''), timeout)
        self._ready = True

    def _at_rest(self, configuration: str | None) -> bool:
        """The planner has seen the arm at rest (at configuration, if given); launched, after
        REALTIME_READY_TICKS ticks of the loop."""
        status = self.planner_status
        # the controller has answered that many ticks: up, and following /planned_trajectory
        if status is None or (self.launch and len(self.log.reference_by_stamp)
                              < REALTIME_READY_TICKS):
            return False
        return status.state == status.IDLE and status.at_rest \
            and configuration in (None, status.current_configuration)

    # -- the lockstep plant -----------------------------------------------------------------
    def run_plant(self, pause_at_ns: int = 0) -> int:
        """Start or resume the lockstep plant through /plant/run; it pauses at the tick
        stamped pause_at_ns (0: runs on). The plant's tick when it answered (ns)."""
        from kapvik_common.stamps import nanoseconds, time_msg
        from kapvik_interfaces.srv import RunSimulation

        client = self._client('plant/run', RunSimulation)
        self._wait(client.service_is_ready, 'the plant')
        future = client.call_async(RunSimulation.Request(pause_at=time_msg(pause_at_ns)))
        self._wait(future.done, 'the plant to answer /plant/run')
        self._pause_point = pause_at_ns or None
        return nanoseconds(future.result().now)

    def _plant_paused(self) -> bool:
        """Lockstep: the plant has reached its pause point (or never started)."""
        point = self._pause_point
        return point is not None and (point == 0 or self.log.reached(point))

    def _pause_plant(self) -> None:
        """Pause a running lockstep plant at its next tick, and wait until it is there."""
        if self._plant_paused():
            return
        now = self.run_plant(1)
        self._pause_point = now
        self._wait(lambda: self.log.reached(now), 'the plant to pause')

    # -- goals ------------------------------------------------------------------------------
    def _client(self, name: str, service_type: Any = None) -> Any:
        if name not in self._clients:
            if service_type is not None:
                self._clients[name] = self.node.create_client(service_type, name)
            else:
                from rclpy.action import ActionClient

                kind = GOAL_KINDS[name]
                action_type = getattr(importlib.import_module(kind.module), kind.type_name)
                self._clients[name] = ActionClient(self.node, action_type, kind.action)
        return self._clients[name]

    @staticmethod
    def goal_type(kind: str) -> Any:
        """The action's Goal message type of a goal kind (a key of GOAL_KINDS)."""
        entry = GOAL_KINDS[kind]
        return getattr(importlib.import_module(entry.module), entry.type_name).Goal

    def move_to_configuration(self, name: str, *, duration_scale: float = 1.0,
                              preempt: bool = False) -> None:
        """Send the arm to a named configuration (the planner's move_to_configuration)."""
        goal = self.goal_type('configuration')(configuration=name,
                                               duration_scale=duration_scale, preempt=preempt)
        self.send_goal('configuration', goal, f'move to {name!r}')

    def move_to_joints(self, positions: Sequence[float], *,
                       joint_names: Sequence[str] = (), duration_scale: float = 1.0,
                       preempt: bool = False) -> None:
        """Send the arm to joint positions (rad; in joint_names' order, default the
        description's) from wherever it rests (the planner's move_to_joints)."""
        goal = self.goal_type('joints')(
            joint_names=list(joint_names), positions=[float(value) for value in positions],
            duration_scale=duration_scale, preempt=preempt)
        rounded = [round(float(value), 6) for value in positions]
        self.send_goal('joints', goal, f'move to joints {rounded}')

    def move_to_pose(self, position: Sequence[float], pitch: float | None = None, *,
                     duration_scale: float = 1.0, preempt: bool = False) -> None:
        """Send the tool point to position (m, arm_base) at pitch (rad; None: the reachable
        pitch nearest to the current wrist) (the planner's move_to_pose)."""
        goal = self.goal_type('pose')(duration_scale=duration_scale, preempt=preempt,
                                      free_pitch=pitch is None,
                                      pitch=0.0 if pitch is None else float(pitch))
        goal.position.x, goal.position.y, goal.position.z = (float(value) for value in position)
        self.send_goal('pose', goal, f'move the tool to {list(position)} m, pitch '
                                     f'{"free" if pitch is None else pitch}')

    def run_mission(self, name: str, *, duration_scale: float = 1.0,
                    site: Sequence[float] | None = None) -> None:
        """Run a described mission (the planner's run_mission); site: (x, y) m of the
        sample's ground site (None: the described one)."""
        goal = self.goal_type('mission')(mission=name, duration_scale=duration_scale,
                                         site=[] if site is None else list(site))
        self.send_goal('mission', goal, f'mission {name!r}'
                       + ('' if site is None else f' at site {list(site)} m'))

    def follow_trajectory(self, trajectory: TrajectoryFile, *, start_ns: int = 0) -> None:
        """Send a FollowJointTrajectory goal to the controller (joint_trajectory_controller's
        contract); start_ns: its header stamp (0: start now)."""
        goal = self.goal_type('follow')()
        message = goal.trajectory
        message.joint_names = list(trajectory.joint_names)
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(start_ns, NANOSECONDS)
        message.points = [_point(trajectory, index) for index in range(trajectory.times.size)]
        goal.path_tolerance = _tolerances(trajectory.path_tolerance)
        goal.goal_tolerance = _tolerances(trajectory.goal_tolerance)
        sec, nanosec = divmod(round(trajectory.goal_time_tolerance * NANOSECONDS), NANOSECONDS)
        goal.goal_time_tolerance.sec, goal.goal_time_tolerance.nanosec = sec, nanosec
        self.send_goal('follow', goal, f'follow a trajectory of {trajectory.times.size} '
                                       f'points, {trajectory.duration:g} s')

    def send_goal(self, kind: str, goal: Any, description: str) -> None:
        """Send goal (a Goal message of the kind's action); GoalRejected when refused.
        Lockstep: sent with the plant paused, which then runs as the kind is paced."""
        if not self._ready:
            self.wait_until_ready()
        client = self._client(kind)
        self._wait(client.server_is_ready, f'the {GOAL_KINDS[kind].action} action server')
        if self._paced:
            self._pause_plant()
        first = len(self.log.trajectories)
        future = client.send_goal_async(goal, feedback_callback=self._on_feedback)
        self._wait(future.done, f'the planner to answer the goal: {description}')
        handle = future.result()
        if not handle.accepted:
            raise GoalRejected(f'the planner refused the goal: {description}')
        task = _Task(kind=kind, description=description, goal=goal, goal_handle=handle,
                     result_future=handle.get_result_async(), first_trajectory=first,
                     sent_wall=time.monotonic())
        self._task = task
        self._publish_goal(kind, goal)
        self.say(f'{description}: accepted')
        if self._paced:
            self._start_paced(task)

    def _publish_goal(self, kind: str, goal: Any) -> None:
        from std_msgs.msg import String

        from kapvik_description.yaml_io import safe_dump

        document = {'kind': kind, 'action': GOAL_KINDS[kind].action, **_fields(goal)}
        self._goal_publisher.publish(String(data=safe_dump(document, sort_keys=False)))

    def _start_paced(self, task: _Task) -> None:
        """Lockstep: once the goal's first trajectory is out (the planner plans and checks
        every leg while the plant is paused), run to its end and the hold, or on."""
        if not GOAL_KINDS[task.kind].planner:
            end = self._goal_end(task)
        else:
            self._wait(lambda: len(self.log.trajectories) > task.first_trajectory
                       or task.result_future.done(), f'the trajectory of {task.description}')
            if len(self.log.trajectories) == task.first_trajectory:
                return     # ended before it moved (refused by the planner): stay paused
            # ... and in the controller: in a process of its own it may match the planner's
            # publisher later than this commander did, and would find the trajectory late
            if 'controller' in self.options.selected_roles():
                first_end = self.log.trajectories[task.first_trajectory][1]
                self._wait(lambda: self.log.follows(first_end) or task.result_future.done(),
                           f'the controller to follow the trajectory of {task.description}')
            if GOAL_KINDS[task.kind].runs_on:
                self.run_plant(0)
                return
            end = self.log.trajectories[-1][1]
        end += round(HOLD_AFTER_TRAJECTORY * NANOSECONDS)
        task.pause_at = end
        self.run_plant(end)

    def _goal_end(self, task: _Task) -> int:
        """A trajectory goal's end (ns): its stamp (zero: now, the paused tick) plus its
        last point's time."""
        trajectory = task.goal.trajectory
        stamp = trajectory.header.stamp.sec * NANOSECONDS + trajectory.header.stamp.nanosec
        last = trajectory.points[-1].time_from_start
        start = stamp if stamp else max(self.log.latest_true_ns, 0)
        return start + last.sec * NANOSECONDS + last.nanosec

    def _on_feedback(self, message: Any) -> None:
        if self._task is not None:
            self._task.feedback = message.feedback

    def feedback(self) -> Any:
        """The running task's latest feedback message (None before the first)."""
        return None if self._task is None else self._task.feedback

    def is_task_complete(self) -> bool:
        """Spin the graph a little; True once the running task's result has arrived."""
        task = self._task
        if task is None:
            return True
        self.executor.spin_once(timeout_sec=0.05)
        self._check_processes()
        done = bool(task.result_future.done())
        if self._paced and task.pause_at is not None and not done \
                and self.log.reached(task.pause_at):
            task.pause_at = None     # paused at the planned end, not yet settled: run on
            self.run_plant(0)
        self._report(task)
        return done

    def _report(self, task: _Task) -> None:
        feedback = task.feedback
        if feedback is None:
            return
        if not hasattr(feedback, 'progress') and not hasattr(feedback, 'leg_index'):
            return     # a trajectory's feedback: desired, actual, error
        if hasattr(feedback, 'leg_index'):
            if feedback.leg_index != task.reported:
                task.reported = feedback.leg_index
                self.say(f'{task.description}: leg {feedback.leg_index + 1}/'
                         f'{feedback.leg_count} {feedback.leg_name}')
        elif feedback.progress - task.reported >= 0.1:
            task.reported = math.floor(feedback.progress * 10) / 10
            self.say(f'{task.description}: {feedback.progress * 100:3.0f} % '
                     f'({feedback.elapsed.sec} s of sim time)')

    def wait_for_result(self, timeout: float = 900.0) -> TaskResult:
        """Spin until the running task ends; its result."""
        deadline = time.monotonic() + timeout
        while not self.is_task_complete():
            if time.monotonic() > deadline:
                task = self._task
                raise CommanderError(f'{task.description if task else "the task"} did not '
                                     f'finish within {timeout:.0f} s')
        return self.result()

    def result(self) -> TaskResult:
        """The result of the last task (CommanderError while it runs)."""
        task = self._task
        if task is None or not task.result_future.done():
            raise CommanderError('no finished task')
        response = task.result_future.result()
        result = response.result
        if hasattr(result, 'error_code'):   # FollowJointTrajectory: an error code and string
            success = result.error_code == result.SUCCESSFUL \
                and _status_name(response.status) == 'SUCCEEDED'
            message = result.error_string or _status_name(response.status)
        else:
            success, message = bool(result.success), str(result.message)
        return TaskResult(status=_status_name(response.status), success=success,
                          message=message, result=result)

    def settle(self) -> None:
        """After a result, hold the goal: lockstep, up to the paced pause; otherwise for
        SETTLE_HOLD_TICKS more ticks. Nothing when the plant never ran for the task."""
        task = self._task
        if task is not None and task.pause_at is not None:
            pause_at = task.pause_at
            self._wait(lambda: self.log.reached(pause_at), 'the arm to hold at the goal')
            return
        if self._paced and self._plant_paused():
            return
        ticks = self.log.ticks
        self._wait(lambda: self.log.ticks >= ticks + SETTLE_HOLD_TICKS,
                   'the arm to hold at the goal')

    def run(self, send: Callable[[], None], timeout: float = 900.0) -> TaskResult:
        """send() a goal (e.g. lambda: arm.move_to_configuration('navigation')), wait for
        its result, settle; the result."""
        send()
        result = self.wait_for_result(timeout)
        self.settle()
        return result

    def cancel_task(self) -> bool:
        """Cancel the running task (lockstep: with the plant paused); True if accepted.
        The task then ends CANCELED once the arm has come to rest."""
        task = self._task
        if task is None or task.result_future.done():
            return False
        resume = self._paced and not self._plant_paused()
        if resume:
            self._pause_plant()
        future = task.goal_handle.cancel_goal_async()
        self._wait(future.done, f'the planner to answer the cancel of {task.description}')
        if resume:
            self.run_plant(task.pause_at or 0)
        return bool(future.result().goals_canceling)

    # -- what the run did -------------------------------------------------------------------
    @property
    def wall_time(self) -> float:
        """Wall s since the graph started."""
        return time.monotonic() - self._started_wall

    def task_wall_time(self) -> float:
        """Wall s since the last task was sent."""
        return 0.0 if self._task is None else time.monotonic() - self._task.sent_wall

    def tracking_metrics(self, goal: Sequence[float]) -> RunMetrics:
        """Tracking over every complete tick so far, against goal (rad per joint)."""
        try:
            return self.log.metrics(goal, self.task_wall_time())
        except ValueError as error:
            raise CommanderError(str(error)) from None

    @property
    def first_trajectory(self) -> int:
        """Index in log.trajectories of the last task's first trajectory."""
        return 0 if self._task is None else self._task.first_trajectory
