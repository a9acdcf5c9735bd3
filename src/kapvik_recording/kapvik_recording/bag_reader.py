"""Reading bags: topics and counts (`kapvik bag info`), raw messages (replay), arrays (plots).

The `mcap` library reads the file, mcap-ros2-support's decoder turns CDR into objects using
the schema stored in the bag, so a bag is readable without the message packages installed.
The arrays for plots and checks (read_topic_series, read_trajectories) are decoded by rclpy's
deserialize_message (C) where the type installed here has the bag's very definition; any
other schema goes through mcap-ros2-support.

A bag is an `.mcap` file or a rosbag2 folder (metadata.yaml and/or .mcap files). A file
without a summary (its recorder was killed) is read record by record up to the last
complete record: every finished chunk is recovered.
"""

from __future__ import annotations

import array
from collections.abc import Container, Iterable, Iterator, Mapping, Sequence
import dataclasses
from dataclasses import dataclass, field
import functools
import heapq
import importlib
import itertools
import pathlib
import struct
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary
import numpy as np
import numpy.typing as npt
import yaml

from kapvik_common.cdr import NANOSECONDS
from kapvik_description import yaml_io
from kapvik_recording import chunk_reader
from kapvik_recording.bag_writer import (
    METADATA_FILE,
    METADATA_KEY,
    METADATA_RECORD,
    BagError,
    QosProfile,
    parse_qos_profiles,
)

FloatArray = npt.NDArray[np.float64]
# What a cut-off file raises inside its last record.
_TRUNCATION_ERRORS = (McapError, EOFError, struct.error, ValueError, IndexError)


class BagReadError(BagError):
    """The path is not a bag, or a bag cannot be read."""


# -- locating bags ---------------------------------------------------------------------------

def is_bag(path: str | pathlib.Path) -> bool:
    """True for an .mcap file or a folder with metadata.yaml or .mcap files in it."""
    path = pathlib.Path(path)
    if path.is_file():
        return path.suffix == '.mcap'
    return path.is_dir() and ((path / METADATA_FILE).is_file() or any(path.glob('*.mcap')))


def mcap_files(path: str | pathlib.Path) -> tuple[pathlib.Path, ...]:
    """The MCAP files of a bag, in recording order."""
    path = pathlib.Path(path)
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagReadError(f'{path} is not an .mcap file')
        return (path,)
    if not path.is_dir():
        raise BagReadError(f'no bag at {path}')
    metadata = _folder_metadata(path)
    if metadata is not None:
        files = tuple(path / pathlib.PurePath(name).name
                      for name in metadata.get('relative_file_paths', []))
        missing = [str(item) for item in files if not item.is_file()]
        if missing:
            raise BagReadError(f'{path}: metadata.yaml names missing files {missing}')
        if files:
            return files
    files = tuple(sorted(path.glob('*.mcap')))
    if not files:
        raise BagReadError(f'{path} holds no .mcap file')
    return files


def find_bags(path: str | pathlib.Path) -> tuple[pathlib.Path, ...]:
    """The bag at path, or else the bags directly inside the folder path, sorted."""
    path = pathlib.Path(path)
    if is_bag(path):
        return (path,)
    if not path.is_dir():
        raise BagReadError(f'no bag or folder of bags at {path}')
    bags = tuple(sorted(child for child in path.iterdir() if is_bag(child)))
    if not bags:
        raise BagReadError(f'{path} is neither a bag nor a folder of bags')
    return bags


def _folder_metadata(folder: pathlib.Path) -> dict[str, Any] | None:
    metadata_path = folder / METADATA_FILE
    if not metadata_path.is_file():
        return None
    try:
        document = yaml_io.safe_load(metadata_path.read_text())
        information = document['rosbag2_bagfile_information']
    except (yaml.YAMLError, TypeError, KeyError) as error:
        raise BagReadError(f'{metadata_path} is not rosbag2 metadata: {error}') from None
    if not isinstance(information, dict):
        raise BagReadError(f'{metadata_path}: rosbag2_bagfile_information is not a mapping')
    return information


# -- one MCAP file -----------------------------------------------------------------------------

@dataclass
class _FileScan:
    """Records of a file without a usable summary, read up to where it is cut off."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    compressions: set[str] = field(default_factory=set)
    start_ns: int | None = None
    end_ns: int | None = None
    chunk_count: int = 0


def _summary(stream: IO[bytes]) -> Summary | None:
    """The file's summary, or None when it has none or is cut off."""
    try:
        stream.seek(0)
        return SeekingReader(stream).get_summary()
    except _TRUNCATION_ERRORS:
        return None


