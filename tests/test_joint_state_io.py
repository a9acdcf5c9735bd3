"""joint_state_io: reading joint vectors from JointState, and building or refilling them."""

from __future__ import annotations

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from kapvik_common.joint_state_io import JointStateMessages, joint_state_msg, read_joint_vector

NAMES = ['a_joint', 'b_joint']


def test_a_refilled_message_serializes_each_period_s_values() -> None:
    messages = JointStateMessages(NAMES, reuse=True)
    sent = []
    for tick in range(3):
        message = messages.make(Time(sec=tick), position=np.array([tick, -tick], dtype=float),
                                effort=[0.5 * tick, 1.0])
        sent.append((id(message), serialize_message(message)))
    assert len({identity for identity, _ in sent}) == 1        # one message, refilled
    for tick, (_, data) in enumerate(sent):
        received = deserialize_message(data, JointState)
        assert received.header.stamp.sec == tick and list(received.name) == NAMES
        assert list(received.position) == [tick, -tick]
        assert list(received.velocity) == []
        assert list(received.effort) == [0.5 * tick, 1.0]


def test_a_field_that_changes_length_gets_a_new_message() -> None:
    messages = JointStateMessages(NAMES, reuse=True)
    first = messages.make(Time(sec=1), position=[1.0, 2.0])
    lost = messages.make(Time(sec=2))                    # a lost reading: no positions
    assert lost is not first and list(lost.position) == []
    assert list(first.position) == [1.0, 2.0]            # untouched by the refusal
    again = messages.make(Time(sec=3), position=[3.0, 4.0])
    assert again is not lost and list(again.position) == [3.0, 4.0]
    assert messages.make(Time(sec=4), position=[5.0, 6.0]) is again


def test_without_reuse_every_message_is_new() -> None:
    # on the intra-process bus the subscribers keep the object they are handed
    messages = JointStateMessages(NAMES, reuse=False)
    first = messages.make(Time(sec=1), effort=[1.0, 2.0])
    second = messages.make(Time(sec=2), effort=[3.0, 4.0])
    assert first is not second and list(first.effort) == [1.0, 2.0]


def test_read_joint_vector_reorders_and_refuses_bad_input() -> None:
    message = joint_state_msg(['b_joint', 'a_joint'], Time(), position=[2.0, 1.0])
    assert read_joint_vector(message, 'position', NAMES).tolist() == [1.0, 2.0]
    with pytest.raises(ValueError, match='non-finite'):
        read_joint_vector(joint_state_msg(NAMES, Time(), position=[np.nan, 0.0]),
                          'position', NAMES)
    with pytest.raises(ValueError, match="unknown joints \\['c_joint'\\]"):
        read_joint_vector(joint_state_msg(['a_joint', 'c_joint'], Time(), position=[0, 0]),
                          'position', NAMES)
    with pytest.raises(ValueError, match='1 values for 2 joint names'):
        message = joint_state_msg(NAMES, Time())
        message.position = [1.0]
        read_joint_vector(message, 'position', NAMES)
