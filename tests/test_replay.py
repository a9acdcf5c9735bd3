"""replay_node and `kapvik replay`: a bag played into a fresh recorder gives the same bag.

Source bags are written with rosbags-serialized payloads; the replay publishes those bytes
unchanged and a recorder in the same process records them again. With /clock the replay
drives use_sim_time nodes.
"""

from __future__ import annotations

import pathlib
import subprocess
import sys
from typing import Any

import pytest

from bag_helpers import (
    LATCHED,
    VOLATILE,
    read_with_mcap_ros2,
    read_with_rosbags,
    serialize,
    synthetic_run,
    typestore,
)
from kapvik_recording import bag_reader
from kapvik_recording.bag_writer import BagWriter
from ros_helpers import events_executor, spin_until

KAPVIK = pathlib.Path(sys.prefix) / 'bin' / 'kapvik'
TICKS = 50          # 0.5 s of a 100 Hz run


def source_bag(path: pathlib.Path, robot: Any) -> dict[str, int]:
    """A recorded-looking bag: latched description, the run's topics and their /tf (as the
    recorder derives it)."""
    from kapvik_recording.tf_cdr import TF_QOS, TF_TYPE, TfSerializer

    store = typestore()
    tf = TfSerializer(robot)
    written: dict[str, int] = {'/robot_description': 1}
    with BagWriter(path) as writer:
        writer.add_topic('/robot_description', 'std_msgs/msg/String', [LATCHED])
        writer.add_topic('/tf', TF_TYPE, [TF_QOS])
        writer.write('/robot_description', serialize(
            store, store.types['std_msgs/msg/String'](data='<robot name="kapvik_arm"/>')), 5)
        for topic, type_name, message, stamp_ns in synthetic_run(store, robot, TICKS):
            writer.add_topic(topic, type_name, [VOLATILE])
            log_time = 1_000_000_000 + stamp_ns + 1_000 * (written.get(topic, 0) % 7)
            writer.write(topic, serialize(store, message), log_time, stamp_ns)
            written[topic] = written.get(topic, 0) + 1
            if topic == '/plant/joint_states':
                writer.write('/tf', tf.serialize(message.position, stamp_ns), log_time,
                             stamp_ns)
                written['/tf'] = written.get('/tf', 0) + 1
    return written


def replay_node(context: Any, bag: pathlib.Path, **parameters: Any) -> Any:
    from rclpy.parameter import Parameter

    from kapvik_recording.replay_node import ReplayNode

    overrides = [Parameter('bag', value=str(bag))]
    overrides += [Parameter(name, Parameter.Type.STRING_ARRAY, value) if isinstance(value, list)
                  else Parameter(name, value=value) for name, value in parameters.items()]
    return ReplayNode(context=context, parameter_overrides=overrides)


