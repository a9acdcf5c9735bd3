"""kapvik_foxglove_bridge.commands: the mapping behind the bridge's command capabilities,
without ROS nodes or a server (rcl_interfaces' message classes only, to check the fields;
rosbags reads the CDR independently)."""

from __future__ import annotations

import json
import pathlib
import sys
from typing import Any

import pytest

from kapvik_foxglove_bridge import commands
from kapvik_foxglove_bridge.commands import (
    CommandError,
    NativeValue,
    ParameterSubscriptions,
    ServiceTable,
)
from kapvik_recording import mcap_schema

MOVE = 'kapvik_interfaces/srv/MoveToConfiguration'


def installed_srv(type_name: str) -> str:
    package, _, name = mcap_schema.split_type_name(type_name)
    return (pathlib.Path(sys.prefix) / 'share' / package / 'srv' / f'{name}.srv').read_text()


def sections(schema: str) -> dict[str, str]:
    """The types of a complete ros2msg schema: its own text under '', then each MSG:."""
    parts = schema.split(f'\n{mcap_schema.DELIMITER}\n')
    found = {'': parts[0]}
    for part in parts[1:]:
        header, _, text = part.partition('\n')
        assert header.startswith('MSG: '), header
        found[header[len('MSG: '):]] = text
    return found


# -- services --------------------------------------------------------------------------------

def test_a_service_has_the_schemas_of_its_request_and_response() -> None:
    request, response = commands.service_schemas(MOVE)
    text = installed_srv(MOVE)
    own_request, own_response = text.split('\n---\n')
    assert request == own_request.strip() + '\n'
    assert sections(request) == {'': request}          # strings, floats, a bool: no MSG:
    found = sections(response)
    assert found[''] == own_response.strip() + '\n'
    assert found['trajectory_msgs/JointTrajectory'] == mcap_schema.definition_text(
        'trajectory_msgs/msg/JointTrajectory')
    assert set(found) == {'', 'trajectory_msgs/JointTrajectory', 'std_msgs/Header',
                          'builtin_interfaces/Time', 'trajectory_msgs/JointTrajectoryPoint',
                          'builtin_interfaces/Duration'}
    # an empty request (std_srvs/Trigger) is an empty schema
    assert commands.service_schemas('std_srvs/srv/Trigger')[0] == ''
    with pytest.raises(mcap_schema.SchemaError, match='one --- line'):
        commands.split_service_definition('int32 a\n---\nint32 b\n---\nint32 c\n')
    with pytest.raises(mcap_schema.SchemaError, match='not a service type'):
        commands.service_schemas('std_msgs/msg/String')
    with pytest.raises(mcap_schema.SchemaError, match='no .srv definition'):
        commands.service_schemas('no_such_pkg/srv/Nothing')


def test_the_service_table_follows_the_graph() -> None:
    looked_up: list[str] = []

    def schemas_of(type_name: str) -> tuple[str, str]:
        looked_up.append(type_name)
        if type_name.startswith('missing'):
            raise mcap_schema.SchemaError(f'no .srv definition of {type_name}')
        return f'# request of {type_name}\n', f'# response of {type_name}\n'

    table = ServiceTable(schemas_of=schemas_of)
    graph = [('/planner/move_to_configuration', [MOVE]),
             ('/planner/move_to_configuration/_action/send_goal', ['x/srv/SendGoal']),
             ('/twice', ['a/srv/A', 'b/srv/B']),
             ('/broken', ['missing/srv/Gone'])]
    changes = table.update(graph)
    assert [spec.name for spec in changes.added] == ['/planner/move_to_configuration']
    move = table.services['/planner/move_to_configuration']
    assert (move.type_name, move.request_type, move.response_type) == (
        MOVE, MOVE + '_Request', MOVE + '_Response')
    assert move.request_schema == f'# request of {MOVE}\n'
    assert 'several types' in table.skipped['/twice']
    assert 'no .srv definition' in table.skipped['/broken']
    # unchanged: not advertised again, nor looked up; a refused one is not tried again
    looked_up.clear()
    run = 'kapvik_interfaces/srv/RunSimulation'
    changes = table.update([*graph, ('/plant/run', [run])])
    assert [spec.type_name for spec in changes.added] == [run]
    assert looked_up == [run] and not changes.removed
    # gone, or of another type now: removed (and the new type advertised)
    changes = table.update([('/plant/run', ['kapvik_interfaces/srv/Other'])])
    assert {spec.name for spec in changes.removed} == {'/planner/move_to_configuration',
                                                       '/plant/run'}
    assert [spec.type_name for spec in changes.added] == ['kapvik_interfaces/srv/Other']


# -- parameters ------------------------------------------------------------------------------

