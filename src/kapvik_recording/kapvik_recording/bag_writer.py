"""An MCAP bag writer in rosbag2's layout (what `ros2 bag record -s mcap` writes). No rclpy.

Layout of a bag (the same as rosbag2_storage_mcap, ROS 2 Jazzy, metadata version 9):

- MCAP header profile `ros2`; one Schema per message type, named `pkg/msg/Type`, encoding
  `ros2msg`, data = the complete definition (mcap_schema.message_definition);
- one Channel per topic, message encoding `cdr`, metadata `offered_qos_profiles` (the
  publishers' QoS as rosbag2's YAML) and `topic_type_hash` (RIHS01, when known);
- Messages with logTime = receive time and publishTime = the header stamp (or the receive
  time when the type has no header), both ns on the recorder's clock;
- a Metadata record `rosbag2` with `serialized_metadata` (the bag metadata YAML) at close,
  then the summary (schemas, channels, statistics, chunk and metadata indexes);
- chunks compressed with zstd (or lz4, or none), small (DEFAULT_CHUNK_SIZE) and written
  straight to the OS, so that a killed recorder leaves all finished chunks readable.

Output path: a name ending in `.mcap` is one file; anything else is a rosbag2 folder
`<name>/` holding `<name>_0.mcap` and, at close, `metadata.yaml` (`ros2 bag info/play`
and rosbags read the folder; Foxglove opens the .mcap).

Channels and schemas are registered on a topic's first message: a channel record written
only into the summary (a topic that never published) is an error for `mcap doctor`.
Topics without messages still appear in metadata.yaml with a count of 0.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import os
import pathlib
import struct
from types import TracebackType
from typing import Any

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer
import yaml

from kapvik_common.cdr import NANOSECONDS
from kapvik_description import yaml_io
from kapvik_recording import mcap_schema

PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'kapvik_recording.bag_writer (mcap-python)'
METADATA_RECORD = 'rosbag2'
METADATA_KEY = 'serialized_metadata'
METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9          # rosbag2 of ROS 2 Jazzy: QoS enums as strings
STORAGE_IDENTIFIER = 'mcap'
DEFAULT_CHUNK_SIZE = 256 * 1024   # bytes before compression: about 1 s of a 100 Hz graph
COMPRESSIONS: Mapping[str, CompressionType] = {
    'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}

_TIME_LIMIT_NS = 2 ** 64   # MCAP times are uint64 ns
# rmw's "infinite" duration (RMW_DURATION_INFINITE): what rosbag2 writes for unset limits.
INFINITE_DURATION_NS = 9_223_372_036_854_775_807
HISTORY_POLICIES = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY_POLICIES = ('system_default', 'reliable', 'best_effort', 'unknown',
                        'best_available')
DURABILITY_POLICIES = ('system_default', 'transient_local', 'volatile', 'unknown',
                       'best_available')
LIVELINESS_POLICIES = ('system_default', 'automatic', 'manual_by_topic', 'unknown',
                       'best_available')


class BagError(ValueError):
    """Bad use of a bag: unknown topic, bad time, existing output, malformed metadata."""


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (rmw_qos_profile_t, durations in ns).

    Publishers' profiles come from graph discovery, where DDS reports no history: rosbag2
    then stores history `unknown` and depth 0, and so do we.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (('history', HISTORY_POLICIES),
                              ('reliability', RELIABILITY_POLICIES),
                              ('durability', DURABILITY_POLICIES),
                              ('liveliness', LIVELINESS_POLICIES)):
            if getattr(self, name) not in allowed:
                raise BagError(f'QoS {name} must be one of {allowed}, got {getattr(self, name)!r}')
        if self.depth < 0:
            raise BagError(f'QoS depth must be >= 0, got {self.depth}')
        for name in ('deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            if not 0 <= getattr(self, name) <= INFINITE_DURATION_NS:
                raise BagError(f'QoS {name} must be in [0, 2^63), got {getattr(self, name)}')

    def as_yaml(self) -> dict[str, Any]:
        """rosbag2's YAML mapping (version 9) of this profile."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_yaml(self.deadline_ns),
            'lifespan': _duration_yaml(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_yaml(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_yaml(cls, mapping: Mapping[str, Any]) -> QosProfile:
        """Parse one profile; accepts the enum numbers of metadata versions before 9 too."""
        try:
            return cls(
                history=_policy_name(mapping['history'], HISTORY_POLICIES, _HISTORY_NUMBERS),
                depth=int(mapping['depth']),
                reliability=_policy_name(mapping['reliability'], RELIABILITY_POLICIES,
                                         _RELIABILITY_NUMBERS),
                durability=_policy_name(mapping['durability'], DURABILITY_POLICIES,
                                        _DURABILITY_NUMBERS),
                deadline_ns=_duration_ns(mapping['deadline']),
                lifespan_ns=_duration_ns(mapping['lifespan']),
                liveliness=_policy_name(mapping['liveliness'], LIVELINESS_POLICIES,
                                        _LIVELINESS_NUMBERS),
                liveliness_lease_duration_ns=_duration_ns(mapping['liveliness_lease_duration']),
                avoid_ros_namespace_conventions=bool(mapping['avoid_ros_namespace_conventions']),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise BagError(f'malformed offered_qos_profiles entry {dict(mapping)!r}: '
                           f'{error}') from None


# rmw enum values, for metadata written before version 9.
_HISTORY_NUMBERS = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY_NUMBERS = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                        4: 'best_available'}
_DURABILITY_NUMBERS = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                       4: 'best_available'}
_LIVELINESS_NUMBERS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic',
                       4: 'unknown', 5: 'best_available'}


