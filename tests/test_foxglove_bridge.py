"""kapvik_foxglove_bridge: its channel table and subscription bookkeeping (no ROS, no client),
then a running bridge seen by a Foxglove client on the `websockets` package, its messages
decoded by an independent CDR reader (rosbags); its command capabilities (services,
parameters, client publishing, time) offered only when allowed, and the arm driven through
them on a lockstep graph. The mapping behind the commands: test_foxglove_commands.py."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
import gc
import json
import math
import os
import pathlib
import struct
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import Kinematics
from kapvik_foxglove_bridge.channels import (
    DESCRIPTION_TOPIC,
    ChannelTable,
    Source,
    Subscribers,
    string_message,
)
from kapvik_recording import mcap_schema

JOINT_STATE = 'sensor_msgs/msg/JointState'
SUBPROTOCOL = 'foxglove.sdk.v1'
WAIT = 20.0   # s, the bound of every wait (never reached when things work)
COMMAND_CAPABILITIES = {'services', 'parameters', 'parametersSubscribe', 'clientPublish'}
# The topic a client's trajectory is published to for the controller: the one it follows.
TRAJECTORY_TOPIC = '/arm_controller/joint_trajectory'
TRAJECTORY_TYPE = 'trajectory_msgs/msg/JointTrajectory'


# -- the core, without ROS -------------------------------------------------------------------

def table(**options: Any) -> ChannelTable:
    return ChannelTable(urdf='<robot name="arm"/>', **options)


def test_every_topic_is_a_channel_with_its_ros2msg_schema() -> None:
    channels = table()
    changes = channels.update([('/joint_states', [JOINT_STATE]),
                               ('/plant/joint_states', [JOINT_STATE]),
                               ('/planner/status', ['kapvik_interfaces/msg/PlannerStatus']),
                               ('/_hidden', [JOINT_STATE]),
                               ('/mixed', [JOINT_STATE, 'std_msgs/msg/String'])],
                              latched=['/planner/status'])
    assert {spec.topic for spec in changes.added} == {
        '/joint_states', '/plant/joint_states', '/planner/status', '/tf', DESCRIPTION_TOPIC}
    assert not changes.removed
    joint_states = channels.channels['/joint_states']
    assert joint_states.schema == mcap_schema.message_definition(JOINT_STATE)
    assert joint_states.schema.startswith('# This is a message that holds data')
    assert '\nMSG: std_msgs/Header\n' in joint_states.schema
    assert channels.channels['/planner/status'].latched
    assert not joint_states.latched
    assert 'several types' in channels.skipped['/mixed']
    tf = channels.channels['/tf']
    assert (tf.source, tf.ros_topic, tf.type_name) == (
        Source.DERIVED_TF, '/plant/joint_states', 'tf2_msgs/msg/TFMessage')
    assert tf.schema == mcap_schema.message_definition('tf2_msgs/msg/TFMessage')
    description = channels.channels[DESCRIPTION_TOPIC]
    assert description.source is Source.STATIC
    assert description.static_data == string_message('<robot name="arm"/>')


def test_the_rovers_frames_and_gravity_arrow_are_latched_graph_channels() -> None:
    """The plant's /tf_static (world -> base_link -> arm_base) and /rover/gravity pass
    through beside the derived /tf: the 3D view shows the rover's tilt and gravity."""
    channels = table()
    channels.update([('/plant/joint_states', [JOINT_STATE]),
                     ('/tf_static', ['tf2_msgs/msg/TFMessage']),
                     ('/rover/gravity', ['visualization_msgs/msg/Marker']),
                     ('/rover/imu', ['sensor_msgs/msg/Imu'])],
                    latched=['/tf_static', '/rover/gravity'])
    for topic in ('/tf_static', '/rover/gravity'):
        spec = channels.channels[topic]
        assert (spec.source, spec.ros_topic, spec.latched) == (Source.GRAPH, topic, True)
    assert channels.channels['/tf'].source is Source.DERIVED_TF
    assert not channels.channels['/rover/imu'].latched


def test_the_table_follows_the_graph() -> None:
    channels = table(excluded=frozenset({'/rosout'}))
    channels.update([('/joint_states', [JOINT_STATE]), ('/rosout', ['rcl_interfaces/msg/Log'])])
    assert set(channels.channels) == {'/joint_states', DESCRIPTION_TOPIC}   # no tf source yet
    # a node publishes the description: the graph's channel replaces the bridge's own
    changes = channels.update([('/joint_states', [JOINT_STATE]),
                               (DESCRIPTION_TOPIC, ['std_msgs/msg/String'])],
                              latched=[DESCRIPTION_TOPIC])
    assert [spec.source for spec in changes.removed] == [Source.STATIC]
    assert [(spec.topic, spec.source) for spec in changes.added] == [
        (DESCRIPTION_TOPIC, Source.GRAPH)]
    # unchanged topics are not advertised again; vanished ones are removed
    changes = channels.update([(DESCRIPTION_TOPIC, ['std_msgs/msg/String'])],
                              latched=[DESCRIPTION_TOPIC])
    assert not changes.added
    assert [spec.topic for spec in changes.removed] == ['/joint_states']
    # a discovered /tf never competes with the derived one; without derive_tf it is a topic
    assert '/tf' not in table().desired([('/tf', ['tf2_msgs/msg/TFMessage'])])
    assert table(tf_source=None).desired([('/tf', ['tf2_msgs/msg/TFMessage'])])['/tf'].source \
        is Source.GRAPH
    only = table(selected=frozenset({'/joint_states'}))
    assert set(only.desired([('/joint_states', [JOINT_STATE]), ('/x', [JOINT_STATE])])) == {
        '/joint_states'}


