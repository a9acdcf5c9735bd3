"""Plain CDR (XCDR1) as ROS 2 publishes it, read and written without rclpy where a pure
module needs it (the recorder's /tf, the Foxglove channels) or rclpy's serializer costs
more than the message (/clock).

Layout: a 4-byte encapsulation header (0, 1 = little endian, 0, 0 = big endian, then two
option bytes), then the body, whose alignment counts from the end of that header: 4 for
(u)int32 and string lengths, 8 for float64. Every other message the bus records goes
through rclpy's serialize_message (kapvik_common.intra_process).
"""

from __future__ import annotations

from collections.abc import Callable
import struct
from typing import Any

CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
# per second: a builtin_interfaces Time or Duration is int32 sec, uint32 nanosec < this.
# Defined here, not in stamps, so that pure modules share it without importing ROS messages.
NANOSECONDS = 1_000_000_000
UINT32_LE = struct.Struct('<I')
_STAMP = struct.Struct('<4siI')        # encapsulation header, then a builtin_interfaces/Time
TIME = 'builtin_interfaces/Time'       # as rosidl spells it (get_fields_and_field_types)


def padding(body_offset: int, alignment: int) -> int:
    """Bytes of padding that bring body_offset to a multiple of alignment."""
    return -body_offset % alignment


def cdr_string(text: str) -> bytes:
    """A CDR string: uint32 length (with the terminating NUL), the UTF-8 bytes, NUL."""
    encoded = text.encode('utf-8') + b'\x00'
    return UINT32_LE.pack(len(encoded)) + encoded


def read_string(data: bytes, offset: int, uint32: struct.Struct = UINT32_LE
                ) -> tuple[str, int]:
    """The CDR string at absolute offset `offset` (first 4-aligned in the body) and the
    offset after it; uint32 gives the byte order. ValueError if malformed."""
    offset += padding(offset - 4, 4)
    (length,) = uint32.unpack_from(data, offset)
    end = offset + 4 + length
    if length == 0 or end > len(data) or data[end - 1] != 0:
        raise ValueError(f'a string of {length} bytes at offset {offset} is malformed')
    return bytes(data[offset + 4:end - 1]).decode('utf-8'), end


def read_string_sequence(data: bytes, offset: int, uint32: struct.Struct = UINT32_LE
                         ) -> tuple[list[str], int]:
    """The CDR sequence<string> at absolute offset `offset` and the offset after it."""
    offset += padding(offset - 4, 4)
    (count,) = uint32.unpack_from(data, offset)
    offset += 4
    if count > len(data):   # cannot be: each string takes at least 5 bytes
        raise ValueError(f'a sequence of {count} strings in {len(data)} bytes')
    texts = []
    for _ in range(count):
        text, offset = read_string(data, offset, uint32)
        texts.append(text)
    return texts, offset


def serialize_clock(msg: Any) -> bytes:
    """rosgraph_msgs/Clock -> CDR bytes, little endian."""
    return _STAMP.pack(CDR_LITTLE_ENDIAN, msg.clock.sec, msg.clock.nanosec)


def serializer_for(msg_class: Any) -> Callable[[Any], bytes] | None:
    """A serializer written here for messages of this rosidl class (rosgraph_msgs/Clock),
    else None: rclpy's serialize_message then."""
    fields = getattr(msg_class, 'get_fields_and_field_types', None)
    if fields is not None and list(fields().items()) == [('clock', TIME)]:
        return serialize_clock
    return None
