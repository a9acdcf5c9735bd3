"""recorder_node: a live graph recorded to MCAP, read back by independent readers.

In process: synthetic publishers (volatile and transient local) and the recorder on a
private context. As processes: .venv/bin/recorder_node stopped by SIGINT / SIGTERM (a
complete file), by SIGSTOP for a while (nothing lost of a loop publisher) and by SIGKILL (a
file whose finished chunks are readable).
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest

from bag_helpers import (
    Graph,
    counts,
    joint_state,
    plain,
    read_with_mcap_ros2,
    read_with_rosbags,
    record_live_graph,
    recorder,
    serialize,
    typestore,
)
from kapvik_recording import bag_reader
from ros_helpers import events_executor, spin_until

RECORDER = pathlib.Path(sys.prefix) / 'bin' / 'recorder_node'


def test_records_the_graph_with_qos_stamps_and_tf(ros_context: Any, tmp_path: pathlib.Path,
                                                  robot: Any) -> None:
    from kapvik_dynamics.kinematics import Kinematics

    bag = tmp_path / 'graph'
    graph, positions = record_live_graph(ros_context, bag, robot, ticks=30)
    expected = {topic: len(messages) for topic, messages in graph.sent.items()}
    expected['/tf'] = expected['/plant/joint_states']
    by_rosbags = read_with_rosbags(bag)
    by_mcap = read_with_mcap_ros2(bag)
    recorded = {topic: count for topic, count in counts(by_mcap).items() if topic != '/rosout'}
    assert recorded == expected
    assert {topic: count for topic, count in counts(by_rosbags).items()
            if topic != '/rosout'} == expected
    for topic, messages in graph.sent.items():   # same payloads, in order
        assert [item[2] for item in by_mcap[topic]] == [plain(msg) for msg in messages], topic
    # publishTime = header stamp; logTime = receive time on the node clock (wall here).
    for log_time, publish_time, message in by_mcap['/controller/state']:
        stamp = message['header']['stamp']
        assert publish_time == stamp['sec'] * 1_000_000_000 + stamp['nanosec']
        assert abs(log_time - time.time_ns()) < 60e9
    info = bag_reader.bag_info(bag)
    assert info.complete
    latched = info.topic('/robot_description').offered_qos_profiles
    assert [(qos.reliability, qos.durability) for qos in latched] == \
        [('reliable', 'transient_local')]
    assert info.topic('/plant/joint_states').type_description_hash.startswith('RIHS01_')

    # /tf: the chain of recorded transforms gives the kinematics' tool pose.
    kinematics = Kinematics(robot)
    frames = [robot.base_frame] + [joint.child_link for joint in robot.joints] + \
        [robot.tool_frame]
    for (_, _, tf), position in zip(by_mcap['/tf'], positions, strict=True):
        transforms = tf['transforms']
        assert [(item['header']['frame_id'], item['child_frame_id']) for item in transforms] \
            == list(zip(frames[:-1], frames[1:], strict=True))
        pose = np.eye(4)
        for item in transforms:
            pose = pose @ matrix(item['transform'])
        np.testing.assert_allclose(pose, kinematics.tool_pose(position), atol=1e-12)
    assert [item[1] for item in by_mcap['/tf']] == \
        [item[1] for item in by_mcap['/plant/joint_states']]


def matrix(transform: dict[str, Any]) -> Any:
    x, y, z, w = (transform['rotation'][key] for key in 'xyzw')
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    result = np.eye(4)
    result[:3, :3] = rotation
    result[:3, 3] = [transform['translation'][key] for key in 'xyz']
    return result


def test_tf_frames_match_the_urdf(robot: Any) -> None:
    """Foxglove places the URDF links by /tf: each recorded transform must be the URDF
    joint's origin times its rotation about z, for the same link names."""
    import xml.etree.ElementTree as ElementTree

    from kapvik_description.model import share_directory
    from kapvik_recording.tf_cdr import ArmTransforms

    urdf = ElementTree.parse(share_directory() / 'urdf' / 'kapvik.urdf').getroot()
    joints = {joint.find('child').get('link'): joint for joint in urdf.findall('joint')}
    arm = ArmTransforms(robot)
    q = np.array([0.3, -0.4, 0.7, -0.2])
    pairs = zip(arm.frames, arm.transforms(q), strict=True)
    for index, ((parent, child), transform) in enumerate(pairs):
        joint = joints[child]
        assert joint.find('parent').get('link') == parent
        origin = joint.find('origin')
        roll, pitch, yaw = (float(value) for value in origin.get('rpy').split())
        expected = np.eye(4)
        expected[:3, :3] = rotation_z(yaw) @ rotation_y(pitch) @ rotation_x(roll)
        expected[:3, 3] = [float(value) for value in origin.get('xyz').split()]
        if joint.get('type') == 'revolute':
            turn = np.eye(4)
            turn[:3, :3] = rotation_z(q[index])
            expected = expected @ turn
        np.testing.assert_allclose(transform, expected, atol=1e-12, err_msg=child)


