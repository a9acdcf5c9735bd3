"""Lockstep real-time factor of the whole graph, next to a bare rclpy ring in the same run.

The baseline is three nodes passing a JointState around a ring (plant -> encoder ->
controller -> plant) over DDS with no work in the callbacks: the most a lockstep graph
passing its messages through rclpy and DDS can do on this machine. Ours does the same ring
plus the physics, the estimator, the control law, the planner and (optionally) the
recorder; in one process its loop messages take the intra-process bus (a run over DDS
only is measured too, for comparison).

The last row is the evidence for kapvik_common.cdr's hand-written serializer: the recorded
one-process graph with it against the same graph with rclpy's serialize_message, in
alternating pairs (the machine is shared), median of each.
"""

from __future__ import annotations

import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks.common import Row

RING_TICKS = 3000
SERIALIZER_PAIRS = 3   # graph runs with and without cdr.py's serializer, alternating
SERIALIZER_GAIN = 1.05   # below this real-time factor ratio, rclpy's serializer would do
CONTROL_RATE = 100.0  # Hz: ticks per simulated second
TOPICS = ('ring_a', 'ring_b', 'ring_c')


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
        publisher.publish(msg)

    node.create_subscription(JointState, listen, forward, qos)
    return node, publisher


RING_PROCESS = """
import sys, time, rclpy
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


GRAPH_PROCESS = """
import sys
sys.path.insert(0, {root!r})
from benchmarks.bench_graph import graph_real_time_factor_here
print(graph_real_time_factor_here(processes={processes!r}, record={record!r},
                                  intra_process={intra_process!r},
                                  hand_serializer={hand_serializer!r}))
"""


def graph_real_time_factor(*, processes: bool, record: bool, intra_process: bool = True,
                           hand_serializer: bool = True) -> float:
    """The run in a fresh Python process, as `kapvik sim` runs it: no contexts, DDS
    participants or threads left over from the runs before it."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    result = subprocess.run([sys.executable, '-c', GRAPH_PROCESS.format(
        root=root, processes=processes, record=record, intra_process=intra_process,
        hand_serializer=hand_serializer)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        text=True, timeout=900, check=False)
    lines = result.stdout.split()
    if result.returncode != 0 or not lines:
        raise RuntimeError(f'benchmark run failed (exit {result.returncode})')
    return float(lines[-1])


def graph_real_time_factor_here(*, processes: bool, record: bool, intra_process: bool = True,
                                hand_serializer: bool = True) -> float:
    from kapvik_bringup.sim import SimOptions, run_scenario
    from kapvik_description import load_description

    if not hand_serializer:   # the bus's recorder bytes from rclpy's serialize_message
        import kapvik_common.intra_process
        kapvik_common.intra_process.serializer_for = lambda msg_class: None

    robot = load_description()
    with tempfile.TemporaryDirectory() as folder:
        options = SimOptions(seed=1, processes=processes, intra_process=intra_process,
                             bag=pathlib.Path(folder) / 'bench_bag' if record else None)
        result = run_scenario(robot, robot.scenario('stowage_to_navigation'), options)
    if not result.success:
        raise RuntimeError(f'benchmark run failed: {result.message}')
    return result.metrics.real_time_factor


def run() -> list[Row]:
    rows = []
    ring_one = bare_ring_ticks_per_second() / CONTROL_RATE
    ring_many = bare_ring_ticks_per_second(processes=True) / CONTROL_RATE
    # (processes, intra-process bus, record, the ring to compare with, target)
    runs = ((False, True, False, ring_one, None), (False, True, True, ring_one, 100.0),
            (False, False, True, ring_one, None),
            (True, False, False, ring_many, None), (True, False, True, ring_many, 20.0))
    for processes, bus, record, ring, target in runs:
        where = 'one process per node' if processes else 'one process'
        how = '' if processes else (', bus' if bus else ', DDS only')
        factor = graph_real_time_factor(processes=processes, record=record, intra_process=bus)
        rows.append(Row(
            name=f'lockstep stowage_to_navigation, {where}{how}, '
                 f'{"recording" if record else "no recording"}',
            value=factor, unit='x real time',
            baseline_name=f'bare 3-node rclpy ring, {where}', baseline_value=ring,
            target=None if target is None else f'>= {target:g}',
            met=None if target is None else factor >= target))
    rows.append(serializer_row())
    return rows


def serializer_row(pairs: int = SERIALIZER_PAIRS) -> Row:
    """The recorded one-process graph, bus bytes from cdr.py vs from serialize_message."""
    factors: dict[bool, list[float]] = {True: [], False: []}
    for index in range(pairs):
        for hand in (True, False) if index % 2 == 0 else (False, True):
            factors[hand].append(graph_real_time_factor(processes=False, record=True,
                                                        hand_serializer=hand))
    ours, baseline = statistics.median(factors[True]), statistics.median(factors[False])
    return Row(name=f'one process, bus, recording, cdr.py serializer, median of {pairs}',
               value=ours, unit='x real time',
               baseline_name='the same, rclpy serialize_message',
               baseline_value=baseline, target=f'ratio >= {SERIALIZER_GAIN:g}',
               met=ours >= SERIALIZER_GAIN * baseline)
