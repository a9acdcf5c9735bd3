"""The bridge's core, without rclpy or a server: which channels to advertise, with which
schema, and when a ROS subscription must start or end.

- ChannelTable: from the graph's topics and types (discovered periodically) to the Foxglove
  channels, each with its `ros2msg` schema (the text rosbag2 stores in a bag,
  kapvik_recording.mcap_schema) and the ROS topic it is fed from. Two channels are the
  bridge's own: /tf, derived from the true joint states (tf_source), and /robot_description,
  the URDF generated from the description while nobody in the graph publishes it.
- Subscribers: which clients subscribe to which channel. The ROS subscription of a channel
  exists only while at least one client subscribes to it: `subscribe` says when the first
  client came, `unsubscribe` when the last one left.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
import enum
from typing import TypeVar

from kapvik_common.cdr import CDR_LITTLE_ENDIAN, cdr_string
from kapvik_recording import mcap_schema
from kapvik_recording.tf_cdr import TF_TOPIC, TF_TYPE

SCHEMA_ENCODING = mcap_schema.SCHEMA_ENCODING   # 'ros2msg'
MESSAGE_ENCODING = 'cdr'
DESCRIPTION_TOPIC = '/robot_description'
DESCRIPTION_TYPE = 'std_msgs/msg/String'
Spec = TypeVar('Spec')


class Source(enum.Enum):
    """Where a channel's messages come from."""

    GRAPH = 'graph'        # a ROS topic, its CDR bytes passed through unchanged
    DERIVED_TF = 'tf'      # /tf computed from each message of tf_source
    STATIC = 'static'      # fixed bytes of the bridge's own (the URDF), sent on subscribe


@dataclass(frozen=True)
class ChannelSpec:
    """One Foxglove channel: its topic, ROS type and schema, and what feeds it."""

    topic: str
    type_name: str            # pkg/msg/Type
    schema: str               # ros2msg text: the type's .msg, then its dependencies
    source: Source
    ros_topic: str            # the ROS topic subscribed to (tf_source for /tf; '' if static)
    ros_type: str             # that topic's type
    latched: bool = False     # its publishers are transient local: resend to late clients
    static_data: bytes = b''  # the CDR message of a STATIC channel

    @property
    def stamped(self) -> bool:
        """Its messages start with a stamp: a std_msgs/Header, or a builtin_interfaces/Time
        (rosgraph_msgs/Clock, rcl_interfaces/Log). That stamp is their log time."""
        return self.source is Source.DERIVED_TF or leads_with_stamp(self.type_name)


@dataclass(frozen=True)
class TableChanges:
    added: tuple[ChannelSpec, ...]
    removed: tuple[ChannelSpec, ...]


_TIME_TYPES = frozenset({'builtin_interfaces/Time', 'builtin_interfaces/msg/Time'})


def leads_with_stamp(type_name: str) -> bool:
    """True when the type's first field is a std_msgs/Header or a builtin_interfaces/Time:
    either way its CDR body starts with int32 sec, uint32 nanosec."""
    if mcap_schema.starts_with_header(type_name):
        return True
    try:
        text = mcap_schema.definition_text(type_name)
    except mcap_schema.SchemaError:
        return False
    return mcap_schema.first_field_type(text) in _TIME_TYPES


def string_message(text: str) -> bytes:
    """A std_msgs/String as CDR (little endian): its one field, a string."""
    return CDR_LITTLE_ENDIAN + cdr_string(text)


def differences(old: Mapping[str, Spec], new: Mapping[str, Spec]
                ) -> tuple[tuple[Spec, ...], tuple[Spec, ...]]:
    """(added, removed) from old to new, by name: a spec that changed is in both."""
    added = tuple(spec for name, spec in new.items() if old.get(name) != spec)
    removed = tuple(spec for name, spec in old.items() if new.get(name) != spec)
    return added, removed


def is_hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


