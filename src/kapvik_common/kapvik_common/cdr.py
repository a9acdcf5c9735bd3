"""Plain CDR (XCDR1) as ROS 2 publishes it, written without rclpy for the hot message types.

Layout: a 4-byte encapsulation header (0, 1 = little endian, 0, 0 = big endian, then two
option bytes), then the body, whose alignment counts from the end of that header: 4 for
(u)int32 and string lengths, 8 for float64.

In a one-process lockstep graph the recorder needs the bytes of every loop message, and
rclpy's serialize_message (convert to the C struct, then Fast-CDR) costs about 11 us for a
JointState and 12 us for a ControllerState. FlatSerializer writes them in 4 and 8.5 us:
the names (the same every tick) are encoded once per layout, the float64 sequences are
copied from their array buffers. For the whole graph (`make bench`, bench_graph's last
row: the recorded one-process lockstep graph with these serializers against the same graph
with serialize_message, in alternating pairs, on the shared 2-core machine) that is a 1.15
times higher real-time factor (median of 5 pairs; three other sets of 4 to 8 pairs gave
1.07 to 1.31, single pairs 0.70 to 1.89) and 13 % less CPU time for the whole run (10.6
against 12.1 s, medians of 7 and 8): each tick records three JointStates, a
ControllerState and a /clock.
The bytes deserialize to the same message as rclpy's (tested). They differ from rclpy's
in bytes no reader looks at: padding is zero here, where Fast-CDR leaves whatever was in its
buffer, and rclpy's length counts up to 8 such bytes past the end of the content.
"""

from __future__ import annotations

from collections.abc import Callable
import struct
import sys
from typing import Any

CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
# per second: a builtin_interfaces Time or Duration is int32 sec, uint32 nanosec < this.
# Defined here, not in stamps, so that pure modules share it without importing ROS messages.
NANOSECONDS = 1_000_000_000
UINT32_LE = struct.Struct('<I')
_STAMP = struct.Struct('<4siI')        # encapsulation header, then a builtin_interfaces/Time
_LITTLE_ENDIAN_HOST = sys.byteorder == 'little'   # array buffers are in host order
_MAX_LAYOUTS = 64                      # cached name blocks (a bad publisher cannot grow it)
# field types as rosidl spells them (get_fields_and_field_types)
HEADER, TIME = 'std_msgs/Header', 'builtin_interfaces/Time'
STRINGS, DOUBLES, BOOLEAN = 'sequence<string>', 'sequence<double>', 'boolean'
STRING = 'string'
FLAT_KINDS = frozenset((STRINGS, DOUBLES, BOOLEAN, STRING))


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


def string_sequence(texts: tuple[str, ...], body_offset: int) -> bytes:
    """A sequence<string> starting at body_offset (4-aligned strings, no leading padding)."""
    block = bytearray(UINT32_LE.pack(len(texts)))
    for text in texts:
        block += b'\x00' * padding(body_offset + len(block), 4) + cdr_string(text)
    return bytes(block)


class FlatSerializer:
    """CDR (little endian) of a message made of a std_msgs/Header, then string sequences,
    float64 sequences, booleans and strings: sensor_msgs/JointState, kapvik's
    ControllerState.

    Everything from the header's frame_id up to the first field after the leading string
    sequences depends only on those strings (the frame and the joint names, the same every
    tick), so that block is built once per such set of values.
    """

    def __init__(self, fields: list[tuple[str, str]]) -> None:
        names = [name for name, _ in fields]
        if not fields or fields[0][1] != HEADER or any(
                kind not in FLAT_KINDS for _, kind in fields[1:]):
            raise ValueError(f'not a flat message: {fields}')
        leading = 1
        while leading < len(fields) and fields[leading][1] == STRINGS:
            leading += 1
        self._header = names[0]
        self._leading = names[1:leading]                 # cached with the frame_id
        self._rest = fields[leading:]
        self._layouts: dict[tuple[Any, ...], tuple[bytes, int]] = {}

    def _layout(self, key: tuple[Any, ...]) -> tuple[bytes, int]:
        """(the bytes after the stamp up to the first uncached field, body offset at their
        end) for key = (frame_id, each leading string sequence)."""
        layout = self._layouts.get(key)
        if layout is None:
            block = cdr_string(key[0])
            for texts in key[1:]:
                block += b'\x00' * padding(8 + len(block), 4)
                block += string_sequence(texts, 8 + len(block))
            if len(self._layouts) >= _MAX_LAYOUTS:
                self._layouts.clear()
            layout = self._layouts[key] = (block, 8 + len(block))
        return layout

    def __call__(self, msg: Any) -> bytes:
        header = getattr(msg, self._header)
        stamp = header.stamp
        block, offset = self._layout((header.frame_id,) + tuple(
            tuple(getattr(msg, name)) for name in self._leading))
        parts = [_STAMP.pack(CDR_LITTLE_ENDIAN, stamp.sec, stamp.nanosec), block]
        for name, kind in self._rest:
            value = getattr(msg, name)
            if kind == BOOLEAN:
                parts.append(b'\x01' if value else b'\x00')
                offset += 1
                continue
            pad = padding(offset, 4)
            offset += pad
            if kind == STRING:
                part = cdr_string(value)
                parts.append(b'\x00' * pad + part)
                offset += len(part)
                continue
            if kind == STRINGS:
                part = string_sequence(tuple(value), offset)
                parts.append(b'\x00' * pad + part)
                offset += len(part)
                continue
            count = len(value)
            parts.append(b'\x00' * pad + UINT32_LE.pack(count))
            offset += 4
            if count:
                pad = padding(offset, 8)
                parts.append(b'\x00' * pad)
                parts.append(value.tobytes())   # an array('d') in host (little endian) order
                offset += pad + 8 * count
        return b''.join(parts)


def serialize_clock(msg: Any) -> bytes:
    """rosgraph_msgs/Clock -> CDR bytes, little endian."""
    return _STAMP.pack(CDR_LITTLE_ENDIAN, msg.clock.sec, msg.clock.nanosec)


def serializer_for(msg_class: Any) -> Callable[[Any], bytes] | None:
    """A serializer written here for messages of this rosidl class, or None when its fields
    are not all of the kinds above (or the host is big endian: array buffers are in host
    order)."""
    fields = getattr(msg_class, 'get_fields_and_field_types', None)
    if not _LITTLE_ENDIAN_HOST or fields is None:
        return None
    items = list(fields().items())
    if items == [('clock', TIME)]:
        return serialize_clock
    try:
        return FlatSerializer(items)
    except ValueError:
        return None