def test_a_ros_subscription_lives_from_the_first_client_to_the_last() -> None:
    subscribers = Subscribers()
    assert subscribers.subscribe('/tf', 1) is True        # first: create it
    assert subscribers.subscribe('/tf', 2) is False
    assert subscribers.subscribe('/tf', 2) is False       # twice: still one client
    assert subscribers.unsubscribe('/tf', 1) is False
    assert subscribers.unsubscribe('/tf', 3) is False     # never subscribed
    assert subscribers.unsubscribe('/tf', 2) is True      # last: destroy it
    assert subscribers.count('/tf') == 0
    assert subscribers.unsubscribe('/tf', 2) is False
    subscribers.subscribe('/a', 1)
    assert subscribers.drop('/a') is True and subscribers.drop('/a') is False


# -- a running bridge and a client -----------------------------------------------------------

class SpinningGraph:
    """The nodes of one context, spun on an EventsExecutor in a thread of its own."""

    def __init__(self, context: Any, nodes: list[Any]) -> None:
        from ros_helpers import events_executor

        self.executor = events_executor(context)
        for node in nodes:
            self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

        self.error: BaseException | None = None
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=0.01)
        except BaseException as error:   # a callback's: the test reports it
            self.error = error

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=WAIT)
        if self.error is not None:
            raise self.error


@pytest.fixture
def graph(ros_context: Any, robot: RobotDescription) -> Iterator[dict[str, Any]]:
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from kapvik_common.qos import LOOP_QOS
    from kapvik_description.description_node import DescriptionNode
    from kapvik_foxglove_bridge.bridge_node import FoxgloveBridgeNode

    bridge = FoxgloveBridgeNode(context=ros_context, parameter_overrides=[
        Parameter('port', value=0), Parameter('discovery_period', value=0.05)])
    description = DescriptionNode(context=ros_context)
    source = rclpy.create_node('joint_state_source', context=ros_context)
    publishers = {topic: source.create_publisher(JointState, topic, LOOP_QOS)
                  for topic in ('/joint_states', '/plant/joint_states')}
    spinning = SpinningGraph(ros_context, [bridge, description, source])
    try:
        yield {'bridge': bridge, 'publishers': publishers, 'message': JointState,
               'urdf': pathlib.Path(description.get_parameter('urdf_path').value).read_text()}
    finally:
        spinning.stop()


async def wait_for(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f'no {what} within {WAIT} s')
        await asyncio.sleep(0.01)


