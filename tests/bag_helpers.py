"""Helpers shared by the bag tests (test_bag_writer, test_recorder, test_replay, test_plot).

Payloads are serialized by the rosbags library (an implementation independent of rclpy and
of mcap-ros2-support) and bags are read back by rosbags (with the embedded schemas AND with
types registered from the installed .msg files) and by mcap-ros2-support's decoder. A small
synthetic graph publishes to the real recorder node, and tools/mcap_check (the project's
stand-in for `mcap doctor`) is built here with Go.
"""

from __future__ import annotations

import array
from collections.abc import Iterable
import dataclasses
import os
import pathlib
import shutil
import subprocess
from typing import Any, NoReturn

import numpy as np
import pytest

from kapvik_recording import bag_reader
from kapvik_recording.bag_writer import BagWriter, QosProfile
from ros_helpers import events_executor, spin_until

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
INTERFACES_MSG = REPOSITORY / 'src' / 'kapvik_interfaces' / 'msg'
MCAP_CHECK_SOURCE = REPOSITORY / 'tools' / 'mcap_check'
GO_WORK = REPOSITORY / 'build' / 'go'   # modules, temporary files: git-ignored, in the repo
LATCHED = QosProfile(history='unknown', depth=0, durability='transient_local')
VOLATILE = QosProfile(history='unknown', depth=0)


# -- serialized messages and independent readers ----------------------------------------------

def typestore() -> Any:
    """rosbags' Jazzy types plus kapvik_interfaces registered from its .msg source files."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(INTERFACES_MSG.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'kapvik_interfaces/msg/{path.stem}'))
    store.register(types)
    return store


def plain(value: Any) -> Any:
    """Nested Python values of a message of any library (rosbags, mcap_ros2, rclpy)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (np.generic,)):
        return value.item()
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.ndarray):
        return [plain(item) for item in value.tolist()]
    if isinstance(value, (list, tuple, array.array)):
        return [plain(item) for item in value]
    if dataclasses.is_dataclass(value):
        return {item.name: plain(getattr(value, item.name)) for item in dataclasses.fields(value)
                if not item.name.startswith('__')}
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    slots = getattr(type(value), '__slots__', ())
    return {name: plain(getattr(value, name)) for name in slots if not name.startswith('_')}


def read_with_rosbags(bag: pathlib.Path) -> dict[str, list[tuple[int, Any]]]:
    """(logTime, plain message) per topic, decoded twice by rosbags: with the bag's embedded
    schemas and with the independent type store; both decodings must agree."""
    from rosbags.highlevel import AnyReader

    store = typestore()
    result: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([bag]) as reader:
        for connection, timestamp, raw in reader.messages():
            embedded = plain(reader.deserialize(raw, connection.msgtype))
            independent = plain(store.deserialize_cdr(raw, connection.msgtype))
            assert embedded == independent, connection.topic
            result.setdefault(connection.topic, []).append((timestamp, embedded))
    return result


