"""recorder_node: records the graph's topics to an MCAP bag in rosbag2's layout.

Messages are taken as serialized CDR (raw subscriptions: no decode, no re-encode) and
written by kapvik_recording.bag_writer. On an intra-process bus (kapvik sim in one process)
the bus hands over the same CDR, serialized once per message (kapvik_common.cdr). Every
topic is subscribed with the QoS its publishers offer, the way `ros2 bag record` adapts:
reliable if every publisher is reliable, transient local if every publisher is (so the
latched /robot_description, /planned_trajectory and /planner/status already published
before the recorder started are recorded too).

Times: logTime is the receive time on the node clock (the simulation time under
use_sim_time, or with `clock_from_stamps` the latest /clock it recorded); publishTime is
the message's header stamp when its type starts with a std_msgs/Header, read from the
first 8 bytes after the 4-byte CDR encapsulation header (int32 sec, uint32 nanosec;
mcap_schema.header_stamp_ns), and the receive time otherwise.

/tf: a tf2_msgs/TFMessage derived from every /plant/joint_states (the true state): one
transform per joint (parent link -> child link, the MDH joint transform of
kapvik_dynamics.kinematics) plus the fixed tool frame, stamped like the joint state. With
/robot_description in the same bag, Foxglove's 3D panel animates the arm from the bag alone.
The joint positions are read from the CDR bytes and the TFMessage is written straight to
CDR in its fixed layout (kapvik_recording.tf_cdr.TfSerializer: no rclpy decode, no generic
encoder), because in lockstep every microsecond spent here per tick slows the whole graph.

Published topics:
  /recorder/status (diagnostic_msgs/DiagnosticStatus, latched): every `flush_period` and
    at close: the messages written, the messages lost (rclpy's message_lost events of its
    subscriptions: what DDS dropped before the recorder took it), per topic `count:<topic>`
    and `lost:<topic>`, and `connected`, the recorded topics with a matched publisher.
    WARN once a message was lost. The bag's metadata (custom_data) keeps the losses too:
    `messages_lost` and `lost:<topic>`.
Subscribed topics: every discovered topic (or `topics`), rediscovered every
  `discovery_period`; hidden topics (a name part starting with '_') only when listed.
  Each with a history of `queue_depth` messages: DDS receives into it on its own thread,
  so a recorder busy for a while (a chunk compressed, a disk stall) takes up what
  arrived meanwhile; at 100 Hz the default holds 10 s.
Parameters (all read-only): kapvik_recording.recorder_parameters, the one table of them.

Shutdown: SIGINT and SIGTERM finish the bag (summary, metadata); see main().
"""

from __future__ import annotations

from collections.abc import Sequence
import datetime
import functools
import signal
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.time_source import CLOCK_TOPIC

from kapvik_common import intra_process
from kapvik_common.parameters import declare_values
from kapvik_common.qos import LATCHED_QOS
from kapvik_common.stamps import clock_reader
from kapvik_description import load_description
from kapvik_recording import mcap_schema
from kapvik_recording.bag_writer import INFINITE_DURATION_NS, BagError, BagWriter, QosProfile
from kapvik_recording.recorder_parameters import RECORDER_PARAMETERS, RecorderValues
from kapvik_recording.tf_cdr import TF_QOS, TF_TOPIC, TF_TYPE, TfSerializer

_HISTORY = {HistoryPolicy.SYSTEM_DEFAULT: 'system_default', HistoryPolicy.KEEP_LAST: 'keep_last',
            HistoryPolicy.KEEP_ALL: 'keep_all', HistoryPolicy.UNKNOWN: 'unknown'}
_RELIABILITY = {ReliabilityPolicy.SYSTEM_DEFAULT: 'system_default',
                ReliabilityPolicy.RELIABLE: 'reliable',
                ReliabilityPolicy.BEST_EFFORT: 'best_effort',
                ReliabilityPolicy.UNKNOWN: 'unknown',
                ReliabilityPolicy.BEST_AVAILABLE: 'best_available'}