def rotation_x(angle: float) -> Any:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle: float) -> Any:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(angle: float) -> Any:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# -- /tf serialized straight to CDR --------------------------------------------------------------

def _assert_same_transforms(ours: dict[str, Any], reference: dict[str, Any]) -> None:
    """Frames and stamps exactly; poses to rounding, a rotation up to its sign (q ~ -q)."""
    assert len(ours['transforms']) == len(reference['transforms'])
    for mine, theirs in zip(ours['transforms'], reference['transforms'], strict=True):
        assert mine['header'] == theirs['header']
        assert mine['child_frame_id'] == theirs['child_frame_id']
        for key in ('translation', 'rotation'):
            got = np.array(list(mine['transform'][key].values()))
            want = np.array(list(theirs['transform'][key].values()))
            if key == 'rotation' and got @ want < 0.0:
                got = -got
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-15)


def test_tf_bytes_equal_the_generic_encoder_and_decode_everywhere(robot: Any) -> None:
    """TfSerializer's fixed-layout bytes are what mcap_ros2's schema-driven encoder makes
    of their values; rosbags and mcap_ros2's decoder read the same values, which are the
    matrix route's (frames, stamp, pose)."""
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

    from kapvik_recording import mcap_schema
    from kapvik_recording.tf_cdr import TF_TYPE, TfSerializer, tf_message

    definition = mcap_schema.message_definition(TF_TYPE)
    encode = serialize_dynamic(TF_TYPE, definition)[TF_TYPE]
    decode = generate_dynamic(TF_TYPE, definition)[TF_TYPE]
    store = typestore()
    serializer = TfSerializer(robot)
    largest_stamp = (2 ** 31 - 1) * 1_000_000_000 + 999_999_999   # int32 seconds
    for q, stamp_ns in ((np.array([0.3, -0.4, 0.7, -0.2]), 0),
                        (np.zeros(4), 1),
                        (np.array([-2.7, 1.5, -2.6, 0.08]), 1_765_000_000_123_456_789),
                        (np.array([np.pi, -np.pi / 2, 1.9, -1.5]), largest_stamp)):
        data = serializer.serialize(q, stamp_ns)
        reference = tf_message(serializer.arm.frames, serializer.arm.transforms(q), stamp_ns)
        decoded = plain(decode(data))
        assert data == bytes(encode(decoded))
        assert plain(store.deserialize_cdr(data, TF_TYPE)) == decoded
        _assert_same_transforms(decoded, reference)
        assert all(transform['transform']['rotation']['w'] >= 0.0
                   for transform in decoded['transforms'])
    with pytest.raises(ValueError, match='does not fit a ROS Time'):
        serializer.serialize(np.zeros(4), largest_stamp + 1)


