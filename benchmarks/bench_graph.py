"""Lockstep real-time factor of the whole graph, each row beside the floor of the same run.

The floor is what the graph cannot go below on this machine: the pure cores alone in closed
loop (the plant at 1 kHz with the smooth step, the encoder, the estimator and the law, as
tests/test_sortie.py runs them, no ROS) plus a bare rclpy ring, three nodes passing a
JointState around (plant -> encoder -> controller -> plant) over DDS with no work in the
callbacks, in one process or across processes as the row's graph runs. A tick of the floor
costs the cores' tick plus the ring's; the row's ratio is the graph's real-time factor over
the floor's. Each row's floor is measured right before and right after its graph run (the
mean of the two ticks), so that a shared machine whose load changes during the bench
loads a row and its floor alike; the floor rows give the cores and the ring over all of a
mode's measurements. Across processes the rows count the deliveries between processes per
tick (each subscriber in another process of a topic published every tick), the ring's
being 3.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

from benchmarks.common import Row

RING_TICKS = 3000
CONTROL_RATE = 100.0  # Hz: ticks per simulated second
SCENARIO = 'stowage_to_navigation'
RING_DELIVERIES = 3   # per tick across processes: ring_a, ring_b, ring_c


def _ring_node(context, name: str, listen: str, speak: str, on_tick=None):
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    node = Node(name, context=context)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    publisher = node.create_publisher(JointState, speak, qos)

    def forward(msg):
        if on_tick is not None:
            on_tick()
        try:
            publisher.publish(msg)
        except RuntimeError:   # RCLError: SIGTERM shut a member process's context down under it
            if node.context.ok():
                raise

    node.create_subscription(JointState, listen, forward, qos)
    return node, publisher


RING_PROCESS = """
import sys, time, rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
sys.path.insert(0, {root!r})
from benchmarks.bench_graph import _ring_node
rclpy.init()
node, publisher = _ring_node(None, {name!r}, {listen!r}, {speak!r})
executor = EventsExecutor()
executor.add_node(node)
try:
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
except RCLError:   # the executor's own take or wait, the context shut down under it
    if rclpy.ok():
        raise
"""


def bare_ring_ticks_per_second(ticks: int = RING_TICKS, *, processes: bool = False) -> float:
    """Ticks per second of the ring: all in one process, or encoder and controller members
    in processes of their own (the plant member, which counts, is always here)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    others = (('ring_encoder', 'ring_a', 'ring_b'), ('ring_controller', 'ring_b', 'ring_c'))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    children = [subprocess.Popen([sys.executable, '-c', RING_PROCESS.format(
        root=root, name=name, listen=listen, speak=speak)])
        for name, listen, speak in others] if processes else []
    context = Context()
    rclpy.init(context=context)
    count = [0]

    def tick():
        count[0] += 1

    try:
        executor = EventsExecutor(context=context)
        nodes = [_ring_node(context, 'ring_plant', 'ring_c', 'ring_a', tick)]
        if not processes:
            nodes += [_ring_node(context, *member) for member in others]
        for node, _ in nodes:
            executor.add_node(node)
        plant, publisher = nodes[0]
        deadline = time.monotonic() + 30.0
        while plant.count_subscribers('ring_a') == 0 or plant.count_publishers('ring_c') == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('ring did not connect')
        settle = time.monotonic() + (1.0 if processes else 0.2)   # let readers and writers match
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
        start = time.perf_counter()
        publisher.publish(JointState(name=['a', 'b', 'c', 'd'], position=[0.0] * 4))
        while count[0] < ticks:
            executor.spin_once(timeout_sec=1.0)
            if time.perf_counter() - start > 60.0:
                raise RuntimeError('ring stalled')
        elapsed = time.perf_counter() - start
        for node, _ in nodes:
            node.destroy_node()
        return ticks / elapsed
    finally:
        rclpy.try_shutdown(context=context)
        for child in children:
            child.terminate()
            child.wait(timeout=10)


