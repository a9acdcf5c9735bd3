"""Fault tests (issue 8): the graph keeps working, and loses nothing, under faults and abuse.

- the controller is SIGKILLed mid-motion (realtime): the plant's watchdog brakes and holds
  the arm, the recorder keeps recording, a restarted controller holds the arm again
  (it refuses the latched trajectory already under way);
- encoder dropouts and bursts of lost readings (lockstep): time goes on, the controller
  predicts through them, flags them, and the arm keeps tracking (also when the very first
  reading is lost);
- a planner request flood (100 requests/s for 5 s) while a motion runs: every request is
  answered, none is accepted, the motion finishes unharmed;
- malformed messages on every input topic are rejected, counted, and survived.

The graphs are the real nodes, started by the commander (kapvik_bringup.commander) with
the parameters `kapvik sim` gives them, all on one EventsExecutor in this process, except
the killed controller, which is its own process started the way `kapvik sim --processes`
starts it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import contextlib
import dataclasses
import math
import pathlib
import time
from typing import Any

from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
import numpy as np
import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from kapvik_bringup.commander import ArmCommander, GraphOptions
from kapvik_bringup.graph import node_parameters
from kapvik_common.executors import end_nodes
from kapvik_common.joint_state_io import joint_state_msg
from kapvik_common.qos import SERVICE_QOS
from kapvik_controller.controller_node import ControllerNode
from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant_node import PlantNode
from kapvik_encoder_sim.encoder_node import EncoderNode
from kapvik_interfaces.action import MoveToConfiguration as MoveAction
from kapvik_interfaces.msg import ControllerState, PlannerStatus, PlantStatus
from kapvik_interfaces.srv import ListConfigurations, MoveToConfiguration
from kapvik_planner.planner_node import PlannerNode
from kapvik_recording.bag_reader import iter_decoded_messages
from ros_helpers import events_executor, spin_until, spin_until_future

NANOSECONDS = 1_000_000_000
PERIOD_NS = 10_000_000                # the 100 Hz control period
SIGMA_DEG = 0.025                     # encoder noise of one reading (report sec. 7.2)
PROBE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LOOP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


# -- graph plumbing ----------------------------------------------------------------------------

def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * NANOSECONDS + msg.header.stamp.nanosec


def time_msg(nanoseconds: int) -> TimeMsg:
    return TimeMsg(sec=nanoseconds // NANOSECONDS, nanosec=nanoseconds % NANOSECONDS)


@contextlib.contextmanager
def commanded_graph(robot: RobotDescription, context: Any, **options: Any
                    ) -> Iterator[ArmCommander]:
    """The graph `kapvik sim` runs, as the commander starts it on the test's context (the
    roles, overrides and processes the test asks for); ended with the block."""
    with ArmCommander(robot, GraphOptions(**options), context=context) as arm:
        yield arm


class Probe:
    """The test's own node: records what the graph publishes, with wall receive times."""

    def __init__(self, context: Any, *, sim_time: bool) -> None:
        self.node = rclpy.create_node('fault_probe', context=context, parameter_overrides=[
            Parameter('use_sim_time', value=sim_time)])
        self.true_states: list[tuple[float, int, np.ndarray]] = []   # wall, stamp, q
        self.statuses: list[tuple[float, PlantStatus]] = []
        self.controller_states: list[ControllerState] = []
        self.clock_ns: list[int] = []
        self.planner_status: PlannerStatus | None = None
        node = self.node
        node.create_subscription(JointState, 'plant/joint_states', self.on_true_state,
                                 PROBE_QOS)
        node.create_subscription(PlantStatus, 'plant/status', lambda msg: self.statuses.append(
            (time.monotonic(), msg)), PROBE_QOS)
        node.create_subscription(ControllerState, 'controller/state',
                                 self.controller_states.append, PROBE_QOS)
        node.create_subscription(Clock, 'clock', lambda msg: self.clock_ns.append(
            msg.clock.sec * NANOSECONDS + msg.clock.nanosec), PROBE_QOS)
        node.create_subscription(PlannerStatus, 'planner/status', self.on_planner_status,
                                 LATCHED_QOS)
        # the planner's deep service queue on this side too: a flood's responses arrive
        # in bursts
        self.move = node.create_client(MoveToConfiguration, 'move_to_configuration',
                                       qos_profile=SERVICE_QOS)

    def on_true_state(self, msg: JointState) -> None:
        self.true_states.append((time.monotonic(), stamp_ns(msg), np.array(msg.position)))

    def on_planner_status(self, msg: PlannerStatus) -> None:
        self.planner_status = msg

    def request(self, configuration: str, duration_scale: float = 1.0,
                preempt: bool = False) -> Any:
        return self.move.call_async(MoveToConfiguration.Request(
            configuration=configuration, duration_scale=duration_scale, preempt=preempt))

    def true_stamped_after(self, stamp: int) -> np.ndarray:
        """By stamp, not receive time: a state published just before an event can still
        be on its way when the event is seen."""
        return np.array([q for _, stamped, q in self.true_states if stamped > stamp])