def test_joint_positions_are_read_from_the_cdr_bytes(robot: Any) -> None:
    """The fast path (plant layout) and the general reader (other order, big endian) give
    the description-order vector; malformed data raises naming the problem."""
    from rclpy.serialization import serialize_message

    from kapvik_recording.tf_cdr import TfSerializer

    serializer = TfSerializer(robot)
    q = [0.1, -0.2, 0.3, 0.4]
    for frame_id in ('', 'a', 'ab', 'abc', 'abcd', 'arm_base'):   # every padding
        message = joint_state(robot, 7, q)
        message.header.frame_id = frame_id
        data = serialize_message(message)   # rclpy leaves padding bytes uninitialised
        assert serializer.plant_layout_positions(data).tolist() == q
        assert serializer.joint_positions(data).tolist() == q
    reordered = joint_state(robot, 7, q[::-1])
    reordered.name = list(robot.joint_names)[::-1]
    assert serializer.plant_layout_positions(serialize_message(reordered)) is None
    assert serializer.joint_positions(serialize_message(reordered)).tolist() == q
    store = typestore()
    rosbags_state = store.types['sensor_msgs/msg/JointState'](
        header=store.types['std_msgs/msg/Header'](
            stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id='x'),
        name=list(robot.joint_names), position=np.array(q), velocity=np.array([], dtype=float),
        effort=np.array([], dtype=float))
    big_endian = bytes(store.serialize_cdr(rosbags_state, rosbags_state.__msgtype__,
                                           little_endian=False))
    assert serializer.plant_layout_positions(big_endian) is None
    assert serializer.joint_positions(big_endian).tolist() == q
    assert serializer.joint_positions(serialize(store, rosbags_state)).tolist() == q

    good = serialize_message(joint_state(robot, 7, q))
    unknown = joint_state(robot, 7, q)
    unknown.name[0] = 'antenna_joint'
    short = joint_state(robot, 7, q[:3])
    for data, problem in ((serialize_message(unknown), "unknown joints \\['antenna_joint'\\]"),
                          (serialize_message(short), 'position has 3 values for 4'),
                          (good[:-84], 'malformed JointState'),   # ends in position
                          (good[:40], 'malformed JointState'),   # ends in the names
                          (b'\x00\x07' + good[2:], 'not a plain CDR message')):
        with pytest.raises(ValueError, match=problem):
            serializer.joint_positions(data)
    with pytest.raises(ValueError, match='must be finite'):
        serializer.from_joint_state(serialize_message(joint_state(robot, 7, [0.0, np.nan, 0, 0])),
                                    0)


def test_bad_true_state_is_recorded_without_tf(ros_context: Any, tmp_path: pathlib.Path,
                                               robot: Any) -> None:

    graph = Graph(ros_context)
    node = recorder(ros_context, tmp_path / 'bad.mcap', topics=['/plant/joint_states'])
    executor = events_executor(ros_context)
    executor.add_node(graph.node)
    executor.add_node(node)
    bad = joint_state(robot, 1, np.zeros(4))
    bad.name[2] = bad.name[1]   # a duplicate joint name
    try:
        assert spin_until(executor, lambda: node.ready(['/plant/joint_states']), 10.0)
        for message in (joint_state(robot, 0, np.zeros(4)), bad,
                        joint_state(robot, 2, np.full(4, 0.1))):
            graph.publish(graph.true_state, message)
        assert spin_until(executor, lambda: node.writer.topics[
            '/plant/joint_states'].message_count == 3, 10.0)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        graph.node.destroy_node()
    by_mcap = read_with_mcap_ros2(tmp_path / 'bad.mcap')
    assert len(by_mcap['/plant/joint_states']) == 3   # recorded as received
    assert [item[1] for item in by_mcap['/tf']] == [100_000_000_000, 100_020_000_000]