def cores_seconds_per_tick(scenario: str = SCENARIO) -> float:
    """Wall s per control tick of the scenario's motion in closed loop on the pure cores,
    as tests/test_sortie.py runs a leg (the planning before the loop is not counted)."""
    import numpy as np

    from kapvik_controller.control_law import ComputedTorqueController
    from kapvik_controller.estimator import JointStateEstimator
    from kapvik_controller.reference import InterpolatedTrajectory
    from kapvik_description import load_description
    from kapvik_dynamics.dynamics import ArmDynamics
    from kapvik_dynamics.plant import ArmPlant
    from kapvik_encoder_sim.encoder_model import EncoderModel
    from kapvik_planner.planning import plan_between
    from kapvik_planner.trajectory import knot_points

    robot = load_description()
    route = robot.scenario(scenario)
    dt = 1.0 / robot.control.rate
    plan = plan_between(robot, route.start, route.goal)
    times_ns, q, qd = knot_points(plan.trajectory)
    trajectory = InterpolatedTrajectory(0.0, times_ns / 1e9, q, qd)
    plant = ArmPlant(robot, ArmDynamics(robot), smooth_step=dt,
                     initial_positions=robot.configuration(route.start).positions)
    encoder = EncoderModel(robot.encoder_noise_stddev, seed=1)
    controller = ComputedTorqueController(
        robot, ArmDynamics(robot), kp=robot.control.kp, kv=robot.control.kv,
        estimator=JointStateEstimator(robot.dof, dt, robot.encoder_noise_stddev))
    ticks = int(round(plan.duration / dt)) + 1
    start = time.perf_counter()
    for tick in np.arange(ticks) * dt:
        output = controller.step(encoder.measure(plant.positions), trajectory.sample(tick))
        plant.set_command(output.torque)
        plant.advance(dt)
    return (time.perf_counter() - start) / ticks


GRAPH_PROCESS = """
import json, sys
sys.path.insert(0, {root!r})
from benchmarks.bench_graph import graph_run_here
print(json.dumps(graph_run_here(processes={processes!r}, record={record!r},
                                intra_process={intra_process!r})))
"""

# topic -> (publisher nodes, subscriber nodes), as the observer saw them
Endpoints = dict[str, tuple[list[str], list[str]]]
# what the graph says for an endpoint whose node it has not discovered yet: not a node
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


@dataclass(frozen=True)
class GraphRun:
    real_time_factor: float
    endpoints: Endpoints             # across processes only (else empty)
    per_tick: dict[str, float]       # messages per tick of each topic (recorded runs)

    def deliveries_between_processes(self, per_tick: dict[str, float]) -> float:
        """Each node its own process: per topic, its messages per tick times its
        subscriber nodes other than its publishers."""
        return sum(rate * len(set(self.endpoints.get(topic, ([], []))[1])
                              - set(self.endpoints.get(topic, ([], []))[0]))
                   for topic, rate in per_tick.items())


