"""Intra-process delivery for nodes that share one process and one rclpy Context.

rclpy has no counterpart of rclcpp's `use_intra_process_comms`: two nodes in one process
still exchange every message through DDS (serialize, write, wake the executor, take,
deserialize, build the Python objects). In lockstep that is most of a simulated tick. An
IntraProcessBus, created on a Context before its nodes, hands the message object itself
to the subscribers in the same process, in publish order, as tasks of the nodes' executor
(so timers, services and actions still interleave with the loop as usual).

Nodes create their loop endpoints with create_publisher / create_subscription of this
module. Without a bus on the node's Context those are plain rclpy endpoints; with one,
every endpoint is still a real DDS endpoint (the graph, `ros2 topic info` and QoS matching
see them), and a publisher chooses per message, like rclcpp:
- every subscriber of its topic is on the bus: the message goes over the bus only;
- anybody else listens (another process, a node without the bus): it goes over DDS only,
  and the bus subscribers take it from DDS like everybody else.
So no message is delivered twice and an outside publisher (a test injecting bad input,
`ros2 topic pub`) still reaches the nodes. The graph is checked again every
GRAPH_REFRESH s of wall time, so a late outside subscriber misses at most that much.

/clock: nodes on the bus under use_sim_time get their time from the bus too (their clocks
are attached to the bus's TimeSource), so that a message and the clock tick it belongs to
arrive in publish order and runs stay reproducible.

Ownership as in rclcpp's unique_ptr publish: after publish() the message belongs to its
subscribers, who must not change it (nor may the publisher).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import time
from typing import Any, cast
import weakref

from rclpy.clock import ROSClock
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription
from rclpy.time_source import CLOCK_TOPIC, TimeSource
from rosgraph_msgs.msg import Clock

from kapvik_common.cdr import serializer_for
from kapvik_common.stamps import nanoseconds, time_msg

GRAPH_REFRESH = 0.25   # s of wall time between checks for subscribers outside the bus
ROUND = 32             # messages delivered per executor task at most

_BUSES: weakref.WeakKeyDictionary[Any, IntraProcessBus] = weakref.WeakKeyDictionary()


class _Endpoint:
    """A bus subscriber: its callback and whether it wants serialized bytes."""

    __slots__ = ('callback', 'raw')

    def __init__(self, callback: Callable[[Any], None], raw: bool) -> None:
        self.callback = callback
        self.raw = raw


class IntraProcessBus:
    """Same-process delivery for the nodes of one Context (see the module docstring)."""

    def __init__(self, context: Any) -> None:
        if context in _BUSES:
            raise RuntimeError('this Context has an intra-process bus already')
        _BUSES[context] = self
        self._subscribers: dict[str, list[_Endpoint]] = {}
        self._readers: dict[str, int] = {}   # DDS readers of the members, per topic
        self._queue: deque[tuple[Callable[[Any], None], Any]] = deque()
        self._member: weakref.ReferenceType[Node] | None = None   # whose executor runs us
        self._scheduled = False
        self._time_source = TimeSource()   # no node: it never subscribes to /clock itself
        self._time_source.ros_time_is_active = True
        self._clock_nodes: set[int] = set()
        # per message class: cdr.py's serializer where it has one, else rclpy's
        self._serializers: dict[type, Callable[[Any], bytes]] = {}
        self.delivered = 0                 # messages handed over without DDS

    @staticmethod
    def of(context: Any) -> IntraProcessBus | None:
        return _BUSES.get(context)

    # -- endpoints -------------------------------------------------------------------------
    def _join(self, node: Node) -> None:
        """First endpoint of a node: its clock follows the bus under sim time."""
        if self._member is None or self._member() is None:
            self._member = weakref.ref(node)
        if id(node) in self._clock_nodes or not node.get_parameter('use_sim_time').value:
            return
        self._clock_nodes.add(id(node))
        self._time_source.attach_clock(cast(ROSClock, node.get_clock()))   # sim time: a ROSClock
        # its own TimeSource's /clock reader counts as a reader on the bus; the bus's one
        # TimeSource sets every member's clock
        self._readers[CLOCK_TOPIC] = self._readers.get(CLOCK_TOPIC, 0) + 1
        if len(self._clock_nodes) == 1:
            self._subscribers.setdefault(CLOCK_TOPIC, []).append(
                _Endpoint(self._time_source.clock_callback, raw=False))

    def add_subscription(self, node: Node, subscription: Subscription,
                         callback: Callable[[Any], None], raw: bool) -> None:
        self._join(node)
        topic = subscription.topic_name
        self._subscribers.setdefault(topic, []).append(_Endpoint(callback, raw))
        self._readers[topic] = self._readers.get(topic, 0) + 1

    def remove_subscription(self, subscription: Subscription,
                            callback: Callable[[Any], None]) -> None:
        topic = subscription.topic_name
        endpoints = self._subscribers.get(topic, [])
        kept = [endpoint for endpoint in endpoints if endpoint.callback != callback]
        self._readers[topic] = self._readers.get(topic, 0) - (len(endpoints) - len(kept))
        endpoints[:] = kept

    def local_subscribers(self, topic: str) -> list[_Endpoint]:
        return self._subscribers.get(topic, [])

    def local_readers(self, topic: str) -> int:
        """How many of the topic's DDS readers belong to the bus's members."""
        return self._readers.get(topic, 0)

    def executor(self) -> Any:
        """The executor spinning the bus's nodes (None before they are added to one)."""
        node = None if self._member is None else self._member()
        return None if node is None else node.executor

    # -- delivery --------------------------------------------------------------------------
    def post(self, endpoints: list[_Endpoint], msg: Any) -> None:
        """Queue msg for the endpoints; serialized once if any of them records bytes."""
        data = None
        for endpoint in endpoints:
            if endpoint.raw:
                if data is None:
                    data = self._serializer(type(msg))(msg)
                self._queue.append((endpoint.callback, data))
            else:
                self._queue.append((endpoint.callback, msg))
        self.delivered += 1
        self._schedule()

    def _serializer(self, msg_class: type) -> Callable[[Any], bytes]:
        serializer = self._serializers.get(msg_class)
        if serializer is None:
            serializer = self._serializers[msg_class] = \
                serializer_for(msg_class) or serialize_message
        return serializer

    def _schedule(self) -> None:
        if not self._scheduled:
            self._scheduled = True
            self.executor().create_task(self._deliver)

    def _deliver(self) -> None:
        """One round, an executor task: at most ROUND messages, in publish order.

        A lockstep ring never empties the queue, so a round ends after ROUND messages
        (about two ticks of the Kapvik loop) and the executor gets its turn in between:
        timers, services, actions and DDS messages interleave with the loop. Fewer, longer
        rounds cost less: the executor polls its pending tasks (an action's goal) after
        each one.
        """
        self._scheduled = False
        queue = self._queue
        try:
            for _ in range(ROUND):
                if not queue:
                    break
                callback, msg = queue.popleft()
                callback(msg)
        finally:
            if queue:   # what this round published (or left after an exception)
                self._schedule()