def _policy_name(value: Any, allowed: Sequence[str], numbers: Mapping[int, str]) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        if value not in numbers:
            raise ValueError(f'unknown policy number {value}')
        return numbers[value]
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f'unknown policy {value!r}')
    return value


def _duration_yaml(nanoseconds: int) -> dict[str, int]:
    sec, nsec = divmod(nanoseconds, NANOSECONDS)
    return {'sec': sec, 'nsec': nsec}


def _duration_ns(mapping: Mapping[str, Any]) -> int:
    return min(int(mapping['sec']) * NANOSECONDS + int(mapping['nsec']), INFINITE_DURATION_NS)


def serialize_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """The `offered_qos_profiles` channel metadata: a YAML sequence, as rosbag2 dumps it."""
    items = [profile.as_yaml() for profile in profiles]
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False) if items else ''


def parse_qos_profiles(text: str) -> tuple[QosProfile, ...]:
    """The profiles of an `offered_qos_profiles` string ('' gives none)."""
    if not text.strip():
        return ()
    try:
        items = yaml_io.safe_load(text)
    except yaml.YAMLError as error:
        raise BagError(f'offered_qos_profiles is not YAML: {error}') from None
    if not isinstance(items, list):
        raise BagError(f'offered_qos_profiles must be a YAML list, got {type(items).__name__}')
    return tuple(QosProfile.from_yaml(item) for item in items)


@dataclass(frozen=True)
class TopicRecord:
    """What a bag knows about one topic."""

    name: str
    type: str                               # pkg/msg/Type
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ''         # RIHS01_<sha256>, '' when unknown
    message_count: int = 0

    def metadata_yaml(self) -> dict[str, Any]:
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.type,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [profile.as_yaml()
                                         for profile in self.offered_qos_profiles],
                'type_description_hash': self.type_description_hash,
            },
            'message_count': self.message_count,
        }


def bag_paths(output: str | os.PathLike[str]) -> tuple[pathlib.Path, pathlib.Path | None]:
    """(the .mcap file, the rosbag2 folder or None) that an output path stands for."""
    path = pathlib.Path(output)
    if path.suffix == '.mcap':
        return path, None
    return path / f'{path.name}_0.mcap', path


