"""tf_cdr: the recorder's /tf derivation and the CDR byte layouts it reads and writes.

Pure (no rclpy): from the true joint state (sensor_msgs/JointState as plain CDR bytes) to
the arm's tf2_msgs/TFMessage, one transform per joint (parent link -> child link, the MDH
joint transform of kapvik_dynamics.kinematics) plus the fixed tool frame, all with the
joint state's stamp.

- ArmTransforms: the frames and 4x4 transforms of a joint vector; tf_message: the same as
  a dict for a generic schema encoder (the reference the bytes are tested against).
- read_joint_state_positions: names and positions of JointState CDR bytes (either byte
  order, clear ValueError on malformed data).
- TfSerializer: JointState bytes in, TFMessage bytes out, in one precomputed fixed layout
  (a struct.pack, no generic encoder), because in lockstep every microsecond the
  recorder spends per tick slows the whole graph.
- TF_TOPIC, TF_TYPE, TF_QOS: the /tf channel the recorder writes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import struct
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_common.cdr import (
    CDR_LITTLE_ENDIAN,
    NANOSECONDS,
    UINT32_LE,
    cdr_string,
    padding,
    read_string,
    read_string_sequence,
)
from kapvik_common.joint_state_io import read_joint_vector
from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import Kinematics
from kapvik_recording.bag_writer import QosProfile

FloatArray = npt.NDArray[np.float64]
TF_TOPIC = '/tf'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
# tf2_ros' publisher QoS for /tf (what a real TransformBroadcaster offers).
TF_QOS = QosProfile(history='keep_last', depth=100, reliability='reliable',
                    durability='volatile')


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
    sec, nanosec = divmod(stamp_ns, NANOSECONDS)
    stamp = {'sec': sec, 'nanosec': nanosec}
    result = []
    for (parent, child), transform in zip(frames, np.asarray(transforms).tolist(), strict=True):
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
        children = tuple(joint.child_link for joint in robot.joints)
        self.frames = (*zip(parents, children, strict=True),
                       (robot.joints[-1].child_link, robot.tool_frame))
        tool = np.eye(4)
        tool[:3, 3] = robot.tool.offset   # the tool point shares frame 4's orientation
        self.tool_transform = tool

    def transforms(self, q: FloatArray) -> FloatArray:
        """(dof + 1, 4, 4): each joint's transform, then the fixed tool transform."""
        return np.concatenate([self.kinematics.joint_transforms(q), self.tool_transform[None]])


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
    try:
        offset = read_string(data, 12, uint32)[1]   # skip the stamp (8 bytes) and frame_id
        names, offset = read_string_sequence(data, offset, uint32)
        offset += padding(offset - 4, 4)
        (count,) = uint32.unpack_from(data, offset)
        offset += 4
        offset += padding(offset - 4, 8)
        positions = struct.unpack_from(f'{order}{count}d', data, offset)
    except (struct.error, ValueError) as error:
        raise ValueError(f'malformed JointState ({len(data)} bytes): {error}') from None
    return JointPositions(tuple(names), positions)


