"""Conversions between sensor_msgs/JointState and joint vectors in description order.

Every node that reads joint vectors from a message goes through read_joint_vector, so
that wrong lengths, unknown or missing joint names and non-finite values are rejected
the same way everywhere (a ValueError naming the problem; the node logs and counts it).
"""

from __future__ import annotations

import array
from collections.abc import Sequence
import math
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def read_joint_vector(msg: Any, field: str, joint_names: Sequence[str], *,
                      names_field: str = 'name') -> FloatArray:
    """The msg.<field> values, named by msg.<names_field>, reordered to joint_names;
    ValueError if malformed."""
    names = list(getattr(msg, names_field))
    values = getattr(msg, field)
    if len(values) != len(names):
        raise ValueError(f'{field} has {len(values)} values for {len(names)} joint names')
    if names == list(joint_names):   # the usual case, every tick: nothing to reorder
        vector = np.array(values, dtype=float)
    else:
        _check_names(names, joint_names)
        vector = np.array(values, dtype=float)[[names.index(name) for name in joint_names]]
    # NaN or inf: refused at the edge (math on the floats: 0.3 us; numpy's isfinite 1.9)
    if not all(map(math.isfinite, values)):
        raise ValueError(f'{field} has non-finite values: {vector.tolist()}')
    return vector


def _check_names(names: list[str], joint_names: Sequence[str]) -> None:
    if len(names) == len(joint_names) and set(names) == set(joint_names):
        return
    unknown = sorted(set(names) - set(joint_names))
    missing = sorted(set(joint_names) - set(names))
    detail = '; '.join(part for part in (
        f'unknown joints {unknown}' if unknown else '',
        f'missing joints {missing}' if missing else '',
        'duplicate joint names' if len(set(names)) != len(names) else '') if part)
    raise ValueError(f'joint names do not match the arm: {detail or names}')


def joint_state_msg(joint_names: Sequence[str], stamp: Any, *,
                    position: Sequence[float] | FloatArray | None = None,
                    velocity: Sequence[float] | FloatArray | None = None,
                    effort: Sequence[float] | FloatArray | None = None,
                    frame_id: str = '') -> Any:
    """A sensor_msgs/JointState; fields left None stay empty (nothing we cannot know)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    # built in one constructor call from arrays of doubles: every control tick builds
    # three of these, and field-by-field assignment costs twice as much
    return JointState(header=Header(stamp=stamp, frame_id=frame_id), name=list(joint_names),
                      position=_doubles(position), velocity=_doubles(velocity),
                      effort=_doubles(effort))


def _doubles(values: Sequence[float] | FloatArray | None) -> array.array[float]:
    if values is None:
        return array.array('d')
    if isinstance(values, np.ndarray):
        return array.array('d', values.astype(float, copy=False).tobytes())
    return array.array('d', [float(value) for value in values])


class JointStateMessages:
    """The JointState messages of one loop publisher, built or refilled.

    With reuse (a publisher whose publish() serializes at once: no intra-process bus on the
    context, as in realtime mode with one process per node), one message is refilled in
    place every period, names and arrays kept: 0.4 of the cost of building one (7.3 against
    17.0 us in make bench's bench_realtime), and no message allocated on the hot path.
    Without it (on the bus the subscribers keep the object they are handed), every message
    is a new one.
    """

    def __init__(self, joint_names: Sequence[str], *, reuse: bool) -> None:
        self.joint_names = list(joint_names)
        self.reuse = reuse
        self._message: Any = None

    def make(self, stamp: Any, *, position: Sequence[float] | FloatArray | None = None,
             velocity: Sequence[float] | FloatArray | None = None,
             effort: Sequence[float] | FloatArray | None = None) -> Any:
        """A JointState stamped `stamp` with these values (None: the field stays empty)."""
        values = (position, velocity, effort)
        message = self._message
        if message is not None and _refill(message, stamp, values):
            return message
        message = joint_state_msg(self.joint_names, stamp, position=position,
                                  velocity=velocity, effort=effort)
        if self.reuse:
            self._message = message
        return message


_FIELDS = ('position', 'velocity', 'effort')


def _refill(message: Any, stamp: Any,
            values: tuple[Sequence[float] | FloatArray | None, ...]) -> bool:
    """The values written into message's arrays in place; False (nothing written) where a
    field's length would change."""
    arrays = [getattr(message, field) for field in _FIELDS]
    if any(len(current) != (0 if new is None else len(new))
           for current, new in zip(arrays, values, strict=True)):
        return False
    message.header.stamp = stamp
    for current, new in zip(arrays, values, strict=True):
        if new is not None and len(new):
            np.frombuffer(current, dtype=np.float64)[:] = new
    return True
