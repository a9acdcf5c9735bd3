"""recorder_node: records the graph's topics to an MCAP bag in rosbag2's layout.

Messages are taken as serialized CDR (raw subscriptions: no decode, no re-encode) and
written by kapvik_bringup.bag_writer. Every topic is subscribed with the QoS its publishers
offer, the way `ros2 bag record` adapts: reliable if every publisher is reliable, transient
local if every publisher is (so the latched /robot_description, /planned_trajectory and
/planner/status already published before the recorder started are recorded too).

Times: logTime is the receive time on the node clock (the simulation time under
use_sim_time); publishTime is the message's header stamp when its type starts with a
std_msgs/Header, read from the first 8 bytes after the 4-byte CDR encapsulation header
(int32 sec, uint32 nanosec; mcap_schema.header_stamp_ns), and the receive time otherwise.

/tf: a tf2_msgs/TFMessage derived from every /plant/joint_states (the true state): one
transform per joint (parent link -> child link, the MDH joint transform of
kapvik_dynamics.kinematics) plus the fixed tool frame, stamped like the joint state. With
/robot_description in the same bag, Foxglove's 3D panel animates the arm from the bag alone.
The joint positions are read from the CDR bytes and the TFMessage is written straight to
CDR in its fixed layout (TfSerializer: no rclpy decode, no generic encoder), because in
lockstep every microsecond spent here per tick slows the whole graph.

Published topics: none.
Subscribed topics: every discovered topic (or `topics`), rediscovered every
  `discovery_period`; hidden topics (a name part starting with '_') only when listed.
Parameters (all read-only):
  output (string): a folder (rosbag2 style: <name>/<name>_0.mcap + metadata.yaml) or a
    file ending in .mcap; default: rosbag2_<date>-<time> in the working directory.
  topics (string[]): topics to record; empty (default): all.
  exclude (string[]): topics never recorded; default: [/parameter_events].
  compression (string): zstd (default), lz4 or none (MCAP chunk compression).
  chunk_size (int): bytes of a chunk before compression; default 262144.
  flush_period (double): s of wall time after which an open chunk is finished (what a
    SIGKILL can lose at most); default 1.0.
  discovery_period (double): s of wall time between topic discoveries; default 0.25.
  queue_depth (int): subscription history per topic; default 1000 (a lagging recorder
    must not lose lockstep ticks).
  derive_tf (bool): write the derived /tf; default true.
  tf_source (string): the true joint states; default /plant/joint_states.
  description (string): robot description YAML for the kinematics; default: installed.

Shutdown: SIGINT and SIGTERM finish the bag (summary, metadata); see main().
"""

from __future__ import annotations

import datetime
import functools
import math
import signal
import struct
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)

from kapvik_bringup import mcap_schema
from kapvik_bringup.bag_writer import (
    COMPRESSIONS, DEFAULT_CHUNK_SIZE, INFINITE_DURATION_NS, BagError, BagWriter, QosProfile)
from kapvik_description import RobotDescription, load_description
from kapvik_description.joint_state_io import read_joint_vector
from kapvik_dynamics.kinematics import Kinematics

FloatArray = npt.NDArray[np.float64]
TF_TOPIC = '/tf'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
# tf2_ros' publisher QoS for /tf (what a real TransformBroadcaster offers).
TF_QOS = QosProfile(history='keep_last', depth=100, reliability='reliable',
                    durability='volatile')
DEFAULT_EXCLUDE = ('/parameter_events',)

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


# -- /tf from the true joint state (pure math and CDR) -----------------------------------------

