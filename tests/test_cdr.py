"""kapvik_common.cdr: our CDR bytes deserialize to the message rclpy would have sent."""

from __future__ import annotations

import math

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from kapvik_common.cdr import FlatSerializer, serialize_clock, serializer_for  # noqa: E402
from kapvik_interfaces.msg import ControllerState, PlannerStatus, PlantStatus  # noqa: E402

# frame_id and name lengths that leave every padding case (0-3 bytes before a count,
# 0-7 before the float64) somewhere in the set
JOINT_STATES = [
    JointState(),
    JointState(header=Header(stamp=Time(sec=7, nanosec=999_999_999), frame_id='base_link'),
               name=['shoulder_joint', 'upper_arm_joint', 'elbow_joint', 'wrist_joint'],
               position=[0.1, -0.2, 0.3, -math.pi], velocity=[1.0, 2.0, 3.0, 4.0],
               effort=[-1e-300, 5e300, 0.0, -0.0]),
    JointState(header=Header(stamp=Time(sec=-3, nanosec=1), frame_id='ab'),
               name=['a', 'bb', 'ccc'], position=[1.0, 2.0, 3.0]),
    JointState(header=Header(frame_id='abc'), name=['j'], velocity=[math.inf]),
    JointState(header=Header(frame_id='αβ'), name=['δ', ''], effort=[math.nan, 1.0]),
    JointState(name=['a', 'b'], position=[], velocity=[1.0, 2.0], effort=[]),
]


def _same(a: JointState, b: JointState) -> bool:
    def values(sequence):   # NaN equals NaN for this comparison
        return [repr(value) for value in sequence]
    return (a.header == b.header and list(a.name) == list(b.name)
            and all(values(getattr(a, field)) == values(getattr(b, field))
                    for field in ('position', 'velocity', 'effort')))


@pytest.mark.parametrize('index', range(len(JOINT_STATES)))
def test_joint_state_bytes_decode_like_rclpy(index):
    msg = JOINT_STATES[index]
    serialize = serializer_for(JointState)
    assert isinstance(serialize, FlatSerializer)
    ours = serialize(msg)
    assert _same(deserialize_message(ours, JointState), msg)
    # the content of rclpy's bytes (which count up to 8 bytes of padding past the end)
    assert len(ours) <= len(serialize_message(msg)) <= len(ours) + 8
    assert serialize(msg) == ours   # the cached layout gives the same bytes again


def test_a_layout_cache_full_of_junk_names_still_serializes_right():
    serialize = serializer_for(JointState)
    for index in range(200):
        msg = JointState(name=[f'joint_{index}'], position=[float(index)])
        assert _same(deserialize_message(serialize(msg), JointState), msg)


def test_clock_bytes_decode_like_rclpy():
    msg = Clock(clock=Time(sec=123, nanosec=456_789))
    assert deserialize_message(serialize_clock(msg), Clock) == msg
    assert serialize_clock(msg) == bytes(serialize_message(msg))


def _controller_state(index: int) -> ControllerState:
    values = [math.sin(index + k) for k in range(4)]
    return ControllerState(
        header=Header(stamp=Time(sec=index, nanosec=index * 1000), frame_id='x' * (index % 5)),
        joint_names=['shoulder_joint', 'elbow', 'w'][:1 + index % 3],
        reference_position=values, reference_velocity=values[:index % 4],
        reference_acceleration=[], measured_position=values[:1],
        estimated_position=values, estimated_velocity=values,
        position_error=values[:2], velocity_error=[math.nan], torque_command=values,
        tracking=index % 2 == 0, measurement_stale=index % 3 == 0,
        source=['hold', 'planner', '', 'follow_joint_trajectory'][index % 4])


@pytest.mark.parametrize('index', range(12))
def test_controller_state_bytes_decode_like_rclpy(index):
    msg = _controller_state(index)
    ours = serializer_for(ControllerState)(msg)
    back = deserialize_message(ours, ControllerState)
    assert repr(back) == repr(msg)   # repr: NaN compares unequal to itself
    assert len(ours) <= len(serialize_message(msg)) <= len(ours) + 8


def test_only_the_kinds_written_here_get_a_serializer():
    assert serializer_for(Clock) is serialize_clock
    assert serializer_for(PlantStatus) is None     # sequence<boolean>, uint64: rclpy's
    assert serializer_for(PlannerStatus) is None   # a uint8 after the header
    assert serializer_for(int) is None