class _WriteThroughFile:
    """A file whose every write reaches the OS at once (no user-space buffer to lose).

    The MCAP writer writes only whole records (a finished chunk and its message indexes),
    so after a SIGKILL the file ends at a record boundary or inside the last record.
    """

    def __init__(self, path: pathlib.Path) -> None:
        self._file = open(path, 'xb', buffering=0)   # noqa: SIM115 (closed in close())

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = self._file.write(view)
            view = view[written or 0:]
        return len(data)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        """Nothing is buffered here; the OS page cache survives a killed process."""

    def close(self) -> None:
        self._file.close()


_MESSAGE_RECORD = struct.Struct('<BQHIQQ')   # opcode, length; channel, sequence, log, publish
_MESSAGE_FIELDS_SIZE = 22                     # the record's fields before its data


class _ChunkWriter(Writer):
    """mcap's Writer whose add_message, chunked, writes the message record's header in one
    struct.pack: the same file byte for byte (test_bag_writer compares them) in less than
    half the time (bench_recorder: BagWriter.write against Writer.add_message alone). The
    library builds a Message object and writes its fields one struct.pack at a time;
    every message of the recorder pays that on the loop's thread.

    It keeps the library's chunk and statistics bookkeeping, which mcap 1.6 holds in the
    Writer's private attributes: where they are not found (another mcap), the library's
    own add_message runs, and `fast` says so."""

    def __init__(self, stream: Any, **options: Any) -> None:
        super().__init__(stream, **options)
        self._statistics: Any = getattr(self, '_Writer__statistics', None)
        self._chunk: Any = getattr(self, '_Writer__chunk_builder', None)
        self._finish_full_chunk: Any = getattr(self, '_Writer__maybe_finalize_chunk', None)
        self.fast = None not in (self._statistics, self._chunk, self._finish_full_chunk)

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        if not self.fast:
            super().add_message(channel_id, log_time, data, publish_time, sequence)
            return
        statistics, chunk = self._statistics, self._chunk
        if statistics.message_count == 0 or log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        statistics.channel_message_counts[channel_id] += 1
        statistics.message_count += 1
        if chunk.num_messages == 0 or log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        records = chunk.record_writer
        index.records.append((log_time, records.count))
        chunk.num_messages += 1
        records.write(_MESSAGE_RECORD.pack(Opcode.MESSAGE, _MESSAGE_FIELDS_SIZE + len(data),
                                           channel_id, sequence, log_time, publish_time))
        records.write(data)
        self._finish_full_chunk()


