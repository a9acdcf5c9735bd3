"""bag_writer and mcap_schema: rosbag2's MCAP layout, checked with independent readers.

Payloads are serialized by the rosbags library and read back by rosbags (with our embedded
schemas AND with types registered from the installed .msg files) and by mcap-ros2-support's
decoder (helpers in bag_helpers). Bags written by the writer and by the real recorder node
pass tools/mcap_check, the project's stand-in for `mcap doctor`, which must also find
damage in them.
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil
import struct
import sys
from typing import Any

import numpy as np
import pytest
import yaml

from bag_helpers import (
    LATCHED,
    build_mcap_check,
    counts,
    plain,
    read_with_mcap_ros2,
    read_with_rosbags,
    record_live_graph,
    run_mcap_check,
    serialize,
    stamp,
    synthetic_run,
    typestore,
    write_synthetic_bag,
)
from kapvik_recording import bag_reader, mcap_schema
from kapvik_recording.bag_writer import (
    BagError,
    BagWriter,
    QosProfile,
    parse_qos_profiles,
    serialize_qos_profiles,
)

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


def test_series_decoded_by_rclpy_equal_mcap_ros2s_and_several_topics_read_in_one_pass(
        tmp_path: pathlib.Path, robot: Any) -> None:
    bag = tmp_path / 'run'
    write_synthetic_bag(bag, robot, ticks=40)
    requests = {'/plant/joint_states': ('position', 'velocity', 'effort'),
                '/controller/state': ('reference_position', 'torque_command', 'tracking')}
    together = bag_reader.read_topics_series(bag, requests, robot.joint_names)
    for topic, fields in requests.items():
        alone = bag_reader.read_topic_series(bag, topic, fields, robot.joint_names)
        assert len(together[topic]) == len(alone) == 40
        for name in fields:
            np.testing.assert_array_equal(together[topic][name], alone[name])
        by_mcap_ros2 = [item.message for item in bag_reader.iter_decoded_messages(bag, [topic])]
        for name in fields:
            rows = np.array([np.asarray(getattr(message, name), dtype=float)
                             for message in by_mcap_ros2])
            np.testing.assert_array_equal(alone[name], rows)
    native = next(bag_reader.iter_decoded_messages(bag, ['/controller/state'], native=True))
    assert type(native.message).__module__.startswith('kapvik_interfaces.msg')


def test_series_of_messages_written_out_of_log_time_order_come_in_log_time_order(
        tmp_path: pathlib.Path, robot: Any) -> None:
    """read_topics_series reads in the file's order and sorts each topic itself: the same
    rows as the reader's log time order (ties kept in the order of writing)."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from kapvik_common.joint_state_io import joint_state_msg

    path = tmp_path / 'shuffled.mcap'
    log_times = [30, 10, 20, 20, 0]
    with BagWriter(path) as writer:
        writer.add_topic('/plant/joint_states', 'sensor_msgs/msg/JointState')
        for index, log_time in enumerate(log_times):
            message = joint_state_msg(robot.joint_names, Time(), position=[float(index)] * 4)
            writer.write('/plant/joint_states', serialize_message(message), log_time)
    series = bag_reader.read_topic_series(path, '/plant/joint_states', ['position'])
    ordered = list(bag_reader.iter_decoded_messages(path, native=True))
    assert [round(time * 1e9) for time in series.log_time] == [0, 10, 20, 20, 30]
    assert series['position'][:, 0].tolist() == [4.0, 1.0, 2.0, 3.0, 0.0]
    assert [item.message.position[0] for item in ordered] == [4.0, 1.0, 2.0, 3.0, 0.0]
    # a dotted name reaches into nested messages
    nested = bag_reader.read_topic_series(path, '/plant/joint_states', ['header.stamp.sec'])
    assert nested['header.stamp.sec'].tolist() == [0.0] * 5
    with pytest.raises(bag_reader.BagReadError, match="no field 'header.stamp.minute'"):
        bag_reader.read_topic_series(path, '/plant/joint_states', ['header.stamp.minute'])