# Under use_sim_time the node's TimeSource reads /clock; with clock_from_stamps (a lockstep
# recorder in a process of its own) the /clock it records sets its clock, and it has no
# other /clock subscription.
@pytest.mark.parametrize('clock', ['use_sim_time', 'clock_from_stamps'])
def test_log_time_is_sim_time_under_use_sim_time(ros_context: Any, tmp_path: pathlib.Path,
                                                 robot: Any, clock: str) -> None:
    import rclpy
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    graph = Graph(ros_context)
    clock_publisher = graph.node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
    topics = ['/joint_states'] + (['/clock'] if clock == 'clock_from_stamps' else [])
    node = recorder(ros_context, tmp_path / 'sim.mcap', topics=topics, derive_tf=False,
                    **{clock: True})
    executor = events_executor(ros_context)
    executor.add_node(graph.node)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: node.ready(topics)
                          and clock_publisher.get_subscription_count() >= 1, 10.0)
        assert clock_publisher.get_subscription_count() == 1
        for tick in range(3):
            now = rclpy.time.Time(seconds=42.0 + tick * 0.01).to_msg()
            clock_publisher.publish(Clock(clock=now))
            assert spin_until(executor, lambda now=now: node.get_clock().now().nanoseconds
                              == now.sec * 1_000_000_000 + now.nanosec, 5.0)
            graph.publish(graph.measured, joint_state(robot, tick, np.zeros(4)))
            assert spin_until(executor, lambda tick=tick: node.writer.message_count
                              == len(topics) * (tick + 1), 5.0)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        graph.node.destroy_node()
    log_times = [raw.log_time_ns for raw in bag_reader.iter_raw_messages(tmp_path / 'sim.mcap')
                 if raw.topic == '/joint_states']
    assert log_times == [42_000_000_000, 42_010_000_000, 42_020_000_000]


def test_topic_list_and_exclude(ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:

    graph = Graph(ros_context)
    node = recorder(ros_context, tmp_path / 'some.mcap',
                    topics=['/joint_states', 'controller/state'], exclude=['/controller/state'],
                    derive_tf=False)
    executor = events_executor(ros_context)
    executor.add_node(graph.node)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: node.ready(['/joint_states']), 10.0)
        assert not node.ready(['/controller/state', '/planned_trajectory'])   # not recorded
        for tick in range(5):
            graph.publish(graph.measured, joint_state(robot, tick, np.zeros(4)))
            graph.publish(graph.true_state, joint_state(robot, tick, np.zeros(4)))
        assert spin_until(executor,
                          lambda: node.writer.topics['/joint_states'].message_count == 5, 10.0)
        assert set(node.recording) == {'/joint_states'}
    finally:
        executor.remove_node(node)
        node.destroy_node()
        graph.node.destroy_node()
    assert {topic.name: topic.message_count
            for topic in bag_reader.bag_info(tmp_path / 'some.mcap').topics} == \
        {'/joint_states': 5}


def test_bad_parameters_are_refused(ros_context: Any, tmp_path: pathlib.Path) -> None:
    from kapvik_common.parameters import ParameterError

    with pytest.raises(ParameterError, match="compression must be one of 'zstd', 'lz4', "
                       "'none', got 'rar'"):
        recorder(ros_context, tmp_path / 'x', compression='rar')
    assert not (tmp_path / 'x').exists()   # refused before a bag was opened


# -- as a process -----------------------------------------------------------------------------

def start_recorder(output: pathlib.Path, *parameters: str) -> subprocess.Popen[bytes]:
    command = [str(RECORDER), '--ros-args', '-p', f'output:={output}',
               '-p', 'topics:=[/joint_states]', '-p', 'derive_tf:=false', *parameters]
    return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, env=dict(os.environ))


