"""foxglove_bridge: the ROS 2 graph, live in Foxglove, the way foxglove_bridge (C++) serves it.

A WebSocket server of the foxglove-sdk package (Foxglove's protocol, subprotocol
`foxglove.sdk.v1`) advertises every topic of the graph, rediscovered every
`discovery_period`, as a channel with its ROS 2 message definition (`ros2msg` schema: the
text a bag stores, kapvik_recording.mcap_schema) and `cdr` messages. The CDR bytes of each
message are passed through as they arrive (raw subscriptions: no decode, no re-encode).
Two channels are the bridge's own: /tf, derived from the true joint states like the
recorder's (kapvik_recording.tf_cdr), and /robot_description (the URDF generated from the
description) while no node of the graph publishes one.

Nothing is subscribed in ROS until a client subscribes: the ROS subscription of a channel is
created when its first client subscribes and destroyed when its last one leaves, so a
bridge without clients costs the graph only its periodic discovery. The server calls its
listener from its own threads; the listener only queues the request, and a wall-clock timer
of the node applies it (rclpy endpoints belong to the executor's thread; the EventsExecutor
has no guard conditions to wake it sooner). A late client of a latched channel
(/robot_description, /planner/status) gets the channel's last message again.

Log times come from the messages, so that Foxglove's timeline is the graph's clock (the
simulated time of a lockstep run): a message's own stamp when its type starts with a
std_msgs/Header or a builtin_interfaces/Time (/clock, /rosout), else the newest stamp
forwarded so far, else the node clock. Under use_sim_time (a lockstep graph gives it) the
server also has the protocol's `time` capability and broadcasts the node's clock, the
graph's simulated time, so that Foxglove's current time is the simulation's (as
foxglove_bridge does from /clock); in realtime it has none and Foxglove uses the wall clock.
In one process with the graph the node's clock follows the intra-process bus, whose /clock
then stays off DDS.

Commands (`allow_commands`, off by default): the capabilities `services`, `parameters`,
`parametersSubscribe` and `clientPublish`, as foxglove_bridge offers them
(kapvik_foxglove_bridge.ros_commands): a client can then call any service of the graph,
set any node's parameters and publish to any topic, so move the arm. The protocol has no
authentication: anyone who reaches the port can.

The SDK's own logs stop at warnings (SDK_LOG_LEVEL), in Rust: the SDK hands each log record
to Python's logging, which takes the GIL, and its server logs at debug level while it holds
its context's lock (advertising the channels to a client that connects), while
`Channel.close()` (a topic gone from the graph) waits for that lock holding the GIL: the
first client of a process could deadlock the bridge and all that shares its process.
FOXGLOVE_LOG_LEVEL=debug brings the logs back, and the risk.

Published topics: those clients publish to (allow_commands). Subscribed topics: those a
client watches (and tf_source for /tf), /parameter_events while a client watches a
parameter. Parameters (all read-only): kapvik_foxglove_bridge.bridge_parameters, the one
table of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import functools
import logging
import queue
from typing import Any

import foxglove
from foxglove.websocket import Capability, ServerListener
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from kapvik_common import intra_process
from kapvik_common.node_main import run_node
from kapvik_common.parameters import declare_parameters
from kapvik_description import load_description
from kapvik_description.urdf import generate_urdf
from kapvik_foxglove_bridge.bridge_parameters import BRIDGE_PARAMETERS
from kapvik_foxglove_bridge.channels import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    ChannelSpec,
    ChannelTable,
    Source,
    Subscribers,
)
from kapvik_foxglove_bridge.commands import CLIENT_ENCODINGS, ServiceSpec
from kapvik_foxglove_bridge.ros_commands import Job, RosCommands
from kapvik_recording import mcap_schema
from kapvik_recording.tf_cdr import TfSerializer

REQUEST_PERIOD = 0.02   # wall s: how soon a client's request reaches ROS (and time is sent)
COMMAND_CAPABILITIES = (Capability.Services, Capability.Parameters, Capability.ClientPublish)
# The SDK's logs reach Python from here up (see the module docstring: below it they would
# take the GIL under the server's lock). The first call of a process sets it for good.
SDK_LOG_LEVEL = logging.WARNING


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


class _Listener(ServerListener):
    """The server's callbacks (its threads): a subscription is queued for the node's thread;
    the commands go to RosCommands (None: not offered), which waits for the node where a
    request needs an answer."""

    def __init__(self, subscribe: Callable[[bool, int, str], Job],
                 jobs: queue.SimpleQueue[Job], commands: RosCommands | None) -> None:
        self.subscribe = subscribe
        self.jobs = jobs
        self.commands = commands

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.jobs.put(self.subscribe(True, int(client.id), str(channel.topic)))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.jobs.put(self.subscribe(False, int(client.id), str(channel.topic)))

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        if self.commands is not None:
            self.commands.advertise(int(client.id), channel)

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        if self.commands is not None:
            self.commands.unadvertise(int(client.id), client_channel_id)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        if self.commands is not None:
            self.commands.message(int(client.id), client_channel_id, data)

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        return self._answer(lambda commands: commands.get_parameters(param_names))

    def on_set_parameters(self, client: Any, parameters: list[foxglove.Parameter],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        return self._answer(lambda commands: commands.set_parameters(parameters, request_id))

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        if self.commands is not None:
            self.commands.subscribe_parameters(param_names)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        if self.commands is not None:
            self.commands.unsubscribe_parameters(param_names)

    def _answer(self, request: Callable[[RosCommands], list[foxglove.Parameter]]
                ) -> list[foxglove.Parameter]:
        if self.commands is None:
            return []
        try:
            return request(self.commands)
        except (ValueError, TimeoutError) as error:   # the SDK would only log it
            self.commands.warn(f'a parameter request failed: {error}')
            return []


class FoxgloveBridgeNode(Node):
    """Serves the graph to Foxglove clients until destroyed (destroy_node stops the server)."""

    def __init__(self, **kwargs: Any) -> None:
        foxglove.set_log_level(SDK_LOG_LEVEL)   # before the SDK starts anything
        super().__init__(BRIDGE_PARAMETERS.node, **kwargs)
        values = declare_parameters(self, BRIDGE_PARAMETERS)
        robot = load_description(values['description'] or None)
        self.queue_depth = int(values['queue_depth'])
        self.table = ChannelTable(
            selected=frozenset(_absolute(topic) for topic in values['topics']),
            excluded=frozenset(_absolute(topic) for topic in values['exclude']),
            tf_source=_absolute(values['tf_source']) if values['derive_tf'] else None,
            urdf=generate_urdf(robot))
        self.subscribers = Subscribers()
        self._tf = TfSerializer(robot)
        self._now = self.get_clock().now
        # what the server's threads ask of the node, done on its thread by apply_requests
        self._jobs: queue.SimpleQueue[Job] = queue.SimpleQueue()
        self.commands = RosCommands(self, lambda: self.server, self._jobs,
                                    values['command_timeout']) \
            if values['allow_commands'] else None
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        if self.sim_time:   # in a lockstep process: the clock of the bus, /clock off DDS
            intra_process.follow_bus_clock(self)
        # a private context: the channels of this bridge reach this server only
        self._sdk_context = foxglove.Context()
        self._channels: dict[str, Any] = {}            # topic -> foxglove.Channel
        self._ros: dict[str, tuple[Any, Callable[[bytes], None]]] = {}   # topic -> sub
        self._last_latched: dict[str, bytes] = {}
        self._newest_stamp = -1                        # ns, of the messages forwarded
        self.forwarded = 0                             # messages handed to the server
        wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.discovery_timer = self.create_timer(values['discovery_period'], self.discover,
                                                 clock=wall_clock)
        self.request_timer = self.create_timer(REQUEST_PERIOD, self.apply_requests,
                                               clock=wall_clock)
        # last: nothing after it can fail and leave a server running (a busy port raises)
        capabilities = [*(COMMAND_CAPABILITIES if self.commands is not None else ()),
                        *((Capability.Time,) if self.sim_time else ())]
        self.server = foxglove.start_server(
            name='kapvik_foxglove_bridge', host=values['host'], port=values['port'],
            context=self._sdk_context, capabilities=capabilities,
            server_listener=_Listener(self._subscription_job, self._jobs, self.commands),
            supported_encodings=list(CLIENT_ENCODINGS) if self.commands is not None
            else [MESSAGE_ENCODING])
        self.port = int(self.server.port)
        self.get_logger().info(f'Foxglove WebSocket server on ws://{values["host"]}:'
                               f'{self.port} (open it in Foxglove: Open connection, '
                               'Foxglove WebSocket)' + (
                                   '; commands allowed: any client that reaches it can '
                                   'move the arm' if self.commands is not None else ''))
        self.discover()

    # -- channels ----------------------------------------------------------------------------
    def discover(self) -> None:
        """Advertise new topics of the graph, unadvertise the ones gone."""
        graph = []
        latched = []
        for topic, types in self.get_topic_names_and_types():
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue   # only subscribers: nothing to show (yet)
            graph.append((topic, types))
            if all(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                   for info in publishers):
                latched.append(topic)
        changes = self.table.update(graph, latched)
        for spec in changes.removed:
            self._unadvertise(spec)
        for spec in changes.added:
            self._advertise(spec)
        for topic, reason in list(self.table.skipped.items()):
            self.get_logger().warning(f'not advertising {topic}: {reason}')
            self.table.skipped.pop(topic)
            self.table.excluded = self.table.excluded | {topic}   # said once
        if self.commands is not None:
            self._discover_services(self.commands)

    def _discover_services(self, commands: RosCommands) -> None:
        added, removed = commands.discover_services()
        if removed:
            self.server.remove_services([spec.name for spec in removed])
        for spec in added:
            try:
                self.server.add_services([self._service(commands, spec)])
            except (RuntimeError, ValueError, TypeError) as error:   # the SDK refuses it
                self.get_logger().warning(f'not advertising service {spec.name}: {error}')

    @staticmethod
    def _service(commands: RosCommands, spec: ServiceSpec) -> foxglove.Service:
        def schema(name: str, text: str) -> foxglove.MessageSchema:
            return foxglove.MessageSchema(encoding=MESSAGE_ENCODING, schema=foxglove.Schema(
                name=name, encoding=SCHEMA_ENCODING, data=text.encode()))

        return foxglove.Service(spec.name, schema=foxglove.ServiceSchema(
            spec.type_name, request=schema(spec.request_type, spec.request_schema),
            response=schema(spec.response_type, spec.response_schema)),
            handler=commands.handler(spec))

    def _advertise(self, spec: ChannelSpec) -> None:
        schema = foxglove.Schema(name=spec.type_name, encoding=SCHEMA_ENCODING,
                                 data=spec.schema.encode())
        self._channels[spec.topic] = foxglove.Channel(
            spec.topic, schema=schema, message_encoding=MESSAGE_ENCODING,
            context=self._sdk_context)

    def _unadvertise(self, spec: ChannelSpec) -> None:
        self._stop_ros(spec.topic)
        self.subscribers.drop(spec.topic)
        self._last_latched.pop(spec.topic, None)
        channel = self._channels.pop(spec.topic, None)
        if channel is not None:
            channel.close()   # the server unadvertises it (and reports unsubscriptions)

    # -- the server's requests ---------------------------------------------------------------
    def apply_requests(self) -> None:
        """Do what the server's threads queued (subscriptions, commands); send the time."""
        while True:
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                break
            try:
                job()
            except Exception as error:   # a client's request must not end the bridge
                self.get_logger().error(f'a client request failed: {error!r}')
        if self.sim_time:   # every period, so that a new client has it at once
            now = self._now().nanoseconds
            if now > 0:
                self.server.broadcast_time(now)

    def _subscription_job(self, subscribe: bool, client: int, topic: str) -> Job:
        return functools.partial(self._apply_subscription, subscribe, client, topic)

    def _apply_subscription(self, subscribe: bool, client: int, topic: str) -> None:
        """A client's (un)subscription: ROS follows the first and the last."""
        spec = self.table.channels.get(topic)
        if spec is None or topic not in self._channels:
            return   # a channel removed meanwhile
        if subscribe:
            if self.subscribers.subscribe(topic, client):
                self._start_ros(spec)
            else:
                self._resend_latched(spec)
        elif self.subscribers.unsubscribe(topic, client):
            self._stop_ros(topic)

    def _resend_latched(self, spec: ChannelSpec) -> None:
        """A late client of a latched channel: the last message again (to every client of
        it; a repeated description or status is harmless)."""
        data = spec.static_data if spec.source is Source.STATIC \
            else self._last_latched.get(spec.topic)
        if data:
            self._channels[spec.topic].log(data, log_time=self._log_time(None))

    def _start_ros(self, spec: ChannelSpec) -> None:
        if spec.source is Source.STATIC:
            self._resend_latched(spec)
            return
        channel = self._channels[spec.topic]
        try:
            message_class = mcap_schema.import_message_class(spec.ros_type)
        except mcap_schema.SchemaError as error:
            self.get_logger().warning(f'cannot subscribe to {spec.ros_topic}: {error}')
            return
        if spec.source is Source.DERIVED_TF:
            callback: Callable[[bytes], None] = functools.partial(self._forward_tf, channel)
        else:
            callback = functools.partial(self._forward, channel, spec.stamped,
                                         spec.topic if spec.latched else None)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1 if spec.latched else self.queue_depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.latched
            else DurabilityPolicy.VOLATILE)
        if not spec.latched:   # a best-effort publisher must match too
            offers = self.get_publishers_info_by_topic(spec.ros_topic)
            if any(info.qos_profile.reliability != ReliabilityPolicy.RELIABLE
                   for info in offers):
                qos.reliability = ReliabilityPolicy.BEST_EFFORT
        subscription = intra_process.create_subscription(
            self, message_class, spec.ros_topic, callback, qos, raw=True)
        self._ros[spec.topic] = (subscription, callback)

    def _stop_ros(self, topic: str) -> None:
        entry = self._ros.pop(topic, None)
        if entry is not None:
            intra_process.destroy_subscription(self, *entry)

    @property
    def ros_subscriptions(self) -> tuple[str, ...]:
        """The channels that have a ROS subscription now (a client watches them)."""
        return tuple(sorted(self._ros))

    # -- messages ----------------------------------------------------------------------------
    def _log_time(self, stamp: int | None) -> int:
        """The stamp, or else the newest one seen, or else the node clock (ns)."""
        if stamp is not None:
            if stamp > self._newest_stamp:
                self._newest_stamp = stamp
            return stamp
        return self._newest_stamp if self._newest_stamp >= 0 else self._now().nanoseconds

    def _forward(self, channel: Any, stamped: bool, latched_topic: str | None,
                 data: bytes) -> None:
        channel.log(data, log_time=self._log_time(
            mcap_schema.header_stamp_ns(data) if stamped else None))
        if latched_topic is not None:
            self._last_latched[latched_topic] = data
        self.forwarded += 1

    def _forward_tf(self, channel: Any, joint_state: bytes) -> None:
        stamp = self._log_time(mcap_schema.header_stamp_ns(joint_state))
        try:
            data = self._tf.from_joint_state(joint_state, stamp)
        except ValueError as error:
            self.get_logger().warning(f'no /tf for a {self.table.tf_source} message: {error}',
                                      throttle_duration_sec=1.0)
            return
        channel.log(data, log_time=stamp)
        self.forwarded += 1

    # -- shutdown ----------------------------------------------------------------------------
    def destroy_node(self) -> None:
        self.server.stop()
        if self.commands is not None:
            self.commands.destroy()
        for topic in list(self._ros):
            self._stop_ros(topic)
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    return run_node(FoxgloveBridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
