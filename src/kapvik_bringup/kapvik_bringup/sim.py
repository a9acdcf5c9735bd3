"""The simulation runner behind `kapvik sim`: start the graph, drive a scenario, measure.

The graph is the real one: description, plant, encoder, controller, planner and
(optionally) recorder nodes, either all in this process on one EventsExecutor or each as
its own process started from its installed executable (what `ros2 run` would start).
The runner's own node drives the planner's `move_to_configuration` action, exactly as a
user would, and collects the true state and the controller's reference per tick.

Public pieces for tests and tools that build graphs of their own: NODES, node_parameters,
node_command (a node as its own process), start_clock and run_plant (the lockstep plant's
clock), SimOptions, run_scenario.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass
import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np

from kapvik_bringup.loop_timing import LoopTiming, loop_timing
from kapvik_bringup.tracking_metrics import RunMetrics, tracking_metrics
from kapvik_common.node_main import destroy_waitables
from kapvik_common.stamps import NANOSECONDS, nanoseconds, time_msg
from kapvik_description import RobotDescription, Route
from kapvik_dynamics.mismatch import ModelMismatch

# (package, executable, module with the node class, class name)
NODES = {
    'description': ('kapvik_description', 'description_node',
                    'kapvik_description.description_node', 'DescriptionNode'),
    'plant': ('kapvik_dynamics', 'plant_node', 'kapvik_dynamics.plant_node', 'PlantNode'),
    'encoder': ('kapvik_encoder_sim', 'encoder_node', 'kapvik_encoder_sim.encoder_node',
                'EncoderNode'),
    'controller': ('kapvik_controller', 'controller_node', 'kapvik_controller.controller_node',
                   'ControllerNode'),
    'planner': ('kapvik_planner', 'planner_node', 'kapvik_planner.planner_node', 'PlannerNode'),
    'recorder': ('kapvik_recording', 'recorder_node', 'kapvik_recording.recorder_node',
                 'RecorderNode'),
    'foxglove_bridge': ('kapvik_foxglove_bridge', 'foxglove_bridge',
                        'kapvik_foxglove_bridge.bridge_node', 'FoxgloveBridgeNode'),
}
MODES = ('lockstep', 'realtime')
# Reference bags leave out what can be derived (/tf, /clock) or is only diagnostic.
LEAN_BAG_EXCLUDE = ('/parameter_events', '/rosout', '/clock')
SETTLE_HOLD_TICKS = 300     # control ticks (3 s) of holding after the goal is reached
LOCKSTEP_START_DELAY = 2.0   # s of simulated time between planning and the trajectory start
# Lockstep runs are reproducible because the runner acts at fixed simulated times: the
# plant pauses at GOAL_TIME (half a second of readings at rest for the planner), the goal
# is sent and accepted while it is paused, and the run ends HOLD_AFTER_TRAJECTORY after
# the planned trajectory ends (the planner reports the goal reached about 1 s after the
# end; the hold assist breaks a joint out of stiction within about 2 s, so the final
# error is that of an arm at rest, not one still settling).
GOAL_TIME_NS = 500_000_000
HOLD_AFTER_TRAJECTORY = 4.0  # s
# Topics the recorder must be connected to before the first tick, so the bag has them all.
# The run's parameters, latched: in every bag it records (the recorder has no metadata
# input of its own, so they travel as a message).
RUN_PARAMETERS_TOPIC = '/sim/run_parameters'
RECORDED_LOOP_TOPICS = ('/plant/joint_states', '/joint_states', '/effort_command',
                        '/controller/state', '/plant/status')


class SimError(RuntimeError):
    """The run could not complete: a node is missing, the goal was rejected or timed out."""


@dataclass(frozen=True)
class SimOptions:
    seed: int = 1
    mode: str = 'lockstep'
    processes: bool = False              # one process per node instead of one in total
    intra_process: bool = True           # one process: loop messages skip DDS (the bus)
    bag: pathlib.Path | None = None      # record the run to this MCAP bag
    mass_scale: float = 1.0              # plant vs the controller's model (robustness runs)
    friction_scale: float = 1.0
    mismatch: ModelMismatch | None = None   # per-joint plant factors (None: as described)
    kp: float | None = None                 # controller gains (None: the description's)
    kv: float | None = None
    encoder_noise_deg: float | None = None  # sigma of one reading (None: the description's)
    # kg of the described sample at another fill: a scenario carries it in the scoop from
    # the start, a mission's attach puts it there (None: a scenario runs empty, a mission
    # attaches the described mass)
    sample_mass: float | None = None
    mission: bool = False                # a mission's graph (kapvik_bringup.mission)
    lean_bag: bool = False               # leave derivable topics out of the bag (reference bags)
    # realtime: SCHED_FIFO priority of the loop nodes (plant, encoder, controller) and of
    # the runner that times them (kapvik_common.realtime); 0: the default scheduler
    realtime_priority: int = 0
    # ROS 2 params files for the nodes (`/**` or node-name keys); the run's own parameters
    # (mode, seed, start configuration, the flags given) win over them.
    params_files: tuple[pathlib.Path, ...] = ()
    foxglove_port: int | None = None     # serve the graph to Foxglove on this port (0: any)
    # the plant's /plant/power and /arm/base_wrench every period: about 0.15 ms of a
    # lockstep tick (11.3x -> 9.8x real time for stowage_to_navigation), so on for missions
    # and on request (--loads), off for the report scenarios
    publish_loads: bool = False
    timeout: float = 900.0               # wall s for one scenario
    progress: Callable[[str], None] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')


@dataclass(frozen=True)
class ScenarioResult:
    scenario: str
    success: bool
    message: str
    metrics: RunMetrics
    bag: pathlib.Path | None
    loop: LoopTiming | None = None      # realtime: the loop's timing as the runner saw it

    def as_dict(self) -> dict[str, object]:
        return {'scenario': self.scenario, 'success': self.success, 'message': self.message,
                **self.metrics.as_dict(), 'bag': None if self.bag is None else str(self.bag),
                **({} if self.loop is None else {'loop': self.loop.as_dict()})}


def node_parameters(role: str, scenario: Route, options: SimOptions) -> dict[str, Any]:
    """The parameters each node gets for a run; the plant owns the clock in lockstep."""
    lockstep = options.mode == 'lockstep'
    # The plant owns the clock; the description node never reads one, nor does the
    # Foxglove bridge (it takes the messages' stamps; a /clock reader outside the bus would
    # send the lockstep /clock over DDS).
    parameters: dict[str, Any] = {
        'use_sim_time': lockstep and role not in ('plant', 'description', 'foxglove_bridge')}
    if role == 'plant':
        parameters.update(mode=options.mode, initial_configuration=scenario.start,
                          start_on_request=lockstep,
                          mass_scale=options.mass_scale, friction_scale=options.friction_scale,
                          publish_loads=options.publish_loads)
        if options.sample_mass is not None and not options.mission:
            parameters.update(payload_mass=options.sample_mass)
        if options.mismatch is not None:
            parameters.update(options.mismatch.parameters())
    elif role == 'encoder':
        parameters.update(mode=options.mode, seed=options.seed)
        if options.encoder_noise_deg is not None:
            parameters.update(noise_stddev_deg=options.encoder_noise_deg)
    elif role == 'controller':
        parameters.update(mode=options.mode)
        parameters.update({name: value for name, value in (('kp', options.kp),
                                                           ('kv', options.kv))
                           if value is not None})
    elif role == 'planner':
        if lockstep:
            # The trajectory must reach the controller before it starts, or the reference
            # jumps; simulated time runs at tens of times real time, so the lead is generous
            # in simulated seconds (and keeps lockstep runs reproducible).
            parameters.update(start_delay=LOCKSTEP_START_DELAY)
        if options.sample_mass is not None and options.mission:
            parameters.update(sample_mass=options.sample_mass)
    elif role == 'recorder':
        parameters.update(output=str(options.bag))
        if options.lean_bag:
            parameters.update(derive_tf=False, exclude=list(LEAN_BAG_EXCLUDE))
    elif role == 'foxglove_bridge':
        parameters.update(port=options.foxglove_port)
    if role in ('plant', 'encoder', 'controller') and not lockstep \
            and options.realtime_priority > 0:
        parameters.update(realtime_priority=options.realtime_priority)
    return parameters


def run_parameters(robot: RobotDescription, options: SimOptions) -> dict[str, Any]:
    """What a run was made with (`kapvik sim --json`, the bag's /sim/run_parameters):
    the described values where the options leave them."""
    mismatch = options.mismatch or ModelMismatch.nominal(robot.dof)
    return {'mode': options.mode, 'seed': options.seed, 'mass_scale': options.mass_scale,
            'friction_scale': options.friction_scale,
            'kp': robot.control.kp if options.kp is None else options.kp,
            'kv': robot.control.kv if options.kv is None else options.kv,
            'encoder_noise_deg': math.degrees(robot.encoder_noise_stddev)
            if options.encoder_noise_deg is None else options.encoder_noise_deg,
            'sample_mass': sample_mass(robot, options),
            'mismatch': mismatch.as_dict(robot.joint_names)}


def sample_mass(robot: RobotDescription, options: SimOptions) -> float:
    """kg of sample a run carries: from the start (a scenario) or once scooped (a mission)."""
    if options.sample_mass is not None:
        return options.sample_mass
    if options.mission and robot.sample is not None:
        return robot.sample.mass
    return 0.0


def roles(options: SimOptions) -> list[str]:
    selected = ['description', 'plant', 'encoder', 'controller', 'planner']
    if options.bag is not None:
        selected.append('recorder')
    if options.foxglove_port is not None:
        selected.append('foxglove_bridge')
    return selected


class _Supervisor:
    """The runner's node: drives the action, keeps one row per control tick."""

    def __init__(self, node: Any, robot: RobotDescription) -> None:
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from kapvik_common.intra_process import create_subscription
        from kapvik_common.qos import LATCHED_QOS
        from kapvik_interfaces.action import MoveToConfiguration
        from kapvik_interfaces.msg import ControllerState, PlannerStatus, PlantStatus

        self.node = node
        self.robot = robot
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.true_by_stamp: dict[int, tuple[list[float], list[float]]] = {}
        self.reference_by_stamp: dict[int, list[float]] = {}
        self.saturated_by_stamp: dict[int, list[bool]] = {}
        self.loop_subscriptions = (
            create_subscription(node, JointState, 'plant/joint_states', self.on_true_state, qos),
            create_subscription(node, ControllerState, 'controller/state', self.on_controller,
                                qos),
            create_subscription(node, PlantStatus, 'plant/status', self.on_status, qos))
        # the loop's timing: when each reading and each command reached the runner
        self.reading_receipts: dict[int, int] = {}
        self.command_receipts: list[tuple[int, int]] = []
        self.braking: list[bool] = []
        create_subscription(node, JointState, 'joint_states', self.on_reading, qos)
        create_subscription(node, JointState, 'effort_command', self.on_command, qos)
        self.trajectory_end_ns: int | None = None
        self.latest_ns = -1              # the newest true state's stamp
        self.latest_reference_ns = -1    # the newest controller state's stamp
        node.create_subscription(JointTrajectory, 'planned_trajectory', self.on_trajectory,
                                 LATCHED_QOS)
        self.planner_status: Any = None
        node.create_subscription(PlannerStatus, 'planner/status', self.on_planner_status,
                                 LATCHED_QOS)
        self.action_client = ActionClient(node, MoveToConfiguration, 'move_to_configuration')
        self.goal_type = MoveToConfiguration.Goal
        self.last_feedback: Any = None

    @staticmethod
    def _stamp(msg: Any) -> int:
        return nanoseconds(msg.header.stamp)

    def on_true_state(self, msg: Any) -> None:
        stamp = self._stamp(msg)
        self.true_by_stamp[stamp] = (list(msg.position), list(msg.effort))
        self.latest_ns = max(self.latest_ns, stamp)

    def on_controller(self, msg: Any) -> None:
        stamp = self._stamp(msg)
        self.reference_by_stamp[stamp] = list(msg.reference_position)
        self.latest_reference_ns = max(self.latest_reference_ns, stamp)

    def on_status(self, msg: Any) -> None:
        self.saturated_by_stamp[self._stamp(msg)] = list(msg.saturated)
        self.braking.append(bool(msg.braking))

    def on_reading(self, msg: Any) -> None:
        self.reading_receipts[self._stamp(msg)] = time.monotonic_ns()

    def on_command(self, msg: Any) -> None:
        self.command_receipts.append((self._stamp(msg), time.monotonic_ns()))

    def loop_timing(self) -> LoopTiming | None:
        if len(self.command_receipts) < 2:
            return None
        period_ns = round(NANOSECONDS / self.robot.control.rate)
        return loop_timing(self.command_receipts, self.reading_receipts, self.braking,
                           period_ns, list(self.true_by_stamp))

    def on_planner_status(self, msg: Any) -> None:
        self.planner_status = msg

    def ready_at(self, configuration: str) -> bool:
        """Realtime: the loop has run half a second and the planner has seen the arm at rest
        at configuration (a goal sent before it has readings is refused)."""
        status = self.planner_status
        return len(self.true_by_stamp) >= 50 and status is not None \
            and status.current_configuration == configuration

    def on_trajectory(self, msg: Any) -> None:
        if msg.points:
            self.trajectory_end_ns = (nanoseconds(msg.header.stamp)
                                      + nanoseconds(msg.points[-1].time_from_start))

    def connected(self) -> bool:
        """Each loop topic it listens to has a publisher matched: no tick will be missed
        (the lockstep plant pauses after a few ticks, so a late match would miss them)."""
        return all(subscription.get_publisher_count() > 0
                   for subscription in self.loop_subscriptions)

    def reached(self, stamp_ns: int) -> bool:
        """The true state and the controller's state of the tick stamped stamp_ns (or of a
        later one) have both arrived: that tick is complete in the metrics."""
        return min(self.latest_ns, self.latest_reference_ns) >= stamp_ns

    def on_feedback(self, feedback_msg: Any) -> None:
        self.last_feedback = feedback_msg.feedback

    def metrics(self, goal: Sequence[float], wall_duration: float) -> RunMetrics:
        stamps = sorted(set(self.true_by_stamp) & set(self.reference_by_stamp))
        if not stamps:
            raise SimError('no control tick was recorded: is the controller running?')
        dof = self.robot.dof
        saturated = [self.saturated_by_stamp.get(stamp, [False] * dof) for stamp in stamps]
        return tracking_metrics(
            self.robot.joint_names, np.array(stamps) / NANOSECONDS,
            np.array([self.reference_by_stamp[stamp] for stamp in stamps]),
            np.array([self.true_by_stamp[stamp][0] for stamp in stamps]),
            np.array([self.true_by_stamp[stamp][1] for stamp in stamps]),
            np.array(saturated), goal, wall_duration=wall_duration)


def _spin_until(executor: Any, condition: Callable[[], bool], timeout: float,
                what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise SimError(f'timed out after {timeout:.0f} s waiting for {what}')
        executor.spin_once(timeout_sec=0.05)


def _recorder_connected(runner: Any) -> bool:
    """The recorder (in this process or another) subscribes to every loop topic."""
    return all(any(info.node_name == 'recorder_node'
                   for info in runner.get_subscriptions_info_by_topic(topic))
               for topic in RECORDED_LOOP_TOPICS + (RUN_PARAMETERS_TOPIC,))


def _publish_run_parameters(runner: Any, parameters: dict[str, Any]) -> None:
    """The run's parameters (model mismatch, gains, seed) as YAML on a latched topic, so
    that the bag holds what the run was made with."""
    from std_msgs.msg import String
    import yaml

    from kapvik_common.qos import LATCHED_QOS

    publisher = runner.create_publisher(String, RUN_PARAMETERS_TOPIC, LATCHED_QOS)
    publisher.publish(String(data=yaml.safe_dump(parameters, sort_keys=False)))


def start_clock(executor: Any, runner: Any) -> None:
    """Ask the lockstep plant (started with start_on_request) to start its clock, through
    runner (any node on executor); the plant then waits for the encoder and controller."""
    run_plant(executor, runner, 0)


def run_plant(executor: Any, runner: Any, pause_at_ns: int) -> None:
    """Start or resume the lockstep plant through /plant/run, spinning executor until it
    answers; it pauses at pause_at_ns of simulated time (0: never). SimError on a timeout."""
    from kapvik_interfaces.srv import RunSimulation

    client = runner.create_client(RunSimulation, 'plant/run')
    _spin_until(executor, client.service_is_ready, 60.0, 'the plant')
    future = client.call_async(RunSimulation.Request(pause_at=time_msg(pause_at_ns)))
    _spin_until(executor, future.done, 30.0, 'the plant to answer /plant/run')
    runner.destroy_client(client)


def node_command(role: str, parameters: dict[str, Any],
                 params_files: Sequence[pathlib.Path] = ()) -> list[str]:
    """The command line `ros2 run <pkg> <exe> --ros-args -p ...` would execute for the node
    of role (a key of NODES) with parameters: its installed executable, else `python -m`.
    The params files' values for the node come first as `-p`s of their own, resolved here
    as for a node in this process (node_overrides): a `--params-file` would not let
    parameters win, since rcl applies a file's `/**` after a node entry that came first."""
    from kapvik_common.parameters import format_value, params_file_values

    package, executable, module, _ = NODES[role]
    installed = pathlib.Path(sys.prefix) / 'lib' / package / executable
    command = [str(installed)] if installed.is_file() else [sys.executable, '-m', module]
    command.append('--ros-args')
    values = params_file_values(params_files, executable) | parameters   # executable = node
    for name, value in values.items():
        command += ['-p', f'{name}:={format_value(value)}']
    return command


def node_overrides(role: str, parameters: dict[str, Any],
                   params_files: Sequence[pathlib.Path] = ()) -> list[Any]:
    """node_command's parameters as parameter_overrides, for a node in this process: the
    params files' values for the node (its executable is its name), then parameters."""
    from rclpy.parameter import Parameter

    from kapvik_common.parameters import params_file_overrides

    overrides = params_file_overrides(params_files, NODES[role][1])
    return overrides + [Parameter(name, value=value) for name, value in parameters.items()]


def run_scenario(robot: RobotDescription, scenario: Route, options: SimOptions
                 ) -> ScenarioResult:
    """Run one scenario from its start configuration to its goal; metrics of the run."""
    def drive(executor: Any, supervisor: Any, say: Callable[[str], None]) -> Any:
        say(f'{scenario.name}: waiting for the graph')
        _spin_until(executor, supervisor.action_client.server_is_ready, 60.0,
                    'the planner action server')
        if options.mode == 'lockstep':
            run_plant(executor, supervisor.node, GOAL_TIME_NS)
        goal_sent_wall = time.monotonic()
        result = _drive(executor, supervisor, scenario, options, say)
        metrics = supervisor.metrics(robot.configuration(scenario.goal).positions,
                                     time.monotonic() - goal_sent_wall)
        return ScenarioResult(scenario=scenario.name, success=bool(result.success),
                              message=result.message, metrics=metrics, bag=options.bag,
                              loop=None if options.mode == 'lockstep'
                              else supervisor.loop_timing())

    return run_graph(robot, scenario, options, drive)[1]


def run_graph(robot: RobotDescription, scenario: Route, options: SimOptions,
              drive: Callable[[Any, Any, Callable[[str], None]], Any],
              supervisor_class: type[_Supervisor] = _Supervisor) -> tuple[Any, Any]:
    """Start the graph with the plant at the scenario's start, wait for it to connect,
    then drive(executor, supervisor, say) (the lockstep plant not yet started: drive runs
    it); (supervisor, what drive returned), the graph torn down."""
    import importlib

    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from kapvik_common.intra_process import IntraProcessBus

    say = options.progress or (lambda text: None)
    context = Context()
    rclpy.init(context=context)
    processes: list[subprocess.Popen[bytes]] = []
    nodes: list[Any] = []
    executor = EventsExecutor(context=context)
    if options.intra_process and not options.processes:
        IntraProcessBus(context)
    if options.mode == 'realtime':
        # no collector pauses in the runner that times the loop (and in one process is it)
        from kapvik_common.realtime import HEAP
        HEAP.start()
    try:
        for role in roles(options):
            parameters = node_parameters(role, scenario, options)
            if options.processes:
                processes.append(subprocess.Popen(
                    node_command(role, parameters, options.params_files),
                    stdin=subprocess.DEVNULL))
                continue
            _, _, module, class_name = NODES[role]
            node_class = getattr(importlib.import_module(module), class_name)
            overrides = node_overrides(role, parameters, options.params_files)
            nodes.append(node_class(context=context, parameter_overrides=overrides))
        runner = rclpy.create_node('kapvik_sim_runner', context=context)
        if options.mode == 'realtime' and options.realtime_priority > 0:
            # the runner times the loop, one priority below it: an observer must not hold
            # up the loop (in one process it is the loop: the same priority)
            from kapvik_common.realtime import RealtimeSettings, apply_realtime

            settings = RealtimeSettings(options.realtime_priority if not options.processes
                                        else max(options.realtime_priority - 1, 1))
            for warning in apply_realtime(settings).warnings:
                print(f'kapvik sim: {warning}', file=sys.stderr)
        nodes.append(runner)
        for node in nodes:
            executor.add_node(node)
        supervisor = supervisor_class(runner, robot)
        if options.bag is not None:
            _publish_run_parameters(runner, run_parameters(robot, options))
            _spin_until(executor, lambda: _recorder_connected(runner), 60.0,
                        'the recorder to subscribe to the control loop')
        if options.mode == 'lockstep':
            _spin_until(executor, supervisor.connected, 60.0,
                        'the plant and the controller to connect to the runner')
        return supervisor, drive(executor, supervisor, say)
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
        for node in nodes:
            if type(node).__name__ == 'RecorderNode':
                from kapvik_recording.recorder_node import drain
                drain(executor, node)
        # An EventsExecutor keeps the nodes it spun alive underneath until it is shut down,
        # destroyed or not: they would stay in the DDS graph and serve their latched
        # messages (the old trajectory) to the next scenario's nodes.
        executor.shutdown()
        for node in nodes:
            destroy_waitables(node)   # the runner's action client
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        if options.mode == 'realtime':
            HEAP.stop()


def _drive(executor: Any, supervisor: _Supervisor, scenario: Route, options: SimOptions,
           say: Callable[[str], None]) -> Any:
    """Send the goal for the scenario and spin until its result arrives."""
    goal = supervisor.goal_type(configuration=scenario.goal)
    lockstep = options.mode == 'lockstep'
    # The planner starts a motion only from rest at a known pose: give it half a second of
    # readings before asking (lockstep: the plant pauses there until the goal is accepted).
    _spin_until(executor, (lambda: supervisor.reached(GOAL_TIME_NS)) if lockstep
                else (lambda: supervisor.ready_at(scenario.start)), 60.0,
                'the first control ticks' if lockstep
                else f'the planner to see the arm at rest at {scenario.start!r}')
    future = supervisor.action_client.send_goal_async(goal,
                                                      feedback_callback=supervisor.on_feedback)
    _spin_until(executor, future.done, 30.0, 'the planner to answer the goal')
    goal_handle = future.result()
    if not goal_handle.accepted:
        raise SimError(f'the planner refused the goal {scenario.goal!r}')
    say(f'{scenario.name}: moving to {scenario.goal!r}')
    result_future = goal_handle.get_result_async()
    end_ns = None
    if lockstep:
        _spin_until(executor, lambda: supervisor.trajectory_end_ns is not None, 30.0,
                    'the planned trajectory')
        trajectory_end_ns = supervisor.trajectory_end_ns
        assert trajectory_end_ns is not None   # waited for above
        end_ns = trajectory_end_ns + round(HOLD_AFTER_TRAJECTORY * NANOSECONDS)
        run_plant(executor, supervisor.node, end_ns)
    last_report = -1.0
    deadline = time.monotonic() + options.timeout
    while not result_future.done():
        if time.monotonic() > deadline:
            raise SimError(f'{scenario.name} did not finish within {options.timeout:.0f} s')
        executor.spin_once(timeout_sec=0.05)
        feedback = supervisor.last_feedback
        if feedback is not None and feedback.progress - last_report >= 0.1:
            last_report = math.floor(feedback.progress * 10) / 10
            say(f'{scenario.name}: {feedback.progress * 100:3.0f} % '
                f'({feedback.elapsed.sec} s of sim time)')
        if end_ns is not None and supervisor.reached(end_ns) and not result_future.done():
            # paused at the planned end, not yet settled: run on, as in realtime
            run_plant(executor, supervisor.node, 0)
            end_ns = None
    if end_ns is not None:   # the usual lockstep end: paused at the planned time
        _spin_until(executor, lambda: supervisor.reached(end_ns), 60.0,
                    'the arm to hold at the goal')
        return result_future.result().result
    # The result comes once the mean reading is within the planner's goal tolerance; hold
    # 3 s more.
    ticks_at_result = len(supervisor.true_by_stamp)
    _spin_until(executor, lambda: len(supervisor.true_by_stamp) >= ticks_at_result
                + SETTLE_HOLD_TICKS, 60.0, 'the arm to hold at the goal')
    return result_future.result().result


def default_bag_path(out_dir: pathlib.Path, scenario: str) -> pathlib.Path:
    return out_dir / 'bags' / scenario


def run_scenarios(robot: RobotDescription, names: Sequence[str], options: SimOptions,
                  out_dir: pathlib.Path | None = None) -> list[ScenarioResult]:
    """Each name a scenario, or a mission (kapvik_bringup.mission); in order."""
    results: list[ScenarioResult] = []
    for name in names:
        scenario_options = options
        if out_dir is not None and options.bag is None:
            bag = default_bag_path(out_dir, name)
            bag.parent.mkdir(parents=True, exist_ok=True)
            scenario_options = dataclasses.replace(options, bag=bag)
        if name in robot.mission_names:
            from kapvik_bringup.mission import run_mission

            results.append(run_mission(robot, robot.mission(name), scenario_options))
        else:
            results.append(run_scenario(robot, robot.scenario(name), scenario_options))
    return results


def isolate_ros_environment() -> None:
    """Discovery on this host only unless the caller configured otherwise."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
