"""Per-message cost of recording (the bag writer, the derived /tf, the recorder node) and of
reading a bag back.

Baselines measured in the same run: mcap's own Writer.add_message under BagWriter.write;
mcap's SeekingReader.iter_messages under the chunk index reader of bag_reader (the
reference sortie's bag, one topic and all of them);
the generic path (rclpy deserialize, dict, mcap-ros2-support's schema-driven encoder)
under the recorder's fixed-layout /tf serializer; a bare raw subscription that does
nothing, under the recorder node receiving the same burst of messages in process.
"""

from __future__ import annotations

from collections.abc import Callable
import pathlib
import tempfile
import time
from typing import Any

from benchmarks.common import Row, time_per_call
from kapvik_description import load_description

TF_TARGET_US = 20.0     # /tf of one true joint state, kinematics included
BURST = 2000            # messages published before the recorder spins
STAMP_NS = 1_765_000_000_123_456_789


def _joint_state_bytes(joint_names: Any) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    message = JointState(name=list(joint_names), position=[0.1, 0.4, -0.3, 0.05],
                         velocity=[0.0] * 4, effort=[1.0, 2.0, 3.0, 4.0])
    message.header.stamp.sec = 100
    return serialize_message(message)


def writer_rows(folder: pathlib.Path, data: bytes) -> list[Row]:
    from mcap.writer import Writer

    from kapvik_recording.bag_writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE, BagWriter

    clock = [0]
    with BagWriter(folder / 'writer.mcap') as writer:
        writer.add_topic('/a', 'sensor_msgs/msg/JointState')

        def write() -> None:
            clock[0] += 1
            writer.write('/a', data, clock[0], clock[0])

        ours = time_per_call(write)
    with open(folder / 'library.mcap', 'wb') as stream:
        library = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE, compression=COMPRESSIONS['zstd'])
        library.start(profile='ros2', library='bench')
        schema = library.register_schema(name='sensor_msgs/msg/JointState', encoding='ros2msg',
                                         data=b'')
        channel = library.register_channel(topic='/a', message_encoding='cdr',
                                           schema_id=schema)

        def add_message() -> None:
            clock[0] += 1
            library.add_message(channel_id=channel, log_time=clock[0], data=data,
                                publish_time=clock[0])

        baseline = time_per_call(add_message)
        library.finish()
    return [Row(name=f'BagWriter.write, one {len(data)}-byte JointState, zstd', value=ours,
                unit='us/msg', baseline_name='mcap Writer.add_message alone',
                baseline_value=baseline)]


def tf_rows(data: bytes) -> list[Row]:
    from mcap_ros2._dynamic import serialize_dynamic
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from kapvik_common.joint_state_io import read_joint_vector
    from kapvik_recording import mcap_schema
    from kapvik_recording.tf_cdr import TF_TYPE, TfSerializer, tf_message

    robot = load_description()
    serializer = TfSerializer(robot)
    arm = serializer.arm
    encode = serialize_dynamic(TF_TYPE, mcap_schema.message_definition(TF_TYPE))[TF_TYPE]

    def generic() -> bytes:   # what the recorder did before the fixed layout
        state = deserialize_message(data, JointState)
        q = read_joint_vector(state, 'position', robot.joint_names)
        return bytes(encode(tf_message(arm.frames, arm.transforms(q), STAMP_NS)))

    if len(generic()) != len(serializer.from_joint_state(data, STAMP_NS)):
        raise RuntimeError('the two /tf paths disagree')   # values: tests/test_recorder.py
    ours = time_per_call(lambda: serializer.from_joint_state(data, STAMP_NS))
    baseline_name = 'rclpy deserialize + matrices + dict + mcap_ros2 encoder'
    return [
        Row(name='/tf of a JointState: CDR in, closed-form poses, TFMessage out', value=ours,
            unit='us/msg', baseline_name=baseline_name, baseline_value=time_per_call(generic),
            target=f'< {TF_TARGET_US:g} us', met=ours < TF_TARGET_US),
    ]


def _recorder(context: Any, output: pathlib.Path, topic: str, derive_tf: bool) -> Any:
    from rclpy.parameter import Parameter

    from kapvik_recording.recorder_node import RecorderNode

    return RecorderNode(context=context, parameter_overrides=[
        Parameter('output', value=str(output)),
        Parameter('topics', Parameter.Type.STRING_ARRAY, [topic]),
        Parameter('derive_tf', value=derive_tf), Parameter('tf_source', value=topic),
        Parameter('queue_depth', value=BURST + 10)])