class LoopPublisher:
    """A publisher that uses the bus when every subscriber of its topic is on it."""

    def __init__(self, node: Node, publisher: Publisher, bus: IntraProcessBus | None) -> None:
        self.node = node
        self.publisher = publisher
        self.topic_name = publisher.topic_name
        self._bus = bus
        self._next_graph_check = 0.0
        self._outside = True

    def _anybody_outside(self) -> bool:
        now = time.monotonic()
        if now >= self._next_graph_check:
            self._next_graph_check = now + GRAPH_REFRESH
            local = self._bus.local_readers(self.topic_name) if self._bus else 0
            self._outside = self.node.count_subscribers(self.topic_name) > local
        return self._outside

    def publish(self, msg: Any) -> None:
        bus = self._bus
        if bus is None or self._anybody_outside() or bus.executor() is None:
            self.publisher.publish(msg)
            return
        endpoints = bus.local_subscribers(self.topic_name)
        if endpoints:
            bus.post(endpoints, msg)

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()

    @property
    def serializes(self) -> bool:
        """Every publish() serializes the message at once (no bus on the context): the
        publisher may change the message again after publish()."""
        return self._bus is None


def create_publisher(node: Node, msg_type: Any, topic: str, qos: QoSProfile | int
                     ) -> LoopPublisher:
    """node.create_publisher, over the Context's bus when it has one."""
    return LoopPublisher(node, node.create_publisher(msg_type, topic, qos),
                         IntraProcessBus.of(node.context))


def create_subscription(node: Node, msg_type: Any, topic: str,
                        callback: Callable[[Any], None], qos: QoSProfile | int, *,
                        raw: bool = False, **options: Any) -> Subscription:
    """node.create_subscription (options: its keywords, e.g. event_callbacks), also served
    by the Context's bus when it has one."""
    subscription = node.create_subscription(msg_type, topic, callback, qos, raw=raw, **options)
    bus = IntraProcessBus.of(node.context)
    if bus is not None:
        bus.add_subscription(node, subscription, callback, raw)
    return subscription


def follow_bus_clock(node: Node) -> None:
    """A node under use_sim_time whose loop endpoints come later, or never (the Foxglove
    bridge's clock): its clock follows the Context's bus now, and its own /clock reader
    counts as one of the bus's, so that the /clock of the graph stays off DDS."""
    bus = IntraProcessBus.of(node.context)
    if bus is not None:
        bus._join(node)


class StampClock:
    """A lockstep node's clock set from the stamps of the readings it takes, as /clock would
    set it, without a /clock subscription (parameter `clock_from_stamps`, for a node in a
    process of its own: between processes, a /clock delivery and an executor wake per tick
    less). Time only goes forward: an older stamp leaves the clock where it is."""

    def __init__(self, node: Node) -> None:
        self._source = TimeSource()   # no node: it never subscribes to /clock itself
        self._source.ros_time_is_active = True
        self._source.attach_clock(cast(ROSClock, node.get_clock()))
        self._latest_ns = -1

    def follow(self, stamp: Any) -> None:
        """The clock at a builtin_interfaces Time, if later than it is."""
        self.follow_ns(nanoseconds(stamp))

    def follow_ns(self, stamp_ns: int | None) -> None:
        """follow() for a time in integer nanoseconds (None: nothing to follow)."""
        if stamp_ns is not None and stamp_ns > self._latest_ns:
            self._latest_ns = stamp_ns
            self._source.clock_callback(Clock(clock=time_msg(stamp_ns)))


def destroy_subscription(node: Node, subscription: Subscription,
                         callback: Callable[[Any], None]) -> None:
    bus = IntraProcessBus.of(node.context)
    if bus is not None:
        bus.remove_subscription(subscription, callback)
    node.destroy_subscription(subscription)