def probe_on(arm: ArmCommander, *, sim_time: bool) -> Probe:
    """A probe spun with the graph, ended with it."""
    probe = Probe(arm.context, sim_time=sim_time)
    arm.add_node(probe.node)
    return probe


def wait_for_move(executor: EventsExecutor, probe: Probe, configuration: str) -> Any:
    """Ask the planner (once it has seen the arm at rest) to move; its accepted answer."""
    assert spin_until(executor, probe.move.service_is_ready, 30.0), 'no planner service'
    assert spin_until(executor, lambda: len(probe.true_states) >= 50, 30.0), 'no ticks'
    response = spin_until_future(executor, probe.request(configuration), 30.0)
    assert response.accepted, response.message
    return response


# -- 1. the controller killed mid-motion (realtime) --------------------------------------------

HOLD_TICKS = 100               # plant ticks the braked arm, then the held arm, is watched
RESUMED_HOLD_TOLERANCE_DEG = 0.05


@dataclasses.dataclass
class KilledController:
    """A realtime graph whose controller process was SIGKILLed mid-motion."""

    arm: ArmCommander
    probe: Probe
    killed_wall: float         # time.monotonic() right after the SIGKILL
    brake_latency: float       # s of wall time from the SIGKILL to the plant braking
    braked_wall: float         # time.monotonic() when the plant braked
    braked_at: np.ndarray      # rad, true positions then
    braked_stamp_ns: int       # the plant's clock then (what it stamps its messages with)


# s of wall time the plant must stay braked after the kill: longer than a command in flight
BRAKE_HELD = 0.5


@contextlib.contextmanager
def controller_killed_mid_motion(robot: RobotDescription, context: Any, tmp_path: pathlib.Path
                                 ) -> Iterator[KilledController]:
    """Plant, encoder, planner, recorder here; the controller its own process, killed after
    ~1 s of tracking the stowage -> navigation motion."""
    scenario = robot.scenario('stowage_to_navigation')
    options = GraphOptions(mode='realtime', start=scenario.start, bag=tmp_path / 'bag',
                           processes=frozenset({'controller'}))
    assert node_parameters('controller', options) == {'use_sim_time': False,
                                                      'mode': 'realtime'}
    with ArmCommander(robot, options, context=context, log_dir=tmp_path) as arm:
        probe = probe_on(arm, sim_time=False)
        plant = arm.nodes['plant']
        # The realtime plant starts braked; the first valid command releases it.
        assert arm.spin_until(lambda: not plant.braking, 60.0), arm.process_output('controller')
        wait_for_move(arm.executor, probe, scenario.goal)
        assert arm.spin_until(lambda: sum(
            state.tracking for state in probe.controller_states) >= 100, 30.0)
        assert not np.allclose(probe.true_states[-1][2],
                               robot.configuration(scenario.start).positions,
                               rtol=0.0, atol=1e-6), 'the arm has not moved'
        arm.stop_node('controller', kill=True)
        killed = time.monotonic()
        # The brake that lasts: a command the controller sent just before the SIGKILL may
        # still arrive after a watchdog brake (one run of a busy clean clone's CI braked on a
        # 54 ms stall 2 ms after the kill, then such a command released the brakes again).
        while True:
            assert spin_until(arm.executor, lambda: plant.braking, 30.0, step=0.001)
            braked_wall = time.monotonic()
            braked_at = plant.plant.positions.copy()
            braked_stamp_ns = plant.get_clock().now().nanoseconds
            if not spin_until(arm.executor, lambda: not plant.braking, BRAKE_HELD, step=0.001):
                break
        yield KilledController(arm, probe, killed, braked_wall - killed, braked_wall,
                               braked_at, braked_stamp_ns)


def test_killed_controller_brakes_the_arm_and_the_recorder_goes_on(robot, ros_context,
                                                                   tmp_path):
    with controller_killed_mid_motion(robot, ros_context, tmp_path) as killed:
        plant, recorder = killed.arm.nodes['plant'], killed.arm.nodes['recorder']
        probe = killed.probe

        def recorded() -> int:
            return recorder.writer.topics['/plant/joint_states'].message_count
        recorded_at_brake = recorded()

        def watched() -> bool:   # HOLD_TICKS true states stamped after the brake, recorded
            return len(probe.true_stamped_after(killed.braked_stamp_ns)) >= HOLD_TICKS \
                and recorded() - recorded_at_brake >= HOLD_TICKS \
                and any(stamp_ns(msg) > killed.braked_stamp_ns for _, msg in probe.statuses)
        assert killed.arm.spin_until(watched, 60.0)
        held = probe.true_stamped_after(killed.braked_stamp_ns)
        statuses = [msg for _, msg in probe.statuses if stamp_ns(msg) > killed.braked_stamp_ns]
        recorded_while_braked = recorded() - recorded_at_brake
        status_latency = min(received for received, msg in probe.statuses
                             if received >= killed.killed_wall and msg.braking) \
            - killed.killed_wall
        print(f'brake latency {killed.brake_latency * 1e3:.1f} ms, braking on /plant/status '
              f'after {status_latency * 1e3:.1f} ms (command_timeout '
              f'{plant.command_timeout * 1e3:g} ms); {len(held)} true states while braked, '
              f'{recorded_while_braked} recorded (latencies reported, not asserted: wall time)')
        # Every status stamped after the brake says braking, and the braked arm stays put.
        assert plant.braking and statuses and all(status.braking for status in statuses)
        np.testing.assert_array_equal(held, np.broadcast_to(killed.braked_at, held.shape))
        recorder.close()
        braking = [message.message.braking
                   for message in iter_decoded_messages(recorder.writer.mcap_path,
                                                        ['/plant/status'])]
        assert any(braking) and not all(braking)


