"""bag_writer and mcap_schema: rosbag2's MCAP layout, checked with independent readers.

Payloads are serialized by the rosbags library (an implementation independent of rclpy and
of mcap-ros2-support) and read back by rosbags (with our embedded schemas AND with types
registered from the installed .msg files) and by mcap-ros2-support's decoder. The helpers
at the top are shared by the other bag tests (test_recorder, test_replay, test_plot).
"""

from __future__ import annotations

import array
import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys
from collections.abc import Iterable
from typing import Any

import numpy as np
import pytest
import yaml

from kapvik_bringup import bag_reader, mcap_schema
from kapvik_bringup.bag_writer import (
    BagError, BagWriter, QosProfile, parse_qos_profiles, serialize_qos_profiles)

INTERFACES_MSG = pathlib.Path(__file__).resolve().parents[1] / 'src' / 'kapvik_interfaces' / 'msg'
LATCHED = QosProfile(history='unknown', depth=0, durability='transient_local')
VOLATILE = QosProfile(history='unknown', depth=0)
MCAP_CLI = shutil.which('mcap') or ('/tmp/gobin/mcap' if os.path.exists('/tmp/gobin/mcap')
                                    else None)


# -- shared helpers ---------------------------------------------------------------------------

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
            measurement_stale=False), ns
        yield '/plant/status', 'kapvik_interfaces/msg/PlantStatus', types[
            'kapvik_interfaces/msg/PlantStatus'](
            header=header, joint_names=names, saturated=np.abs(command) > limits,
            at_limit=np.zeros(4, dtype=bool), commanded_effort=command,
            saturation_count=tick, rejected_commands=0, braking=False), ns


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


# -- schema text --------------------------------------------------------------------------------

def msg_text(type_name: str) -> str:
    path = mcap_schema.find_definition_file(type_name)
    assert path is not None, type_name
    return path.read_text()


def test_schema_text_is_rosbag2s_complete_definition() -> None:
    delimiter = '=' * 80
    expected = (msg_text('sensor_msgs/msg/JointState')
                + f'\n{delimiter}\nMSG: std_msgs/Header\n' + msg_text('std_msgs/msg/Header')
                + f'\n{delimiter}\nMSG: builtin_interfaces/Time\n'
                + msg_text('builtin_interfaces/msg/Time'))
    assert mcap_schema.message_definition('sensor_msgs/msg/JointState') == expected
    # Dependencies sorted per file, depth first, each once (Header appears once although
    # TransformStamped and nothing else needs it).
    tf_text = mcap_schema.message_definition('tf2_msgs/msg/TFMessage')
    order = [line[5:] for line in tf_text.splitlines() if line.startswith('MSG: ')]
    assert order == ['geometry_msgs/TransformStamped', 'geometry_msgs/Transform',
                     'geometry_msgs/Quaternion', 'geometry_msgs/Vector3', 'std_msgs/Header',
                     'builtin_interfaces/Time']
    assert tf_text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    # The short and the full type name give the same text.
    assert mcap_schema.message_definition('std_msgs/String') == msg_text('std_msgs/msg/String')


def test_field_dependency_rules() -> None:
    text = ('# a comment naming other_pkg/Thing thing\n'
            'uint8 MODE=1            # constants are primitive\n'
            'string<=8 bounded\n'
            'wstring wide\n'
            'Local local             # same package\n'
            'geometry_msgs/Point[] points\n'
            '  std_msgs/Header[<=3] headers\n'
            'float64[4] fixed\n')
    assert mcap_schema.field_dependencies(text, 'my_pkg') == [
        'geometry_msgs/Point', 'my_pkg/Local', 'std_msgs/Header']


def test_missing_or_malformed_types_raise_naming_them() -> None:
    with pytest.raises(mcap_schema.SchemaError, match='no_such_pkg/msg/Nope'):
        mcap_schema.message_definition('no_such_pkg/msg/Nope')
    with pytest.raises(mcap_schema.SchemaError, match='not a ROS type name'):
        mcap_schema.message_definition('JointState')
    with pytest.raises(mcap_schema.SchemaError, match='missing_pkg'):
        mcap_schema.message_definition('x/msg/Y', extra_definitions={
            'x/msg/Y': 'missing_pkg/Z z\n'})


