"""One source per parameter: each node declares exactly its spec table, and the parameter
tables of docs/nodes/<node>.md and the shipped config/<node>.params.yaml files are generated
from it.

The nodes are created in this process on a private Context whose arguments load the shipped
params file (`--ros-args --params-file`), so rcl's reading of the generated files is tested
along the way.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
from dataclasses import dataclass
import importlib
import math
import pathlib
import sys
from typing import Any

import pytest

from conftest import nodes_of
from kapvik_common.executors import end_nodes
from kapvik_common.parameters import (
    AtStartUp,
    FromDescription,
    NodeParameters,
    ParameterError,
    ParameterSpec,
    declare_parameters,
    declare_values,
    format_value,
    markdown_table,
    params_file_overrides,
    params_file_text,
    params_file_values,
    read_params_file,
    typed_values,
)
from ros_helpers import executors_of

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY / 'tools'))
import node_docs  # noqa: E402

NODE_CLASSES = {
    'description_node': 'kapvik_description.description_node:DescriptionNode',
    'plant_node': 'kapvik_dynamics.plant_node:PlantNode',
    'encoder_node': 'kapvik_encoder_sim.encoder_node:EncoderNode',
    'controller_node': 'kapvik_controller.controller_node:ControllerNode',
    'planner_node': 'kapvik_planner.planner_node:PlannerNode',
    'recorder_node': 'kapvik_recording.recorder_node:RecorderNode',
    'replay_node': 'kapvik_recording.replay_node:ReplayNode',
    'foxglove_bridge': 'kapvik_foxglove_bridge.bridge_node:FoxgloveBridgeNode',
}
TABLES = {table.node: table for table in node_docs.node_tables()}
TYPE_NAMES = {1: 'bool', 2: 'integer', 3: 'double', 4: 'string', 6: 'bool[]',
              7: 'integer[]', 8: 'double[]', 9: 'string[]'}   # rcl_interfaces ParameterType


def node_class(node: str) -> Any:
    module, name = NODE_CLASSES[node].split(':')
    return getattr(importlib.import_module(module), name)


@contextlib.contextmanager
def context_with_args(*args: str) -> Iterator[Any]:
    """A private rclpy Context initialised with command-line arguments (the ros_context
    fixture takes none), cleaned up as that fixture does."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, args=['test', *args])
    try:
        yield context
    finally:
        end_nodes(executors_of(context), nodes_of(context), context)