def _stream_records(stream: IO[bytes], emit_chunks: bool = False) -> Iterator[Any]:
    """Records in file order, stopping quietly at the first incomplete one."""
    stream.seek(0)
    records = StreamReader(stream, emit_chunks=emit_chunks).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except _TRUNCATION_ERRORS:
            return
        yield record


def _scan(stream: IO[bytes]) -> _FileScan:
    """Walk a file chunk by chunk; a chunk cut off by a crash ends the walk."""
    scan = _FileScan()
    for record in _stream_records(stream, emit_chunks=True):
        inner: Iterable[Any] = (record,)
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record)
            except _TRUNCATION_ERRORS:
                return scan
            scan.chunk_count += 1
            scan.compressions.add(record.compression or 'none')
        for item in inner:
            if isinstance(item, Schema):
                scan.schemas[item.id] = item
            elif isinstance(item, Channel):
                scan.channels[item.id] = item
            elif isinstance(item, Metadata):
                scan.metadata.append(item)
            elif isinstance(item, Message):
                scan.counts[item.channel_id] = scan.counts.get(item.channel_id, 0) + 1
                scan.start_ns = item.log_time if scan.start_ns is None \
                    else min(scan.start_ns, item.log_time)
                scan.end_ns = item.log_time if scan.end_ns is None \
                    else max(scan.end_ns, item.log_time)
    return scan


