"""kapvik_common.cdr: our CDR bytes deserialize to the message rclpy would have sent; the
strings it reads are those rclpy wrote."""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from kapvik_common.cdr import (  # noqa: E402
    cdr_string,
    read_string,
    read_string_sequence,
    serialize_clock,
    serializer_for,
)
from kapvik_interfaces.msg import ControllerState, PlannerStatus, PlantStatus  # noqa: E402


def test_clock_bytes_decode_like_rclpy():
    msg = Clock(clock=Time(sec=123, nanosec=456_789))
    assert deserialize_message(serialize_clock(msg), Clock) == msg
    assert serialize_clock(msg) == bytes(serialize_message(msg))


def test_only_the_clock_gets_a_serializer_of_its_own():
    assert serializer_for(Clock) is serialize_clock
    for other in (JointState, ControllerState, PlantStatus, PlannerStatus, int):
        assert serializer_for(other) is None   # rclpy's serialize_message


@pytest.mark.parametrize('names', [[], ['a'], ['bb', 'ccc', 'αβ'], ['', 'shoulder_joint']])
def test_strings_read_back_from_rclpy_bytes(names):
    msg = JointState(header=Header(frame_id='ab' * len(names)), name=names)
    data = bytes(serialize_message(msg))
    frame_id, offset = read_string(data, 12)   # after the header and the stamp
    assert frame_id == msg.header.frame_id
    assert read_string_sequence(data, offset)[0] == names
    assert cdr_string(frame_id) == data[12:12 + len(cdr_string(frame_id))]