def publish_to_process(ros_context: Any, robot: Any, process: subprocess.Popen[bytes],
                       count: int) -> Any:
    """Publish count JointStates once the recorder process subscribed; the graph."""
    from rclpy.duration import Duration

    graph = Graph(ros_context, depth=count)   # a burst: keep all of it until acknowledged
    executor = events_executor(ros_context)
    executor.add_node(graph.node)
    try:
        assert spin_until(executor, lambda: graph.measured.get_subscription_count() >= 1
                          or process.poll() is not None, 20.0), 'the recorder did not subscribe'
        assert process.poll() is None, process.stdout.read().decode() if process.stdout else ''
        for tick in range(count):
            graph.publish(graph.measured, joint_state(robot, tick, np.full(4, tick * 1e-3)))
        assert graph.measured.wait_for_all_acked(Duration(seconds=10.0))
    finally:
        executor.remove_node(graph.node)
    return graph


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_the_bag(ros_context: Any, tmp_path: pathlib.Path, robot: Any,
                                 stop_signal: signal.Signals) -> None:
    bag = tmp_path / 'stopped'
    process = start_recorder(bag)
    try:
        graph = publish_to_process(ros_context, robot, process, 200)
    finally:
        process.send_signal(stop_signal)
        output, _ = process.communicate(timeout=20)
    assert process.returncode == 0, output.decode()
    info = bag_reader.bag_info(bag)
    assert info.complete and (bag / 'metadata.yaml').is_file()
    assert info.topic('/joint_states').message_count == 200
    recorded = read_with_mcap_ros2(bag)['/joint_states']
    assert [item[2] for item in recorded] == [plain(msg) for msg in graph.sent['/joint_states']]
    graph.node.destroy_node()


def test_a_recorder_process_stopped_for_one_and_a_half_seconds_loses_nothing(
        ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:
    """The recorder's whole process, its DDS threads too, gets no CPU for 1.5 s (SIGSTOP;
    in bench_realtime, a CPU hog beside the loop's SCHED_FIFO processes) while a loop topic
    goes on at 100 Hz on the loop's QoS: the bag has every message, none counted lost."""
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    import yaml

    from kapvik_common.qos import LOOP_QOS

    bag = tmp_path / 'stopped'
    process = start_recorder(bag)
    node = rclpy.create_node('loop_publisher', context=ros_context)
    publisher = node.create_publisher(JointState, '/joint_states', LOOP_QOS)
    executor = events_executor(ros_context)
    executor.add_node(node)
    count = 250
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1
                          or process.poll() is not None, 20.0), 'the recorder did not subscribe'
        for tick in range(count):
            if tick == 20:
                process.send_signal(signal.SIGSTOP)
            if tick == 170:   # 1.5 s later: 150 messages published meanwhile
                process.send_signal(signal.SIGCONT)
            publisher.publish(joint_state(robot, tick, np.zeros(4)))
            time.sleep(0.01)
        assert publisher.wait_for_all_acked(Duration(seconds=10.0))
    finally:
        process.send_signal(signal.SIGCONT)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=20)
        executor.remove_node(node)
        node.destroy_node()
    assert process.returncode == 0, output.decode()
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    lost = metadata['rosbag2_bagfile_information']['custom_data']['messages_lost']
    assert bag_reader.bag_info(bag).topic('/joint_states').message_count == count
    assert lost == '0'


