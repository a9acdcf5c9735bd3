"""Plain CDR (XCDR1) as ROS 2 publishes it, written without rclpy for the hot message types.

Layout: a 4-byte encapsulation header (0, 1 = little endian, 0, 0 = big endian, then two
option bytes), then the body, whose alignment counts from the end of that header: 4 for
(u)int32 and string lengths, 8 for float64.

In a one-process lockstep graph the recorder needs the bytes of every loop message, and
rclpy's serialize_message (convert to the C struct, then Fast-CDR) costs about 12 us for a
JointState. serialize_joint_state writes the same message in a few microseconds: the names
(the same every tick) are encoded once per layout, the float64 sequences are copied from
their array buffers. The bytes deserialize to the same message as rclpy's (tested). They
differ from rclpy's in bytes no reader looks at: padding is zero here, where Fast-CDR
leaves whatever was in its buffer, and rclpy's length counts up to 8 such bytes past the
end of the content.
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable
from typing import Any

CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
UINT32_LE = struct.Struct('<I')
_STAMP = struct.Struct('<4siI')        # encapsulation header, then a builtin_interfaces/Time
_COUNT = struct.Struct('<I')
_LITTLE_ENDIAN_HOST = sys.byteorder == 'little'   # array buffers are in host order
_MAX_LAYOUTS = 64                      # cached name blocks (a bad publisher cannot grow it)


def padding(body_offset: int, alignment: int) -> int:
    """Bytes of padding that bring body_offset to a multiple of alignment."""
    return -body_offset % alignment


def cdr_string(text: str) -> bytes:
    """A CDR string: uint32 length (with the terminating NUL), the UTF-8 bytes, NUL."""
    encoded = text.encode('utf-8') + b'\x00'
    return UINT32_LE.pack(len(encoded)) + encoded


def _string_sequence(texts: tuple[str, ...], body_offset: int) -> bytes:
    """A sequence<string> starting at body_offset (4-aligned strings, no leading padding)."""
    block = bytearray(UINT32_LE.pack(len(texts)))
    for text in texts:
        block += b'\x00' * padding(body_offset + len(block), 4) + cdr_string(text)
    return bytes(block)


class JointStateSerializer:
    """sensor_msgs/JointState -> CDR bytes, little endian.

    Everything between the stamp and the first float64 sequence (frame_id, the names)
    depends only on frame_id and the names, so it is built once per such pair.
    """

    def __init__(self) -> None:
        self._layouts: dict[tuple[str, tuple[str, ...]], tuple[bytes, int]] = {}

    def _layout(self, frame_id: str, names: tuple[str, ...]) -> tuple[bytes, int]:
        """(the bytes after the stamp up to the position count, body offset at their end)."""
        key = (frame_id, names)
        layout = self._layouts.get(key)
        if layout is None:
            block = cdr_string(frame_id)
            offset = 8 + len(block)               # body offset: after the stamp, frame_id
            block += b'\x00' * padding(offset, 4)
            block += _string_sequence(names, offset + padding(offset, 4))
            if len(self._layouts) >= _MAX_LAYOUTS:
                self._layouts.clear()
            layout = self._layouts[key] = (block, 8 + len(block))
        return layout

    def __call__(self, msg: Any) -> bytes:
        stamp = msg.header.stamp
        block, offset = self._layout(msg.header.frame_id, tuple(msg.name))
        parts = [_STAMP.pack(CDR_LITTLE_ENDIAN, stamp.sec, stamp.nanosec), block]
        for values in (msg.position, msg.velocity, msg.effort):
            pad = padding(offset, 4)
            count = len(values)
            parts.append(b'\x00' * pad + _COUNT.pack(count))
            offset += pad + 4
            if count:
                pad = padding(offset, 8)
                parts.append(b'\x00' * pad)
                parts.append(values.tobytes())
                offset += pad + 8 * count
        return b''.join(parts)


def serialize_clock(msg: Any) -> bytes:
    """rosgraph_msgs/Clock -> CDR bytes, little endian."""
    return _STAMP.pack(CDR_LITTLE_ENDIAN, msg.clock.sec, msg.clock.nanosec)


def fast_serializers() -> dict[type, Callable[[Any], bytes]]:
    """Message class -> serializer for the types written here (none on a big-endian host,
    where array buffers are not in the byte order written)."""
    if not _LITTLE_ENDIAN_HOST:
        return {}
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    return {JointState: JointStateSerializer(), Clock: serialize_clock}