def callback_rows(folder: pathlib.Path, data: bytes) -> list[Row]:
    """The subscription callback alone (clock, stamp, write; + /tf), without DDS."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        node = _recorder(context, folder / 'callback.mcap', '/bench/true_state', True)
        node.writer.add_topic('/bench/other', 'sensor_msgs/msg/JointState')
        node.writer.add_topic('/bench/true_state', 'sensor_msgs/msg/JointState')
        plain = time_per_call(lambda: node.on_message('/bench/other', True, data))
        true_state = time_per_call(lambda: node.on_true_state('/bench/true_state', True, data))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return [Row(name='recorder callback, a message (clock, stamp, write)', value=plain,
                unit='us/msg'),
            Row(name='recorder callback, a true state and its /tf', value=true_state,
                unit='us/msg')]


Listener = Callable[[Any, str], tuple[Any, Callable[[], int]]]


def burst_cost(make_listener: Listener, repeats: int = 3) -> float:
    """Best of repeats: wall us per message for a listener node (make_listener(context,
    topic) -> (node, count of messages taken)) to take a burst DDS has already delivered."""
    return min(_one_burst(make_listener) for _ in range(repeats))


def _one_burst(make_listener: Listener) -> float:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    topic = '/bench/joint_states'
    context = Context()
    rclpy.init(context=context)
    try:
        talker = rclpy.create_node('bench_talker', context=context)
        publisher = talker.create_publisher(
            JointState, topic, QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE))
        listener, received = make_listener(context, topic)
        executor = EventsExecutor(context=context)
        executor.add_node(talker)
        executor.add_node(listener)
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('the listener did not subscribe')
        message = JointState(name=list(load_description().joint_names),
                             position=[0.1, 0.4, -0.3, 0.05], velocity=[0.0] * 4,
                             effort=[0.0] * 4)
        for tick in range(BURST):
            message.header.stamp.sec = tick
            publisher.publish(message)
        time.sleep(1.0)   # DDS fills the reader's history; only taking it is timed
        start = time.perf_counter()
        while received() < BURST:
            executor.spin_once(timeout_sec=0.5)
            if time.perf_counter() - start > 30.0:
                raise RuntimeError(f'only {received()} of {BURST} messages arrived')
        elapsed = time.perf_counter() - start
        executor.remove_node(listener)
        listener.destroy_node()   # a recorder closes its bag
        return elapsed / BURST * 1e6
    finally:
        rclpy.try_shutdown(context=context)


def node_rows(folder: pathlib.Path) -> list[Row]:
    """The recorder node in process, DDS and executor included, next to a bare listener."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    def bare(context: Any, topic: str) -> tuple[Any, Callable[[], int]]:
        import rclpy

        node = rclpy.create_node('bench_bare_listener', context=context)
        taken = [0]

        def take(_: bytes) -> None:
            taken[0] += 1

        node.create_subscription(JointState, topic, take, QoSProfile(
            depth=BURST + 10, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        return node, lambda: taken[0]

    def recorder(derive_tf: bool) -> Listener:
        def make(context: Any, topic: str) -> tuple[Any, Callable[[], int]]:
            output = pathlib.Path(tempfile.mkdtemp(dir=folder)) / 'burst.mcap'
            node = _recorder(context, output, topic, derive_tf)
            per_message = 2 if derive_tf else 1   # the joint state and its /tf
            return node, lambda: node.writer.message_count // per_message
        return make

    baseline = burst_cost(bare)
    name = 'bare rclpy raw subscription, no work'
    return [Row(name=f'recorder node, burst in process, {label}',
                value=burst_cost(recorder(derive_tf)), unit='us/msg', baseline_name=name,
                baseline_value=baseline)
            for label, derive_tf in (('a message', False), ('a true state + /tf', True))]


REFERENCE_BAG = pathlib.Path(__file__).resolve().parent.parent / 'bags' / 'sample_return'


def _read_seconds(read: Callable[[], int], repeats: int = 3) -> tuple[float, int]:
    """Best wall seconds of repeats reads, and the messages one read yields."""
    best, count = float('inf'), 0
    for _ in range(repeats):
        start = time.perf_counter()
        count = read()
        best = min(best, time.perf_counter() - start)
    return best, count


def reader_rows(bag: pathlib.Path = REFERENCE_BAG) -> list[Row]:
    from mcap.reader import SeekingReader

    from kapvik_recording import bag_reader

    (path,) = bag_reader.mcap_files(bag)
    rows = []
    for label, topics in (('one topic (/plant/joint_states)', ['/plant/joint_states']),
                          ('every topic', None)):
        def ours(topics: list[str] | None = topics) -> int:
            return sum(1 for _ in bag_reader.iter_raw_messages(path, topics))

        def library(topics: list[str] | None = topics) -> int:
            with open(path, 'rb') as stream:
                return sum(1 for _ in SeekingReader(stream).iter_messages(topics=topics))

        (value, count), (baseline, expected) = _read_seconds(ours), _read_seconds(library)
        assert count == expected, (label, count, expected)
        rows.append(Row(name=f'read the reference sortie bag, {label}: {count} messages',
                        value=value, unit='s', baseline_name='mcap SeekingReader.iter_messages',
                        baseline_value=baseline))
    return rows


def run() -> list[Row]:
    data = _joint_state_bytes(load_description().joint_names)
    with tempfile.TemporaryDirectory() as name:
        folder = pathlib.Path(name)
        return (writer_rows(folder, data) + tf_rows(data) + callback_rows(folder, data)
                + node_rows(folder) + reader_rows())


if __name__ == '__main__':
    for row in run():
        baseline = '' if row.baseline_value is None else \
            f'   {row.baseline_name}: {row.baseline_value:.3g} (ratio {row.ratio:.2f})'
        print(f'{row.name:<66}{row.value:>8.3g} {row.unit}{baseline}')