def read_with_mcap_ros2(bag: pathlib.Path) -> dict[str, list[tuple[int, int, Any]]]:
    """(logTime, publishTime, plain message) per topic from mcap + mcap_ros2's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    result: dict[str, list[tuple[int, int, Any]]] = {}
    for path in bag_reader.mcap_files(bag):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages():
                result.setdefault(channel.topic, []).append(
                    (message.log_time, message.publish_time, plain(decoded)))
    return result


def counts(messages: dict[str, list[Any]]) -> dict[str, int]:
    return {topic: len(items) for topic, items in messages.items()}


def serialize(store: Any, message: Any) -> bytes:
    return bytes(store.serialize_cdr(message, message.__msgtype__))


def stamp(store: Any, nanoseconds: int) -> Any:
    time_type = store.types['builtin_interfaces/msg/Time']
    return store.types['std_msgs/msg/Header'](
        stamp=time_type(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000),
        frame_id='')


def synthetic_run(store: Any, robot: Any, ticks: int, period_ns: int = 10_000_000
                  ) -> Iterable[tuple[str, str, Any, int]]:
    """(topic, type, message, stamp ns) of a small closed-loop run: shoulder and elbow move,
    the elbow torque saturates for a while, the encoder is noisy."""
    types = store.types
    names = list(robot.joint_names)
    limits = np.asarray(robot.torque_limits)
    rng = np.random.default_rng(7)
    for tick in range(ticks):
        t = tick * period_ns * 1e-9
        ns = tick * period_ns
        header = stamp(store, ns)
        q_d = np.array([0.0, 1.5 - 0.05 * t, 0.02 * t * t, 0.0])
        v_d = np.array([0.0, -0.05, 0.04 * t, 0.0])
        a_d = np.array([0.0, 0.0, 0.04, 0.0])
        q = q_d - 2e-4 * np.sin(3.0 * t)
        q_enc = q + rng.normal(0.0, robot.encoder_noise_stddev, 4)
        command = np.array([0.0, 20.0 * np.sin(t), 60.0 if 0.2 < t < 0.3 else 10.0, 1.0])
        yield '/plant/joint_states', 'sensor_msgs/msg/JointState', types[
            'sensor_msgs/msg/JointState'](header=header, name=names, position=q, velocity=v_d,
                                          effort=np.clip(command, -limits, limits)), ns
        yield '/joint_states', 'sensor_msgs/msg/JointState', types['sensor_msgs/msg/JointState'](
            header=header, name=names, position=q_enc, velocity=np.array([], dtype=float),
            effort=np.array([], dtype=float)), ns
        yield '/controller/state', 'kapvik_interfaces/msg/ControllerState', types[
            'kapvik_interfaces/msg/ControllerState'](
            header=header, joint_names=names, reference_position=q_d, reference_velocity=v_d,
            reference_acceleration=a_d, measured_position=q_enc, estimated_position=q_enc,
            estimated_velocity=v_d + rng.normal(0.0, 1e-3, 4), position_error=q_d - q_enc,
            velocity_error=np.zeros(4), torque_command=command, tracking=True,
            measurement_stale=False, source='planner'), ns
        yield '/plant/status', 'kapvik_interfaces/msg/PlantStatus', types[
            'kapvik_interfaces/msg/PlantStatus'](
            header=header, joint_names=names, saturated=np.abs(command) > limits,
            at_limit=np.zeros(4, dtype=bool), commanded_effort=command,
            saturation_count=tick, rejected_commands=0, braking=False,
            command_publishers=1, command_conflict=False), ns


def write_synthetic_bag(path: pathlib.Path, robot: Any, ticks: int = 60,
                        description: str = '<robot name="kapvik_arm"/>') -> dict[str, int]:
    """A bag like a recorded run (incl. a latched /robot_description); counts per topic."""
    store = typestore()
    written: dict[str, int] = {}
    with BagWriter(path) as writer:
        writer.add_topic('/robot_description', 'std_msgs/msg/String', [LATCHED])
        writer.write('/robot_description',
                     serialize(store, store.types['std_msgs/msg/String'](data=description)), 1)
        written['/robot_description'] = 1
        for topic, type_name, message, stamp_ns in synthetic_run(store, robot, ticks):
            if topic not in written:
                writer.add_topic(topic, type_name, [VOLATILE])
                written[topic] = 0
            writer.write(topic, serialize(store, message), stamp_ns + 1_000 + written[topic],
                         stamp_ns)
            written[topic] += 1
    return written


# -- a live graph recorded by the real recorder node ------------------------------------------

def joint_state(robot: Any, tick: int, position: Any) -> Any:
    from sensor_msgs.msg import JointState

    message = JointState(name=list(robot.joint_names), position=[float(v) for v in position],
                         velocity=[0.1 * tick, 0.0, -0.2, 0.0], effort=[1.0, 2.0, 3.0, 4.0])
    message.header.stamp.sec, message.header.stamp.nanosec = 100 + tick // 100, \
        (tick % 100) * 10_000_000
    return message


def controller_state(robot: Any, tick: int) -> Any:
    from kapvik_interfaces.msg import ControllerState

    message = ControllerState(joint_names=list(robot.joint_names),
                              reference_position=[0.0, 1.0 + 0.01 * tick, 0.5, 0.0],
                              torque_command=[0.0, 12.5, -3.25, 0.0], tracking=True)
    message.header.stamp.sec, message.header.stamp.nanosec = 100 + tick // 100, \
        (tick % 100) * 10_000_000
    return message


class Graph:
    """Synthetic publishers of a few of the graph's topics, on their documented QoS."""

    def __init__(self, context: Any, depth: int = 10) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from kapvik_interfaces.msg import ControllerState

        self.node = rclpy.create_node('synthetic_graph', context=context)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.description = self.node.create_publisher(String, '/robot_description', latched)
        self.true_state = self.node.create_publisher(JointState, '/plant/joint_states', reliable)
        self.measured = self.node.create_publisher(JointState, '/joint_states', reliable)
        self.controller = self.node.create_publisher(ControllerState, '/controller/state',
                                                     reliable)
        self.sent: dict[str, list[Any]] = {}

    def publish(self, publisher: Any, message: Any) -> None:
        publisher.publish(message)
        self.sent.setdefault(publisher.topic_name, []).append(message)

    def matched(self, subscribers: int = 1) -> bool:
        return all(publisher.get_subscription_count() >= subscribers for publisher in (
            self.description, self.true_state, self.measured, self.controller))


def recorder(context: Any, output: pathlib.Path, **parameters: Any) -> Any:
    from rclpy.parameter import Parameter

    from kapvik_recording.recorder_node import RecorderNode

    overrides = [Parameter('output', value=str(output))]
    for name, value in parameters.items():
        overrides.append(Parameter(name, Parameter.Type.STRING_ARRAY, value)
                         if isinstance(value, list) else Parameter(name, value=value))
    return RecorderNode(context=context, parameter_overrides=overrides)