def test_a_schema_other_than_the_installed_types_is_decoded_from_the_bag() -> None:
    definition = mcap_schema.cached_message_definition('sensor_msgs/msg/JointState')
    assert bag_reader._native_type('sensor_msgs/msg/JointState', definition.encode()) \
        is not None
    older = definition.replace('float64[] effort', 'float64[] torque')
    assert older != definition
    assert bag_reader._native_type('sensor_msgs/msg/JointState', older.encode()) is None
    assert bag_reader._native_type('no_such_msgs/msg/Thing', b'int32 a') is None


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
    # a window of log time, with the summary's chunk index and without one
    for bag in (path, crashed):
        window = bag_reader.iter_decoded_messages(bag, ['/chatter'], window_ns=(1_100, 1_200))
        assert [decoded.log_time_ns for decoded in window] == list(range(1_100, 1_200)), bag


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_the_writers_messages_are_mcaps_byte_for_byte(compression: str) -> None:
    """bag_writer's add_message (one struct.pack a record) against mcap's own Writer: the
    same file for messages on several channels, out of log time order, over many chunks."""
    import io

    from mcap.writer import Writer

    from kapvik_recording.bag_writer import COMPRESSIONS, _ChunkWriter

    def written(writer_class: type[Writer]) -> tuple[bytes, Writer]:
        stream = io.BytesIO()
        writer = writer_class(stream, chunk_size=1024, compression=COMPRESSIONS[compression])
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(name='std_msgs/msg/String', encoding='ros2msg',
                                        data=b'string data')
        channels = [writer.register_channel(topic=f'/t{index}', message_encoding='cdr',
                                            schema_id=schema) for index in range(3)]
        for index in range(500):
            log_time = 10_000 + index - (index % 9) * 30
            writer.add_message(channel_id=channels[index % 3 if index % 4 else 0],
                               log_time=log_time, data=bytes(index % 40) + b'x',
                               publish_time=log_time + 5, sequence=index)
        writer.finish()
        return stream.getvalue(), writer

    ours, writer = written(_ChunkWriter)
    assert writer.fast      # this mcap's private bookkeeping was found (mcap 1.6)
    assert ours == written(Writer)[0]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_the_chunk_index_reader_yields_what_mcaps_reader_yields(
        tmp_path: pathlib.Path, compression: str) -> None:
    """chunk_reader against mcap's SeekingReader: the same (topic, message) sequence for
    every selection of topics and window, in log time order and in file order, over chunks
    whose times overlap (messages written out of log time order)."""
    from mcap.reader import SeekingReader

    from kapvik_recording import chunk_reader

    path = tmp_path / 'chunks.mcap'
    topics = ('/a', '/b', '/c')
    with BagWriter(path, compression=compression, chunk_size=1024) as writer:
        for topic in topics:
            writer.add_topic(topic, 'std_msgs/msg/String')
        for index in range(600):
            log_time = 1_000 + index + (index % 7) * 40   # later chunks reach back in time
            writer.write(topics[index % 3 if index % 5 else 0],
                         bytes(range(index % 50)) + index.to_bytes(4, 'little'), log_time)

    def read(reader: Any) -> list[tuple[str, int, int, int, bytes]]:
        return [(channel.topic, message.log_time, message.sequence, message.publish_time,
                 message.data) for _, channel, message in reader]

    with open(path, 'rb') as stream:
        summary = SeekingReader(stream).get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 10
        for selected in (None, ['/a'], ['/b', '/c'], ['/none']):
            for window in ((None, None), (1_100, 1_300), (1_150, 1_151), (5_000, None)):
                for ordered in (True, False):
                    stream.seek(0)   # where mcap's reader expects the file
                    expected = read(SeekingReader(stream).iter_messages(
                        topics=selected, log_time_order=ordered,
                        starting_at=window[0], ending_before=window[1]))
                    ours = read(chunk_reader.indexed_messages(
                        stream, summary, None if selected is None else set(selected),
                        ordered, *window))
                    assert ours == expected, (selected, window, ordered)
                    if selected is None and window == (None, None):
                        assert len(ours) == 600


# -- tools/mcap_check: the mcap doctor stand-in -------------------------------------------------