def test_header_stamp_is_read_from_the_cdr_bytes() -> None:
    store = typestore()
    message = store.types['sensor_msgs/msg/JointState'](
        header=stamp(store, 12_000_000_345), name=['a'], position=np.array([1.0]),
        velocity=np.array([], dtype=float), effort=np.array([], dtype=float))
    little = serialize(store, message)
    big = bytes(store.serialize_cdr(message, message.__msgtype__, little_endian=False))
    assert little[:2] == b'\x00\x01' and big[:2] == b'\x00\x00'
    assert mcap_schema.header_stamp_ns(little) == 12_000_000_345
    assert mcap_schema.header_stamp_ns(big) == 12_000_000_345
    assert mcap_schema.header_stamp_ns(little[:11]) is None
    assert mcap_schema.header_stamp_ns(b'\x00\x07' + little[2:]) is None   # not plain CDR
    assert mcap_schema.starts_with_header('sensor_msgs/msg/JointState')
    assert mcap_schema.starts_with_header('kapvik_interfaces/msg/PlannerStatus')  # after consts
    assert not mcap_schema.starts_with_header('std_msgs/msg/String')
    assert not mcap_schema.starts_with_header('rosgraph_msgs/msg/Clock')


# -- QoS metadata -------------------------------------------------------------------------------