def test_restarted_controller_holds_the_arm_where_it_braked(robot, ros_context, tmp_path):
    with controller_killed_mid_motion(robot, ros_context, tmp_path) as killed:
        arm, plant, probe = killed.arm, killed.arm.nodes['plant'], killed.probe
        arm.start_node('controller')
        assert arm.spin_until(lambda: not plant.braking, 60.0), arm.process_output('controller')
        released_ns = plant.get_clock().now().nanoseconds
        first_state = len(probe.controller_states)
        assert arm.spin_until(lambda: len(probe.controller_states)
                          >= first_state + HOLD_TICKS
                          and len(probe.true_stamped_after(released_ns)) >= HOLD_TICKS, 60.0)
        resumed = probe.true_stamped_after(released_ns)
        states = probe.controller_states[first_state:]
        drift_deg = np.degrees(np.abs(resumed - killed.braked_at).max(axis=0))
        tracking = sum(state.tracking for state in states)
        print(f'restarted controller: {len(resumed)} true states, drift from the braked pose '
              f'{np.round(drift_deg, 4).tolist()} deg, tracking in {tracking} of {len(states)} '
              'ticks')
        assert drift_deg.max() < RESUMED_HOLD_TOLERANCE_DEG
        assert tracking == 0


# -- 2. encoder dropouts and bursts of lost readings (lockstep) --------------------------------

DROPOUT_PROBABILITY = 0.2
BURST_EVERY = 100              # ticks: a burst of lost readings starts every simulated second
BURST_LENGTH = 10              # consecutive readings lost in a burst (0.1 s)
FIRST_BURST_TICK = 150         # after the controller's first reading and the planner's rest check
DROPOUT_RUN = 14.0             # s of simulated time: ~2 s of hold, ~10 s of motion
DROPOUT_ERROR_LIMIT_DEG = 3 * SIGMA_DEG   # |reference - true|: as without dropouts
ESTIMATE_ERROR_LIMIT_DEG = 0.2           # |estimate - true| through the gaps