def stamp_of(joint_state_cdr: bytes) -> int:
    """The header stamp (ns) of a serialized sensor_msgs/JointState."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    stamp = deserialize_message(joint_state_cdr, JointState).header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def steady_receiver(context: Any, topic: str) -> tuple[Any, dict[int, int]]:
    """A node that notes the steady-clock time (ns) at which each JointState on topic
    arrives, by header stamp: the clock the replay paces itself by."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    steady = Clock(clock_type=ClockType.STEADY_TIME)
    received_at: dict[int, int] = {}
    node = rclpy.create_node('steady_receiver', context=context)

    def on_message(msg: JointState) -> None:
        received_at[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = \
            steady.now().nanoseconds

    node.create_subscription(JointState, topic, on_message, QoSProfile(depth=1000))
    return node, received_at


def test_replay_into_a_fresh_recorder_reproduces_the_bag(ros_context: Any,
                                                         tmp_path: pathlib.Path,
                                                         robot: Any) -> None:
    from rclpy.parameter import Parameter

    from kapvik_recording.recorder_node import RecorderNode

    source = tmp_path / 'source'
    written = source_bag(source, robot)
    copy = tmp_path / 'copy'
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(copy)),
        Parameter('exclude', value=['/parameter_events', '/rosout'])])
    # steady receive time (the replay's own pacing clock) of each true state, by stamp
    listener, received_at = steady_receiver(ros_context, '/plant/joint_states')
    # it starts once the recorder subscribes to every topic (no guessing a start delay)
    # all but /tf, which the recorder derives from the true states (and ignores from others)
    replay = replay_node(ros_context, source, rate=4.0, start_delay=0.2, wait_for_subscribers=1,
                         topics=[topic for topic in written if topic != '/tf'])
    assert '/tf' not in replay.publishers_by_topic
    executor = events_executor(ros_context)
    executor.add_node(recorder)
    executor.add_node(listener)
    executor.add_node(replay)
    try:
        assert spin_until(executor, lambda: replay.finished, 20.0)
        assert replay.wait_for_delivery()
        assert spin_until(executor, lambda: recorder.writer.message_count == sum(
            written.values()), 10.0), recorder.writer.topics
        assert spin_until(executor, lambda: len(received_at) == written['/plant/joint_states'],
                          10.0)
    finally:
        for node in (recorder, listener, replay):
            executor.remove_node(node)
            node.destroy_node()
    assert replay.published_count == sum(written.values()) - written['/tf']

    original = read_with_mcap_ros2(source)
    again = read_with_mcap_ros2(copy)
    assert {topic: len(items) for topic, items in again.items()} == written
    for topic, items in original.items():
        # Same payloads; same header stamps (publishTime) where there is a header; logTime
        # is the new receive time.
        assert [item[2] for item in again[topic]] == [item[2] for item in items], topic
        if 'header' in items[0][2]:
            assert [item[1] for item in again[topic]] == [item[1] for item in items], topic
    assert {topic: len(items) for topic, items in read_with_rosbags(copy).items()} == written
    # The latched topic was replayed transient local and recorded as such.
    qos = bag_reader.bag_info(copy).topic('/robot_description').offered_qos_profiles
    assert [profile.durability for profile in qos] == ['transient_local']
    # Pacing: each message is due at the recorded spacing divided by the rate, and none
    # arrives before it is due (how late is the machine's business, not asserted).
    recorded = [(raw.log_time_ns, stamp_of(raw.data)) for raw in
                bag_reader.iter_raw_messages(source, ['/plant/joint_states'])]
    first_log_time = recorded[0][0]
    for log_time, stamp in recorded:
        due = replay.due_ns(log_time)
        assert due - replay.due_ns(first_log_time) == int((log_time - first_log_time) / 4.0)
        assert received_at[stamp] >= due, (stamp, received_at[stamp] - due)