def test_qos_profiles_round_trip_in_rosbag2_yaml() -> None:
    profiles = (LATCHED, QosProfile(history='keep_last', depth=7, reliability='best_effort',
                                    lifespan_ns=1_500_000_000))
    text = serialize_qos_profiles(profiles)
    items = yaml.safe_load(text)
    assert items[0]['durability'] == 'transient_local' and items[0]['history'] == 'unknown'
    assert items[1]['lifespan'] == {'sec': 1, 'nsec': 500_000_000}
    assert items[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert set(items[0]) == {'history', 'depth', 'reliability', 'durability', 'deadline',
                             'lifespan', 'liveliness', 'liveliness_lease_duration',
                             'avoid_ros_namespace_conventions'}
    assert parse_qos_profiles(text) == profiles
    # Metadata before version 9 stored the rmw enum numbers.
    old = yaml.safe_dump([dict(items[0], history=1, reliability=2, durability=1,
                               liveliness=1)])
    assert parse_qos_profiles(old)[0] == dataclasses.replace(
        LATCHED, history='keep_last', reliability='best_effort')
    with pytest.raises(BagError, match='durability'):
        QosProfile(durability='sticky')
    with pytest.raises(BagError, match='malformed'):
        parse_qos_profiles('- {history: keep_last}\n')


# -- whole bags ---------------------------------------------------------------------------------

def test_round_trip_through_independent_readers(tmp_path: pathlib.Path, robot: Any) -> None:
    bag = tmp_path / 'run'
    written = write_synthetic_bag(bag, robot, ticks=40)
    assert sorted(path.name for path in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']

    by_rosbags = read_with_rosbags(bag)
    by_mcap = read_with_mcap_ros2(bag)
    assert counts(by_rosbags) == written
    assert counts(by_mcap) == written
    store = typestore()
    expected = {}
    for topic, _, message, stamp_ns in synthetic_run(store, robot, 40):
        expected.setdefault(topic, []).append((stamp_ns, plain(message)))
    for topic, items in expected.items():
        assert [item[1] for item in by_rosbags[topic]] == [item[1] for item in items], topic
        assert [item[2] for item in by_mcap[topic]] == [item[1] for item in items], topic
        assert [item[1] for item in by_mcap[topic]] == [item[0] for item in items], topic

    info = bag_reader.bag_info(bag)
    assert info.complete and info.profile == 'ros2' and info.compression == ('zstd',)
    assert {topic.name: topic.message_count for topic in info.topics} == written
    assert info.topic('/robot_description').offered_qos_profiles == (LATCHED,)
    assert info.ros_distro == 'jazzy'

    from mcap.reader import make_reader
    with open(bag / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert {schema.encoding for schema in summary.schemas.values()} == {'ros2msg'}
        assert {channel.message_encoding for channel in summary.channels.values()} == {'cdr'}
        assert len(summary.schemas) == 4   # one per type, /joint_states shares JointState
        metadata = [record for record in reader.iter_metadata() if record.name == 'rosbag2']
    assert len(metadata) == 1
    serialized = yaml.safe_load(metadata[0].metadata['serialized_metadata'])
    on_disk = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert serialized == on_disk
    assert on_disk['version'] == 9 and on_disk['message_count'] == sum(written.values())


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_single_file_bag(tmp_path: pathlib.Path, compression: str) -> None:
    from rosbags.rosbag2 import Reader

    store = typestore()
    path = tmp_path / 'one.mcap'
    with BagWriter(path, compression=compression) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        writer.add_topic('/silent', 'std_msgs/msg/String')   # never published: no channel
        for index in range(5):
            writer.write('/chatter', serialize(store, store.types['std_msgs/msg/String'](
                data=f'hello {index}')), 100 + index)
    with Reader(path) as reader:
        assert reader.message_count == 5
        texts = [store.deserialize_cdr(raw, 'std_msgs/msg/String').data
                 for _, _, raw in reader.messages()]
    assert texts == [f'hello {index}' for index in range(5)]
    info = bag_reader.bag_info(path)
    assert info.compression == (compression,) and info.duration == pytest.approx(4e-9)
    assert [raw.publish_time_ns for raw in bag_reader.iter_raw_messages(path)] == \
        [100, 101, 102, 103, 104]   # no header: publishTime = logTime


def test_writer_rejects_bad_input(tmp_path: pathlib.Path) -> None:
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'a', compression='gzip')
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagError, match='not empty'):
        BagWriter(tmp_path / 'full')
    with BagWriter(tmp_path / 'b') as writer:
        with pytest.raises(BagError, match='add_topic first'):
            writer.write('/nope', b'\x00\x01\x00\x00', 1)
        writer.add_topic('/s', 'std_msgs/msg/String')
        with pytest.raises(BagError, match='log time'):
            writer.write('/s', b'\x00\x01\x00\x00', -1)
        with pytest.raises(BagError, match='already recorded as std_msgs/msg/String'):
            writer.add_topic('/s', 'std_msgs/msg/Bool')
        with pytest.raises(BagError, match='no .msg definition'):
            writer.add_topic('/t', 'nowhere_msgs/msg/Thing')
        with pytest.raises(BagError, match='absolute'):
            writer.add_topic('relative', 'std_msgs/msg/String')
    with pytest.raises(BagError, match='closed'):
        writer.write('/s', b'\x00\x01\x00\x00', 1)


def test_flushed_chunks_survive_a_crash(tmp_path: pathlib.Path) -> None:
    """A copy of the file taken mid-recording (what a SIGKILL leaves) holds every chunk
    finished so far, readable by the mcap library's non-seeking reader."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    store = typestore()
    path = tmp_path / 'live.mcap'
    writer = BagWriter(path, chunk_size=4096)
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    for index in range(300):
        writer.write('/chatter', serialize(store, store.types['std_msgs/msg/String'](
            data=f'message {index:04d} ' + 'x' * 40)), 1_000 + index)
    writer.flush()
    crashed = tmp_path / 'crashed.mcap'
    shutil.copyfile(path, crashed)
    writer.close()

    recovered = []
    with open(crashed, 'rb') as stream:
        try:
            for _, _, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                recovered.append(message.log_time)
        except McapError:   # the end of a file without summary
            pass
    assert recovered == [1_000 + index for index in range(300)]
    info = bag_reader.bag_info(crashed)
    assert not info.complete and info.message_count == 300 and info.chunk_count > 5
    assert len(list(bag_reader.iter_raw_messages(crashed))) == 300


@pytest.mark.skipif(MCAP_CLI is None, reason='the mcap Go CLI is not installed (go install '
                    'github.com/foxglove/mcap/go/cli/mcap is refused by the Go module proxy '
                    'here; put a release binary named mcap on PATH to run this check)')
def test_mcap_doctor_accepts_the_bag(tmp_path: pathlib.Path, robot: Any) -> None:
    write_synthetic_bag(tmp_path / 'run', robot, ticks=20)
    result = subprocess.run([str(MCAP_CLI), 'doctor', str(tmp_path / 'run' / 'run_0.mcap')],
                            capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'error' not in (result.stdout + result.stderr).lower(), result.stdout


if __name__ == '__main__':
    raise SystemExit(pytest.main([__file__, '-q', *sys.argv[1:]]))