class TfSerializer:
    """The arm's /tf (tf2_msgs/TFMessage) as CDR bytes, from a JointState's CDR bytes.

    The frame names never change, so the message has one fixed layout: per TransformStamped
    int32 sec, uint32 nanosec, the parent and child names (CDR strings and the padding that
    brings the translation to an 8-byte boundary, precomputed once) and seven float64 (the
    translation, then the rotation x, y, z, w). One struct.pack writes it, in a tenth of
    the time of mcap-ros2-support's schema-driven encoder.

    The poses come in closed form, without matrices: joint i's transform is
    Rx(alpha) Dx(a) Rz(theta) Dz(d) (eq. 2), so its translation (a, -sin(alpha) d,
    cos(alpha) d) is constant and its rotation is the quaternion product
    q_x(alpha) q_z(theta) = (s_a c_t, -s_a s_t, c_a s_t, c_a c_t) of the half-angle sines
    and cosines (w >= 0). Equal to the matrix route (ArmTransforms, then Shepperd's method)
    to rounding and up to the sign of the quaternion (tested).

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
            pad = padding(body_offset, 4)
            layout.append('x' * pad + 'iI')   # header.stamp
            body_offset += pad + 8
            part = cdr_string(parent)
            part += b'\x00' * padding(body_offset + len(part), 4) + cdr_string(child)
            part += b'\x00' * padding(body_offset + len(part), 8)
            layout.append(f'{len(part)}s7d')  # frame names, translation, rotation
            body_offset += len(part) + 7 * 8
            self._name_parts.append(part)
        self._layout = struct.Struct(''.join(layout))
        self._tool_values = pose_values(self.arm.tool_transform.tolist())
        # per joint: translation, sin and cos of alpha / 2, theta offset (eq. 2)
        at_zero = self.arm.kinematics.joint_transforms(np.zeros(robot.dof))
        self._joint_constants = tuple(
            (tuple(at_zero[index, :3, 3].tolist()), math.sin(0.5 * joint.mdh.alpha),
             math.cos(0.5 * joint.mdh.alpha), joint.mdh.offset)
            for index, joint in enumerate(robot.joints))
        # The name sequence of a JointState in description order, as (offset, bytes) pieces
        # without the padding between them: serializers leave padding bytes uninitialised.
        # It starts 4-aligned, so the offsets do not depend on where it starts.
        pieces = [(0, UINT32_LE.pack(len(self.joint_names)))]
        end = 4
        for name in self.joint_names:
            encoded = cdr_string(name)
            pieces.append((end + padding(end, 4), encoded))
            end = pieces[-1][0] + len(encoded)
        self._joint_name_pieces = tuple(pieces)
        self._joint_names_length = end

    def plant_layout_positions(self, data: bytes) -> FloatArray | None:
        """The positions, read in place, of a JointState in the plant's layout (little
        endian, the arm's joint names in description order); None for any other layout."""
        if data[:2] != CDR_LITTLE_ENDIAN[:2] or len(data) < 16:
            return None
        offset = 16 + UINT32_LE.unpack_from(data, 12)[0]   # past the stamp and frame_id
        offset += padding(offset, 4)
        for start, piece in self._joint_name_pieces:
            if data[offset + start:offset + start + len(piece)] != piece:
                return None
        offset += self._joint_names_length
        offset += padding(offset, 4)
        if data[offset:offset + 4] != self._joint_name_pieces[0][1]:   # as many as names
            return None
        # The float64 follow the count at a body offset (absolute - 4) that is 8-aligned.
        offset += 4 + padding(offset, 8)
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
        thetas = np.asarray(q, dtype=float).tolist()
        if len(thetas) != len(self._joint_constants) or not all(map(math.isfinite, thetas)):
            raise ValueError(f'q must be {len(self._joint_constants)} values and must be '
                             f'finite, got {thetas}')
        sec, nanosec = divmod(stamp_ns, NANOSECONDS)
        values: list[Any] = [CDR_LITTLE_ENDIAN, len(self._name_parts)]
        extend = values.extend
        # the joints' parts; the last name part (the fixed tool frame) follows the loop
        for part, (translation, sin_alpha, cos_alpha, offset), theta in zip(
                self._name_parts, self._joint_constants, thetas, strict=False):
            half = 0.5 * (theta + offset)
            sin_theta, cos_theta = math.sin(half), math.cos(half)
            sign = 1.0 if cos_alpha * cos_theta >= 0.0 else -1.0
            extend((sec, nanosec, part) + translation)
            extend((sign * sin_alpha * cos_theta, -sign * sin_alpha * sin_theta,
                    sign * cos_alpha * sin_theta, sign * cos_alpha * cos_theta))
        extend((sec, nanosec, self._name_parts[-1]))
        extend(self._tool_values)
        try:
            return self._layout.pack(*values)
        except struct.error as error:   # a stamp outside int32 seconds
            raise ValueError(f'stamp {stamp_ns} ns does not fit a ROS Time: {error}') from None

    def from_joint_state(self, joint_state: bytes, stamp_ns: int) -> bytes:
        """The TFMessage bytes of one serialized true joint state."""
        return self.serialize(self.joint_positions(joint_state), stamp_ns)