def test_clock_drives_a_use_sim_time_node(ros_context: Any, tmp_path: pathlib.Path,
                                          robot: Any) -> None:
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    source = tmp_path / 'source'
    source_bag(source, robot)
    last_log_time = last_log_time_of(source, '/plant/joint_states')
    listener = rclpy.create_node('sim_time_listener', context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    clock_messages: list[int] = []
    listener.create_subscription(Clock, '/clock', lambda msg: clock_messages.append(
        msg.clock.sec * 1_000_000_000 + msg.clock.nanosec), QoSProfile(depth=1000))
    listener.create_subscription(JointState, '/plant/joint_states', lambda msg: None,
                                 QoSProfile(depth=10))
    # it starts once the listener subscribes (no guessing a start delay)
    replay = replay_node(ros_context, source, rate=10.0, clock=True, start_delay=0.2,
                         topics=['/plant/joint_states'], wait_for_subscribers=1)
    executor = events_executor(ros_context)
    executor.add_node(listener)
    executor.add_node(replay)
    seen: list[int] = []

    def sample_clock() -> bool:
        seen.append(listener.get_clock().now().nanoseconds)
        return replay.finished

    try:
        assert listener.get_clock().now().nanoseconds == 0
        assert spin_until(executor, sample_clock, 20.0)
        assert spin_until(executor, lambda: listener.get_clock().now().nanoseconds
                          == last_log_time, 10.0)
        assert spin_until(executor, lambda: clock_messages[-1:] == [last_log_time], 10.0)
    finally:
        executor.remove_node(listener)
        executor.remove_node(replay)
        listener.destroy_node()
        replay.destroy_node()
    # /clock carried every recorded logTime, in order, and the node's time never went back
    log_times = [raw.log_time_ns for raw in
                 bag_reader.iter_raw_messages(source, ['/plant/joint_states'])]
    assert clock_messages == log_times
    advancing = [value for value in seen if value > 0]
    assert advancing == sorted(advancing) and set(advancing) <= set(log_times)


def last_log_time_of(bag: pathlib.Path, topic: str) -> int:
    return max(raw.log_time_ns for raw in bag_reader.iter_raw_messages(bag, [topic]))


def test_bad_requests_are_refused(ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:
    source = tmp_path / 'source'
    source_bag(source, robot)
    with pytest.raises(ValueError, match='has no topic /nope'):
        replay_node(ros_context, source, topics=['/nope'])
    with pytest.raises(ValueError, match='no bag at'):
        replay_node(ros_context, tmp_path / 'missing')
    from kapvik_recording.replay_node import ReplayNode
    with pytest.raises(ValueError, match='bag is required'):
        ReplayNode(context=ros_context)
    for flags, message in ((['--rate', '0'], '--rate must be > 0'),
                           (['--wait-for-subscribers', '-1'], '--wait-for-subscribers must be')):
        result = subprocess.run([str(KAPVIK), 'replay', str(source), *flags],
                                capture_output=True, text=True, timeout=30)
        assert result.returncode == 2 and message in result.stderr, result.stderr


def test_kapvik_replay_command_plays_the_bag(ros_context: Any, tmp_path: pathlib.Path,
                                             robot: Any) -> None:
    """`kapvik replay BAG --topics .. --clock` as a process, heard by an in-process node."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    source = tmp_path / 'source'
    written = source_bag(source, robot)
    listener = rclpy.create_node('replay_listener', context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    received: list[Any] = []
    listener.create_subscription(JointState, '/joint_states', received.append,
                                 QoSProfile(depth=100))
    executor = events_executor(ros_context)
    executor.add_node(listener)
    # --wait-for-subscribers: the listener is in this process, and discovery across
    # processes can outlast any start delay on a loaded machine
    process = subprocess.Popen([str(KAPVIK), 'replay', str(source), '--rate', '5', '--clock',
                                '--topics', '/joint_states', '--start-delay', '0.2',
                                '--wait-for-subscribers', '1'],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT)
    try:
        assert spin_until(executor, lambda: process.poll() is not None, 25.0)
        spin_until(executor, lambda: len(received) == written['/joint_states'], 30.0)
        sim_time = listener.get_clock().now().nanoseconds
    finally:
        if process.poll() is None:
            process.kill()
        output = process.communicate(timeout=10)[0].decode()
        executor.remove_node(listener)
        listener.destroy_node()
    assert process.returncode == 0, output
    assert len(received) == written['/joint_states'], output
    assert sim_time == last_log_time_of(source, '/joint_states')


def test_replay_waits_for_its_subscribers(ros_context: Any, tmp_path: pathlib.Path,
                                          robot: Any) -> None:
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    source = tmp_path / 'source'
    written = source_bag(source, robot)
    replay = replay_node(ros_context, source, rate=10.0, start_delay=0.0,
                         topics=['/joint_states'], wait_for_subscribers=1)
    listener = rclpy.create_node('late_listener', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(replay)
    executor.add_node(listener)
    received: list[Any] = []
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    # the last message's due time, plus a few of the replay's timer ticks
    all_due = replay.due_ns(last_log_time_of(source, '/joint_states')) \
        + 5 * replay.timer.timer_period_ns
    try:
        # nobody listens: by now the replay would have published the whole bag
        assert spin_until(executor, lambda: steady.now().nanoseconds > all_due, 30.0)
        assert replay.published_count == 0 and not replay.finished
        listener.create_subscription(JointState, '/joint_states', received.append,
                                     QoSProfile(depth=100))
        assert spin_until(executor, lambda: replay.finished, 10.0)
        assert spin_until(executor, lambda: len(received) == written['/joint_states'], 5.0)
    finally:
        for node in (replay, listener):
            executor.remove_node(node)
            node.destroy_node()


def test_loop_starts_over(ros_context: Any, tmp_path: pathlib.Path, robot: Any) -> None:

    source = tmp_path / 'source'
    written = source_bag(source, robot)
    replay = replay_node(ros_context, source, rate=50.0, loop=True, start_delay=0.0,
                         topics=['/joint_states'])
    executor = events_executor(ros_context)
    executor.add_node(replay)
    try:
        assert spin_until(executor, lambda: replay.loops >= 3, 10.0)
    finally:
        executor.remove_node(replay)
        replay.destroy_node()
    assert not replay.finished
    assert written['/joint_states'] * 3 <= replay.published_count \
        < written['/joint_states'] * 4
