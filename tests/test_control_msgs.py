"""control_msgs, built by rosidl into the venv, is wire-identical to ROS 2 Jazzy's.

The type hashes (RIHS01) are read twice from what rosidl made of src/control_msgs: the type
description JSON it installed under share/control_msgs/, and the hash function compiled
into the C type support that rclpy hands the middleware (the hash DDS discovery carries).
Both must equal the hashes of the Jazzy release (ros-jazzy-control-msgs 5.x).
"""

from __future__ import annotations

import ctypes
import json
import pathlib

from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import (
    JointComponentTolerance,
    JointTolerance,
    JointTrajectoryControllerState,
)
from control_msgs.srv import QueryTrajectoryState
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectoryPoint

JAZZY_HASHES = {
    'action/FollowJointTrajectory':
        'RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6',
    'msg/JointTolerance':
        'RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648',
    'msg/JointComponentTolerance':
        'RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4',
    'msg/JointTrajectoryControllerState':
        'RIHS01_51d8dd89cc624cbe9daaeeb4d80d6de9b86168ffdc3be41fefc0953e3c26e480',
    'srv/QueryTrajectoryState':
        'RIHS01_4a0935dffef18bc5b9e101c9d03d84e681ecd4cebd724b8f11fde008751a325a',
}
TYPES = {
    'action/FollowJointTrajectory': FollowJointTrajectory,
    'msg/JointTolerance': JointTolerance,
    'msg/JointComponentTolerance': JointComponentTolerance,
    'msg/JointTrajectoryControllerState': JointTrajectoryControllerState,
    'srv/QueryTrajectoryState': QueryTrajectoryState,
}


# -- the C type support structs of rosidl_runtime_c (Jazzy), as far as the hash function --

class TypeHash(ctypes.Structure):
    _fields_ = [('version', ctypes.c_uint8), ('value', ctypes.c_uint8 * 32)]


HashFunction = ctypes.CFUNCTYPE(ctypes.POINTER(TypeHash), ctypes.c_void_p)


class MessageTypeSupport(ctypes.Structure):   # rosidl_message_type_support_t
    _fields_ = [('typesupport_identifier', ctypes.c_char_p), ('data', ctypes.c_void_p),
                ('func', ctypes.c_void_p), ('get_type_hash_func', HashFunction)]


class ServiceTypeSupport(ctypes.Structure):   # rosidl_service_type_support_t
    _fields_ = [('typesupport_identifier', ctypes.c_char_p), ('data', ctypes.c_void_p),
                ('func', ctypes.c_void_p), ('request_typesupport', ctypes.c_void_p),
                ('response_typesupport', ctypes.c_void_p),
                ('event_typesupport', ctypes.c_void_p),
                ('event_message_create_handle_function', ctypes.c_void_p),
                ('event_message_destroy_handle_function', ctypes.c_void_p),
                ('get_type_hash_func', HashFunction)]


class ActionTypeSupport(ctypes.Structure):   # rosidl_action_type_support_t
    _fields_ = [('goal_service_type_support', ctypes.c_void_p),
                ('result_service_type_support', ctypes.c_void_p),
                ('cancel_service_type_support', ctypes.c_void_p),
                ('feedback_message_type_support', ctypes.c_void_p),
                ('status_message_type_support', ctypes.c_void_p),
                ('get_type_hash_func', HashFunction)]


STRUCTS = {'msg': MessageTypeSupport, 'srv': ServiceTypeSupport, 'action': ActionTypeSupport}


def type_support_hash(kind: str, interface: type) -> str:
    """The RIHS string the C type support behind the Python class computes."""
    interface.__class__.__import_type_support__()
    capsule = ctypes.py_object(interface.__class__._TYPE_SUPPORT)
    capsule_api = ctypes.pythonapi
    capsule_api.PyCapsule_GetName.restype = ctypes.c_char_p
    capsule_api.PyCapsule_GetName.argtypes = [ctypes.py_object]
    capsule_api.PyCapsule_GetPointer.restype = ctypes.c_void_p
    capsule_api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    pointer = capsule_api.PyCapsule_GetPointer(capsule, capsule_api.PyCapsule_GetName(capsule))
    support = ctypes.cast(pointer, ctypes.POINTER(STRUCTS[kind])).contents
    type_hash = support.get_type_hash_func(pointer).contents
    return f'RIHS{type_hash.version:02d}_{bytes(type_hash.value).hex()}'


