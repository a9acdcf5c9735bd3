"""The intra-process bus: same-process delivery without DDS, DDS whenever anybody else listens."""

from __future__ import annotations

import pytest

from ros_helpers import events_executor, spin_until

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from kapvik_common import intra_process  # noqa: E402
from kapvik_common.intra_process import IntraProcessBus  # noqa: E402

# deep enough for a burst of 100 messages over DDS (the loop's depth 10 would drop some)
LOOP_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _state(index: int) -> JointState:
    return JointState(name=['a'], position=[float(index)])


@pytest.fixture
def graph(ros_context):
    """An executor and a factory of nodes on the test's context, destroyed after it."""
    executor = events_executor(ros_context)
    nodes = []

    def make(name, context=ros_context, **kwargs):
        node = rclpy.create_node(name, context=context, **kwargs)
        nodes.append(node)
        if context is ros_context:
            executor.add_node(node)
        return node
    yield executor, make
    for node in nodes:
        node.destroy_node()


def test_without_a_bus_endpoints_are_plain_dds(ros_context, graph):
    executor, make = graph
    talker, listener = make('talker'), make('listener')
    received = []
    intra_process.create_subscription(listener, JointState, 'chatter', received.append,
                                      LOOP_QOS)
    publisher = intra_process.create_publisher(talker, JointState, 'chatter', LOOP_QOS)
    assert IntraProcessBus.of(ros_context) is None
    assert spin_until(executor, lambda: publisher.get_subscription_count() == 1)
    publisher.publish(_state(1))
    assert spin_until(executor, lambda: len(received) == 1)
    assert received[0] == _state(1)


def test_same_process_subscribers_get_the_message_object_in_publish_order(ros_context,
                                                                           graph):
    executor, make = graph
    bus = IntraProcessBus(ros_context)
    with pytest.raises(RuntimeError, match='bus already'):
        IntraProcessBus(ros_context)
    talker, first, second = make('talker'), make('first'), make('second')
    got_first, got_second = [], []
    intra_process.create_subscription(first, JointState, 'chatter', got_first.append,
                                      LOOP_QOS)
    intra_process.create_subscription(second, JointState, '/chatter', got_second.append,
                                      LOOP_QOS)
    publisher = intra_process.create_publisher(talker, JointState, 'chatter', LOOP_QOS)
    sent = [_state(index) for index in range(100)]
    for msg in sent:
        publisher.publish(msg)
    assert spin_until(executor, lambda: len(got_first) == len(got_second) == 100)
    assert all(a is b for a, b in zip(got_first, sent, strict=True))     # no copy, no DDS
    assert all(a is b for a, b in zip(got_second, sent, strict=True))
    assert bus.delivered == 100
    spin_until(executor, lambda: False, timeout=0.2)
    assert len(got_first) == 100                           # and nothing twice


def test_a_subscriber_outside_the_bus_switches_the_topic_to_dds(ros_context, graph):
    executor, make = graph
    bus = IntraProcessBus(ros_context)
    talker, member = make('talker'), make('member')
    on_bus, outside = [], []
    intra_process.create_subscription(member, JointState, 'chatter', on_bus.append, LOOP_QOS)
    # a plain subscription: on this context, but not on the bus (like another process)
    member.create_subscription(JointState, 'chatter', outside.append, LOOP_QOS)
    publisher = intra_process.create_publisher(talker, JointState, 'chatter', LOOP_QOS)
    assert spin_until(executor, lambda: publisher.get_subscription_count() == 2)
    for index in range(20):
        publisher.publish(_state(index))
    assert spin_until(executor, lambda: len(on_bus) == len(outside) == 20)
    assert [msg.position[0] for msg in on_bus] == list(range(20))
    assert bus.delivered == 0
    spin_until(executor, lambda: False, timeout=0.2)
    assert len(on_bus) == 20


def test_a_publisher_outside_the_bus_still_reaches_bus_subscribers(ros_context, graph):
    executor, make = graph
    IntraProcessBus(ros_context)
    member, injector = make('member'), make('injector')
    received = []
    intra_process.create_subscription(member, JointState, 'chatter', received.append,
                                      LOOP_QOS)
    plain = injector.create_publisher(JointState, 'chatter', LOOP_QOS)
    assert spin_until(executor, lambda: plain.get_subscription_count() == 1)
    plain.publish(_state(7))
    assert spin_until(executor, lambda: len(received) == 1)
    assert received[0].position[0] == 7.0


def test_raw_subscribers_get_cdr_bytes_and_exceptions_lose_nothing(ros_context, graph):
    executor, make = graph
    IntraProcessBus(ros_context)
    talker, recorder = make('talker'), make('recorder')
    records = []

    def record(data: bytes) -> None:
        records.append(deserialize_message(data, JointState))
        if len(records) == 3:
            raise RuntimeError('a failing callback')
    intra_process.create_subscription(recorder, JointState, 'chatter', record, LOOP_QOS,
                                      raw=True)
    publisher = intra_process.create_publisher(talker, JointState, 'chatter', LOOP_QOS)
    for index in range(10):
        publisher.publish(_state(index))
    with pytest.raises(RuntimeError, match='failing callback'):
        spin_until(executor, lambda: len(records) == 10)
    assert spin_until(executor, lambda: len(records) == 10)
    assert [msg.position[0] for msg in records] == list(range(10))


def test_sim_time_comes_over_the_bus_in_publish_order(ros_context, graph):
    executor, make = graph
    IntraProcessBus(ros_context)
    plant = make('plant')
    follower = make('follower', parameter_overrides=[Parameter('use_sim_time', value=True)])
    other = make('other', parameter_overrides=[Parameter('use_sim_time', value=True)])
    intra_process.create_subscription(other, JointState, 'state', lambda msg: None, LOOP_QOS)
    clock_publisher = intra_process.create_publisher(plant, Clock, 'clock', LOOP_QOS)
    state_publisher = intra_process.create_publisher(plant, JointState, 'state', LOOP_QOS)
    seen = []   # (stamp of the message, the follower's clock when it arrives)
    intra_process.create_subscription(
        follower, JointState, 'state',
        lambda msg: seen.append((msg.header.stamp.sec,
                                 follower.get_clock().now().nanoseconds // 1_000_000_000)),
        LOOP_QOS)
    for second in range(1, 51):
        clock_publisher.publish(Clock(clock=Time(sec=second)))
        msg = _state(second)
        msg.header.stamp = Time(sec=second)
        state_publisher.publish(msg)
    assert spin_until(executor, lambda: len(seen) == 50)
    assert all(stamp == clock for stamp, clock in seen), seen
    assert other.get_clock().now().nanoseconds == 50 * 1_000_000_000   # every member's clock


def test_a_destroyed_subscription_gets_nothing_more(ros_context, graph):
    executor, make = graph
    bus = IntraProcessBus(ros_context)
    talker, listener = make('talker'), make('listener')
    received = []
    subscription = intra_process.create_subscription(listener, JointState, 'chatter',
                                                     received.append, LOOP_QOS)
    publisher = intra_process.create_publisher(talker, JointState, 'chatter', LOOP_QOS)
    publisher.publish(_state(1))
    assert spin_until(executor, lambda: len(received) == 1)
    intra_process.destroy_subscription(listener, subscription, received.append)
    assert bus.local_subscribers('/chatter') == [] and bus.local_readers('/chatter') == 0
    publisher.publish(_state(2))
    spin_until(executor, lambda: False, timeout=0.2)
    assert len(received) == 1