def graph_run(*, processes: bool, record: bool, intra_process: bool = True) -> GraphRun:
    """The run in a fresh Python process, as `kapvik sim` runs it: no contexts, DDS
    participants or threads left over from the runs before it."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    result = subprocess.run([sys.executable, '-c', GRAPH_PROCESS.format(
        root=root, processes=processes, record=record, intra_process=intra_process)],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=900, check=False)
    lines = result.stdout.splitlines()
    if result.returncode != 0 or not lines:
        raise RuntimeError(f'benchmark run failed (exit {result.returncode}):\n'
                           f'{result.stderr[-3000:]}')
    factor, endpoints, per_tick = json.loads(lines[-1])
    return GraphRun(factor, {topic: (pair[0], pair[1]) for topic, pair in endpoints.items()},
                    per_tick)


class GraphObserver:
    """On a thread and a Context of its own: every publisher and subscriber node of each
    topic of the graph while it runs (the union of what it saw)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bench_graph_observer', context=self.context)
        self.endpoints: dict[str, tuple[set[str], set[str]]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(0.5):
            for topic, _ in self.node.get_topic_names_and_types():
                publishers, subscribers = self.endpoints.setdefault(topic, (set(), set()))
                publishers.update(info.node_name for info in
                                  self.node.get_publishers_info_by_topic(topic))
                subscribers.update(info.node_name for info in
                                   self.node.get_subscriptions_info_by_topic(topic))

    def close(self) -> Endpoints:
        import rclpy

        self._stop.set()
        self._thread.join()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        return {topic: (sorted(publishers - {UNKNOWN_NODE}), sorted(subscribers - {UNKNOWN_NODE}))
                for topic, (publishers, subscribers) in self.endpoints.items()}


def graph_run_here(*, processes: bool, record: bool, intra_process: bool = True
                   ) -> tuple[float, Endpoints, dict[str, float]]:
    from kapvik_bringup.sim import SimOptions, run_scenario
    from kapvik_description import load_description
    from kapvik_recording.bag_reader import bag_info

    robot = load_description()
    observer = GraphObserver() if processes else None
    endpoints: Endpoints = {}
    with tempfile.TemporaryDirectory() as folder:
        bag = pathlib.Path(folder) / 'bench_bag'
        options = SimOptions(seed=1, processes=processes, intra_process=intra_process,
                             bag=bag if record else None)
        try:
            result = run_scenario(robot, robot.scenario(SCENARIO), options)
        finally:
            if observer is not None:
                endpoints = observer.close()
        if not result.success:
            raise RuntimeError(f'benchmark run failed: {result.message}')
        per_tick = {topic.name: topic.message_count / result.metrics.ticks
                    for topic in bag_info(bag).topics} if record else {}
    return result.metrics.real_time_factor, endpoints, per_tick


def floor_seconds_per_tick(processes: bool) -> tuple[float, float]:
    """(the cores', the bare ring's) wall s per tick, measured now."""
    return cores_seconds_per_tick(), 1.0 / bare_ring_ticks_per_second(processes=processes)


def graph_rows(processes: bool, settings: tuple[tuple[bool, bool], ...]) -> list[Row]:
    """The floor row and a row per (bus, record) setting of one mode, each graph run
    between two measurements of its floor."""
    where = 'one process per node' if processes else 'one process'
    floors: list[tuple[float, float]] = []
    rows: list[Row] = []
    per_tick: dict[str, float] = {}
    for bus, record in settings:
        before = floor_seconds_per_tick(processes)
        run = graph_run(processes=processes, record=record, intra_process=bus)
        after = floor_seconds_per_tick(processes)
        floors += [before, after]
        floor = 2.0 / (CONTROL_RATE * (sum(before) + sum(after)))
        per_tick = per_tick or run.per_tick
        how = ', bus' if bus else ', DDS only' if not processes else ''
        between = f', {run.deliveries_between_processes(per_tick):.1f} deliveries ' \
            f'between processes per tick (ring {RING_DELIVERIES})' if processes else ''
        rows.append(Row(
            name=f'lockstep {SCENARIO}, {where}{how}, '
                 f'{"recording" if record else "no recording"}{between}',
            value=run.real_time_factor, unit='x real time',
            baseline_name=f'its floor ({where}, measured around it)', baseline_value=floor))
    cores = sum(core for core, _ in floors) / len(floors)
    ring = sum(ring for _, ring in floors) / len(floors)
    return [Row(name=f'floor, {where}: cores ({cores * 1e3:.2f} ms/tick) + bare 3-node rclpy '
                     f'ring ({ring * 1e3:.2f} ms/tick), mean of {len(floors)}',
                value=1.0 / (CONTROL_RATE * (cores + ring)), unit='x real time'), *rows]


def run() -> list[Row]:
    # (bus, record) per mode; recorded first: its bag gives the topic rates
    runs = {False: ((True, True), (True, False), (False, True)),
            True: ((False, True), (False, False))}
    rows = [Row(name=f'pure cores alone in closed loop, {SCENARIO}',
                value=cores_seconds_per_tick() * 1e3, unit='ms/tick')]
    for processes, settings in runs.items():
        rows += graph_rows(processes, settings)
    return rows