def _quaternion(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                r20: float, r21: float, r22: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) unit quaternion of a rotation matrix given by rows (Shepperd's method).

    Plain floats: on 3x3 matrices numpy's per-element indexing costs more than the math.
    """
    trace = r00 + r11 + r22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return x / norm, y / norm, z / norm, w / norm


def pose_values(transform: Sequence[Sequence[float]]) -> tuple[float, ...]:
    """Translation x, y, z then rotation x, y, z, w of a 4x4 transform (nested lists)."""
    (r00, r01, r02, x), (r10, r11, r12, y), (r20, r21, r22, z) = transform[:3]
    return (x, y, z) + _quaternion(r00, r01, r02, r10, r11, r12, r20, r21, r22)


def tf_message(frames: Sequence[tuple[str, str]], transforms: FloatArray, stamp_ns: int
               ) -> dict[str, Any]:
    """A TFMessage as a dict (for a generic schema encoder) of parent->child transforms.

    The recorder writes TfSerializer's bytes instead; this form is the reference they are
    tested against.
    """
    stamp = {'sec': stamp_ns // 1_000_000_000, 'nanosec': stamp_ns % 1_000_000_000}
    result = []
    for (parent, child), transform in zip(frames, np.asarray(transforms).tolist()):
        x, y, z, qx, qy, qz, qw = pose_values(transform)
        result.append({
            'header': {'stamp': stamp, 'frame_id': parent},
            'child_frame_id': child,
            'transform': {'translation': {'x': x, 'y': y, 'z': z},
                          'rotation': {'x': qx, 'y': qy, 'z': qz, 'w': qw}}})
    return {'transforms': result}


class ArmTransforms:
    """Parent->child link transforms of the arm for a joint vector (and the tool frame)."""

    def __init__(self, robot: RobotDescription) -> None:
        self.robot = robot
        self.kinematics = Kinematics(robot)
        parents = (robot.base_frame,) + tuple(joint.child_link for joint in robot.joints[:-1])
        self.frames = tuple(zip(parents, (joint.child_link for joint in robot.joints))) + (
            (robot.joints[-1].child_link, robot.tool_frame),)
        tool = np.eye(4)
        tool[:3, 3] = robot.tool.offset   # the tool point shares frame 4's orientation
        self.tool_transform = tool

    def transforms(self, q: FloatArray) -> FloatArray:
        """(dof + 1, 4, 4): each joint's transform, then the fixed tool transform."""
        return np.concatenate([self.kinematics.joint_transforms(q), self.tool_transform[None]])


# Plain CDR (XCDR1) as ROS 2 publishes it: a 4-byte encapsulation header (0, 1 = little
# endian, 0, 0 = big endian, then two option bytes), then the body, whose alignment counts
# from the end of that header: 4 for (u)int32 and string lengths, 8 for float64.
CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
_UINT32_LE = struct.Struct('<I')


def _padding(body_offset: int, alignment: int) -> int:
    return -body_offset % alignment


def cdr_string(text: str) -> bytes:
    """A CDR string: uint32 length (with the terminating NUL), the UTF-8 bytes, NUL."""
    encoded = text.encode('utf-8') + b'\x00'
    return _UINT32_LE.pack(len(encoded)) + encoded


@dataclass(frozen=True)
class JointPositions:
    """Names and positions of a decoded sensor_msgs/JointState, for read_joint_vector."""

    name: tuple[str, ...]
    position: tuple[float, ...]


def read_joint_state_positions(data: bytes) -> JointPositions:
    """Names and positions of a serialized sensor_msgs/JointState (plain CDR, either byte
    order), without rclpy. ValueError names what is wrong with malformed data."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f'not a plain CDR message (encapsulation {bytes(data[:4]).hex()})')
    order = '<' if data[1] == 1 else '>'
    uint32 = struct.Struct(f'{order}I')

    def aligned(offset: int, alignment: int) -> int:   # absolute offset; body = offset - 4
        return offset + _padding(offset - 4, alignment)

    def string_at(offset: int) -> tuple[str, int]:
        offset = aligned(offset, 4)
        (length,) = uint32.unpack_from(data, offset)
        end = offset + 4 + length
        if length == 0 or end > len(data):
            raise ValueError(f'malformed JointState ({len(data)} bytes): a string of {length} '
                             f'bytes at offset {offset}')
        return bytes(data[offset + 4:end - 1]).decode('utf-8'), end

    try:
        offset = string_at(12)[1]   # skip the stamp (8 bytes) and the frame_id
        (count,) = uint32.unpack_from(data, aligned(offset, 4))
        offset = aligned(offset, 4) + 4
        names = []
        for _ in range(count):
            name, offset = string_at(offset)
            names.append(name)
        (count,) = uint32.unpack_from(data, aligned(offset, 4))
        offset = aligned(aligned(offset, 4) + 4, 8)
        positions = struct.unpack_from(f'{order}{count}d', data, offset)
    except struct.error as error:
        raise ValueError(f'malformed JointState ({len(data)} bytes): {error}') from None
    return JointPositions(tuple(names), positions)


class TfSerializer:
    """The arm's /tf (tf2_msgs/TFMessage) as CDR bytes, from a JointState's CDR bytes.

    The frame names never change, so the message has one fixed layout: per TransformStamped
    int32 sec, uint32 nanosec, the parent and child names (CDR strings and the padding that
    brings the translation to an 8-byte boundary, precomputed once) and seven float64 (the
    translation, then the rotation x, y, z, w). One struct.pack writes it, in a tenth of
    the time of mcap-ros2-support's schema-driven encoder.

    Reading the joint state has a fast path for what the plant publishes (little endian,
    the arm's joint names in description order): the name bytes are compared with the
    expected ones and the positions are read in place. Anything else goes through
    read_joint_state_positions and read_joint_vector (reordering, clear errors).
    """

    def __init__(self, robot: RobotDescription) -> None:
        self.arm = ArmTransforms(robot)
        self.joint_names = robot.joint_names
        layout = ['<4sI']                 # encapsulation header, number of transforms
        body_offset = 4
        self._name_parts: list[bytes] = []
        for parent, child in self.arm.frames:
            pad = _padding(body_offset, 4)
            layout.append('x' * pad + 'iI')   # header.stamp
            body_offset += pad + 8
            part = cdr_string(parent)
            part += b'\x00' * _padding(body_offset + len(part), 4) + cdr_string(child)
            part += b'\x00' * _padding(body_offset + len(part), 8)
            layout.append(f'{len(part)}s7d')  # frame names, translation, rotation
            body_offset += len(part) + 7 * 8
            self._name_parts.append(part)
        self._layout = struct.Struct(''.join(layout))
        self._tool_values = pose_values(self.arm.tool_transform.tolist())
        # The name sequence of a JointState in description order, as (offset, bytes) pieces
        # without the padding between them: serializers leave padding bytes uninitialised.
        # It starts 4-aligned, so the offsets do not depend on where it starts.
        pieces = [(0, _UINT32_LE.pack(len(self.joint_names)))]
        end = 4
        for name in self.joint_names:
            encoded = cdr_string(name)
            pieces.append((end + _padding(end, 4), encoded))
            end = pieces[-1][0] + len(encoded)
        self._joint_name_pieces = tuple(pieces)
        self._joint_names_length = end

    def plant_layout_positions(self, data: bytes) -> FloatArray | None:
        """The positions, read in place, of a JointState in the plant's layout (little
        endian, the arm's joint names in description order); None for any other layout."""
        if data[:2] != CDR_LITTLE_ENDIAN[:2] or len(data) < 16:
            return None
        offset = 16 + _UINT32_LE.unpack_from(data, 12)[0]   # past the stamp and frame_id
        offset += _padding(offset, 4)
        for start, piece in self._joint_name_pieces:
            if data[offset + start:offset + start + len(piece)] != piece:
                return None
        offset += self._joint_names_length
        offset += _padding(offset, 4)
        if data[offset:offset + 4] != self._joint_name_pieces[0][1]:   # as many as names
            return None
        # The float64 follow the count at a body offset (absolute - 4) that is 8-aligned.
        offset += 4 + _padding(offset, 8)
        dof = len(self.joint_names)
        if offset + 8 * dof > len(data):
            return None
        return np.frombuffer(data, dtype='<f8', count=dof, offset=offset)

    def joint_positions(self, joint_state: bytes) -> FloatArray:
        """The positions of a serialized JointState in description order (ValueError if bad)."""
        positions = self.plant_layout_positions(joint_state)
        if positions is None:
            positions = read_joint_vector(read_joint_state_positions(joint_state), 'position',
                                          self.joint_names)
        return positions

    def serialize(self, q: FloatArray, stamp_ns: int) -> bytes:
        """The TFMessage of joint vector q, every transform stamped stamp_ns."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        values: list[Any] = [CDR_LITTLE_ENDIAN, len(self._name_parts)]
        extend = values.extend
        # pose_values() inlined: this loop runs for every true state the recorder receives.
        for part, ((r00, r01, r02, x), (r10, r11, r12, y), (r20, r21, r22, z), _) in zip(
                self._name_parts, self.arm.kinematics.joint_transforms(q).tolist()):
            extend((sec, nanosec, part, x, y, z))
            extend(_quaternion(r00, r01, r02, r10, r11, r12, r20, r21, r22))
        extend((sec, nanosec, self._name_parts[-1]))
        extend(self._tool_values)
        try:
            return self._layout.pack(*values)
        except struct.error as error:   # a stamp outside int32 seconds
            raise ValueError(f'stamp {stamp_ns} ns does not fit a ROS Time: {error}') from None

    def from_joint_state(self, joint_state: bytes, stamp_ns: int) -> bytes:
        """The TFMessage bytes of one serialized true joint state."""
        return self.serialize(self.joint_positions(joint_state), stamp_ns)


# -- the node ------------------------------------------------------------------------------------

def declare_read_only(node: Node, name: str, value: Any, description: str, **extra: Any
                      ) -> Any:
    """Declare a read-only parameter and return its value ([] declares a string array)."""
    if isinstance(value, list) and not value:
        value = Parameter.Type.STRING_ARRAY   # [] alone would read as a byte array
    descriptor = ParameterDescriptor(description=description, read_only=True, **extra)
    parameter = node.declare_parameter(name, value, descriptor)
    if parameter.value is None and value is Parameter.Type.STRING_ARRAY:
        return []
    return parameter.value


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
        super().__init__('recorder_node', **kwargs)

        def declare(name: str, value: Any, description: str, **extra: Any) -> Any:
            return declare_read_only(self, name, value, description, **extra)

        output = declare('output', '', 'bag folder, or file ending in .mcap; '
                         "'' = rosbag2_<date>-<time> in the working directory")
        topics = declare('topics', [], 'topics to record; empty = all discovered topics')
        exclude = declare('exclude', list(DEFAULT_EXCLUDE), 'topics never recorded')
        compression = declare('compression', 'zstd', 'MCAP chunk compression: '
                              + ', '.join(COMPRESSIONS))
        chunk_size = declare('chunk_size', DEFAULT_CHUNK_SIZE,
                             'bytes of an MCAP chunk before compression',
                             integer_range=[IntegerRange(from_value=1024,
                                                         to_value=64 * 1024 * 1024)])
        flush_period = declare('flush_period', 1.0, 'wall s after which an open chunk is '
                               'written (what a crash can lose at most)',
                               floating_point_range=[FloatingPointRange(from_value=0.05,
                                                                        to_value=60.0)])
        discovery_period = declare('discovery_period', 0.25, 'wall s between topic discoveries',
                                   floating_point_range=[FloatingPointRange(from_value=0.01,
                                                                            to_value=60.0)])
        self.queue_depth = declare('queue_depth', 1000, 'subscription history per topic',
                                   integer_range=[IntegerRange(from_value=1,
                                                               to_value=100000)])
        self.derive_tf = declare('derive_tf', True,
                                 'write /tf (tf2_msgs/TFMessage) derived from tf_source')
        self.tf_source = _absolute(declare('tf_source', '/plant/joint_states',
                                           'true joint states the /tf channel is derived from'))
        description = declare('description', '', "robot description YAML; '' = installed")

        self.selected = tuple(_absolute(topic) for topic in topics)
        self.excluded = frozenset(_absolute(topic) for topic in exclude)
        self.recording: dict[str, Any] = {}
        self.skipped: set[str] = set()
        self._tf = TfSerializer(load_description(description or None)) if self.derive_tf \
            else None
        self.writer = BagWriter(output or default_output(), compression=compression,
                                chunk_size=chunk_size)
        self._now = self.get_clock().now   # the node clock: sim time under use_sim_time
        if self._tf is not None:
            self.writer.add_topic(TF_TOPIC, TF_TYPE, [TF_QOS])
        wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.discovery_timer = self.create_timer(discovery_period, self.discover,
                                                 clock=wall_clock)
        self.flush_timer = self.create_timer(flush_period, self.flush, clock=wall_clock)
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
        self.recording[topic] = self.create_subscription(
            message_class, topic, callback, request_qos(offers, self.queue_depth), raw=True)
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
        log_time = self._now().nanoseconds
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

    Unlike node_main.run_node, rclpy's signal handlers are not installed: they interrupt
    whatever Python is doing, which could be the middle of a bag write. Here SIGINT and
    SIGTERM only set a flag; the spin loop (node_main.spin_nodes, 0.1 s steps) sees it,
    the messages already received are recorded (drain), the bag is closed with its
    summary, and the process exits 0.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from kapvik_description.node_main import spin_nodes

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