def write_bag(path: pathlib.Path) -> pathlib.Path:
    """A one-message bag, for the replay node's required `bag`."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from bag_helpers import VOLATILE
    from kapvik_recording.bag_writer import BagWriter

    writer = BagWriter(path)
    writer.add_topic('/chatter', 'std_msgs/msg/String', [VOLATILE])
    writer.write('/chatter', serialize_message(String(data='hello')), 1, 1)
    writer.close()
    return path


# -- generated files -----------------------------------------------------------------------

def test_node_pages_and_params_files_are_generated_from_the_specs() -> None:
    stale = node_docs.out_of_date(node_docs.generated_files())
    assert not stale, f'out of date (run `make docs`): {[str(path) for path in stale]}'


def test_every_node_has_a_table_and_a_page_with_markers() -> None:
    assert set(TABLES) == set(NODE_CLASSES)
    index = (node_docs.NODE_DOCS / 'README.md').read_text()
    for node, table in TABLES.items():
        page = node_docs.node_doc_path(table).read_text()
        assert page.startswith(f'# {node}\n'), node
        assert f'<!-- parameters: {node} -->' in page, node
        assert f'ros2 run {table.package} ' in page, node
        assert f']({node}.md)' in index, node
    pages = {path.stem for path in node_docs.NODE_DOCS.glob('*.md')} - {'README'}
    assert pages == set(TABLES)


def test_a_page_table_is_regenerated_from_a_stale_one(robot: Any) -> None:
    stale = ('intro\n<!-- parameters: encoder_node -->\n| parameter | type |\n| `seed` | '
             'int | old |\n<!-- end parameters -->\nafter\n')
    table = NodeParameters('encoder_node', 'kapvik_encoder_sim',
                           (ParameterSpec('seed', 'integer', 7, 'the seed', (0, 9)),))
    text = node_docs.marked_text(stale, table, robot)
    assert text == ('intro\n<!-- parameters: encoder_node -->\n'
                    '| parameter | type | meaning | default |\n|---|---|---|---|\n'
                    '| `seed` | integer, ro | the seed, [0, 9] | `7` |\n'
                    '<!-- end parameters -->\nafter\n')
    with pytest.raises(ValueError, match='plant_node.md of plant_node marks the parameters '
                       "of 'encoder_node'"):
        node_docs.marked_text(stale, NodeParameters('plant_node', 'x', ()), robot,
                              'plant_node.md')
    with pytest.raises(ValueError, match='no <!-- parameters: encoder_node --> markers'):
        node_docs.marked_text('intro\n', table, robot)


def test_defaults_from_the_description_are_resolved_and_say_so(robot: Any) -> None:
    controller = TABLES['controller_node']
    assert controller['kp'].resolve_default(robot) == robot.control.kp
    page = node_docs.node_doc_path(controller).read_text()
    line = next(line for line in page.splitlines() if line.startswith('| `kp` |'))
    assert f'`{format_value(robot.control.kp)}` (the description: `control.kp`)' in line
    shipped = read_params_file(node_docs.params_file_path(controller))
    assert shipped['controller_node']['kp'] == robot.control.kp


@pytest.mark.parametrize('node', sorted(TABLES))
def test_shipped_params_file_holds_every_default(node: str, robot: Any) -> None:
    table = TABLES[node]
    shipped = read_params_file(node_docs.params_file_path(table))
    expected = {spec.name: spec.resolve_default(robot) for spec in table.specs
                if not spec.host_dependent}
    assert shipped.keys() == {node}
    assert shipped[node].keys() == expected.keys()
    for name, value in expected.items():
        if isinstance(value, float):
            assert math.isclose(shipped[node][name], value, rel_tol=1e-11), name
        else:
            assert shipped[node][name] == value, name


# -- each node declares exactly its table ---------------------------------------------------

@pytest.mark.parametrize('node', sorted(TABLES))
def test_node_declares_its_spec_table(node: str, robot: Any, tmp_path: pathlib.Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from rclpy.parameter import Parameter

    monkeypatch.chdir(tmp_path)   # the recorder's default bag goes to the working directory
    table = TABLES[node]
    overrides: dict[str, Any] = {'bag': str(write_bag(tmp_path / 'input'))} \
        if node == 'replay_node' else {}
    if node == 'foxglove_bridge':
        overrides['port'] = 0   # a free port: 8765 may be taken on this host
    with context_with_args('--ros-args', '--params-file',
                           str(node_docs.params_file_path(table))) as context:
        import rclpy

        instance = node_class(node)(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in overrides.items()])
        built_in = set(rclpy.create_node('bare', context=context).list_parameters(
            [], 0).names)
        declared = [name for name in instance.list_parameters([], 0).names
                    if name not in built_in]
        assert sorted(declared) == sorted(table.names)
        descriptors = instance.describe_parameters(list(table.names))
        parameters = instance.get_parameters_by_prefix('')   # with the unset empty arrays
        for spec, descriptor in zip(table.specs, descriptors, strict=True):
            assert TYPE_NAMES[descriptor.type] == spec.type, spec.name
            assert descriptor.read_only == spec.read_only, spec.name
            assert descriptor.description == spec.description, spec.name
            ranges = ([(item.from_value, item.to_value) for item in
                       descriptor.floating_point_range or descriptor.integer_range])
            assert ranges == ([] if spec.range is None else [spec.range]), spec.name
            value = parameters[spec.name].value
            expected = overrides.get(spec.name, spec.resolve_default(robot))
            if spec.is_array:
                value = [] if value is None else list(value)
            if isinstance(expected, float):
                assert math.isclose(value, expected, rel_tol=1e-11), spec.name
            else:
                assert value == expected, spec.name


# -- the mechanism ---------------------------------------------------------------------------

def test_declare_parameters_applies_types_ranges_and_read_only(ros_context: Any,
                                                               robot: Any) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    table = NodeParameters('spec_node', 'none', (
        ParameterSpec('gain', 'double', FromDescription(lambda robot: robot.control.kp, 'kp'),
                      'a gain', (0.0, 1e4), read_only=False),
        ParameterSpec('names', 'string[]', [], 'some names'),
        ParameterSpec('count', 'integer', 3, 'a count', (1, 5)),
        ParameterSpec('where', 'string', AtStartUp(lambda: '/tmp', 'the host'), 'a path'),
        ParameterSpec('shape', 'string', 'round', 'a shape', read_only=False,
                      choices=('round', 'square')),
        ParameterSpec('offset', 'double', 0.0, 'an offset without a range', read_only=False),
    ))
    node = rclpy.create_node('spec_node', context=ros_context, parameter_overrides=[
        Parameter('count', value=4)])
    values = declare_parameters(node, table, robot)
    assert values == {'gain': robot.control.kp, 'names': [], 'count': 4, 'where': '/tmp',
                      'shape': 'round', 'offset': 0.0}
    assert node.set_parameters([Parameter('gain', value=2.0)])[0].successful
    assert not node.set_parameters([Parameter('gain', value=-1.0)])[0].successful  # range
    assert not node.set_parameters([Parameter('count', value=2)])[0].successful  # read-only
    assert not node.set_parameters([Parameter('gain', value='high')])[0].successful  # type
    assert node.set_parameters([Parameter('shape', value='square')])[0].successful
    refused = node.set_parameters([Parameter('shape', value='oval')])[0]
    assert not refused.successful
    assert refused.reason == "shape must be one of 'round', 'square', got 'oval'"
    refused = node.set_parameters([Parameter('offset', value=math.inf)])[0]
    assert (refused.successful, refused.reason) == (False, 'offset must be finite, got inf')
    assert node.get_parameter('shape').value == 'square'
    assert node.get_parameter('offset').value == 0.0
    with pytest.raises(ValueError, match='description'):
        table['gain'].resolve_default(None)


def test_a_value_outside_the_choices_is_refused_at_declaration(ros_context: Any) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    table = NodeParameters('spec_node', 'none', (
        ParameterSpec('shape', 'string', 'round', 'a shape', choices=('round', 'square')),))
    node = rclpy.create_node('spec_node', context=ros_context, parameter_overrides=[
        Parameter('shape', value='oval')])
    with pytest.raises(ParameterError, match="shape must be one of 'round', 'square', got "
                       "'oval'"):
        declare_parameters(node, table)


def test_spec_checks_type_range_choices_and_finiteness() -> None:
    ratio = ParameterSpec('ratio', 'double', 0.5, 'a ratio', (0.0, 1.0))
    ratio.check(1)                       # an integer is a double's value
    ratio.check(1.0 + 1e-9)              # within rclpy's tolerance of the bound
    for value, message in ((1.1, r'within \[0, 1\], got 1.1'), (math.nan, 'finite'),
                           (True, 'of type double'), ('0.5', 'of type double')):
        with pytest.raises(ParameterError, match=message):
            ratio.check(value)
    counts = ParameterSpec('counts', 'integer[]', [], 'counts')
    counts.check([0, 9])
    with pytest.raises(ParameterError, match="counts must be of type integer.*, got 'x'"):
        counts.check([1, 'x'])
    with pytest.raises(ParameterError, match='array'):
        counts.check(3)
    factors = ParameterSpec('factors', 'double[]', [], 'factors')
    with pytest.raises(ParameterError, match='factors must be finite'):
        factors.check([1.0, math.inf])
    with pytest.raises(ParameterError, match="mode must be one of 'a', 'b', got 'c'"):
        ParameterSpec('mode', 'string', 'c', 'a mode', choices=('a', 'b'))   # the default
    with pytest.raises(ValueError, match='only string parameters have choices'):
        ParameterSpec('count', 'integer', 1, 'a count', choices=('1',))
    with pytest.raises(ParameterError, match='within'):
        ParameterSpec('count', 'integer', 7, 'a count', (0, 5))


def test_every_spec_with_choices_says_so_in_its_docs_and_params_file(robot: Any) -> None:
    with_choices = [(table, spec) for table in TABLES.values() for spec in table.specs
                    if spec.choices]
    assert {(table.node, spec.name) for table, spec in with_choices} >= {
        ('plant_node', 'mode'), ('encoder_node', 'mode'), ('encoder_node', 'realtime_trigger'),
        ('controller_node', 'mode'), ('controller_node', 'realtime_trigger'),
        ('recorder_node', 'compression')}
    for table, spec in with_choices:
        choices = ', '.join(f"'{choice}'" for choice in spec.choices)
        assert f'one of {choices}' in markdown_table(table, robot), spec.name
        assert f'one of {choices}' in params_file_text(table, robot, 'test')


@dataclass(frozen=True)
class SpecValues:
    gain: float
    names: tuple[str, ...]


def test_typed_values_match_the_table_or_refuse() -> None:
    table = NodeParameters('spec_node', 'none', (
        ParameterSpec('gain', 'double', 1.0, 'a gain'),
        ParameterSpec('names', 'string[]', [], 'some names')))
    values = typed_values(table, {'gain': 2.0, 'names': ['a', 'b']}, SpecValues)
    assert values == SpecValues(gain=2.0, names=('a', 'b'))
    other = NodeParameters('spec_node', 'none', (
        ParameterSpec('gain', 'integer', 1, 'a gain'),
        ParameterSpec('names', 'string[]', [], 'some names'),
        ParameterSpec('extra', 'bool', False, 'one more')))
    with pytest.raises(TypeError, match='SpecValues does not match the parameters of '
                       'spec_node: extra, gain'):
        typed_values(other, {'gain': 2, 'names': [], 'extra': False}, SpecValues)


def test_declare_values_returns_the_typed_values(ros_context: Any) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    from kapvik_recording.recorder_parameters import RECORDER_PARAMETERS, RecorderValues

    node = rclpy.create_node('recorder_node', context=ros_context, parameter_overrides=[
        Parameter('topics', value=['/a', '/b']), Parameter('compression', value='lz4')])
    values = declare_values(node, RECORDER_PARAMETERS, RecorderValues)
    assert (values.topics, values.compression, values.chunk_size) == (
        ('/a', '/b'), 'lz4', RECORDER_PARAMETERS['chunk_size'].default)


def test_spec_tables_load_without_rclpy() -> None:
    import subprocess

    code = ('import sys, importlib\n'
            f'for reference in {node_docs.TABLES!r}:\n'
            "    importlib.import_module(reference.split(':')[0])\n"
            "assert 'rclpy' not in sys.modules, 'a spec table imports rclpy'\n")
    subprocess.run([sys.executable, '-c', code], check=True)


PARAMS_FILE = """\
/**:
  ros__parameters:
    seed: 5
    rate: 50.0
encoder_node:
  ros__parameters:
    seed: 7
    noise_stddev_deg: 1e-3
    nested:
      flag: true
/plant_node:
  ros__parameters:
    topics: []
other_node:
  ros__parameters:
    seed: 9
"""


def test_params_files_are_read_as_rcl_reads_them(tmp_path: pathlib.Path) -> None:
    """Wildcard first and the node's own entry over it; 1e-3 a double; nested names
    dotted; an empty array unset; a later file wins over an earlier one."""
    from rcl_interfaces.msg import ParameterDescriptor

    first = tmp_path / 'first.yaml'
    first.write_text(PARAMS_FILE)
    later = tmp_path / 'later.yaml'
    later.write_text('encoder_node:\n  ros__parameters:\n    rate: 20.0\n')
    ours = params_file_values([first, later], 'encoder_node')
    assert ours == {'seed': 7, 'rate': 20.0, 'noise_stddev_deg': 1e-3, 'nested.flag': True}
    assert params_file_values([first], 'plant_node') == {'seed': 5, 'rate': 50.0,
                                                        'topics': []}
    with context_with_args('--ros-args', '--params-file', str(first), '--params-file',
                           str(later)) as context:
        import rclpy

        node = rclpy.create_node('encoder_node', context=context)
        dynamic = ParameterDescriptor(dynamic_typing=True)
        theirs = {name: node.declare_parameter(name, None, dynamic).value for name in ours}
        assert theirs == ours
    overrides = params_file_overrides([first], 'plant_node')
    assert [(item.name, item.value) for item in overrides] == [
        ('seed', 5), ('rate', 50.0), ('topics', None)]


def test_a_wildcard_after_the_node_entry_wins_as_in_rcl(tmp_path: pathlib.Path) -> None:
    """rcl applies the node keys in the order they first appear across the files."""
    from rcl_interfaces.msg import ParameterDescriptor

    node_first = tmp_path / 'node.yaml'
    node_first.write_text('encoder_node:\n  ros__parameters:\n    seed: 1\n    rate: 1.0\n')
    wildcard = tmp_path / 'wildcard.yaml'
    wildcard.write_text('/**:\n  ros__parameters:\n    seed: 2\n'
                        '/encoder_node:\n  ros__parameters:\n    rate: 3.0\n')
    ours = params_file_values([node_first, wildcard], 'encoder_node')
    assert ours == {'seed': 2, 'rate': 3.0}
    with context_with_args('--ros-args', '--params-file', str(node_first), '--params-file',
                           str(wildcard)) as context:
        import rclpy

        node = rclpy.create_node('encoder_node', context=context)
        dynamic = ParameterDescriptor(dynamic_typing=True)
        assert {name: node.declare_parameter(name, None, dynamic).value
                for name in ours} == ours


def test_a_malformed_params_file_is_refused(tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text('encoder_node:\n  seed: 3\n')
    with pytest.raises(ValueError, match='ros__parameters'):
        read_params_file(path)


# -- kapvik sim --params-file ------------------------------------------------------------------

SIM_PARAMS_FILE = """\
/**:
  ros__parameters:
    dropout_probability: 0.1
encoder_node:
  ros__parameters:
    quantization_deg: 0.01
    seed: 42
    mode: realtime
"""


def sim_params_file(tmp_path: pathlib.Path) -> pathlib.Path:
    path = tmp_path / 'sim.params.yaml'
    path.write_text(SIM_PARAMS_FILE)
    return path


def test_sim_params_file_reaches_a_node_in_this_process(ros_context: Any, robot: Any,
                                                        tmp_path: pathlib.Path) -> None:
    """The file's values reach the node; the run's own parameters (mode, seed) win."""
    from kapvik_bringup import graph
    from kapvik_encoder_sim.encoder_node import EncoderNode

    options = graph.GraphOptions(seed=3, params_files=(sim_params_file(tmp_path),))
    parameters = graph.node_parameters('encoder', options)
    node = EncoderNode(context=ros_context, parameter_overrides=graph.node_overrides(
        'encoder', parameters, options.params_files))
    values = {name: node.get_parameter(name).value
              for name in ('quantization_deg', 'dropout_probability', 'seed', 'mode')}
    assert values == {'quantization_deg': 0.01, 'dropout_probability': 0.1, 'seed': 3,
                      'mode': 'lockstep'}
    assert node.model.dropout_probability == 0.1


def test_sim_params_file_reaches_a_node_process(ros_context: Any, tmp_path: pathlib.Path
                                                ) -> None:
    """--processes: the file's values for the node go on its command line, the run's after."""
    import subprocess

    import rclpy
    from rclpy.parameter_client import AsyncParameterClient

    from kapvik_bringup import graph
    from ros_helpers import events_executor, spin_until

    path = sim_params_file(tmp_path)
    command = graph.node_command('encoder', {'mode': 'lockstep', 'seed': 3}, [path])
    assert command[command.index('--ros-args') + 1:] == [
        '-p', 'dropout_probability:=0.1', '-p', 'quantization_deg:=0.01', '-p', 'seed:=3',
        '-p', "mode:='lockstep'"]
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        probe = rclpy.create_node('params_probe', context=ros_context)
        executor = events_executor(ros_context)
        executor.add_node(probe)
        client = AsyncParameterClient(probe, 'encoder_node')
        assert client.wait_for_services(timeout_sec=30.0), 'no encoder_node process'
        names = ['quantization_deg', 'dropout_probability', 'seed', 'mode']
        # A request sent before the server has matched the client's response reader gets
        # no answer (a known DDS service race): ask again.
        for _ in range(5):
            request = client.get_parameters(names)
            if spin_until(executor, request.done, 6.0):
                break
        response = request.result()
        assert response is not None, 'encoder_node never answered get_parameters'
        values = [value.double_value for value in response.values[:2]]
        assert values == [0.01, 0.1]
        assert response.values[2].integer_value == 3
        assert response.values[3].string_value == 'lockstep'
    finally:
        process.kill()
        process.wait(timeout=10)