def _file_messages(path: pathlib.Path, topics: Sequence[str] | None, ordered: bool = True,
                   window_ns: tuple[int, int] | None = None
                   ) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of one file in log time order; not ordered: in the order
    of the file (the order of writing; a caller that sorts itself skips the reader's heap
    of every message, a third of its reading time). window_ns: [start, end) of log time
    only (with a summary, the chunks outside it are not read)."""
    start, end = window_ns if window_ns is not None else (None, None)
    with open(path, 'rb') as stream:
        summary = _summary(stream)
        if summary is not None and summary.chunk_indexes:
            yield from chunk_reader.indexed_messages(
                stream, summary, None if topics is None else set(topics), ordered, start, end)
            return
        if summary is not None:   # not chunked: mcap's reader walks it
            stream.seek(0)
            yield from SeekingReader(stream).iter_messages(
                topics=topics, log_time_order=ordered, starting_at=start, ending_before=end)
            return
        # No summary: read what is there; sort, as log time order is what callers expect.
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        found = []
        for record in _stream_records(stream):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    raise BagReadError(f'{path}: message on unknown channel {record.channel_id}')
                if (topics is None or channel.topic in topics) and (
                        window_ns is None or window_ns[0] <= record.log_time < window_ns[1]):
                    found.append((schemas.get(channel.schema_id), channel, record))
        found.sort(key=lambda item: item[2].log_time)
        yield from found


# -- bag info ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ''
    serialization_format: str = 'cdr'


@dataclass(frozen=True)
class BagInfo:
    """What `ros2 bag info` shows, plus whether every file was closed properly."""

    path: pathlib.Path
    files: tuple[pathlib.Path, ...]
    size_bytes: int
    storage_identifier: str
    profile: str
    library: str
    ros_distro: str
    compression: tuple[str, ...]       # chunk compressions found ('zstd', 'lz4', 'none')
    chunk_count: int
    message_count: int
    start_ns: int                      # log time of the first message (0 without messages)
    end_ns: int                        # log time of the last message
    topics: tuple[TopicInfo, ...]
    complete: bool                     # every file has its summary (closed, not crashed)

    @property
    def duration(self) -> float:
        """s between the first and the last message."""
        return (self.end_ns - self.start_ns) / NANOSECONDS

    def topic(self, name: str) -> TopicInfo:
        for topic in self.topics:
            if topic.name == name:
                return topic
        raise KeyError(f'{self.path} has no topic {name!r}; it has '
                       f'{", ".join(item.name for item in self.topics)}')

    def as_dict(self) -> dict[str, Any]:
        return {
            'path': str(self.path), 'files': [str(item) for item in self.files],
            'size_bytes': self.size_bytes, 'storage_identifier': self.storage_identifier,
            'profile': self.profile, 'library': self.library, 'ros_distro': self.ros_distro,
            'compression': list(self.compression), 'chunk_count': self.chunk_count,
            'message_count': self.message_count, 'start_ns': self.start_ns,
            'end_ns': self.end_ns, 'duration': self.duration, 'complete': self.complete,
            'topics': [{'name': topic.name, 'type': topic.type, 'count': topic.message_count,
                        'serialization_format': topic.serialization_format,
                        'offered_qos_profiles': [profile.as_yaml()
                                                 for profile in topic.offered_qos_profiles],
                        'type_description_hash': topic.type_description_hash}
                       for topic in self.topics],
        }


def _channel_topic(channel: Channel, schemas: Mapping[int, Schema], count: int) -> TopicInfo:
    schema = schemas.get(channel.schema_id)
    return TopicInfo(
        name=channel.topic, type=schema.name if schema is not None else '',
        message_count=count,
        offered_qos_profiles=parse_qos_profiles(channel.metadata.get('offered_qos_profiles', '')),
        type_description_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding)


def _ros_distro(metadata: Iterable[Metadata]) -> str:
    for record in metadata:
        if record.name == METADATA_RECORD and METADATA_KEY in record.metadata:
            try:
                document = yaml_io.safe_load(record.metadata[METADATA_KEY])
            except yaml.YAMLError:
                continue
            if isinstance(document, dict):
                return str(document.get('ros_distro', ''))
    return ''


def bag_info(path: str | pathlib.Path) -> BagInfo:
    """Topics, types, counts, times and file facts of a bag (any of its forms)."""
    path = pathlib.Path(path)
    files = mcap_files(path)
    counts: dict[str, int] = {}
    topics: dict[str, TopicInfo] = {}
    compressions: set[str] = set()
    starts: list[int] = []
    ends: list[int] = []
    chunk_count = 0
    complete = True
    ros_distro = ''
    profile = library = ''
    for file_path in files:
        facts = _file_facts(file_path)
        profile, library = facts.profile, facts.library
        complete = complete and facts.complete
        chunk_count += facts.chunk_count
        compressions.update(facts.compressions)
        if facts.start_ns is not None and facts.end_ns is not None:
            starts.append(facts.start_ns)
            ends.append(facts.end_ns)
        ros_distro = facts.ros_distro or ros_distro
        for channel_id, channel in facts.channels.items():
            count = facts.counts.get(channel_id, 0)
            counts[channel.topic] = counts.get(channel.topic, 0) + count
            topics.setdefault(channel.topic, _channel_topic(channel, facts.schemas, count))
    folder_metadata = _folder_metadata(path) if path.is_dir() else None
    if folder_metadata is not None:
        for topic in _declared_topics(folder_metadata, topics):   # never published
            topics[topic.name] = topic
            counts[topic.name] = 0
        ros_distro = ros_distro or str(folder_metadata.get('ros_distro', ''))
    topic_infos = tuple(
        TopicInfo(name=topic.name, type=topic.type, message_count=counts[topic.name],
                  offered_qos_profiles=topic.offered_qos_profiles,
                  type_description_hash=topic.type_description_hash,
                  serialization_format=topic.serialization_format)
        for topic in sorted(topics.values(), key=lambda item: item.name))
    return BagInfo(
        path=path, files=files, size_bytes=sum(item.stat().st_size for item in files),
        storage_identifier='mcap', profile=profile, library=library, ros_distro=ros_distro,
        compression=tuple(sorted(compressions)), chunk_count=chunk_count,
        message_count=sum(counts.values()), start_ns=min(starts) if starts else 0,
        end_ns=max(ends) if ends else 0, topics=topic_infos, complete=complete)


@dataclass(frozen=True)
class _FileFacts:
    """What bag_info needs of one MCAP file, from its summary or, without one, its records."""

    profile: str
    library: str
    complete: bool                    # the file has its summary
    channels: Mapping[int, Channel]
    schemas: Mapping[int, Schema]
    counts: Mapping[int, int]         # messages per channel id
    chunk_count: int
    compressions: set[str]
    start_ns: int | None              # log time of the first message (None without any)
    end_ns: int | None
    ros_distro: str


def _file_facts(file_path: pathlib.Path) -> _FileFacts:
    with open(file_path, 'rb') as stream:
        try:
            header = next(StreamReader(stream).records)
        except _TRUNCATION_ERRORS as error:
            raise BagReadError(f'{file_path} is not an MCAP file: {error}') from None
        profile, library = getattr(header, 'profile', ''), getattr(header, 'library', '')
        summary = _summary(stream)
        if summary is None or summary.statistics is None:
            scan = _scan(stream)
            return _FileFacts(
                profile=profile, library=library, complete=False, channels=scan.channels,
                schemas=scan.schemas, counts=scan.counts, chunk_count=scan.chunk_count,
                compressions=scan.compressions, start_ns=scan.start_ns, end_ns=scan.end_ns,
                ros_distro=_ros_distro(scan.metadata))
        statistics = summary.statistics
        with_messages = bool(statistics.message_count)
        stream.seek(0)
        return _FileFacts(
            profile=profile, library=library, complete=True, channels=summary.channels,
            schemas=summary.schemas, counts=statistics.channel_message_counts,
            chunk_count=len(summary.chunk_indexes),
            compressions={index.compression or 'none' for index in summary.chunk_indexes},
            start_ns=statistics.message_start_time if with_messages else None,
            end_ns=statistics.message_end_time if with_messages else None,
            ros_distro=_ros_distro(SeekingReader(stream).iter_metadata()))


def _declared_topics(folder_metadata: Mapping[str, Any], known: Container[str]
                     ) -> Iterator[TopicInfo]:
    """The topics a rosbag2 folder's metadata.yaml declares that are not known (yet: known
    is checked at each topic), with no messages counted."""
    for entry in folder_metadata.get('topics_with_message_count', []):
        topic_metadata = entry.get('topic_metadata', {})
        name = topic_metadata.get('name')
        if name and name not in known:
            yield TopicInfo(
                name=name, type=topic_metadata.get('type', ''), message_count=0,
                offered_qos_profiles=tuple(QosProfile.from_yaml(item) for item in
                                           topic_metadata.get('offered_qos_profiles') or []),
                type_description_hash=topic_metadata.get('type_description_hash', ''))


# -- messages ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class RawMessage:
    """One recorded message, still serialized (CDR with its 4-byte encapsulation header)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def iter_raw_messages(path: str | pathlib.Path, topics: Sequence[str] | None = None
                      ) -> Iterator[RawMessage]:
    """The bag's messages (optionally of some topics only) in log time order."""
    selected = list(topics) if topics else None
    streams = [
        (RawMessage(channel.topic, schema.name if schema is not None else '',
                    message.log_time, message.publish_time, bytes(message.data))
         for schema, channel, message in _file_messages(file_path, selected))
        for file_path in mcap_files(path)]
    yield from heapq.merge(*streams, key=lambda item: item.log_time_ns)


