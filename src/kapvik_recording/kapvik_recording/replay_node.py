"""replay_node: publishes a recorded bag on its topics, paced by the recorded times.

Each message goes out as its recorded CDR bytes (rclpy's Publisher.publish accepts a
serialized `bytes` message and sends it unchanged: nothing is decoded or re-encoded), in
logTime order, at wall time start + (logTime - first logTime) / rate, with the QoS its
publishers offered when it was recorded (recorder_node.offer_qos: a transient-local topic
is replayed transient local). Topics whose message package is not installed here (e.g.
tf2_msgs) cannot be published from Python and are skipped with a warning.

With `clock`, /clock (rosgraph_msgs/Clock) is published with each message's logTime just
before the message, so use_sim_time nodes run on the recorded time; the bag's own /clock
is then not replayed. With `loop`, the bag restarts from its first message when it ends;
otherwise the node reports `finished` and main() exits.

Published topics: the bag's topics (or `topics`), and /clock with `clock`.
Parameters (all read-only): kapvik_recording.replay_parameters, the one table of them.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import sys
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from kapvik_common.parameters import declare_values
from kapvik_common.stamps import NANOSECONDS
from kapvik_recording import bag_reader, mcap_schema
from kapvik_recording.recorder_node import offer_qos
from kapvik_recording.replay_parameters import REPLAY_PARAMETERS, ReplayValues

CLOCK_TOPIC = '/clock'
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class ReplayNode(Node):
    """Publishes one bag; `finished` turns true after its last message (unless looping)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(REPLAY_PARAMETERS.node, **kwargs)

        values = declare_values(self, REPLAY_PARAMETERS, ReplayValues)
        bag, topics = values.bag, values.topics
        self.rate = values.rate
        self.publish_clock = values.clock
        self.loop = values.loop
        start_delay, tick = values.start_delay, values.tick
        self._awaited_subscribers = values.wait_for_subscribers   # 0 once they are there
        if not bag:
            raise ValueError('parameter bag is required: the bag folder or .mcap file')
        self.bag = bag
        info = bag_reader.bag_info(bag)
        known = {topic.name: topic for topic in info.topics}
        unknown = [topic for topic in topics if topic not in known]
        if unknown:
            raise ValueError(f'{bag} has no topic {", ".join(unknown)}; it has '
                             f'{", ".join(known)}')
        chosen = [known[name] for name in (topics or known)]
        if self.publish_clock and any(topic.name == CLOCK_TOPIC for topic in chosen):
            self.get_logger().info(f'not replaying the recorded {CLOCK_TOPIC}: '
                                   'it is generated from the logTimes')
            chosen = [topic for topic in chosen if topic.name != CLOCK_TOPIC]
        self.publishers_by_topic: dict[str, Any] = {}
        for topic in chosen:
            try:
                message_class = mcap_schema.import_message_class(topic.type)
            except mcap_schema.SchemaError as error:
                self.get_logger().warning(f'skipping {topic.name}: {error}')
                continue
            self.publishers_by_topic[topic.name] = self.create_publisher(
                message_class, topic.name, offer_qos(topic.offered_qos_profiles))
        self.clock_publisher = None
        if self.publish_clock:
            from rosgraph_msgs.msg import Clock as ClockMessage

            self._clock_message = ClockMessage
            self.clock_publisher = self.create_publisher(ClockMessage, CLOCK_TOPIC, CLOCK_QOS)
        self.published_count = 0
        self.loops = 0
        self.finished = not self.publishers_by_topic
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._start_delay_ns = round(start_delay * NANOSECONDS)
        self._restart(self._start_delay_ns)
        self.timer = self.create_timer(tick, self.step, clock=self._wall)
        self.get_logger().info(
            f'replaying {len(self.publishers_by_topic)} topics of {bag} '
            f'({info.duration:.3f} s recorded) at rate {self.rate:g}'
            + (' with /clock' if self.publish_clock else '') + (', looping' if self.loop else ''))

    def _restart(self, delay_ns: int) -> None:
        self._messages: Iterator[bag_reader.RawMessage] = bag_reader.iter_raw_messages(
            self.bag, list(self.publishers_by_topic))
        self._pending = next(self._messages, None)
        self._bag_start_ns = self._pending.log_time_ns if self._pending is not None else 0
        self._wall_start_ns = self._wall.now().nanoseconds + delay_ns
        self._last_clock_ns = -1

    def _subscribers_matched(self, now_ns: int) -> bool:
        """Every replayed topic has wait_for_subscribers matched subscriptions; once they
        do, the replay starts (no earlier than start_delay) and this stays true."""
        awaited = self._awaited_subscribers
        if awaited == 0:
            return True
        missing = [topic for topic, publisher in self.publishers_by_topic.items()
                   if publisher.get_subscription_count() < awaited]
        if missing:
            self.get_logger().info(f'waiting for {awaited} subscriptions on '
                                   f'{", ".join(missing)}', throttle_duration_sec=5.0)
            return False
        self._wall_start_ns = max(self._wall_start_ns, now_ns)
        self._awaited_subscribers = 0
        return True

    def due_ns(self, log_time_ns: int) -> int:
        """Wall time (steady clock, ns) at which a message of this logTime goes out."""
        return self._wall_start_ns + int((log_time_ns - self._bag_start_ns) / self.rate)

    def step(self) -> None:
        """Publish every message that is due; restart or finish at the end of the bag."""
        if self.finished:
            return
        now = self._wall.now().nanoseconds
        if not self._subscribers_matched(now):
            return
        while self._pending is not None and self.due_ns(self._pending.log_time_ns) <= now:
            message = self._pending
            if self.clock_publisher is not None and message.log_time_ns > self._last_clock_ns:
                clock = self._clock_message()
                clock.clock.sec, clock.clock.nanosec = divmod(message.log_time_ns, NANOSECONDS)
                self.clock_publisher.publish(clock)
                self._last_clock_ns = message.log_time_ns
            self.publishers_by_topic[message.topic].publish(message.data)
            self.published_count += 1
            self._pending = next(self._messages, None)
        if self._pending is None:
            self.loops += 1
            if self.loop:
                self._restart(0)
            else:
                self.finished = True
                self.get_logger().info(f'replay of {self.bag} done: '
                                       f'{self.published_count} messages')

    def wait_for_delivery(self, timeout: float = 2.0) -> bool:
        """Block until reliable subscribers acknowledged everything (or timeout s)."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        publishers = list(self.publishers_by_topic.values())
        if self.clock_publisher is not None:
            publishers.append(self.clock_publisher)
        return all(publisher.wait_for_all_acked(
            Duration(seconds=max(deadline - time.monotonic(), 0.0))) for publisher in publishers)


def run_replay(overrides: Sequence[Parameter] = (), args: Sequence[str] | None = None) -> int:
    """Run a ReplayNode until the bag is done (or SIGINT); the process exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    from kapvik_common.node_main import spin_nodes

    rclpy.init(args=None if args is None else list(args))
    try:
        node = ReplayNode(parameter_overrides=list(overrides))
    except (ValueError, RuntimeError, KeyError, OSError) as error:
        print(f'replay_node: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        spin_nodes(EventsExecutor(), [node], until=lambda: node.finished)
        node.wait_for_delivery()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(args: Sequence[str] | None = None) -> int:
    return run_replay(args=args)


if __name__ == '__main__':
    raise SystemExit(main())