def test_sigkill_leaves_readable_finished_chunks(ros_context: Any, tmp_path: pathlib.Path,
                                                 robot: Any) -> None:
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    bag = tmp_path / 'killed.mcap'
    process = start_recorder(bag, '-p', 'flush_period:=0.1', '-p', 'chunk_size:=4096')
    try:
        publish_to_process(ros_context, robot, process, 300).node.destroy_node()

        def recovered() -> list[int]:
            stamps = []
            with open(bag, 'rb') as stream:
                try:
                    for _, _, message in NonSeekingReader(stream).iter_messages(
                            log_time_order=False):
                        stamps.append(message.publish_time)
                except McapError:   # where the unfinished part begins
                    pass
            return stamps

        deadline = time.monotonic() + 10.0
        while len(recovered()) < 300 and time.monotonic() < deadline:
            time.sleep(0.05)   # the recorder finishes a chunk every flush_period
    finally:
        process.kill()
        process.communicate(timeout=10)
    assert process.returncode == -signal.SIGKILL
    stamps = recovered()
    assert stamps == [(100 + tick // 100) * 1_000_000_000 + (tick % 100) * 10_000_000
                      for tick in range(300)]
    info = bag_reader.bag_info(bag)
    assert not info.complete and info.topic('/joint_states').message_count == 300


# -- stalls and losses ------------------------------------------------------------------------

def test_a_recorder_stalled_for_one_and_a_half_seconds_loses_nothing(
        ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:
    """100 Hz on the loop's QoS (reliable, a history of 10 at the publisher) from another
    participant while the recorder's executor is stuck in one write for 1.5 s: DDS takes
    the messages into the recorder's history (queue_depth) on its own threads, none is
    lost, and the status and the bag's metadata say so."""
    import threading

    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState
    import yaml

    from kapvik_common.qos import LOOP_QOS

    bag = tmp_path / 'stalled'
    node = recorder(ros_context, bag, topics=['/joint_states'], derive_tf=False)
    write = node.writer.write
    stalled: list[bool] = []

    def write_stalling_once(topic: str, *args: Any) -> None:
        if topic == '/joint_states' and node.writer.topics[topic].message_count == 20 \
                and not stalled:
            stalled.append(True)
            time.sleep(1.5)
        write(topic, *args)

    node.writer.write = write_stalling_once
    executor = events_executor(ros_context)
    executor.add_node(node)
    other = Context()
    rclpy.init(context=other)
    publisher_node = rclpy.create_node('stall_publisher', context=other)
    publisher = publisher_node.create_publisher(JointState, '/joint_states', LOOP_QOS)
    count = 300

    def publish() -> None:
        for tick in range(count):
            publisher.publish(joint_state(robot, tick, np.zeros(4)))
            time.sleep(0.01)

    thread = threading.Thread(target=publish)
    try:
        assert spin_until(executor, lambda: node.ready(['/joint_states'])
                          and publisher.get_subscription_count() > 0, 20.0)
        thread.start()
        assert spin_until(executor, lambda: node.writer.topics['/joint_states'].message_count
                          == count, 30.0), node.writer.topics['/joint_states'].message_count
        thread.join()
        assert stalled and node.messages_lost == 0
    finally:
        if thread.is_alive():
            thread.join()
        executor.remove_node(node)
        node.destroy_node()
        publisher_node.destroy_node()
        rclpy.try_shutdown(context=other)
    stamps = [item[1] for item in read_with_mcap_ros2(bag)['/joint_states']]
    assert stamps == sorted(stamps) and len(set(stamps)) == count
    custom = yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    assert custom == {'messages_lost': '0'}


def test_lost_messages_are_counted_in_the_status_and_the_bag(
        ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:
    """What the message_lost event of a subscription reports (DDS dropped messages before
    the recorder took them): counted per topic, WARN on /recorder/status, in the bag."""
    from types import SimpleNamespace

    from diagnostic_msgs.msg import DiagnosticStatus
    import yaml

    from kapvik_common.qos import LATCHED_QOS

    graph = Graph(ros_context)
    bag = tmp_path / 'lossy'
    node = recorder(ros_context, bag, topics=['/joint_states'], derive_tf=False)
    statuses: list[Any] = []
    probe = graph.node.create_subscription(DiagnosticStatus, '/recorder/status',
                                           statuses.append, LATCHED_QOS)
    executor = events_executor(ros_context)
    executor.add_node(graph.node)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: node.ready(['/joint_states']), 10.0)
        graph.publish(graph.measured, joint_state(robot, 0, np.zeros(4)))
        assert spin_until(executor, lambda: node.writer.message_count == 1, 10.0)
        node.on_message_lost('/joint_states', SimpleNamespace(total_count=3,
                                                              total_count_change=3))
        node.publish_status()
        assert spin_until(executor, lambda: any(status.level == DiagnosticStatus.WARN
                                                for status in statuses), 10.0)
    finally:
        graph.node.destroy_subscription(probe)
        executor.remove_node(node)
        node.destroy_node()
        graph.node.destroy_node()
    last = statuses[-1]
    values = {item.key: item.value for item in last.values}
    assert values['messages'] == '1' and values['messages_lost'] == '3'
    assert values['lost:/joint_states'] == '3' and values['connected'] == '/joint_states'
    assert last.message == '1 messages on 1 topics, 3 lost'
    custom = yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    assert custom == {'messages_lost': '3', 'lost:/joint_states': '3'}
