"""kapvik_interfaces, built by rosidl into the venv, work through rclpy in-process."""

from __future__ import annotations

import importlib
import pathlib
import re

import pytest
from rclpy.action import ActionClient, ActionServer
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from kapvik_description.description_node import DescriptionNode
from kapvik_interfaces.action import MoveToConfiguration as MoveAction
from kapvik_interfaces.msg import NamedConfiguration, PlannerStatus
from kapvik_interfaces.srv import ListConfigurations, MoveToConfiguration
from ros_helpers import events_executor, spin_until, spin_until_future

INTERFACES = pathlib.Path(__file__).resolve().parent.parent / 'src' / 'kapvik_interfaces'
# The parts of an interface file, in order, and the generated class of each.
PARTS = {'msg': ('',), 'srv': ('Request', 'Response'), 'action': ('Goal', 'Result', 'Feedback')}
# .msg primitive types under the names rosidl's Python classes give them.
IDL_TYPES = {'bool': 'boolean', 'float64': 'double', 'float32': 'float', 'byte': 'octet'}
DEFINITION = re.compile(r'(?P<type>\S+)\s+(?P<name>\w+)(?:\s*=\s*(?P<constant>\S+)'
                        r'|\s+(?P<default>\S+))?$')


def idl_type(msg_type):
    array = re.fullmatch(r'(.+)\[(\d*)\]', msg_type)
    if array is None:
        return IDL_TYPES.get(msg_type, msg_type)
    element, size = idl_type(array.group(1)), array.group(2)
    return f'{element}[{size}]' if size else f'sequence<{element}>'


def literal(text, msg_type):
    if msg_type == 'bool':
        return {'true': True, 'false': False}[text]
    if msg_type == 'string':
        return text.strip('"\'')
    return float(text) if msg_type.startswith('float') else int(text, 0)


def interface_parts(path):
    """[(fields as {name: idl type}, constants {name: value}, defaults {name: value})] of
    each part of a .msg/.srv/.action file, read from the source."""
    parts = [({}, {}, {})]
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line == '---':
            parts.append(({}, {}, {}))
        elif line:
            match = DEFINITION.fullmatch(line)
            assert match, f'{path.name}: cannot read {line!r}'
            fields, constants, defaults = parts[-1]
            msg_type, name = match['type'], match['name']
            if match['constant'] is not None:
                constants[name] = literal(match['constant'], msg_type)
            else:
                fields[name] = idl_type(msg_type)
                if match['default'] is not None:
                    defaults[name] = literal(match['default'], msg_type)
    return parts


def interface_classes():
    for kind, suffixes in PARTS.items():
        for path in sorted((INTERFACES / kind).glob(f'*.{kind}')):
            module = importlib.import_module(f'kapvik_interfaces.{kind}')
            interface = getattr(module, path.stem)
            classes = [getattr(interface, suffix) if suffix else interface
                       for suffix in suffixes]
            yield path, classes


@pytest.mark.parametrize('path, classes', list(interface_classes()),
                         ids=lambda value: value.name if isinstance(value, pathlib.Path) else '')
def test_generated_classes_match_their_definition(path, classes):
    """The classes in the venv have the fields, constants and defaults the source defines
    (a stale build of kapvik_interfaces fails here)."""
    parts = interface_parts(path)
    assert len(parts) == len(classes)
    for cls, (fields, constants, defaults) in zip(classes, parts, strict=True):
        assert cls.get_fields_and_field_types() == fields, cls.__name__
        assert list(cls.get_fields_and_field_types()) == list(fields)   # the same order
        instance = cls()
        for name, value in constants.items():
            assert getattr(cls, name) == value, f'{cls.__name__}.{name}'
        assert len(set(constants.values())) == len(constants), 'constants must differ'
        for name, value in defaults.items():
            assert getattr(instance, name) == value, f'{cls.__name__}.{name} default'