@dataclass(frozen=True)
class DecodedMessage:
    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    message: Any            # fields as attributes: mcap_ros2's object, or rclpy's (native)


def iter_decoded_messages(path: str | pathlib.Path, topics: Sequence[str] | None = None,
                          native: bool = False, ordered: bool = True,
                          window_ns: tuple[int, int] | None = None
                          ) -> Iterator[DecodedMessage]:
    """iter_raw_messages(), decoded with the schemas stored in the bag. native: as rclpy's
    message objects where the installed type has the bag's definition (its float sequences
    then come as array('d')). Not ordered: file by file, each in the order of writing.
    window_ns: the messages logged in [start, end) ns only."""
    selected = list(topics) if topics else None
    files = [_decoded_file_messages(file_path, selected, native, ordered, window_ns)
             for file_path in mcap_files(path)]
    if not ordered:
        yield from itertools.chain.from_iterable(files)
        return
    yield from heapq.merge(*files, key=lambda item: item.log_time_ns)


@functools.lru_cache(maxsize=256)
def _native_type(schema_name: str, definition: bytes) -> Any:
    """The installed message class of a ros2msg schema whose definition it shares, or None
    (not installed here, or recorded with another version of the type)."""
    from kapvik_recording.mcap_schema import SchemaError, cached_message_definition

    package, kind, name = (schema_name.split('/') + ['', ''])[:3]
    try:
        if cached_message_definition(schema_name).encode() != definition:
            return None
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (SchemaError, ImportError, AttributeError, ValueError):
        return None


def _native_decoder(channel: Channel, schema: Schema | None) -> Any:
    if schema is None or schema.encoding != 'ros2msg' or channel.message_encoding != 'cdr':
        return None
    message_type = _native_type(schema.name, bytes(schema.data))
    if message_type is None:
        return None
    from rclpy.serialization import deserialize_message

    return lambda data: deserialize_message(data, message_type)


