"""trajectory_msgs/JointTrajectory <-> arrays, and the same straight to and from CDR bytes.

A planned motion is a point per control tick: 110 s of motion is 11,001 points. As Python
message objects that costs about 0.1 s to build, 0.08 s to serialize, 0.16 s to
deserialize and more to turn into arrays, and every one of those blocks the node's
executor: a realtime controller would miss 25 ticks (and the plant's watchdog brake)
while it takes in a trajectory. So the planner publishes CDR bytes written from numpy
arrays, and the controller and the runner read them into arrays the same way, in a few
milliseconds. Subscribers that take message objects (rclpy, `ros2 topic echo`, the
recorder's readers) see an ordinary JointTrajectory: the bytes are plain CDR (tested
against rclpy both ways).

The fast paths cover the regular form every planner here writes: positions, velocities
and accelerations for every joint in every point, no effort. Anything else (a message
from another publisher, a malformed one) parses to None, and the caller takes the general
path: deserialize_message, then trajectory_arrays, which names what is wrong.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_common.cdr import (
    CDR_LITTLE_ENDIAN, UINT32_LE, cdr_string, padding, read_string, read_string_sequence,
    string_sequence)
from kapvik_common.stamps import NANOSECONDS, nanoseconds, time_msg

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
FIELDS = ('positions', 'velocities', 'accelerations')
_STAMP = struct.Struct('<iI')


@dataclass(frozen=True)
class TrajectoryArrays:
    """A JointTrajectory as arrays, joints in the message's order.

    stamp_ns: header stamp (0: start on receipt); times_ns: (n,) time_from_start in ns;
    positions, velocities, accelerations: (n, len(joint_names)).
    """

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    times_ns: IntArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray

    @property
    def times(self) -> FloatArray:
        """(n,) s from the start, as sec + nanosec * 1e-9 (what a message reader computes)."""
        sec, nanosec = np.divmod(self.times_ns, NANOSECONDS)
        return sec + nanosec * 1e-9


def times_ns(seconds: npt.ArrayLike) -> IntArray:
    """Seconds to integer nanoseconds, rounded half to even like round(seconds * 1e9)."""
    return np.round(np.asarray(seconds, dtype=float) * 1e9).astype(np.int64)


# -- message objects ----------------------------------------------------------------------------
def trajectory_arrays(msg: Any) -> TrajectoryArrays:
    """The arrays of a JointTrajectory message; ValueError if a point lacks values."""
    names = tuple(msg.joint_names)
    columns = {}
    for field in FIELDS:
        rows = [getattr(point, field) for point in msg.points]
        bad = next((index for index, row in enumerate(rows) if len(row) != len(names)), None)
        if bad is not None:
            raise ValueError(f'point {bad} has {len(rows[bad])} {field} for {len(names)} '
                             f'joints')
        columns[field] = np.array(rows, dtype=float).reshape(len(rows), len(names))
    times = np.array([nanoseconds(point.time_from_start) for point in msg.points],
                     dtype=np.int64)
    return TrajectoryArrays(nanoseconds(msg.header.stamp), msg.header.frame_id,
                            names, times, columns['positions'], columns['velocities'],
                            columns['accelerations'])


def trajectory_message(arrays: TrajectoryArrays) -> Any:
    """The JointTrajectory message of the arrays (for APIs that return one)."""
    from builtin_interfaces.msg import Duration
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    seconds, nanoseconds = (part.tolist() for part in np.divmod(arrays.times_ns, NANOSECONDS))
    points = [JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                   time_from_start=Duration(sec=s, nanosec=ns))
              for q, qd, qdd, s, ns in zip(arrays.positions.tolist(), arrays.velocities.tolist(),
                                           arrays.accelerations.tolist(), seconds, nanoseconds)]
    return JointTrajectory(header=Header(stamp=time_msg(arrays.stamp_ns),
                                         frame_id=arrays.frame_id),
                           joint_names=list(arrays.joint_names), points=points)


# -- CDR bytes ----------------------------------------------------------------------------------
def _point_dtype(phase: int, dof: int) -> np.dtype[Any]:
    """The fields of one regular point that starts at a body offset of `phase` modulo 8
    (its float64 are 8-aligned in the body, so their padding depends on it)."""
    names, formats, offsets = [], [], []

    def field(name: str, fmt: str, at: int) -> None:
        names.append(name)
        formats.append(fmt)
        offsets.append(at - phase)

    offset = phase
    for sequence in FIELDS:
        field(f'{sequence}_count', '<u4', offset)
        offset += 4
        offset += padding(offset, 8)
        field(sequence, f'({dof},)<f8', offset)
        offset += 8 * dof
    field('effort_count', '<u4', offset)
    offset += 4                                   # no effort: no float64 to align
    field('sec', '<i4', offset)
    field('nanosec', '<u4', offset + 4)
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': offset + 8 - phase})


def _point_runs(phase: int, dof: int, count: int) -> list[tuple[np.dtype[Any], int]]:
    """(point dtype, number of points) in order, covering `count` points.

    A point that starts 8-aligned ends 4 bytes off; from there on every point keeps its
    phase (it is a whole number of 8 bytes). So at most the first point differs.
    """
    first = _point_dtype(phase, dof)
    if first.itemsize % 8 == 0 or count == 1:
        return [(first, count)]
    rest = _point_dtype((phase + first.itemsize) % 8, dof)
    assert rest.itemsize % 8 == 0
    return [(first, 1), (rest, count - 1)]


def _header_bytes(stamp_ns: int, frame_id: str, joint_names: Sequence[str], count: int
                  ) -> bytes:
    """Encapsulation, header, joint_names and the point count: everything before the points."""
    sec, nanosec = divmod(stamp_ns, NANOSECONDS)
    block = bytearray(CDR_LITTLE_ENDIAN + _STAMP.pack(sec, nanosec) + cdr_string(frame_id))
    block += b'\x00' * padding(len(block) - 4, 4)
    block += string_sequence(tuple(joint_names), len(block) - 4)
    block += b'\x00' * padding(len(block) - 4, 4) + UINT32_LE.pack(count)
    return bytes(block)


def serialize_trajectory(arrays: TrajectoryArrays) -> bytes:
    """The CDR bytes (little endian) of the JointTrajectory of the arrays."""
    dof, count = len(arrays.joint_names), len(arrays.times_ns)
    parts = [_header_bytes(arrays.stamp_ns, arrays.frame_id, arrays.joint_names, count)]
    if count == 0:
        return parts[0]
    if dof == 0:
        raise ValueError('a trajectory with points needs at least one joint')
    sec, nanosec = np.divmod(arrays.times_ns, NANOSECONDS)
    columns = {'sec': sec, 'nanosec': nanosec,
               **{field: getattr(arrays, field) for field in FIELDS}}
    first = 0
    for dtype, points in _point_runs((len(parts[0]) - 4) % 8, dof, count):
        run = np.zeros(points, dtype=dtype)
        for field in FIELDS:
            run[f'{field}_count'] = dof
        for name, column in columns.items():
            run[name] = column[first:first + points]
        parts.append(run.tobytes())
        first += points
    return b''.join(parts)


def parse_trajectory(data: bytes) -> TrajectoryArrays | None:
    """The arrays of JointTrajectory CDR bytes in the regular form; None for any other
    (big endian, effort, missing values, malformed): deserialize those instead."""
    data = bytes(data)
    try:
        if data[:2] != CDR_LITTLE_ENDIAN[:2]:
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        frame_id, offset = read_string(data, 12)
        names, offset = read_string_sequence(data, offset)
        offset += padding(offset - 4, 4)
        (count,) = UINT32_LE.unpack_from(data, offset)
        offset += 4
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    dof = len(names)
    if count == 0 or dof == 0:
        return None
    runs = []
    for dtype, points in _point_runs((offset - 4) % 8, dof, count):
        # bytes after the last point are padding (rclpy's length counts about 6 per point)
        if len(data) < offset + points * dtype.itemsize:
            return None
        run = np.frombuffer(data, dtype=dtype, count=points, offset=offset)
        if not (all(np.all(run[f'{field}_count'] == dof) for field in FIELDS)
                and np.all(run['effort_count'] == 0)):
            return None
        runs.append(run)
        offset += points * dtype.itemsize

    def column(name: str) -> Any:
        return np.concatenate([run[name] for run in runs])

    times = column('sec').astype(np.int64) * NANOSECONDS + column('nanosec')
    return TrajectoryArrays(sec * NANOSECONDS + nanosec, frame_id, tuple(names), times,
                            *(column(field).astype(float) for field in FIELDS))


def read_trajectory(data: bytes) -> TrajectoryArrays:
    """The arrays of serialized JointTrajectory bytes, whatever their form; ValueError if
    they are malformed or a point lacks values."""
    arrays = parse_trajectory(data)
    if arrays is not None:
        return arrays
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    try:
        msg = deserialize_message(bytes(data), JointTrajectory)
    except Exception as error:   # rclpy raises its own error types for bad CDR
        raise ValueError(f'malformed JointTrajectory ({len(data)} bytes): {error}') from None
    return trajectory_arrays(msg)