class Client:
    """A Foxglove WebSocket client: what the server advertised and sent, by kind."""

    def __init__(self, socket: Any) -> None:
        self.socket = socket
        self.channels: dict[str, dict[str, Any]] = {}
        self.services: dict[str, dict[str, Any]] = {}
        self.server_info: dict[str, Any] = {}
        self.frames: dict[int, list[tuple[int, bytes]]] = {}
        self.times: list[int] = []                         # server time messages, ns
        self.responses: dict[int, tuple[str, bytes]] = {}  # call id -> encoding, payload
        self.failures: dict[int, str] = {}                 # call id -> message
        self.parameters: list[dict[str, Any]] = []         # parameterValues messages
        self.statuses: list[dict[str, Any]] = []
        self.reader: asyncio.Task[None] | None = None      # a client that reads all along
        self.closing = False

    async def receive(self, condition: Callable[[], bool], what: str, timeout: float = WAIT,
                      required: bool = True) -> None:
        """Read frames until condition() holds (TimeoutError after timeout if required)."""
        deadline = time.monotonic() + timeout
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                if not required:
                    return
                raise TimeoutError(f'no {what} within {timeout} s')
            try:
                frame = await asyncio.wait_for(self.socket.recv(), min(remaining, 0.05))
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                self._binary(frame)
            else:
                self._text(json.loads(frame))

    def _binary(self, frame: bytes) -> None:
        opcode = frame[0]
        if opcode == 1:     # message data
            subscription, log_time = struct.unpack_from('<IQ', frame, 1)
            self.frames.setdefault(subscription, []).append((log_time, frame[13:]))
        elif opcode == 2:   # time
            self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        elif opcode == 3:   # service call response
            _, call, length = struct.unpack_from('<III', frame, 1)
            self.responses[call] = (frame[13:13 + length].decode(), frame[13 + length:])
        else:
            raise AssertionError(f'unexpected binary opcode {opcode}')

    def _text(self, message: dict[str, Any]) -> None:
        op = message['op']
        if op == 'serverInfo':
            self.server_info = message
        elif op == 'advertise':
            self.channels.update({item['topic']: item for item in message['channels']})
        elif op == 'unadvertise':
            gone = set(message['channelIds'])
            self.channels = {topic: item for topic, item in self.channels.items()
                             if item['id'] not in gone}
        elif op == 'advertiseServices':
            self.services.update({item['name']: item for item in message['services']})
        elif op == 'unadvertiseServices':
            gone = set(message['serviceIds'])
            self.services = {name: item for name, item in self.services.items()
                             if item['id'] not in gone}
        elif op == 'serviceCallFailure':
            self.failures[message['callId']] = message['message']
        elif op == 'parameterValues':
            self.parameters.append(message)
        elif op == 'status':
            self.statuses.append(message)

    async def send(self, op: str, **fields: Any) -> None:
        await self.socket.send(json.dumps({'op': op, **fields}))

    async def call(self, service: str, call: int, payload: bytes, encoding: str = 'cdr'
                   ) -> None:
        """A service call request (binary opcode 2)."""
        await self.socket.send(struct.pack('<BIII', 2, self.services[service]['id'], call,
                                           len(encoding)) + encoding.encode() + payload)

    async def publish(self, channel: int, payload: bytes) -> None:
        """A client message on a channel the client advertised (binary opcode 1)."""
        await self.socket.send(struct.pack('<BI', 1, channel) + payload)

    def parameter(self, name: str, request: str | None = None) -> Any:
        """The newest value of a parameter the server sent (with that request id)."""
        for message in reversed(self.parameters):
            if message.get('id') != request:
                continue
            for item in message['parameters']:
                if item['name'] == name:
                    return item['value']
        return None