def _decoded_file_messages(path: pathlib.Path, topics: Sequence[str] | None,
                           native: bool = False, ordered: bool = True,
                           window_ns: tuple[int, int] | None = None
                           ) -> Iterator[DecodedMessage]:
    # imported here: a slow import that `bag info` and replay, which never decode, skip
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()   # one per file: it keys its decoders by schema id
    natives: dict[int, Any] = {}
    for schema, channel, message in _file_messages(path, topics, ordered, window_ns):
        if native and channel.id not in natives:
            natives[channel.id] = _native_decoder(channel, schema)
        decoder = natives.get(channel.id) or factory.decoder_for(channel.message_encoding,
                                                                 schema)
        if schema is None or decoder is None:
            raise BagReadError(
                f'{path}: no ros2msg schema to decode {channel.topic} '
                f'({channel.message_encoding}) with')
        yield DecodedMessage(channel.topic, schema.name, message.log_time,
                             message.publish_time, decoder(message.data))


# -- arrays for plots and checks -----------------------------------------------------------------

@dataclass(frozen=True)
class TopicSeries:
    """One topic's numeric fields over time, one row per message.

    Joint vectors are columns in the order of `joint_names` (reordered by name when a message
    lists its joints differently; NaN where a message lacks a joint or a value). Booleans
    become 0.0 / 1.0.
    """

    topic: str
    type: str
    joint_names: tuple[str, ...]
    log_time: FloatArray            # s, receive time on the recorder's clock
    stamp: FloatArray               # s, header stamp (log time for types without a header)
    fields: Mapping[str, FloatArray]

    def __getitem__(self, name: str) -> FloatArray:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f'{self.topic}: no field {name!r}; read were '
                           f'{", ".join(self.fields)}') from None

    def __len__(self) -> int:
        return len(self.log_time)

    def stamped_within(self, start: float, end: float) -> TopicSeries:
        """The rows stamped in [start, end] s."""
        rows = (self.stamp >= start) & (self.stamp <= end)
        return dataclasses.replace(self, log_time=self.log_time[rows], stamp=self.stamp[rows],
                                   fields={name: values[rows]
                                           for name, values in self.fields.items()})


_JOINT_NAME_FIELDS = ('name', 'joint_names')


def _stamp_seconds(message: Any) -> float | None:
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None)
    if stamp is None:
        return None
    return stamp.sec + stamp.nanosec / NANOSECONDS


def _message_time(decoded: DecodedMessage) -> float:
    """s: the message's header stamp, or its log time for types without a header."""
    stamp = _stamp_seconds(decoded.message)
    return decoded.log_time_ns / NANOSECONDS if stamp is None else stamp


def first_stamp(path: str | pathlib.Path, topic: str) -> float | None:
    """s: _message_time of the topic's first message; None without messages. Reads the
    chunks up to that message only."""
    decoded = next(iter_decoded_messages(path, [topic], native=True), None)
    return None if decoded is None else _message_time(decoded)


def read_topic_series(path: str | pathlib.Path, topic: str, fields: Sequence[str],
                      joint_names: Sequence[str] | None = None) -> TopicSeries:
    """Numeric fields of every message of one topic (per-joint arrays or scalars; a dotted
    name reaches into nested messages)."""
    return read_topics_series(path, {topic: fields}, joint_names)[topic]


def read_topics_series(path: str | pathlib.Path, requests: Mapping[str, Sequence[str]],
                       joint_names: Sequence[str] | None = None,
                       window_ns: tuple[int, int] | None = None) -> dict[str, TopicSeries]:
    """read_topic_series() of several topics (topic: its fields) in one pass over the bag
    (window_ns: over the messages logged in [start, end) ns only, where a topic without
    one is left out)."""
    collectors = {topic: _SeriesCollector(topic, fields, joint_names)
                  for topic, fields in requests.items()}
    for decoded in iter_decoded_messages(path, list(requests), native=True, ordered=False,
                                         window_ns=window_ns):
        collectors[decoded.topic].add(decoded)   # each topic sorted by log time at the end
    return {topic: collector.series(path) for topic, collector in collectors.items()
            if window_ns is None or collector.log_times}