_DURABILITY = {DurabilityPolicy.SYSTEM_DEFAULT: 'system_default',
               DurabilityPolicy.TRANSIENT_LOCAL: 'transient_local',
               DurabilityPolicy.VOLATILE: 'volatile', DurabilityPolicy.UNKNOWN: 'unknown',
               DurabilityPolicy.BEST_AVAILABLE: 'best_available'}
STATUS_TOPIC = '/recorder/status'
_LIVELINESS = {LivelinessPolicy.SYSTEM_DEFAULT: 'system_default',
               LivelinessPolicy.AUTOMATIC: 'automatic',
               LivelinessPolicy.MANUAL_BY_TOPIC: 'manual_by_topic',
               LivelinessPolicy.UNKNOWN: 'unknown',
               LivelinessPolicy.BEST_AVAILABLE: 'best_available'}


# -- QoS: rclpy profiles <-> the records stored in the bag -----------------------------------

def _duration_ns(duration: Duration) -> int:
    return min(max(int(duration.nanoseconds), 0), INFINITE_DURATION_NS)


def qos_record(profile: QoSProfile) -> QosProfile:
    """The bag's record of an offered rclpy QoS profile."""
    return QosProfile(
        history=_HISTORY.get(profile.history, 'unknown'), depth=int(profile.depth),
        reliability=_RELIABILITY.get(profile.reliability, 'unknown'),
        durability=_DURABILITY.get(profile.durability, 'unknown'),
        deadline_ns=_duration_ns(profile.deadline), lifespan_ns=_duration_ns(profile.lifespan),
        liveliness=_LIVELINESS.get(profile.liveliness, 'unknown'),
        liveliness_lease_duration_ns=_duration_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def request_qos(offers: Sequence[QosProfile], depth: int) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers)."""
    reliable = bool(offers) and all(offer.reliability == 'reliable' for offer in offers)
    latched = bool(offers) and all(offer.durability == 'transient_local' for offer in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def offer_qos(recorded: Sequence[QosProfile], volatile_depth: int = 100) -> QoSProfile:
    """Publisher QoS that replays a topic as it was offered (rosbag2's player rule).

    When all recorded publishers agree on reliability and durability, those are used; else
    the reliable volatile default. Discovery reports no history, so the depth is the
    recorded one when known, else 1 for a latched topic (its publishers here keep only the
    latest message) and volatile_depth for the others.
    """
    policies = {(offer.reliability, offer.durability) for offer in recorded}
    reliability, durability = policies.pop() if len(policies) == 1 else ('reliable', 'volatile')
    latched = durability == 'transient_local'
    depths = [offer.depth for offer in recorded
              if offer.history in ('keep_last', 'keep_all') and offer.depth > 0]
    depth = max(depths) if depths else (1 if latched else volatile_depth)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# -- the node ------------------------------------------------------------------------------------

def default_output() -> str:
    """rosbag2's default bag name: rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory."""
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def is_hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


class RecorderNode(Node):
    """Records discovered topics to one bag until destroyed (destroy_node() closes it)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(RECORDER_PARAMETERS.node, **kwargs)

        values = declare_values(self, RECORDER_PARAMETERS, RecorderValues)
        output, topics, exclude = values.output, values.topics, values.exclude
        compression, chunk_size = values.compression, values.chunk_size
        flush_period, discovery_period = values.flush_period, values.discovery_period
        self.queue_depth = values.queue_depth
        self.derive_tf = values.derive_tf
        self.tf_source = _absolute(values.tf_source)
        description = values.description

        self.selected = tuple(_absolute(topic) for topic in topics)
        self.excluded = frozenset(_absolute(topic) for topic in exclude) | {STATUS_TOPIC}
        self.recording: dict[str, Any] = {}
        self.lost: dict[str, int] = {}       # per topic: messages DDS reported lost
        self.skipped: set[str] = set()
        self._tf = TfSerializer(load_description(description or None)) if self.derive_tf \
            else None
        self.writer = BagWriter(output or default_output(), compression=compression,
                                chunk_size=chunk_size)
        self._now_ns = clock_reader(self.get_clock())   # sim time under use_sim_time
        # clock_from_stamps: the /clock it records sets the node clock, without a second
        # /clock subscription (the TimeSource's) next to the recording one
        self._stamp_clock = intra_process.StampClock(self) if values.clock_from_stamps \
            else None
        if self._tf is not None:
            self.writer.add_topic(TF_TOPIC, TF_TYPE, [TF_QOS])
        wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.discovery_timer = self.create_timer(discovery_period, self.discover,
                                                 clock=wall_clock)
        self.flush_timer = self.create_timer(flush_period, self.flush, clock=wall_clock)
        self.status_publisher = self.create_publisher(DiagnosticStatus, STATUS_TOPIC,
                                                      LATCHED_QOS)
        self.get_logger().info(f'recording to {self.writer.mcap_path} ({compression}); '
                               f'topics: {", ".join(self.selected) or "all"}')
        self.discover()

    # -- discovery ---------------------------------------------------------------------------
    def wanted(self, topic: str) -> bool:
        if topic in self.excluded or (topic == TF_TOPIC and self._tf is not None):
            return False   # the derived /tf is the only writer of that channel
        if self.selected:
            return topic in self.selected
        return not is_hidden(topic)

    def discover(self) -> None:
        """Subscribe to every wanted topic that has publishers and is not recorded yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recording or topic in self.skipped or not self.wanted(topic):
                continue
            if len(types) != 1:
                self.get_logger().warning(f'not recording {topic}: it has several types {types}')
                self.skipped.add(topic)
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue   # only subscribers so far: nothing to record (retried later)
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, type_name: str, publishers: Sequence[Any]) -> None:
        try:
            message_class = mcap_schema.import_message_class(type_name)
            offers = [qos_record(info.qos_profile) for info in publishers]
            type_hash = str(publishers[0].topic_type_hash)
            self.writer.add_topic(topic, type_name, offers,
                                  type_hash if type_hash.startswith('RIHS') else '')
        except (mcap_schema.SchemaError, BagError) as error:
            self.get_logger().warning(f'not recording {topic}: {error}')
            self.skipped.add(topic)
            return
        has_header = mcap_schema.starts_with_header(type_name)
        handler = self.on_true_state if topic == self.tf_source and self._tf is not None \
            else self.on_message
        callback = functools.partial(handler, topic, has_header)
        events = SubscriptionEventCallbacks(
            message_lost=functools.partial(self.on_message_lost, topic))
        self.recording[topic] = intra_process.create_subscription(
            self, message_class, topic, callback, request_qos(offers, self.queue_depth),
            raw=True, event_callbacks=events)
        latched = ' (transient local)' if all(
            offer.durability == 'transient_local' for offer in offers) else ''
        self.get_logger().info(f'recording {topic} [{type_name}]{latched}')

    def ready(self, topics: Sequence[str]) -> bool:
        """True when every topic is subscribed and connected to a publisher (a runner waits
        for this before the first tick, so that the bag holds every tick)."""
        subscriptions = [self.recording.get(_absolute(topic)) for topic in topics]
        return all(subscription is not None and subscription.get_publisher_count() > 0
                   for subscription in subscriptions)

    # -- messages ----------------------------------------------------------------------------
    def flush(self) -> None:
        """Finish the open chunk, so that a crash loses at most flush_period of data."""
        if not self.writer.closed:
            self.writer.flush()
            self.publish_status()

    def on_message_lost(self, topic: str, info: Any) -> None:
        self.lost[topic] = self.lost.get(topic, 0) + int(info.total_count_change)
        self.get_logger().warning(f'{topic}: {info.total_count_change} messages lost',
                                  throttle_duration_sec=1.0)

    @property
    def messages_lost(self) -> int:
        return sum(self.lost.values())

    def publish_status(self) -> None:
        """/recorder/status: written, lost and connected (see the module docstring)."""
        counts = {name: topic.message_count for name, topic in self.writer.topics.items()}
        connected = sorted(topic for topic, subscription in self.recording.items()
                           if subscription.get_publisher_count() > 0)
        lost = self.messages_lost
        values = [KeyValue(key='messages', value=str(self.writer.message_count)),
                  KeyValue(key='messages_lost', value=str(lost)),
                  KeyValue(key='connected', value=','.join(connected))]
        values += [KeyValue(key=f'count:{topic}', value=str(count))
                   for topic, count in counts.items()]
        values += [KeyValue(key=f'lost:{topic}', value=str(count))
                   for topic, count in self.lost.items()]
        self.status_publisher.publish(DiagnosticStatus(
            level=DiagnosticStatus.WARN if lost else DiagnosticStatus.OK,
            name=self.get_fully_qualified_name(), hardware_id=str(self.writer.mcap_path),
            message=f'{self.writer.message_count} messages on {len(counts)} topics, '
                    f'{lost} lost', values=values))

    def on_message(self, topic: str, has_header: bool, data: bytes) -> None:
        self._record(topic, has_header, data)

    def on_true_state(self, topic: str, has_header: bool, data: bytes) -> None:
        """A message of tf_source: write it, then the /tf derived from it."""
        times = self._record(topic, has_header, data)
        if times is not None:
            self.write_tf(data, *times)

    def _record(self, topic: str, has_header: bool, data: bytes) -> tuple[int, int] | None:
        """Write one received message; (log time, publish time), or None if not written."""
        if self.writer.closed:
            return None
        if topic == CLOCK_TOPIC and self._stamp_clock is not None:
            self._stamp_clock.follow_ns(mcap_schema.header_stamp_ns(data))   # Time, first
        log_time = self._now_ns()
        stamp = mcap_schema.header_stamp_ns(data) if has_header else None
        publish_time = log_time if stamp is None else stamp
        try:
            self.writer.write(topic, data, log_time, publish_time)
        except BagError as error:
            self.get_logger().error(f'dropped a message on {topic}: {error}',
                                    throttle_duration_sec=1.0)
            return None
        return log_time, publish_time

    def write_tf(self, joint_state: bytes, log_time: int, stamp_ns: int) -> None:
        """Append the /tf of one true joint state (same stamp, same receive time)."""
        assert self._tf is not None
        try:
            data = self._tf.from_joint_state(joint_state, stamp_ns)
        except ValueError as error:
            self.get_logger().warning(f'no /tf for a {self.tf_source} message: {error}',
                                      throttle_duration_sec=1.0)
            return
        self.writer.write(TF_TOPIC, data, log_time, stamp_ns)

    # -- shutdown ----------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the bag (summary, rosbag2 metadata); idempotent."""
        if self.writer.closed:
            return
        self.writer.custom_data.update(
            {'messages_lost': str(self.messages_lost)}
            | {f'lost:{topic}': str(count) for topic, count in self.lost.items()})
        self.writer.close()
        counts = ', '.join(f'{name} {topic.message_count}'
                           for name, topic in self.writer.topics.items())
        self.get_logger().info(f'closed {self.writer.mcap_path}: {self.writer.message_count} '
                               f'messages ({counts})')

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def drain(executor: Any, node: RecorderNode, quiet: float = 0.05, limit: float = 2.0) -> None:
    """Record what DDS has already received (and acknowledged) before the bag closes:
    spin until `quiet` s pass without a new message, for at most `limit` s."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        before = node.writer.message_count
        executor.spin_once(timeout_sec=quiet)
        if node.writer.message_count == before:
            return


def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM, then finish the bag.

    As in node_main.run_node, rclpy's signal handlers are not installed: they shut the
    context down under whatever runs, which could be the middle of a bag write. SIGINT and
    SIGTERM only set a flag; the spin loop (node_main.spin_nodes, 0.1 s steps) sees it,
    the messages already received are recorded (drain), the bag is closed with its
    summary, and the process exits 0.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from kapvik_common.node_main import spin_nodes

    stop = threading.Event()
    for signal_number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signal_number, lambda number, frame: stop.set())
    rclpy.init(args=None if args is None else list(args),
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RecorderNode()
    except (ValueError, RuntimeError, KeyError, OSError) as error:
        print(f'recorder_node: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = EventsExecutor()
    try:
        spin_nodes(executor, [node], until=stop.is_set)
        drain(executor, node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