class BurstRelay:
    """Between the encoder (remapped to encoder/joint_states) and /joint_states: passes the
    readings on, except bursts of BURST_LENGTH consecutive ones, which it sends as lost
    (names, no positions: what the encoder itself sends for a dropout in lockstep)."""

    def __init__(self, context: Any, robot: RobotDescription) -> None:
        self.node = rclpy.create_node('burst_relay', context=context)
        self.names = robot.joint_names
        self.lost: set[int] = set()          # stamps forwarded as lost readings
        self.burst: set[int] = set()         # of which in the bursts
        self.encoder_dropouts: set[int] = set()
        self.publisher = self.node.create_publisher(JointState, 'joint_states', LOOP_QOS)
        self.node.create_subscription(JointState, 'encoder/joint_states', self.on_reading,
                                      LOOP_QOS)

    def on_reading(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        tick = stamp // PERIOD_NS
        if not msg.position:
            self.encoder_dropouts.add(stamp)
        if tick >= FIRST_BURST_TICK and (tick - FIRST_BURST_TICK) % BURST_EVERY < BURST_LENGTH:
            self.burst.add(stamp)
            msg = joint_state_msg(self.names, msg.header.stamp)
        if not msg.position:
            self.lost.add(stamp)
        self.publisher.publish(msg)


def test_dropouts_and_bursts_are_predicted_through_and_flagged(robot, ros_context):
    scenario = robot.scenario('stowage_to_navigation')
    relay = BurstRelay(ros_context, robot)
    with commanded_graph(robot, ros_context, seed=1, start=scenario.start,
                         roles=('plant', 'encoder', 'controller', 'planner'),
                         node_overrides={'encoder': {'dropout_probability': DROPOUT_PROBABILITY}},
                         node_arguments={'encoder': ['-r', 'joint_states:=encoder/joint_states']}
                         ) as arm:
        arm.add_node(relay.node)
        probe = probe_on(arm, sim_time=True)
        executor, nodes = arm.executor, arm.nodes
        arm.run_plant()
        wait_for_move(executor, probe, scenario.goal)
        end_ns = round(DROPOUT_RUN * NANOSECONDS)
        assert spin_until(executor, lambda: bool(probe.clock_ns)
                          and probe.clock_ns[-1] >= end_ns, 60.0), \
            f'time stopped at {probe.clock_ns[-1:]} ns'
        encoder, controller = nodes['encoder'], nodes['controller']
        readings = encoder.readings_published + encoder.dropouts

    ticks = len(probe.clock_ns)
    states = {stamp_ns(state): state for state in probe.controller_states}
    true = {stamp: q for _, stamp, q in probe.true_states}
    stale = {stamp for stamp, state in states.items() if state.measurement_stale}
    stamps = sorted(set(states) & set(true))
    error = np.array([np.array(states[stamp].reference_position) - true[stamp]
                      for stamp in stamps])
    estimate_error = np.array([np.array(states[stamp].estimated_position) - true[stamp]
                               for stamp in stamps])
    in_bursts = np.array([stamp in relay.burst for stamp in stamps])
    tracking = np.array([states[stamp].tracking for stamp in stamps])
    dropout_fraction = len(relay.encoder_dropouts) / readings
    max_error_deg = np.degrees(np.abs(error).max())
    print(f'{ticks} ticks, {len(stale)} stale ({len(stale) / len(states):.3f}): encoder '
          f'dropouts {dropout_fraction:.3f} of {readings}, {len(relay.burst)} in bursts; '
          f'{tracking.sum()} ticks tracking; max |reference - true| {max_error_deg:.4f} deg '
          f'(in bursts {np.degrees(np.abs(error[in_bursts]).max()):.4f}), max |estimate - '
          f'true| {np.degrees(np.abs(estimate_error).max()):.4f} deg')
    # Time went on through every lost reading: one /clock, reading and command per tick.
    assert np.all(np.diff(probe.clock_ns) == PERIOD_NS)
    assert controller.commands_published >= ticks - 1
    assert controller.rejected_readings == 0
    assert readings >= ticks - 1
    # Exactly the lost readings are flagged stale.
    assert stale == relay.lost
    assert len(relay.burst) >= BURST_LENGTH * (ticks - FIRST_BURST_TICK) // BURST_EVERY - 1
    assert dropout_fraction == pytest.approx(DROPOUT_PROBABILITY, abs=0.04)
    # The motion was under way, and the arm tracked it through the gaps.
    assert tracking.sum() >= 5 * 100
    assert max_error_deg < DROPOUT_ERROR_LIMIT_DEG
    assert np.degrees(np.abs(estimate_error).max()) < ESTIMATE_ERROR_LIMIT_DEG


def test_lockstep_survives_losing_the_very_first_reading(robot, ros_context):
    # With seed 3 the encoder's first reading at a 20 % dropout rate is lost.
    with commanded_graph(robot, ros_context, seed=3, roles=('plant', 'encoder', 'controller'),
                         node_overrides={'encoder': {'dropout_probability': DROPOUT_PROBABILITY}}
                         ) as arm:
        probe = probe_on(arm, sim_time=True)
        arm.run_plant()
        assert arm.spin_until(lambda: len(probe.clock_ns) > 100, 60.0), (
            f'time stopped at {probe.clock_ns[-1:]} ns; controller rejected '
            f'{arm.nodes["controller"].rejected_readings} readings')


# -- 3. a planner request flood while a motion runs (lockstep) ---------------------------------

FLOOD_RATE = 100.0             # requests per wall second
FLOOD_DURATION = 5.0           # wall s
FINAL_ERROR_LIMIT_DEG = 0.01


@dataclasses.dataclass(frozen=True)
class FloodRequest:
    kind: str
    configuration: str
    duration_scale: float
    preempt: bool
    answers: tuple[str, ...]   # what the rejection must say (one of)


def flood_requests(scenario: Any, other: str, moving: bool) -> list[FloodRequest]:
    """One round of the mix; `other` is a valid goal, asked only while the motion runs."""
    goal = scenario.goal
    return [
        FloodRequest('busy', other if moving else goal, 1.0, False,
                     ('busy',) if moving else ('busy', 'already at')),
        FloodRequest('unknown', 'nowhere', 1.0, False, ('unknown configuration',)),
        FloodRequest('empty', '', 1.0, False, ('empty configuration name',)),
        FloodRequest('nan', other, math.nan, False, ('duration_scale must be',)),
        FloodRequest('inf_preempt', other, math.inf, True, ('duration_scale must be',)),
        FloodRequest('negative', other, -1.0, False, ('duration_scale must be',)),
        FloodRequest('same_goal_preempt', goal, 1.0, True, ('already running', 'already at')),
    ]


def test_request_flood_is_answered_and_the_motion_finishes_unharmed(robot, ros_context):
    scenario = robot.scenario('sample_retrieval_to_sample_transfer')
    goal_positions = np.array(robot.configuration(scenario.goal).positions)
    other = 'navigation'
    with commanded_graph(robot, ros_context, seed=1, start=scenario.start,
                         roles=('plant', 'encoder', 'controller', 'planner')) as arm:
        probe = probe_on(arm, sim_time=True)
        executor = arm.executor
        action = ActionClient(probe.node, MoveAction, 'move_to_configuration')
        assert spin_until(executor, action.server_is_ready, 30.0)
        assert spin_until(executor, probe.move.service_is_ready, 30.0)
        arm.run_plant()
        assert spin_until(executor, lambda: len(probe.true_states) >= 50, 30.0)
        goal_future = action.send_goal_async(MoveAction.Goal(configuration=scenario.goal))
        goal_handle = spin_until_future(executor, goal_future, 30.0)
        assert goal_handle.accepted
        result_future = goal_handle.get_result_async()
        # The planned end in simulated time, less a margin: 'other' is a valid goal that
        # would be accepted once the arm rests at the goal, so it is asked only before.
        assert spin_until(executor, lambda: probe.planner_status is not None
                          and probe.planner_status.state == PlannerStatus.MOVING, 10.0)
        moving_until_ns = probe.clock_ns[-1] + round(
            (probe.planner_status.remaining - 5.0) * NANOSECONDS)

        sent: list[tuple[FloodRequest, Any]] = []
        total = round(FLOOD_RATE * FLOOD_DURATION)
        flood_start = time.monotonic()
        while len(sent) < total:
            # Paced by wall time: request n goes out at n / FLOOD_RATE s (late ones at once).
            due = min(total, 1 + int((time.monotonic() - flood_start) * FLOOD_RATE))
            while len(sent) < due:
                mix = flood_requests(scenario, other, probe.clock_ns[-1] < moving_until_ns)
                request = mix[len(sent) % len(mix)]
                sent.append((request, probe.request(request.configuration,
                                                    request.duration_scale, request.preempt)))
            executor.spin_once(timeout_sec=0.002)
        flood_wall = time.monotonic() - flood_start
        flood_end_ns = probe.clock_ns[-1]
        assert spin_until(executor, lambda: all(future.done() for _, future in sent), 30.0), \
            f'{sum(not future.done() for _, future in sent)} of {total} requests unanswered'
        answered_wall = time.monotonic() - flood_start
        result = spin_until_future(executor, result_future, 120.0).result
        assert spin_until(executor,
                          lambda: probe.planner_status.state == PlannerStatus.IDLE, 5.0)
        status = probe.planner_status
        action.destroy()

    responses = [(request, future.result()) for request, future in sent]
    during_motion = sum('busy' in response.message or 'already running' in response.message
                        for _, response in responses)
    _, last_stamp, final_true = probe.true_states[-1]
    true = {stamp: q for _, stamp, q in probe.true_states}
    references = {stamp_ns(state): np.array(state.reference_position)
                  for state in probe.controller_states if state.tracking}
    tracking_error = np.array([references[stamp] - true[stamp]
                               for stamp in references if stamp in true])
    final_error_deg = np.degrees(np.abs(final_true - goal_positions).max())
    print(f'{total} requests in {flood_wall:.2f} s wall (all answered after '
          f'{answered_wall:.2f} s), {during_motion} answered while the motion ran (flood ended '
          f'at {flood_end_ns * 1e-9:.1f} s of sim time); planner accepted '
          f'{status.accepted_requests}, rejected {status.rejected_requests}; max tracking error '
          f'{np.degrees(np.abs(tracking_error).max()):.4f} deg over {len(tracking_error)} ticks, '
          f'final true error {final_error_deg:.5f} deg')
    assert len(responses) == total
    assert not any(response.accepted for _, response in responses)
    for request, response in responses:
        assert any(answer in response.message for answer in request.answers), \
            (request, response.message)
    # The flood overlapped the motion: valid requests for another goal were refused as busy.
    assert any('busy' in response.message for request, response in responses
               if request.kind == 'busy' and request.configuration == other)
    assert status.accepted_requests == 1 and status.rejected_requests == total
    assert result.success, result.message
    assert len(tracking_error) >= 70 * 100
    assert np.degrees(np.abs(tracking_error).max()) < 3 * SIGMA_DEG
    assert final_error_deg < FINAL_ERROR_LIMIT_DEG


# -- 4. malformed messages on every input topic --------------------------------------------------

class Injector:
    """The test's publisher of bad (and good) messages, and listener of the answers."""

    def __init__(self, context: Any, publishes: dict[str, tuple[Any, QoSProfile]],
                 listens: dict[str, Any]) -> None:
        self.node = rclpy.create_node('fault_injector', context=context)
        self.publishers = {topic: self.node.create_publisher(kind, topic, qos)
                           for topic, (kind, qos) in publishes.items()}
        self.received: dict[str, list[Any]] = {topic: [] for topic in listens}
        for topic, kind in listens.items():
            self.node.create_subscription(kind, topic, self.received[topic].append, PROBE_QOS)

    def publish(self, topic: str, msg: Any) -> None:
        self.publishers[topic].publish(msg)


@contextlib.contextmanager
def injecting(context: Any, node: Any, publishes: dict[str, tuple[Any, QoSProfile]],
              listens: dict[str, Any] | None = None
              ) -> Iterator[tuple[EventsExecutor, Injector]]:
    """The node under test and an injector on one executor, every topic connected both ways
    (so that each single message is delivered); both destroyed on exit."""
    injector = Injector(context, publishes, listens or {})
    executor = events_executor(context)
    executor.add_node(node)
    executor.add_node(injector.node)
    try:
        subscriptions = {subscription.topic_name: subscription
                         for subscription in node.subscriptions}
        for topic, publisher in injector.publishers.items():
            subscription = subscriptions.get(f'/{topic}')
            if subscription is None:   # not an input: only the node's view of the graph
                assert spin_until(executor, lambda topic=topic: node.count_publishers(topic) > 0,
                                  10.0)
                continue
            assert spin_until(executor, lambda publisher=publisher, subscription=subscription:
                              publisher.get_subscription_count() > 0
                              and subscription.get_publisher_count() > 0, 10.0), topic
        yield executor, injector
    finally:
        end_nodes([executor], [injector.node, node])


def bad_joint_states(robot: RobotDescription, field: str, values: Sequence[float],
                     stamp: TimeMsg, *, lost_reading_is_valid: bool = False
                     ) -> list[tuple[str, JointState]]:
    """JointStates that read_joint_vector must refuse, each with what is wrong.

    Names without values are a lost reading to the readers of /joint_states (the encoder's
    dropout), not a malformed message: left out when lost_reading_is_valid.
    """
    names = list(robot.joint_names)
    values = list(values)
    cases = {
        'NaN': (names, [values[0], math.nan] + values[2:]),
        'inf': (names, [math.inf] + values[1:]),
        '-inf': (names, values[:-1] + [-math.inf]),
        'too few values': (names, values[:-1]),
        'too many values': (names, values + [0.0]),
        'no values': (names, []),
        'unknown joint name': (names[:-1] + ['gripper_joint'], values),
        'missing joint': (names[:-1], values[:-1]),
        'duplicate joint': (names[:-1] + names[:1], values),
        'no names': ([], values),
        'empty message': ([], []),
    }
    if lost_reading_is_valid:
        del cases['no values']
    return [(problem, joint_state_msg(case_names, stamp, **{field: case_values}))
            for problem, (case_names, case_values) in cases.items()]


def reject_each(executor: EventsExecutor, publish: Callable[[Any], None],
                messages: Sequence[tuple[str, Any]], counter: Callable[[], int]) -> None:
    """Publish the messages one at a time; each must add exactly one to counter()."""
    for problem, msg in messages:
        before = counter()
        publish(msg)
        assert spin_until(executor, lambda before=before: counter() > before, 5.0), \
            f'{problem}: not counted'
        # a message is counted in the one callback that takes it: a double count is there now
        assert counter() == before + 1, f'{problem}: counted {counter() - before} times'


def spin_for(executor: EventsExecutor, seconds: float) -> None:
    end = time.monotonic() + seconds
    spin_until(executor, lambda: time.monotonic() > end, seconds + 1.0)


class ArmGravity:
    """Valid effort commands: the gravity torque, which holds the arm where it is."""

    def __init__(self, robot: RobotDescription) -> None:
        self.names = robot.joint_names
        self.dynamics = ArmDynamics(robot)

    def torque(self, state: JointState) -> list[float]:
        return self.dynamics.gravity_torque(np.array(state.position)).tolist()

    def command(self, state: JointState) -> JointState:
        return joint_state_msg(self.names, state.header.stamp, effort=self.torque(state))


def test_plant_rejects_and_counts_malformed_effort_commands(robot, ros_context):
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('initial_configuration', value='navigation')])
    hold = ArmGravity(robot)
    with injecting(ros_context, plant, {'effort_command': (JointState, LOOP_QOS),
                                        'joint_states': (JointState, LOOP_QOS)},
                   {'plant/joint_states': JointState, 'joint_states': JointState,
                    'plant/status': PlantStatus}) as (executor, injector):
        states = injector.received['plant/joint_states']
        # Lockstep: the first tick once the ring is connected; a good command advances it.
        assert spin_until(executor, lambda: len(states) >= 1, 10.0)
        injector.publish('effort_command', hold.command(states[-1]))
        assert spin_until(executor, lambda: len(states) >= 2, 5.0)
        tick = stamp_ns(states[-1])
        bad = bad_joint_states(robot, 'effort', hold.torque(states[-1]), time_msg(tick))
        bad += [(f'stamp {name}', joint_state_msg(robot.joint_names, time_msg(stamp),
                                                  effort=hold.torque(states[-1])))
                for name, stamp in (('from the past', tick - PERIOD_NS), ('zero', 0),
                                    ('from the future', tick + PERIOD_NS),
                                    ('far in the future', tick + 3600 * NANOSECONDS))]
        reject_each(executor, lambda msg: injector.publish('effort_command', msg), bad,
                    lambda: plant.rejected_commands)
        assert len(states) == 2 and plant.tick_ns == tick    # time did not move
        injector.publish('effort_command', hold.command(states[-1]))
        assert spin_until(executor, lambda: len(states) >= 3, 5.0)
        assert stamp_ns(states[-1]) == tick + PERIOD_NS
        statuses = injector.received['plant/status']
        assert spin_until(executor, lambda: statuses[-1].rejected_commands == len(bad), 5.0)
        assert plant.rejected_commands == len(bad)