def typestore_of(type_name: str, schema: str) -> Any:
    """A rosbags typestore that knows type_name from the ros2msg schema a client got (as
    Foxglove encodes a request from it), under `pkg/msg/Type` (rosbags' form)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    own, *dependencies = schema.split(f'\n{mcap_schema.DELIMITER}\n')
    types = dict(get_types_from_msg(own, rosbags_name(type_name)))
    for part in dependencies:
        header, _, text = part.partition('\n')
        name = mcap_schema.full_type_name(header.removeprefix('MSG: '))
        if name not in store.fielddefs:
            types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def rosbags_name(type_name: str) -> str:
    package, _, name = mcap_schema.split_type_name(type_name)
    return f'{package}/msg/{name}'


def request_cdr(client: Client, service: str, **fields: Any) -> bytes:
    """A service request encoded from the schema the client was given."""
    request = client.services[service]['request']
    assert (request['encoding'], request['schemaEncoding']) == ('cdr', 'ros2msg')
    store = typestore_of(request['schemaName'], request['schema'])
    name = rosbags_name(request['schemaName'])
    return bytes(store.serialize_cdr(store.types[name](**fields), name))


def response_of(client: Client, service: str, call: int) -> Any:
    """A service response decoded from the schema the client was given (mcap_ros2's reader:
    rosbags refuses the trailing padding of rclpy's CDR of some types)."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    response = client.services[service]['response']
    encoding, payload = client.responses[call]
    assert encoding == response['encoding'] == 'cdr'
    schema = Schema(id=1, name=response['schemaName'], encoding=response['schemaEncoding'],
                    data=response['schema'].encode())
    decode = DecoderFactory().decoder_for('cdr', schema)
    assert decode is not None
    return decode(payload)


def joint_state(message_class: Any, names: tuple[str, ...], q: np.ndarray, stamp_ns: int
                ) -> Any:
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    return message_class(
        header=Header(stamp=Time(sec=stamp_ns // 1_000_000_000,
                                 nanosec=stamp_ns % 1_000_000_000)),
        name=list(names), position=q.tolist(), velocity=[0.0] * len(q),
        effort=[0.5] * len(q))


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_a_client_sees_the_graph_and_gets_what_it_published(
        graph: dict[str, Any], robot: RobotDescription) -> None:
    from rosbags.typesys import Stores, get_typestore
    import websockets
    from websockets.typing import Subprotocol

    bridge = graph['bridge']
    typestore = get_typestore(Stores.ROS2_JAZZY)

    def decode(payload: bytes, type_name: str) -> Any:
        return typestore.deserialize_cdr(payload, type_name)

    published: dict[int, np.ndarray] = {}   # stamp -> q

    async def session() -> None:
        async with websockets.connect(f'ws://127.0.0.1:{bridge.port}',
                                      subprotocols=[Subprotocol(SUBPROTOCOL)]) as socket:
            assert socket.subprotocol == SUBPROTOCOL
            client = Client(socket)
            wanted = {'/joint_states', '/tf', DESCRIPTION_TOPIC}
            await client.receive(lambda: wanted <= set(client.channels), 'advertisement')
            assert client.server_info['name'] == 'kapvik_foxglove_bridge'
            assert client.server_info['capabilities'] == []   # no command, no sim time
            assert client.server_info['supportedEncodings'] == ['cdr']
            for topic, type_name in (('/joint_states', JOINT_STATE),
                                     ('/tf', 'tf2_msgs/msg/TFMessage'),
                                     (DESCRIPTION_TOPIC, 'std_msgs/msg/String')):
                channel = client.channels[topic]
                assert (channel['encoding'], channel['schemaEncoding'],
                        channel['schemaName']) == ('cdr', 'ros2msg', type_name)
                assert channel['schema'] == mcap_schema.message_definition(type_name)
            assert bridge.ros_subscriptions == ()   # no client subscription, no ROS one

            ids = {'/joint_states': 1, '/tf': 2, DESCRIPTION_TOPIC: 3}
            await client.send('subscribe', subscriptions=[
                {'id': ids[topic], 'channelId': client.channels[topic]['id']} for topic in ids])
            await wait_for(lambda: set(bridge.ros_subscriptions) == set(ids),
                           'ROS subscriptions')
            stamp = 1_000_000_000
            # publish until one of each has arrived (DDS matching takes a moment)
            def arrived() -> bool:
                return all(client.frames.get(index) for index in ids.values())

            deadline = time.monotonic() + WAIT
            while not arrived():
                if time.monotonic() > deadline:
                    raise TimeoutError(f'the bridge forwarded only {sorted(client.frames)}')
                q = np.array([0.1, 0.2, -0.3, 0.4]) + stamp * 1e-11
                published[stamp] = q
                for publisher in graph['publishers'].values():
                    publisher.publish(joint_state(graph['message'], robot.joint_names, q,
                                                  stamp))
                stamp += 10_000_000
                await client.receive(arrived, 'messages', timeout=0.05, required=False)

            # the measured joint states, byte for byte what was published
            for log_time, payload in client.frames[1]:
                message = decode(payload, JOINT_STATE)
                stamp_ns = message.header.stamp.sec * 1_000_000_000 + \
                    message.header.stamp.nanosec
                assert log_time == stamp_ns     # the header stamp is the log time
                assert tuple(message.name) == robot.joint_names
                assert np.array_equal(message.position, published[stamp_ns])
                assert np.array_equal(message.effort, [0.5] * 4)
            # /tf: the forward kinematics of the true joint states
            kinematics = Kinematics(robot)
            for log_time, payload in client.frames[2]:
                message = decode(payload, 'tf2_msgs/msg/TFMessage')
                transforms = message.transforms
                assert len(transforms) == robot.dof + 1   # each joint, then the tool
                stamp_ns = transforms[0].header.stamp.sec * 1_000_000_000 + \
                    transforms[0].header.stamp.nanosec
                assert log_time == stamp_ns
                expected = kinematics.joint_transforms(published[stamp_ns])
                parents = [robot.base_frame] + [joint.child_link for joint in robot.joints]
                for index, joint in enumerate(robot.joints):
                    transform = transforms[index]
                    assert (transform.header.frame_id, transform.child_frame_id) == (
                        parents[index], joint.child_link)
                    translation = transform.transform.translation
                    rotation = transform.transform.rotation
                    assert np.allclose([translation.x, translation.y, translation.z],
                                       expected[index, :3, 3], atol=1e-12)
                    assert np.allclose(quaternion_matrix(rotation.x, rotation.y, rotation.z,
                                                         rotation.w),
                                       expected[index, :3, :3], atol=1e-12)
                assert transforms[-1].child_frame_id == robot.tool_frame
            # the latched description, as the description node published it
            description = decode(client.frames[3][0][1],
                                                    'std_msgs/msg/String')
            assert description.data == graph['urdf']

            # the last client of a channel leaves: its ROS subscription goes
            await client.send('unsubscribe', subscriptionIds=[1])
            await wait_for(lambda: '/joint_states' not in bridge.ros_subscriptions,
                           'the end of the /joint_states subscription')
            assert set(bridge.ros_subscriptions) == {'/tf', DESCRIPTION_TOPIC}
        # disconnected: nothing is subscribed any more
        await wait_for(lambda: bridge.ros_subscriptions == (), 'the end of all subscriptions')

    asyncio.run(session())
    # websockets leaves a weak proxy to the closed connection in a reference cycle; a dead
    # proxy in the heap breaks the fixture's search for leftover nodes
    gc.collect()
    assert bridge.forwarded >= 3


# -- commands: services, parameters, client publishing ---------------------------------------

@pytest.fixture
def commanded(ros_context: Any) -> Iterator[dict[str, Any]]:
    """A bridge that allows commands (no sim time: realtime), a probe node with a service,
    parameters and a trajectory subscriber, and a node whose service never answers (it is
    never spun)."""
    from rcl_interfaces.msg import ParameterDescriptor
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_srvs.srv import SetBool, Trigger
    from trajectory_msgs.msg import JointTrajectory

    from kapvik_foxglove_bridge.bridge_node import FoxgloveBridgeNode

    bridge = FoxgloveBridgeNode(context=ros_context, parameter_overrides=[
        Parameter('port', value=0), Parameter('discovery_period', value=0.05),
        Parameter('allow_commands', value=True), Parameter('command_timeout', value=1.0)])
    probe = rclpy.create_node('probe', context=ros_context)
    probe.declare_parameter('gain', 0.5)
    probe.declare_parameter('locked', 'fixed', ParameterDescriptor(read_only=True))
    received: list[Any] = []
    probe.create_subscription(JointTrajectory, '/probe/trajectory', received.append, 10)

    def flag(request: Any, response: Any) -> Any:
        response.success = request.data
        response.message = f'flag {"up" if request.data else "down"}'
        return response

    probe.create_service(SetBool, '/probe/set_flag', flag)
    silent_context = Context()
    rclpy.init(context=silent_context)
    silent = rclpy.create_node('silent', context=silent_context)
    silent.create_service(Trigger, '/silent/trigger', lambda request, response: response)
    spinning = SpinningGraph(ros_context, [bridge, probe])
    try:
        yield {'bridge': bridge, 'received': received}
    finally:
        spinning.stop()
        silent.destroy_node()
        rclpy.try_shutdown(context=silent_context)


def test_with_commands_a_client_calls_services_sets_parameters_and_publishes(
        commanded: dict[str, Any]) -> None:
    import websockets
    from websockets.typing import Subprotocol

    from kapvik_foxglove_bridge import commands

    bridge = commanded['bridge']

    async def session() -> None:
        async with websockets.connect(f'ws://127.0.0.1:{bridge.port}',
                                      subprotocols=[Subprotocol(SUBPROTOCOL)]) as socket:
            client = Client(socket)
            wanted = {'/probe/set_flag', '/silent/trigger', '/probe/get_parameters'}
            await client.receive(lambda: wanted <= set(client.services), 'services')
            # realtime (no use_sim_time): the commands, no time
            assert set(client.server_info['capabilities']) == COMMAND_CAPABILITIES
            assert client.server_info['supportedEncodings'] == ['cdr', 'json']
            flag = client.services['/probe/set_flag']
            request_schema, response_schema = commands.service_schemas('std_srvs/srv/SetBool')
            assert flag['type'] == 'std_srvs/srv/SetBool'
            assert (flag['request']['schemaName'], flag['request']['schema']) == (
                'std_srvs/srv/SetBool_Request', request_schema)
            assert (flag['response']['schemaName'], flag['response']['schema']) == (
                'std_srvs/srv/SetBool_Response', response_schema)
            assert not any('/_' in name for name in client.services)   # no action internals

            await client.call('/probe/set_flag', 1, request_cdr(client, '/probe/set_flag',
                                                                data=True))
            await client.call('/probe/set_flag', 2, b'\x00\x01')              # not CDR of it
            await client.call('/silent/trigger', 3, request_cdr(client, '/silent/trigger'))
            await client.receive(lambda: 1 in client.responses and {2, 3} <= set(
                client.failures), 'the answers')
            answer = response_of(client, '/probe/set_flag', 1)
            assert (answer.success, answer.message) == (True, 'flag up')
            assert 'not a std_srvs/srv/SetBool_Request' in client.failures[2]
            # the SDK's failure message is the exception's, with its type
            assert client.failures[3].endswith('service /silent/trigger did not answer within '
                                               '1 s')
            await parameters(client)
            await publish_json(client, bridge, commanded['received'])

    asyncio.run(session())
    gc.collect()


async def parameters(client: Client) -> None:
    """Get, set (an integer on a double parameter), a read-only one refused, all of them."""
    await client.send('getParameters', parameterNames=['/probe.gain'], id='get')
    await client.receive(lambda: client.parameter('/probe.gain', 'get') is not None, 'gain')
    assert client.parameter('/probe.gain', 'get') == 0.5
    await client.send('setParameters', id='set', parameters=[
        {'name': '/probe.gain', 'value': 2}, {'name': '/probe.locked', 'value': 'free'}])
    await client.receive(lambda: client.parameter('/probe.gain', 'set') is not None, 'the set')
    values = {item['name']: item for item in client.parameters[-1]['parameters']}
    assert values['/probe.gain'] == {'name': '/probe.gain', 'type': 'float64', 'value': 2.0}
    assert values['/probe.locked']['value'] == 'fixed'
    await client.receive(lambda: bool(client.statuses), 'the refusal')
    assert client.statuses[0]['level'] == 1   # warning
    assert client.statuses[0]['message'].startswith('not set: /probe.locked: ')
    await client.send('getParameters', parameterNames=[], id='all')
    await client.receive(lambda: client.parameter('/probe.gain', 'all') is not None, 'all')
    names = {item['name'] for item in client.parameters[-1]['parameters']}
    assert {'/probe.gain', '/probe.locked', '/probe.use_sim_time'} <= names
    assert not any(name.startswith('/foxglove_bridge.') for name in names)   # not its own
    # the node that never answered: left out of the listings from now on
    assert client.parameter('/silent.use_sim_time', 'all') is None


async def publish_json(client: Client, bridge: Any, received: list[Any]) -> None:
    """A JSON channel published to a topic; an encoding the bridge has not, refused."""
    await client.send('advertise', channels=[
        {'id': 1, 'topic': '/probe/trajectory', 'encoding': 'json',
         'schemaName': TRAJECTORY_TYPE},
        {'id': 2, 'topic': '/probe/other', 'encoding': 'protobuf', 'schemaName': 'x.Y'}])
    await wait_for(lambda: bridge.commands.client_publishers.get('/probe/trajectory', 0) > 0,
                   'the client publisher matched')
    await client.receive(lambda: len(client.statuses) == 2, 'the refused channel')
    assert "encoding 'protobuf' is not one of cdr, json" in client.statuses[1]['message']
    message = {'joint_names': ['a', 'b'], 'points': [
        {'positions': [0.1, 0.2], 'time_from_start': {'sec': 3, 'nanosec': 0}}]}
    await client.publish(1, json.dumps(message).encode())
    await wait_for(lambda: bool(received), 'the published trajectory')
    trajectory = received[0]
    assert list(trajectory.joint_names) == ['a', 'b']
    assert list(trajectory.points[0].positions) == [0.1, 0.2]
    assert trajectory.points[0].time_from_start.sec == 3
    await client.send('unadvertise', channelIds=[1])
    await wait_for(lambda: not bridge.commands.client_publishers, 'the publisher gone')


# -- the arm driven from a client, lockstep ----------------------------------------------------

class ClientThread:
    """Protocol clients on an event loop of their own thread, while the test's thread spins
    the graph (the commander's executor)."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()

    def __enter__(self) -> ClientThread:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=WAIT)
        self.loop.close()


def through(arm: Any, clients: ClientThread, coroutine: Any) -> Any:
    """Run a client coroutine to its end, spinning the graph meanwhile; its value."""
    future = asyncio.run_coroutine_threadsafe(coroutine, clients.loop)
    assert arm.spin_until(future.done, 3 * WAIT), 'the client did not finish'
    return future.result()


async def connect(port: int) -> Client:
    """A client that reads everything the server sends, all the time (a client that stops
    reading is disconnected once the server's queue for it fills)."""
    import websockets
    from websockets.typing import Subprotocol

    socket = await websockets.connect(f'ws://127.0.0.1:{port}', max_size=None,
                                      subprotocols=[Subprotocol(SUBPROTOCOL)])
    client = Client(socket)
    client.reader = asyncio.get_running_loop().create_task(
        client.receive(lambda: client.closing, 'the end', math.inf, required=False))
    return client


async def disconnect(*clients: Client) -> None:
    for client in clients:
        client.closing = True   # not a cancel: Python 3.11's wait_for can swallow one
        if client.reader is not None:
            await client.reader
        await client.socket.close()


def test_lockstep_foxglove_drives_the_arm(tmp_path: pathlib.Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Through the bridge of a lockstep graph: the capabilities with the simulated time, a
    move_to_configuration call the arm follows, a trajectory a client publishes that it
    follows too, the controller's gains set and read back and their changes pushed."""
    from description_helpers import NUDGE, nudge_description
    from kapvik_bringup.commander import ArmCommander, GraphOptions
    from kapvik_description import load_description

    path = nudge_description(tmp_path / 'kapvik.yaml')
    monkeypatch.setenv('KAPVIK_DESCRIPTION', str(path))
    robot = load_description(path)
    options = GraphOptions(start='stowage', foxglove_port=0, foxglove_commands=True,
                           node_overrides={'foxglove_bridge': {'discovery_period': 0.1}})
    with ArmCommander(robot, options) as arm, ClientThread() as clients:
        arm.wait_until_ready()
        drive_the_arm(arm, clients, robot, NUDGE)
    # websockets leaves weak proxies to its closed connections in reference cycles: gone
    # now that the clients are (the next test's search for leftover nodes would trip on them)
    gc.collect()


def drive_the_arm(arm: Any, clients: ClientThread, robot: Any, configuration: str) -> None:
    from kapvik_bringup.commander import READY_TIME_NS

    bridge = arm.nodes['foxglove_bridge']
    watcher, commander = (through(arm, clients, connect(bridge.port)) for _ in range(2))
    through(arm, clients, wait_for(lambda: '/move_to_configuration' in commander.services,
                                   'the services'))
    assert set(watcher.server_info['capabilities']) == COMMAND_CAPABILITIES | {'time'}
    # the server's time is the simulation's: paused at the commander's ready point
    through(arm, clients, wait_for(lambda: watcher.times[-1:] == [READY_TIME_NS],
                                   'the time of the paused simulation'))
    assert arm.log.latest_true_ns == READY_TIME_NS

    pause = move_through_a_service(arm, clients, commander, robot, configuration)
    through(arm, clients, wait_for(lambda: watcher.times[-1:] == [pause],
                                   'the time of the paused simulation'))
    assert watcher.times == sorted(watcher.times) and watcher.times[0] == READY_TIME_NS
    follow_a_published_trajectory(arm, clients, commander, robot, configuration)
    set_the_gains(arm, clients, watcher, commander)
    through(arm, clients, disconnect(watcher, commander))


def true_positions(arm: Any) -> np.ndarray:
    return np.array(arm.log.true_by_stamp[arm.log.latest_true_ns][0])


def move_through_a_service(arm: Any, clients: ClientThread, client: Client, robot: Any,
                           configuration: str) -> int:
    """move_to_configuration called by the client: the planner's answer, then the plant
    run (paced as the commander runs it) until the motion is over; the pause (ns)."""
    service = '/move_to_configuration'
    assert client.services[service]['type'] == 'kapvik_interfaces/srv/MoveToConfiguration'
    payload = request_cdr(client, service, configuration=configuration, duration_scale=1.0,
                          preempt=False)
    through(arm, clients, client.call(service, 7, payload))
    through(arm, clients, wait_for(lambda: 7 in client.responses, 'the answer'))
    answer = response_of(client, service, 7)
    assert answer.accepted, answer.message
    assert answer.planned_duration > 0.0
    stamp = answer.trajectory.header.stamp
    start = stamp.sec * 1_000_000_000 + stamp.nanosec
    assert start > arm.log.latest_true_ns                 # the planner's start delay
    assert arm.spin_until(lambda: len(arm.log.trajectories) == 1, WAIT)
    assert arm.log.trajectories[0][0] == start            # the motion the planner started
    pause = start + round((answer.planned_duration + 2.0) * 1e9)
    arm.run_plant(pause)
    assert arm.spin_until(lambda: arm.log.reached(pause), 3 * WAIT)
    np.testing.assert_allclose(true_positions(arm), robot.configuration(configuration).positions,
                               rtol=0.0, atol=np.radians(0.1))
    return pause


def follow_a_published_trajectory(arm: Any, clients: ClientThread, client: Client,
                                  robot: Any, start: str) -> None:
    """A JointTrajectory the client publishes (cdr, as Foxglove's Publish panel does when the
    server lists cdr first) to TRAJECTORY_TOPIC: the arm ends at its last point."""
    from rosbags.typesys import Stores, get_typestore

    bridge = arm.nodes['foxglove_bridge']
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    here = robot.configuration(start).positions
    goal = here + np.radians([-2.0, 0.0, 0.0, 1.0])   # back along the azimuth, the wrist up
    Duration, Point = types['builtin_interfaces/msg/Duration'], types[
        'trajectory_msgs/msg/JointTrajectoryPoint']
    still = np.zeros(robot.dof)
    message = types[TRAJECTORY_TYPE](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](
            sec=0, nanosec=0), frame_id=''),       # stamp zero: start on receipt
        joint_names=list(robot.joint_names), points=[
            Point(positions=np.array(here), velocities=still, accelerations=np.array([]),
                  effort=np.array([]), time_from_start=Duration(sec=0, nanosec=0)),
            Point(positions=goal, velocities=still, accelerations=np.array([]),
                  effort=np.array([]), time_from_start=Duration(sec=3, nanosec=0))])
    through(arm, clients, client.send('advertise', channels=[
        {'id': 5, 'topic': TRAJECTORY_TOPIC, 'encoding': 'cdr', 'schemaName': TRAJECTORY_TYPE}]))
    subscribers = len(arm.node.get_subscriptions_info_by_topic(TRAJECTORY_TOPIC))
    assert arm.spin_until(lambda: bridge.commands.client_publishers.get(
        TRAJECTORY_TOPIC, 0) == subscribers, WAIT), 'the controller did not match'
    through(arm, clients, client.publish(5, bytes(store.serialize_cdr(message,
                                                                       TRAJECTORY_TYPE))))
    assert arm.spin_until(lambda: bridge.commands.published == 1, WAIT)
    pause = arm.log.latest_true_ns + 6_000_000_000     # its 3 s, and 3 s to settle
    arm.run_plant(pause)
    assert arm.spin_until(lambda: arm.log.reached(pause), 3 * WAIT)
    np.testing.assert_allclose(true_positions(arm), goal, rtol=0.0, atol=np.radians(0.1))


def set_the_gains(arm: Any, clients: ClientThread, watcher: Client, client: Client) -> None:
    """kp set by a client and read back; the watcher hears of it, and of kv set in ROS."""
    from rclpy.parameter import Parameter

    controller = arm.nodes['controller']
    bridge = arm.nodes['foxglove_bridge']
    kp, kv = (float(controller.get_parameter(name).value) for name in ('kp', 'kv'))
    through(arm, clients, watcher.send('subscribeParameterUpdates', parameterNames=[
        '/controller_node.kp', '/controller_node.kv']))
    assert arm.spin_until(lambda: bridge.commands.parameter_event_publishers > 0, WAIT)
    through(arm, clients, client.send('setParameters', id='kp', parameters=[
        {'name': '/controller_node.kp', 'value': kp * 1.25, 'type': 'float64'}]))
    through(arm, clients, wait_for(lambda: client.parameter('/controller_node.kp', 'kp')
                                   is not None, 'the new kp'))
    assert client.parameter('/controller_node.kp', 'kp') == kp * 1.25
    assert controller.get_parameter('kp').value == kp * 1.25        # in the controller
    through(arm, clients, client.send('getParameters', id='read',
                                      parameterNames=['/controller_node.kp']))
    through(arm, clients, wait_for(lambda: client.parameter('/controller_node.kp', 'read')
                                   is not None, 'kp read back'))
    assert client.parameter('/controller_node.kp', 'read') == kp * 1.25
    through(arm, clients, wait_for(lambda: watcher.parameter('/controller_node.kp')
                                   == kp * 1.25, 'the kp update'))
    controller.set_parameters([Parameter('kv', value=kv * 1.1)])    # not through the bridge
    through(arm, clients, wait_for(lambda: watcher.parameter('/controller_node.kv')
                                   == kv * 1.1, 'the kv update'))


# -- the SDK's logging -----------------------------------------------------------------------

SDK_LOGS = """
import logging, sys
import rclpy
records = []
class Keep(logging.Handler):
    def emit(self, record):
        records.append(record)
logging.getLogger().addHandler(Keep())
logging.getLogger().setLevel(logging.DEBUG)   # all the SDK forwards to Python
import foxglove
rclpy.init()
if sys.argv[1] == 'bridge':
    from rclpy.parameter import Parameter
    from kapvik_foxglove_bridge.bridge_node import FoxgloveBridgeNode
    node = FoxgloveBridgeNode(parameter_overrides=[Parameter('port', value=0)])
    node.destroy_node()   # stops its server
else:   # the SDK as it comes
    foxglove.start_server(port=0, context=foxglove.Context()).stop()
rclpy.shutdown()
print(sum(record.name.startswith('foxglove') and record.levelno < logging.WARNING
          for record in records))
"""


@pytest.mark.parametrize('how', ['sdk', 'bridge'])
def test_below_warnings_the_sdks_logs_never_reach_python(how: str) -> None:
    """Each would take the GIL, some under the server's lock (the module docstring): as the
    SDK comes its debug and info logs reach Python's logging, the bridge's stop in Rust."""
    environment = {key: value for key, value in os.environ.items()
                   if key != 'FOXGLOVE_LOG_LEVEL'}
    result = subprocess.run([sys.executable, '-c', SDK_LOGS, how], capture_output=True,
                            text=True, timeout=120, env=environment)
    assert result.returncode == 0, result.stderr[-3000:]
    forwarded = int(result.stdout.strip().splitlines()[-1])
    assert (forwarded > 0) if how == 'sdk' else (forwarded == 0), result.stdout


# -- the layout file -------------------------------------------------------------------------

def test_the_layout_file_is_generated_and_plots_fields_that_exist() -> None:
    import re

    from kapvik_foxglove_bridge.layout import layout_path, layout_text

    assert layout_path().read_text() == layout_text(), \
        'stale: run python -m kapvik_foxglove_bridge.layout --write'
    layout = json.loads(layout_text())
    panels = []

    def walk(content: dict[str, Any]) -> None:
        if content['type'] == 'split':
            for item in content['items']:
                walk(item['content'])
        else:
            panels.append(content)

    walk(layout['content'])
    assert {panel['panelType'] for panel in panels} == {'ThreeDee', 'Plot', 'StateTransitions'}
    arm = next(panel for panel in panels if panel['panelType'] == 'ThreeDee')
    assert set(arm['config']['topics']) == {DESCRIPTION_TOPIC, '/rover/gravity'}
    # the world of the plant's /tf_static: a slope tilts the rover in the view
    assert (arm['config']['fixedFrame'], arm['config']['followTf']) == ('world', 'arm_base')
    types = {'/controller/state': 'kapvik_interfaces/msg/ControllerState',
             '/plant/joint_states': JOINT_STATE,
             '/planner/status': 'kapvik_interfaces/msg/PlannerStatus'}
    paths = [series['value'] for panel in panels for series in panel['config'].get('paths', [])]
    assert paths
    for path in paths:
        match = re.fullmatch(r'(/[\w/]+)\.(\w+)(?:\[\d\])?', path)
        assert match is not None, path
        topic, field = match.groups()
        own = mcap_schema.definition_text(types[topic])
        assert re.search(rf'^\S+\s+{field}\b', own, re.MULTILINE), path