class BagWriter:
    """Writes one bag; use as a context manager or call close() (which writes the summary).

    Not thread-safe: call it from one thread (the recorder's executor).
    """

    def __init__(self, output: str | os.PathLike[str], *, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, ros_distro: str | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {tuple(COMPRESSIONS)}, '
                           f'got {compression!r}')
        if chunk_size < 1024:
            raise BagError(f'chunk_size must be at least 1024 bytes, got {chunk_size}')
        self.mcap_path, self.folder = bag_paths(output)
        if self.folder is not None:
            if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
                raise BagError(f'bag folder {self.folder} already exists and is not empty')
            self.folder.mkdir(parents=True, exist_ok=True)
        elif self.mcap_path.exists():
            raise BagError(f'bag file {self.mcap_path} already exists')
        else:
            self.mcap_path.parent.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self.ros_distro = ros_distro or os.environ.get('ROS_DISTRO', 'jazzy')
        self._stream = _WriteThroughFile(self.mcap_path)
        # mcap's Writer only calls write(), tell() and flush(): the write-through file does.
        self._writer = _ChunkWriter(self._stream, chunk_size=chunk_size,
                                    compression=COMPRESSIONS[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._topics: dict[str, TopicRecord] = {}   # message_count stays 0: see _counts
        self._counts: dict[str, int] = {}
        self._schema_texts: dict[str, str] = {}
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False
        self.custom_data: dict[str, str] = {}   # rosbag2's custom_data, written at close

    # -- topics ------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[QosProfile] = (),
                  type_description_hash: str = '', schema_text: str | None = None) -> None:
        """Declare a topic before its first message (its schema is resolved now)."""
        self._check_open()
        if not name.startswith('/'):
            raise BagError(f'topic names must be absolute, got {name!r}')
        full_type = mcap_schema.full_type_name(type_name)
        known = self._topics.get(name)
        if known is not None:
            if known.type != full_type:
                raise BagError(f'topic {name} is already recorded as {known.type}, '
                               f'not {full_type}')
            return
        if full_type not in self._schema_texts:
            try:
                self._schema_texts[full_type] = schema_text if schema_text is not None \
                    else mcap_schema.cached_message_definition(full_type)
            except mcap_schema.SchemaError as error:
                raise BagError(f'topic {name}: {error}') from None
        self._topics[name] = TopicRecord(name, full_type, tuple(offered_qos_profiles),
                                         type_description_hash)
        self._counts[name] = 0

    @property
    def topics(self) -> dict[str, TopicRecord]:
        """The declared topics with their message counts so far."""
        return {name: dataclasses.replace(topic, message_count=self._counts[name])
                for name, topic in self._topics.items()}

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def _register_channel(self, topic_name: str) -> int:
        """Write the channel (and schema) of a topic at its first message; its id."""
        topic = self._topics.get(topic_name)
        if topic is None:
            raise BagError(f'topic {topic_name} was not added to the bag (add_topic first)')
        schema_id = self._schema_ids.get(topic.type)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=topic.type, encoding=mcap_schema.SCHEMA_ENCODING,
                data=self._schema_texts[topic.type].encode())
            self._schema_ids[topic.type] = schema_id
        metadata = {'offered_qos_profiles': serialize_qos_profiles(topic.offered_qos_profiles),
                    'topic_type_hash': topic.type_description_hash}
        channel_id = self._writer.register_channel(
            topic=topic.name, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata=metadata)
        self._channel_ids[topic.name] = channel_id
        return channel_id

    # -- messages ----------------------------------------------------------------------------
    def write(self, topic_name: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; times are ns since the clock's epoch.

        The recorder calls this for every message it receives, so the common case (a known
        channel, valid times) costs a few look-ups and comparisons on top of mcap's writer.
        """
        self._check_open()
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if not (0 <= log_time_ns < _TIME_LIMIT_NS and 0 <= publish < _TIME_LIMIT_NS):
            label, value = ('publish time', publish) if 0 <= log_time_ns < _TIME_LIMIT_NS \
                else ('log time', log_time_ns)
            raise BagError(f'{topic_name}: {label} must be in [0, 2^64) ns, got {value}')
        channel_id = self._channel_ids.get(topic_name)
        if channel_id is None:
            channel_id = self._register_channel(topic_name)
        self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                 publish_time=publish)
        self._counts[topic_name] += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def flush(self) -> None:
        """Finish the chunk in progress so that everything so far survives a crash."""
        self._check_open()
        self._writer.flush()

    # -- closing -----------------------------------------------------------------------------
    def bag_metadata(self) -> dict[str, Any]:
        """rosbag2's BagMetadata (version 9) of what was written so far."""
        start = self._start_ns or 0
        duration = 0 if self._end_ns is None else self._end_ns - start
        count = self.message_count
        relative = self.mcap_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [topic.metadata_yaml()
                                          for topic in self.topics.values()],
            'compression_format': '',   # chunk compression is internal to the MCAP file
            'compression_mode': '',
            'relative_file_paths': [relative],
            'files': [{'path': relative, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': self.ros_distro,
        }

    def close(self) -> None:
        """Write the rosbag2 metadata record and the summary; write metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        metadata = self.bag_metadata()
        try:
            self._writer.add_metadata(METADATA_RECORD, {
                METADATA_KEY: yaml.safe_dump(metadata, sort_keys=False)})
            self._writer.finish()
        finally:
            self._stream.close()
        if self.folder is not None:
            document = {'rosbag2_bagfile_information': metadata}
            (self.folder / METADATA_FILE).write_text(
                yaml.safe_dump(document, sort_keys=False, default_flow_style=False))

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'bag {self.mcap_path} is already closed')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()