def test_realtime_watchdog_is_not_fed_by_malformed_commands(robot, ros_context):
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'),
        Parameter('initial_configuration', value='navigation')])
    hold = ArmGravity(robot)
    with injecting(ros_context, plant, {'effort_command': (JointState, LOOP_QOS)},
                   {'plant/joint_states': JointState}) as (executor, injector):
        states = injector.received['plant/joint_states']
        assert spin_until(executor, lambda: len(states) >= 1, 10.0)
        bad = [msg for _, msg in bad_joint_states(robot, 'effort', hold.torque(states[-1]),
                                                  states[-1].header.stamp)]
        assert plant.braking                     # braked until the first valid command
        injector.publish('effort_command', bad[0])
        assert spin_until(executor, lambda: plant.rejected_commands == 1, 5.0)
        assert plant.braking
        injector.publish('effort_command', hold.command(states[-1]))
        assert spin_until(executor, lambda: not plant.braking, 5.0)
        # Bad commands at the control rate until the watchdog brakes: they do not feed it.
        sent = 0
        while not plant.braking and sent < 1000:          # 10 s of them at the most
            injector.publish('effort_command', bad[sent % len(bad)])
            sent += 1
            spin_for(executor, 0.01)
        assert plant.braking, f'{sent} malformed commands kept the watchdog fed'
        assert spin_until(executor, lambda: plant.rejected_commands == 1 + sent, 5.0)
        injector.publish('effort_command', hold.command(states[-1]))
        assert spin_until(executor, lambda: not plant.braking, 5.0)