def test_parameter_names_are_the_node_a_dot_and_the_parameter() -> None:
    assert commands.parameter_name('/controller_node', 'kp') == '/controller_node.kp'
    assert commands.split_parameter_name('/controller_node.kp') == ('/controller_node', 'kp')
    # a parameter's own dots stay in it; a namespaced node keeps its namespace
    assert commands.split_parameter_name('/arm/controller.gains.kp') == (
        '/arm/controller', 'gains.kp')
    for bad in ('kp', 'controller_node.kp', '/controller_node.', '/controller_node', '/.kp',
                '/arm/.kp'):
        with pytest.raises(CommandError, match='not a parameter name'):
            commands.split_parameter_name(bad)
    assert commands.names_by_node(['/a.x', '/b.y', '/a.z.w']) == {'/a': ['x', 'z.w'],
                                                                 '/b': ['y']}
    assert commands.fully_qualified('controller_node', '/') == '/controller_node'
    assert commands.fully_qualified('controller', '/arm') == '/arm/controller'


def ros_parameter_value(type_code: int, value: Any) -> Any:
    from rcl_interfaces.msg import ParameterValue

    fields = {} if value is None else {commands.VALUE_FIELDS[type_code]: value}
    return ParameterValue(type=type_code, **fields)


def test_the_type_codes_and_fields_are_rcl_interfaces() -> None:
    from rcl_interfaces.msg import ParameterType, ParameterValue

    for name in ('NOT_SET', 'BOOL', 'INTEGER', 'DOUBLE', 'STRING', 'BYTE_ARRAY', 'BOOL_ARRAY',
                 'INTEGER_ARRAY', 'DOUBLE_ARRAY', 'STRING_ARRAY'):
        assert getattr(commands, name) == getattr(ParameterType, f'PARAMETER_{name}')
    assert set(commands.VALUE_FIELDS.values()) == set(
        ParameterValue.get_fields_and_field_types()) - {'type'}


@pytest.mark.parametrize(('value', 'type_code', 'hint'), [
    (True, commands.BOOL, None),
    (42, commands.INTEGER, None),
    (1.0, commands.DOUBLE, commands.FLOAT64),      # whole, still a double
    (-0.25, commands.DOUBLE, commands.FLOAT64),
    ('stowage', commands.STRING, None),
    (b'\x00\x01\xff', commands.BYTE_ARRAY, commands.BYTES),
    ([True, False], commands.BOOL_ARRAY, None),
    ([1, -2, 3], commands.INTEGER_ARRAY, None),
    ([1.0, 2.5], commands.DOUBLE_ARRAY, commands.FLOAT64_ARRAY),
    (['a', 'b'], commands.STRING_ARRAY, None),
])
def test_values_go_both_ways(value: Any, type_code: int, hint: str | None) -> None:
    native = commands.native_value(type_code, ros_parameter_value(
        type_code, commands.ros_value(NativeValue(value, hint))[1]))
    assert native == NativeValue(value, hint)
    assert type(native.value) is type(value)
    assert commands.ros_value(native)[0] == type_code


def test_a_clients_value_takes_the_parameters_type_where_nothing_is_lost() -> None:
    ros_value = commands.ros_value
    # an integer on a double parameter, or hinted float64, is a double
    assert ros_value(NativeValue(30), commands.DOUBLE) == (commands.DOUBLE, 30.0)
    assert ros_value(NativeValue(30, commands.FLOAT64)) == (commands.DOUBLE, 30.0)
    assert ros_value(NativeValue(30), commands.INTEGER) == (commands.INTEGER, 30)
    assert ros_value(NativeValue([1, 2]), commands.DOUBLE_ARRAY) == (
        commands.DOUBLE_ARRAY, [1.0, 2.0])
    assert ros_value(NativeValue([1, 2.5])) == (commands.DOUBLE_ARRAY, [1.0, 2.5])
    # a bool is not an integer; a float on an integer parameter stays a float (refused by
    # the node, not rounded here)
    assert ros_value(NativeValue(True), commands.DOUBLE) == (commands.BOOL, True)
    assert ros_value(NativeValue(2.5), commands.INTEGER) == (commands.DOUBLE, 2.5)
    # an empty array is of the parameter's array type
    assert ros_value(NativeValue([]), commands.DOUBLE_ARRAY) == (commands.DOUBLE_ARRAY, [])
    assert ros_value(NativeValue([]), commands.DOUBLE) == (commands.STRING_ARRAY, [])
    assert ros_value(NativeValue(None)) == (commands.NOT_SET, None)
    assert commands.native_value(commands.NOT_SET, ros_parameter_value(
        commands.NOT_SET, None)) == NativeValue(None)
    for bad in ({'a': 1}, [1, 'a'], [[1]]):
        with pytest.raises(CommandError):
            ros_value(NativeValue(bad))
    with pytest.raises(CommandError, match='unknown parameter type'):
        commands.native_value(42, ros_parameter_value(commands.NOT_SET, None))