def test_the_definitions_are_read():
    """interface_parts finds fields, constants and defaults (else the test above would
    compare empty tables)."""
    fields, constants, _ = interface_parts(INTERFACES / 'msg' / 'PlannerStatus.msg')[0]
    assert set(constants) == {'IDLE', 'MOVING', 'SETTLING'}
    assert fields['state'] == 'uint8' and fields['header'] == 'std_msgs/Header'
    request, response = interface_parts(INTERFACES / 'srv' / 'MoveToConfiguration.srv')
    assert request[2] == {'duration_scale': 1.0, 'preempt': False}
    assert response[0]['trajectory'] == 'trajectory_msgs/JointTrajectory'
    assert idl_type('float64[3]') == 'double[3]'
    assert idl_type('kapvik_interfaces/NamedConfiguration[]') == \
        'sequence<kapvik_interfaces/NamedConfiguration>'


def test_a_status_nobody_set_reads_idle():
    """The planner's status before its first motion: the zero a message starts at."""
    assert PlannerStatus().state == PlannerStatus.IDLE
    assert PlannerStatus.MOVING != PlannerStatus.IDLE


def test_service_and_action_round_trip(ros_context):
    server = Node('interface_server', context=ros_context)
    client_node = Node('interface_client', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(server)
    executor.add_node(client_node)

    def move(request, response):
        response.accepted = request.configuration == 'navigation'
        response.message = f'asked for {request.configuration} x{request.duration_scale}'
        response.planned_duration = 110.0 * request.duration_scale
        response.trajectory.joint_names = ['azimuth_joint']
        return response

    def list_configurations(request, response):
        response.configurations = [
            NamedConfiguration(name='stowage', positions=[0.0, 1.57, 0.0, 0.0])]
        response.current_configuration = 'stowage'
        return response

    def execute(goal_handle):
        feedback = MoveAction.Feedback(progress=0.5, tracking_error=[0.0] * 4)
        goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        return MoveAction.Result(success=True, message=goal_handle.request.configuration,
                                 final_error=[1e-5] * 4)

    server.create_service(MoveToConfiguration, 'move_to_configuration', move)
    server.create_service(ListConfigurations, 'list_configurations', list_configurations)
    ActionServer(server, MoveAction, 'move_to_configuration', execute)

    service_client = client_node.create_client(MoveToConfiguration, 'move_to_configuration')
    assert spin_until(executor, service_client.service_is_ready, 10.0)
    response = spin_until_future(executor, service_client.call_async(
        MoveToConfiguration.Request(configuration='navigation', duration_scale=2.0)))
    assert response.accepted and response.planned_duration == 220.0
    assert response.trajectory.joint_names == ['azimuth_joint']

    list_client = client_node.create_client(ListConfigurations, 'list_configurations')
    assert spin_until(executor, list_client.service_is_ready, 10.0)
    listed = spin_until_future(executor, list_client.call_async(ListConfigurations.Request()))
    assert [config.name for config in listed.configurations] == ['stowage']

    feedback = []
    action_client = ActionClient(client_node, MoveAction, 'move_to_configuration')
    assert spin_until(executor, action_client.server_is_ready, 10.0)
    goal_handle = spin_until_future(executor, action_client.send_goal_async(
        MoveAction.Goal(configuration='sample_retrieval'),
        feedback_callback=lambda msg: feedback.append(msg.feedback.progress)))
    assert goal_handle.accepted
    result = spin_until_future(executor, goal_handle.get_result_async()).result
    assert result.success and result.message == 'sample_retrieval'
    assert list(result.final_error) == [1e-5] * 4
    assert spin_until(executor, lambda: feedback == [0.5], 5.0)


def test_robot_description_is_latched(ros_context):
    """A subscriber that joins after the publication still gets the URDF."""
    publisher = DescriptionNode(context=ros_context)
    listener = Node('late_listener', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(publisher)
    executor.add_node(listener)
    received = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(String, 'robot_description',
                                 lambda msg: received.append(msg.data), latched)
    assert spin_until(executor, lambda: bool(received), 10.0)
    assert '<robot' in received[0] and 'shoulder_joint' in received[0]