def test_encoder_rejects_and_counts_malformed_true_states(robot, ros_context):
    encoder = EncoderNode(context=ros_context)
    positions = robot.configuration('navigation').positions
    with injecting(ros_context, encoder, {'plant/joint_states': (JointState, LOOP_QOS)},
                   {'joint_states': JointState}) as (executor, injector):
        readings = injector.received['joint_states']
        bad = bad_joint_states(robot, 'position', positions, time_msg(PERIOD_NS))
        reject_each(executor, lambda msg: injector.publish('plant/joint_states', msg), bad,
                    lambda: encoder.rejected_states)
        assert readings == [] and encoder.readings_published == 0
        injector.publish('plant/joint_states', joint_state_msg(
            robot.joint_names, time_msg(2 * PERIOD_NS), position=positions))
        assert spin_until(executor, lambda: len(readings) == 1, 5.0)
        assert stamp_ns(readings[0]) == 2 * PERIOD_NS
        assert np.degrees(np.abs(np.array(readings[0].position) - positions).max()) \
            <= 3 * SIGMA_DEG
        assert encoder.rejected_states == len(bad)


def test_controller_rejects_and_counts_malformed_readings(robot, ros_context):
    controller = ControllerNode(context=ros_context)
    positions = robot.configuration('navigation').positions
    names = list(robot.joint_names)

    def now_ns() -> int:
        return controller.get_clock().now().nanoseconds

    with injecting(ros_context, controller, {'joint_states': (JointState, LOOP_QOS)},
                   {'effort_command': JointState}) as (executor, injector):
        commands = injector.received['effort_command']

        def read(msg: JointState) -> None:
            injector.publish('joint_states', msg)

        def rejected() -> int:
            return controller.rejected_readings

        # Lockstep waits for every tick's command: a lost reading before any reading is
        # answered with no torque (nothing to estimate from yet), not rejected.
        lost_first = now_ns()
        read(joint_state_msg(names, time_msg(lost_first)))
        assert spin_until(executor, lambda: len(commands) == 1, 5.0)
        assert stamp_ns(commands[0]) == lost_first and list(commands[0].effort) == [0.0] * 4
        assert controller.rejected_readings == 0
        first = now_ns()
        read(joint_state_msg(names, time_msg(first), position=positions))
        assert spin_until(executor, lambda: len(commands) == 2, 5.0)
        assert stamp_ns(commands[1]) == first
        bad = bad_joint_states(robot, 'position', positions, time_msg(now_ns()),
                               lost_reading_is_valid=True)
        bad += [
            ('a lost reading of unknown joints', joint_state_msg(
                names[:-1] + ['gripper_joint'], time_msg(now_ns()))),
            ('stamp from the past', joint_state_msg(names, time_msg(first - NANOSECONDS),
                                                    position=positions)),
            ('stamp of the last reading again', joint_state_msg(names, time_msg(first),
                                                                position=positions)),
            ('stamp from the future', joint_state_msg(
                names, time_msg(now_ns() + 5 * NANOSECONDS), position=positions)),
        ]
        # Bad readings carry newer stamps than the last good one: only their content is bad.
        reject_each(executor, read, bad, rejected)
        assert len(commands) == 2
        later = now_ns()
        read(joint_state_msg(names, time_msg(later), position=positions))
        assert spin_until(executor, lambda: len(commands) == 3, 5.0)
        read(joint_state_msg(names, time_msg(now_ns())))   # a lost reading: predicted
        assert spin_until(executor, lambda: len(commands) == 4, 5.0)
        assert stamp_ns(commands[2]) == later
        assert np.all(np.isfinite(commands[3].effort)) and len(commands[3].effort) == len(names)
        assert controller.rejected_readings == len(bad)
        assert controller.stale_ticks == 2