class _SeriesCollector:
    """One topic's rows, gathered message by message."""

    def __init__(self, topic: str, fields: Sequence[str],
                 joint_names: Sequence[str] | None) -> None:
        self.topic = topic
        self.log_times: list[float] = []
        self.stamps: list[float] = []
        self.rows: dict[str, list[Any]] = {name: [] for name in fields}
        self.paths = {name: name.split('.') for name in fields}   # dotted: nested fields
        self.names: tuple[str, ...] | None = \
            tuple(joint_names) if joint_names is not None else None
        self.type_name = ''

    def add(self, decoded: DecodedMessage) -> None:
        message = decoded.message
        self.type_name = decoded.type
        message_names = next((tuple(getattr(message, attribute))
                              for attribute in _JOINT_NAME_FIELDS
                              if hasattr(message, attribute)), None)
        if self.names is None:
            self.names = message_names or ()
        self.log_times.append(decoded.log_time_ns / NANOSECONDS)
        self.stamps.append(_message_time(decoded))
        for name, values in self.rows.items():
            values.append(_row(self._field(message, name, decoded.type), message_names,
                               self.names))

    def _field(self, message: Any, name: str, type_name: str) -> Any:
        """message.<name>, where a dotted name reaches into nested messages
        ('wrench.force.x')."""
        value = message
        for part in self.paths[name]:
            if not hasattr(value, part):
                raise BagReadError(f'{self.topic} ({type_name}) has no field {name!r}')
            value = getattr(value, part)
        return value

    def series(self, path: str | pathlib.Path) -> TopicSeries:
        if not self.log_times:
            raise BagReadError(f'{path}: no message on {self.topic}')
        log_time = np.array(self.log_times)
        order = np.argsort(log_time, kind='stable')   # as the reader's log time order
        arrays = {name: _stack(values, name, self.topic)[order]
                  for name, values in self.rows.items()}
        return TopicSeries(topic=self.topic, type=self.type_name,
                           joint_names=self.names or (), log_time=log_time[order],
                           stamp=np.array(self.stamps)[order], fields=arrays)


def _row(value: Any, message_names: tuple[str, ...] | None, names: tuple[str, ...]) -> Any:
    if isinstance(value, (list, tuple, np.ndarray, array.array)):
        values = np.asarray(value, dtype=float)
        if message_names is None or not names or len(values) != len(message_names):
            return values
        if message_names == names:
            return values
        index = {joint: position for position, joint in enumerate(message_names)}
        return np.array([values[index[joint]] if joint in index else np.nan
                         for joint in names])
    return float(value)


def _stack(values: list[Any], name: str, topic: str) -> FloatArray:
    if all(np.ndim(value) == 0 for value in values):
        return np.array(values, dtype=float)
    width = max(len(value) for value in values)
    result = np.full((len(values), width), np.nan)
    for index, value in enumerate(values):
        if np.ndim(value) == 0:
            raise BagReadError(f'{topic}.{name} mixes scalars and arrays')
        result[index, :len(value)] = value
    return result


@dataclass(frozen=True)
class TrajectorySample:
    """One trajectory_msgs/JointTrajectory message, its points on absolute time."""

    joint_names: tuple[str, ...]
    time: FloatArray            # s, header stamp + time_from_start of each point
    positions: FloatArray       # (N, dof) rad
    velocities: FloatArray      # (N, dof) rad/s (NaN where a point has none)
    accelerations: FloatArray   # (N, dof) rad/s^2 (NaN where a point has none)


def read_trajectories(path: str | pathlib.Path, topic: str = '/planned_trajectory'
                      ) -> tuple[TrajectorySample, ...]:
    """Every trajectory published on the topic (usually one per motion)."""
    result = []
    for decoded in iter_decoded_messages(path, [topic], native=True):
        message = decoded.message
        start = _stamp_seconds(message) or 0.0
        names = tuple(message.joint_names)
        points = list(message.points)
        times = np.array([start + point.time_from_start.sec
                          + point.time_from_start.nanosec / NANOSECONDS for point in points])
        result.append(TrajectorySample(
            names, times, *(_point_column(points, attribute, len(names))
                            for attribute in ('positions', 'velocities', 'accelerations'))))
    return tuple(result)


def _point_column(points: Sequence[Any], attribute: str, dof: int) -> FloatArray:
    """(N, dof) of one field of the trajectory points; NaN rows where a point has none."""
    table = np.full((len(points), dof), np.nan)
    for index, point in enumerate(points):
        values = list(getattr(point, attribute))
        if len(values) == dof:
            table[index] = values
    return table