def record_live_graph(context: Any, bag: pathlib.Path, robot: Any, ticks: int = 30,
                      **parameters: Any) -> tuple[Graph, list[Any]]:
    """Record `ticks` ticks of the synthetic graph (and a /robot_description latched before
    the recorder starts) with the recorder node; the graph (what it sent) and the true
    positions. The bag is closed when this returns."""
    from std_msgs.msg import String

    graph = Graph(context)
    graph.publish(graph.description, String(data='<robot name="kapvik_arm"/>'))
    node = recorder(context, bag, **parameters)
    executor = events_executor(context)
    executor.add_node(graph.node)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: graph.matched() and node.ready(
            ['/plant/joint_states', 'joint_states', '/controller/state']), 10.0)
        positions = [np.array([0.1, 0.4 + 0.01 * tick, -0.3, 0.05]) for tick in range(ticks)]
        for tick, position in enumerate(positions):
            graph.publish(graph.true_state, joint_state(robot, tick, position))
            graph.publish(graph.measured, joint_state(robot, tick, position + 1e-4))
            graph.publish(graph.controller, controller_state(robot, tick))
            executor.spin_once(timeout_sec=0.0)
        expected = {topic: len(messages) for topic, messages in graph.sent.items()}
        assert spin_until(executor, lambda: all(
            node.writer.topics[topic].message_count == count
            for topic, count in expected.items()), 10.0), node.writer.topics
    finally:
        executor.shutdown()
        node.destroy_node()   # closes the bag
        graph.node.destroy_node()
    return graph, positions


# -- tools/mcap_check ---------------------------------------------------------------------------

def go_environment() -> dict[str, str]:
    """The environment of a Go build: the module cache, temporary files and Go's user
    configuration (telemetry) under build/go; never a toolchain download. The build cache
    is Go's own (content-addressed, safe to share between builds): in one of build/go the
    standard library was compiled again by every fresh clone, most of a minute of CPU in
    each test run."""
    for name in ('tmp', 'config'):
        (GO_WORK / name).mkdir(parents=True, exist_ok=True)
    shared = subprocess.run(['go', 'env', 'GOCACHE'], capture_output=True, text=True,
                            timeout=60, stdin=subprocess.DEVNULL).stdout.strip()
    return dict(os.environ, GOPATH=str(GO_WORK),
                GOCACHE=shared if shared.startswith('/') else str(GO_WORK / 'cache'),
                GOTMPDIR=str(GO_WORK / 'tmp'), XDG_CONFIG_HOME=str(GO_WORK / 'config'),
                GOFLAGS='-modcacherw -buildvcs=false', GOTOOLCHAIN='local')


def in_ci() -> bool:
    """CI set (as GitHub Actions, GitLab CI and most others set it), and not to false."""
    return os.environ.get('CI', '').strip().lower() not in ('', '0', 'false', 'no')


def skip_outside_ci(reason: str) -> NoReturn:
    """Skip the calling test on a developer's machine; fail it in CI, where the bag
    validator must run, not vanish into a skip."""
    if in_ci():
        pytest.fail(f'{reason}; CI is set, so tools/mcap_check must run: put a Go toolchain '
                    'on PATH (the version in tools/mcap_check/go.mod) and let it reach '
                    'the module proxy', pytrace=False)
    pytest.skip(reason)


def build_mcap_check(directory: pathlib.Path) -> pathlib.Path:
    """Build tools/mcap_check into directory. Without `go` on PATH, or when its modules
    cannot be downloaded, the calling test skips, or fails when CI is set; a build error
    fails it."""
    go = shutil.which('go')
    if go is None:
        skip_outside_ci('no `go` on PATH: tools/mcap_check (the mcap doctor stand-in) needs Go')
    environment = go_environment()
    try:
        download = subprocess.run([go, '-C', str(MCAP_CHECK_SOURCE), 'mod', 'download'],
                                  capture_output=True, text=True, timeout=300,
                                  env=environment, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        skip_outside_ci('downloading the Go modules of tools/mcap_check timed out')
    if download.returncode != 0:
        last = (download.stderr.strip().splitlines() or ['no message'])[-1]
        skip_outside_ci(f'cannot download the Go modules of tools/mcap_check: {last}')
    binary = directory / 'mcap_check'
    build = subprocess.run([go, 'build', '-C', str(MCAP_CHECK_SOURCE), '-o', str(binary), '.'],
                           capture_output=True, text=True, timeout=600, env=environment,
                           stdin=subprocess.DEVNULL)
    assert build.returncode == 0, build.stderr
    return binary


def run_mcap_check(binary: pathlib.Path, *arguments: str | os.PathLike[str]
                   ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(binary), *map(str, arguments)], capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)