def trajectory_msg(names: Sequence[str], times: Sequence[float],
                   positions: Sequence[Sequence[float]], *, velocities: Any = None,
                   accelerations: Any = None, start: TimeMsg | None = None) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names))
    if start is not None:
        msg.header.stamp = start
    for index, (seconds, point) in enumerate(zip(times, positions, strict=True)):
        nanoseconds = round(seconds * NANOSECONDS)
        msg.points.append(JointTrajectoryPoint(
            positions=list(point),
            velocities=list(velocities[index] if velocities is not None else [0.0] * len(point)),
            accelerations=list(accelerations[index] if accelerations is not None
                               else [0.0] * len(point)),
            time_from_start=DurationMsg(sec=nanoseconds // NANOSECONDS,
                                        nanosec=nanoseconds % NANOSECONDS)))
    return msg


def test_controller_rejects_and_counts_malformed_trajectories(robot, ros_context):
    controller = ControllerNode(context=ros_context)
    names = list(robot.joint_names)
    start = list(robot.configuration('stowage').positions)
    goal = list(robot.configuration('navigation').positions)
    zeros = [0.0] * len(names)
    nan_row = [math.nan] + zeros[1:]
    beyond = [goal[0], robot.upper_limits[1] + 0.01] + goal[2:]
    bad = [
        ('unknown joint name', trajectory_msg(names[:-1] + ['gripper_joint'], [0, 10],
                                              [start, goal])),
        ('missing joint', trajectory_msg(names[:-1], [0, 10], [start[:-1], goal[:-1]])),
        ('duplicate joint', trajectory_msg(names[:-1] + names[:1], [0, 10], [start, goal])),
        ('no points', trajectory_msg(names, [], [])),
        ('too few positions', trajectory_msg(names, [0, 10], [start, goal[:-1]])),
        ('too many velocities', trajectory_msg(names, [0, 10], [start, goal],
                                               velocities=[zeros, zeros + [0.0]])),
        ('NaN position', trajectory_msg(names, [0, 10], [start, [math.nan] + goal[1:]])),
        ('inf velocity', trajectory_msg(names, [0, 10], [start, goal],
                                        velocities=[zeros, [math.inf] + zeros[1:]])),
        ('NaN acceleration', trajectory_msg(names, [0, 10], [start, goal],
                                            accelerations=[nan_row, zeros])),
        ('times not increasing', trajectory_msg(names, [0, 10, 10], [start, goal, goal])),
        ('times going back', trajectory_msg(names, [0, 10, 5], [start, goal, goal])),
        ('beyond a joint limit', trajectory_msg(names, [0, 20], [start, beyond])),
        ('faster than the joints go', trajectory_msg(names, [0, 10], [start, goal])),
    ]
    with injecting(ros_context, controller, {'planned_trajectory': (JointTrajectory,
                                                                    LATCHED_QOS),
                                             'joint_states': (JointState, LOOP_QOS)},
                   {'controller/state': ControllerState}) as (executor, injector):
        reject_each(executor, lambda msg: injector.publish('planned_trajectory', msg), bad,
                    lambda: controller.rejected_trajectories)
        assert controller.trajectory is None
        begin = controller.get_clock().now().nanoseconds
        injector.publish('planned_trajectory', trajectory_msg(names, [0, 20], [start, goal],
                                                              start=time_msg(begin)))
        assert spin_until(executor, lambda: controller.trajectory is not None, 5.0)
        assert controller.trajectory.start_time == pytest.approx(begin * 1e-9)
        np.testing.assert_array_equal(controller.trajectory.goal, goal)
        # ...and tracks it: the next reading is answered with a running reference.
        states = injector.received['controller/state']
        injector.publish('joint_states', joint_state_msg(
            names, time_msg(controller.get_clock().now().nanoseconds), position=start))
        assert spin_until(executor, lambda: len(states) == 1, 5.0)
        assert states[0].tracking
        assert controller.rejected_trajectories == len(bad)


def test_planner_rejects_and_counts_malformed_readings(robot, ros_context):
    planner = PlannerNode(context=ros_context)
    positions = robot.configuration('stowage').positions
    with injecting(ros_context, planner, {'joint_states': (JointState, LOOP_QOS)}) as (
            executor, injector):
        client = injector.node.create_client(ListConfigurations, 'list_configurations')
        assert spin_until(executor, client.service_is_ready, 10.0)

        def resting_at() -> str:
            return spin_until_future(executor, client.call_async(
                ListConfigurations.Request()), 5.0).current_configuration

        stamp = planner.get_clock().now().to_msg()
        bad = bad_joint_states(robot, 'position', positions, stamp, lost_reading_is_valid=True)
        reject_each(executor, lambda msg: injector.publish('joint_states', msg), bad,
                    lambda: planner.rejected_readings)
        assert resting_at() == ''                # none of them was taken for a reading
        injector.publish('joint_states', joint_state_msg(robot.joint_names, stamp,
                                                         position=positions))
        assert spin_until(executor, lambda: resting_at() == 'stowage', 5.0)
        assert planner.rejected_readings == len(bad)