def test_parameter_events_reach_the_watched_names_only() -> None:
    watched = ParameterSubscriptions()
    assert watched.subscribe(['/controller_node.kp']) is True      # first: read the events
    assert watched.subscribe(['/controller_node.kv']) is False
    assert watched.subscribe([]) is False
    value = ros_parameter_value(commands.DOUBLE, 33.0)
    updates = watched.updates('/controller_node', [
        ('kp', commands.DOUBLE, value), ('mode', commands.STRING,
                                         ros_parameter_value(commands.STRING, 'lockstep'))])
    assert updates == [('/controller_node.kp', NativeValue(33.0, commands.FLOAT64))]
    assert watched.updates('/planner_node', [('kp', commands.DOUBLE, value)]) == []
    assert watched.unsubscribe(['/controller_node.kp']) is False
    assert watched.unsubscribe(['/controller_node.kv']) is True    # last: stop reading
    assert watched.unsubscribe(['/controller_node.kv']) is False


# -- client publishing -----------------------------------------------------------------------

def test_a_client_channel_is_checked_before_anything_is_published() -> None:
    publication = commands.publication('/planned_trajectory', 'cdr',
                                       'trajectory_msgs/JointTrajectory')
    assert (publication.type_name, publication.encoding) == (
        'trajectory_msgs/msg/JointTrajectory', 'cdr')
    for topic, encoding, schema, reason in (
            ('/t', 'protobuf', 'std_msgs/msg/String', 'is not one of cdr, json'),
            ('relative', 'cdr', 'std_msgs/msg/String', 'visible absolute topic'),
            ('/_hidden', 'cdr', 'std_msgs/msg/String', 'visible absolute topic'),
            ('/t', 'cdr', 'std_srvs/srv/Trigger', 'not a message type'),
            ('/t', 'json', 'not a type', 'not a ROS type name')):
        with pytest.raises(CommandError, match=reason):
            commands.publication(topic, encoding, schema)


def test_json_messages_become_cdr_and_cdr_passes_through() -> None:
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    trajectory = commands.publication('/planned_trajectory', 'json',
                                      'trajectory_msgs/msg/JointTrajectory')
    message = {'joint_names': ['azimuth', 'shoulder'], 'points': [
        {'positions': [0, 1.5], 'time_from_start': {'sec': 2, 'nanosec': 500}}]}
    data = commands.cdr_message(trajectory, json.dumps(message).encode())
    decoded = typestore.deserialize_cdr(data, 'trajectory_msgs/msg/JointTrajectory')
    assert decoded.joint_names == ['azimuth', 'shoulder']
    assert decoded.header.stamp.sec == 0 and decoded.header.frame_id == ''   # defaults
    point = decoded.points[0]
    assert point.positions.tolist() == [0.0, 1.5] and point.velocities.size == 0
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (2, 500)
    raw = commands.publication('/planned_trajectory', 'cdr',
                               'trajectory_msgs/msg/JointTrajectory')
    assert commands.cdr_message(raw, data) == data
    for bad, reason in ((b'{"joint_names": ', 'not a JSON message'),
                        (b'[1, 2]', 'is an object'),
                        (b'{"joint_names": 3}', 'not a trajectory_msgs/msg/JointTrajectory')):
        with pytest.raises(CommandError, match=reason):
            commands.cdr_message(trajectory, bad)


def test_a_client_publisher_matches_the_topics_endpoints() -> None:
    qos = commands.publisher_qos
    latched, volatile = (True, True), (True, False)
    # as the other publishers offer: the planner's latched /planned_trajectory
    assert qos([latched], [latched]) == commands.PublisherQos(True, True, 1)
    assert qos([(False, False)], [volatile]) == commands.PublisherQos(False, False, 10)
    # no publisher: what every subscriber takes (a latched one needs a latched publisher)
    assert qos([], [volatile, latched]) == commands.PublisherQos(True, True, 1)
    assert qos([], [volatile, (False, False)]) == commands.PublisherQos(True, False, 10)
    assert qos([], []) == commands.PublisherQos(True, False, 10)


# -- the graph's bridge, and kapvik sim's flag ------------------------------------------------

def test_the_bridge_of_a_graph_takes_commands_only_when_asked(
        capsys: pytest.CaptureFixture[str]) -> None:
    from kapvik_bringup.cli import main
    from kapvik_bringup.graph import GraphOptions, node_parameters

    def bridge(**options: Any) -> dict[str, Any]:
        return node_parameters('foxglove_bridge', GraphOptions(foxglove_port=0, **options))

    # lockstep: the simulated time (for the protocol's `time`); realtime: the wall clock
    assert bridge() == {'use_sim_time': True, 'port': 0}
    assert bridge(mode='realtime') == {'use_sim_time': False, 'port': 0}
    assert bridge(foxglove_commands=True) == {'use_sim_time': True, 'port': 0,
                                              'allow_commands': True}
    assert main(['sim', 'stowage_to_navigation', '--foxglove-commands']) == 2
    assert '--foxglove-commands needs --foxglove' in capsys.readouterr().err