def installed_description_hash(name: str) -> str:
    share = pathlib.Path(get_package_share_directory('control_msgs'))
    description = json.loads((share / f'{name}.json').read_text())
    hashes = {entry['type_name']: entry['hash_string'] for entry in description['type_hashes']}
    return hashes[f'control_msgs/{name}']


@pytest.mark.parametrize('name', sorted(JAZZY_HASHES))
def test_type_hashes_equal_jazzys(name):
    kind = name.split('/')[0]
    from_json = installed_description_hash(name)
    from_type_support = type_support_hash(kind, TYPES[name])
    print(f'control_msgs/{name} {from_json} (type support {from_type_support})')
    assert from_json == JAZZY_HASHES[name]
    assert from_type_support == JAZZY_HASHES[name]


def test_follow_joint_trajectory_error_codes():
    result = FollowJointTrajectory.Result
    codes = {name: getattr(result, name) for name in (
        'SUCCESSFUL', 'INVALID_GOAL', 'INVALID_JOINTS', 'OLD_HEADER_TIMESTAMP',
        'PATH_TOLERANCE_VIOLATED', 'GOAL_TOLERANCE_VIOLATED')}
    assert codes == {'SUCCESSFUL': 0, 'INVALID_GOAL': -1, 'INVALID_JOINTS': -2,
                     'OLD_HEADER_TIMESTAMP': -3, 'PATH_TOLERANCE_VIOLATED': -4,
                     'GOAL_TOLERANCE_VIOLATED': -5}
    assert (JointComponentTolerance.X_AXIS, JointComponentTolerance.ROTATION) == (1, 5)


def point(positions: list[float], seconds: int) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(positions=positions, velocities=[0.0] * len(positions),
                                time_from_start=Duration(sec=seconds))


def round_trip(message):
    again = deserialize_message(serialize_message(message), type(message))
    assert again == message
    return again


def test_goal_result_feedback_and_state_round_trip():
    goal = FollowJointTrajectory.Goal(
        path_tolerance=[JointTolerance(name='elbow_joint', position=0.01, velocity=-1.0)],
        component_goal_tolerance=[JointComponentTolerance(
            joint_name='base', component=JointComponentTolerance.TRANSLATION, position=0.1)],
        goal_time_tolerance=Duration(sec=1, nanosec=500_000_000))
    goal.trajectory.joint_names = ['azimuth_joint', 'shoulder_joint']
    goal.trajectory.points = [point([0.0, 1.5], 0), point([0.1, 1.2], 30)]
    again = round_trip(goal)
    assert again.trajectory.points[1].positions.tolist() == [0.1, 1.2]
    assert again.path_tolerance[0].velocity == -1.0

    result = round_trip(FollowJointTrajectory.Result(
        error_code=FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED,
        error_string='elbow_joint: 0.02 rad off the path'))
    assert result.error_code == -4
    feedback = FollowJointTrajectory.Feedback(joint_names=['wrist_joint'],
                                              desired=point([0.5], 3), actual=point([0.49], 3))
    assert round_trip(feedback).actual.positions.tolist() == [0.49]

    state = JointTrajectoryControllerState(joint_names=['wrist_joint'], reference=point([1.0], 2),
                                           speed_scaling_factor=1.0)
    state.header.frame_id = 'arm_base'
    assert round_trip(state).speed_scaling_factor == 1.0


def test_query_trajectory_state_round_trip():
    request = round_trip(QueryTrajectoryState.Request(time=Time(sec=12, nanosec=3)))
    assert request.time.nanosec == 3
    response = round_trip(QueryTrajectoryState.Response(
        success=True, name=['azimuth_joint'], position=[0.25], velocity=[0.0],
        acceleration=[-0.01]))
    assert response.success and response.acceleration.tolist() == [-0.01]