@pytest.fixture(scope='session')
def mcap_check(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """tools/mcap_check, built once per test session (skips without Go or its modules)."""
    return build_mcap_check(tmp_path_factory.mktemp('mcap_check'))


def channel_counts(report: str) -> dict[str, int]:
    """{topic: count} from mcap_check -v lines '<file>: channel <id> <topic>: <n> messages'."""
    result = {}
    for line in report.splitlines():
        words = line.split()
        if len(words) == 6 and words[1] == 'channel' and words[5] == 'messages':
            result[words[3].rstrip(':')] = int(words[4])
    return result


def test_mcap_check_accepts_a_bag_of_the_recorder_node(mcap_check: pathlib.Path,
                                                       ros_context: Any, tmp_path: pathlib.Path,
                                                       robot: Any) -> None:
    bag = tmp_path / 'recorded'
    graph, _ = record_live_graph(ros_context, bag, robot, ticks=40)
    result = run_mcap_check(mcap_check, '-v', '-strict-order', bag / 'recorded_0.mcap')
    assert result.returncode == 0, result.stdout + result.stderr
    assert ': OK: profile "ros2"' in result.stdout and ', 0 warnings' in result.stdout
    recorded = {topic: count for topic, count in channel_counts(result.stdout).items()
                if topic != '/rosout'}
    expected = {topic: len(messages) for topic, messages in graph.sent.items()}
    assert recorded == dict(expected, **{'/tf': expected['/plant/joint_states']})


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_mcap_check_accepts_writer_bags(mcap_check: pathlib.Path, tmp_path: pathlib.Path,
                                        robot: Any, compression: str) -> None:
    path = tmp_path / 'run.mcap'
    store = typestore()
    with BagWriter(path, compression=compression, chunk_size=4096) as writer:
        writer.add_topic('/never', 'std_msgs/msg/String')   # declared, no message
        for topic, type_name, message, stamp_ns in synthetic_run(store, robot, 30):
            writer.add_topic(topic, type_name)
            writer.write(topic, serialize(store, message), 1_000 + stamp_ns, stamp_ns)
    result = run_mcap_check(mcap_check, '-v', '-strict-order', path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert channel_counts(result.stdout) == {'/plant/joint_states': 30, '/joint_states': 30,
                                             '/controller/state': 30, '/plant/status': 30}
    assert ' in 1 chunks' not in result.stdout   # several chunks, each checked


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset, body length) of the top-level records of an MCAP file."""
    records, offset = [], 8
    while offset + 9 <= len(data) - 8:
        opcode, length = struct.unpack_from('<BQ', data, offset)
        records.append((opcode, offset, length))
        offset += 9 + length
    return records


def test_mcap_check_finds_damage(mcap_check: pathlib.Path, tmp_path: pathlib.Path,
                                 robot: Any) -> None:
    """Each kind of damage is reported (exit status 1) with what is wrong."""
    bag = tmp_path / 'run'
    write_synthetic_bag(bag, robot, ticks=20)
    original = (bag / 'run_0.mcap').read_bytes()
    records = mcap_records(original)
    chunk = next(record for record in records if record[0] == 0x06)
    statistics = next(record for record in records if record[0] == 0x0B)
    message_index = next(record for record in records if record[0] == 0x07)

    def damaged(name: str, change: Any) -> str:
        data = bytearray(original)
        change(data)
        path = tmp_path / f'{name}.mcap'
        path.write_bytes(data)
        result = run_mcap_check(mcap_check, path)
        assert result.returncode == 1, result.stdout
        return result.stdout

    def flip_chunk_byte(data: bytearray) -> None:
        data[chunk[1] + 9 + chunk[2] // 2] ^= 0xFF

    def statistics_count(data: bytearray) -> None:   # message_count, the first field
        struct.pack_into('<Q', data, statistics[1] + 9, 999)

    def index_offset(data: bytearray) -> None:   # channel u16, byte length u32, (time, offset)
        struct.pack_into('<Q', data, message_index[1] + 9 + 6 + 8, 3)

    assert 'the chunk at offset' in damaged('flipped', flip_chunk_byte)
    report = damaged('statistics', statistics_count)
    assert 'Statistics count 999 messages, the file has 81' in report
    assert 'summary CRC' in report
    assert 'points at no message of this channel' in damaged('index', index_offset)
    assert 'a truncated file' in damaged('killed', lambda data: data.__delitem__(
        slice(len(data) // 2, None)))
    assert 'not exactly the closing magic' in damaged('trailing', lambda data: data.extend(b'x'))
    assert run_mcap_check(mcap_check).returncode == 2   # no file: usage


if __name__ == '__main__':
    raise SystemExit(pytest.main([__file__, '-q', *sys.argv[1:]]))
