"""kapvik_foxglove_bridge: its channel table and subscription bookkeeping (no ROS, no client),
then a running bridge seen by a Foxglove client on the `websockets` package, its messages
decoded by an independent CDR reader (rosbags)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
import gc
import json
import pathlib
import struct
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
    """A Foxglove WebSocket client: advertised channels, and message frames by subscription."""

    def __init__(self, socket: Any) -> None:
        self.socket = socket
        self.channels: dict[str, dict[str, Any]] = {}
        self.server_info: dict[str, Any] = {}
        self.frames: dict[int, list[tuple[int, bytes]]] = {}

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
                opcode, subscription, log_time = struct.unpack_from('<BIQ', frame)
                assert opcode == 1   # message data
                self.frames.setdefault(subscription, []).append((log_time, frame[13:]))
                continue
            message = json.loads(frame)
            if message['op'] == 'serverInfo':
                self.server_info = message
            elif message['op'] == 'advertise':
                self.channels.update({item['topic']: item for item in message['channels']})
            elif message['op'] == 'unadvertise':
                gone = set(message['channelIds'])
                self.channels = {topic: item for topic, item in self.channels.items()
                                 if item['id'] not in gone}

    async def send(self, op: str, **fields: Any) -> None:
        await self.socket.send(json.dumps({'op': op, **fields}))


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