@dataclass
class ChannelTable:
    """The advertised channels, kept in step with the graph by update()."""

    schema_of: Callable[[str], str] = mcap_schema.cached_message_definition
    selected: frozenset[str] = frozenset()       # only these topics (empty: all)
    excluded: frozenset[str] = frozenset()
    tf_source: str | None = '/plant/joint_states'   # None: no derived /tf
    urdf: str | None = None                      # served when the graph has no description
    channels: dict[str, ChannelSpec] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)   # topic: why not advertised

    def wanted(self, topic: str) -> bool:
        if topic in self.excluded:
            return False
        if topic == TF_TOPIC and self.tf_source is not None:
            return False   # the derived /tf is the only source of that channel
        if self.selected:
            return topic in self.selected
        return not is_hidden(topic)

    def _graph_channel(self, topic: str, types: Sequence[str], latched: bool
                       ) -> ChannelSpec | None:
        if len(types) != 1:
            self.skipped[topic] = f'it has several types: {", ".join(types)}'
            return None
        try:
            schema = self.schema_of(types[0])
        except mcap_schema.SchemaError as error:
            self.skipped[topic] = str(error)
            return None
        return ChannelSpec(topic=topic, type_name=types[0], schema=schema, source=Source.GRAPH,
                           ros_topic=topic, ros_type=types[0], latched=latched)

    def desired(self, graph: Iterable[tuple[str, Sequence[str]]],
                latched: Iterable[str] = ()) -> dict[str, ChannelSpec]:
        """The channels the graph calls for: its topics (those with publishers), the derived
        /tf while tf_source is there, the URDF while no node publishes a description."""
        latched_topics = set(latched)
        result: dict[str, ChannelSpec] = {}
        types_by_topic = dict((topic, tuple(types)) for topic, types in graph)
        for topic, types in types_by_topic.items():
            if not self.wanted(topic):
                continue
            known = self.channels.get(topic)
            if known is not None and known.source is Source.GRAPH and \
                    (known.ros_type,) == types and known.latched == (topic in latched_topics):
                result[topic] = known   # unchanged: no schema lookup
                continue
            spec = self._graph_channel(topic, types, topic in latched_topics)
            if spec is not None:
                result[topic] = spec
        source_types = types_by_topic.get(self.tf_source or '')
        if self.tf_source is not None and source_types == ('sensor_msgs/msg/JointState',):
            result[TF_TOPIC] = ChannelSpec(
                topic=TF_TOPIC, type_name=TF_TYPE, schema=self.schema_of(TF_TYPE),
                source=Source.DERIVED_TF, ros_topic=self.tf_source,
                ros_type='sensor_msgs/msg/JointState')
        if self.urdf is not None and DESCRIPTION_TOPIC not in result \
                and self.wanted(DESCRIPTION_TOPIC):
            known = self.channels.get(DESCRIPTION_TOPIC)
            result[DESCRIPTION_TOPIC] = known if known is not None and \
                known.source is Source.STATIC else ChannelSpec(
                    topic=DESCRIPTION_TOPIC, type_name=DESCRIPTION_TYPE,
                    schema=self.schema_of(DESCRIPTION_TYPE), source=Source.STATIC,
                    ros_topic='', ros_type='', latched=True,
                    static_data=string_message(self.urdf))
        return result

    def update(self, graph: Iterable[tuple[str, Sequence[str]]], latched: Iterable[str] = ()
               ) -> TableChanges:
        """Bring the table in step with the graph: what to advertise and unadvertise.

        graph: (topic, types) of every topic that has a publisher; latched: those whose
        publishers are all transient local. A channel whose type or source changed is
        removed and added again."""
        desired = self.desired(graph, latched)
        added, removed = differences(self.channels, desired)
        self.channels = desired
        return TableChanges(added=added, removed=removed)


@dataclass
class Subscribers:
    """Client subscriptions per channel topic; the ROS side follows first and last."""

    clients: dict[str, set[int]] = field(default_factory=dict)

    def subscribe(self, topic: str, client: int) -> bool:
        """Record a client's subscription; True when it is the channel's first."""
        clients = self.clients.setdefault(topic, set())
        first = not clients
        clients.add(client)
        return first

    def unsubscribe(self, topic: str, client: int) -> bool:
        """Forget a client's subscription; True when the channel has no client left."""
        clients = self.clients.get(topic)
        if not clients or client not in clients:
            return False
        clients.discard(client)
        if clients:
            return False
        del self.clients[topic]
        return True

    def drop(self, topic: str) -> bool:
        """Forget every subscription of a removed channel; True if it had any."""
        return bool(self.clients.pop(topic, None))

    def count(self, topic: str) -> int:
        return len(self.clients.get(topic, ()))

    @property
    def active(self) -> Mapping[str, set[int]]:
        return self.clients
