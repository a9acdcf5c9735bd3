"""One table of parameter specs per node drives its declarations, its docs and its params file.

The idea of PickNik's generate_parameter_library (not on PyPI): a node's parameters are
listed once, as ParameterSpec rows (name, type, default, range or choices, read-only,
description), in a `<node>_parameters.py` beside the node. From that table
- declare_parameters() declares them on the node (ParameterDescriptor with type,
  description, range and read_only), checks every value against its spec (type, range,
  choices, finite), keeps checking every later change the same way (an on-set callback),
  and returns the values; declare_values() returns them as a typed dataclass;
- tools/node_docs.py (`make docs`) writes the parameter tables of docs/nodes/<node>.md and
  the `config/<node>.params.yaml` defaults that ship with each package.

A default may come from the robot description (kapvik.yaml: gravity, control rate, gains,
encoder noise): FromDescription resolves it from the node's RobotDescription, and the docs
say where it comes from. A default that only the running host knows (an installed path) is
AtStartUp: resolved when the node starts, never written to a params file.

This module imports rclpy only inside the functions that need it, so that the spec tables
(and the doc generator, and the tests that read them) load without ROS.

ROS 2 params files (`--params-file`, format `node_name: {ros__parameters: {...}}`, with
`/**` for every node) are read by rcl when a node runs in a process of its own; for nodes
sharing one process (`kapvik sim`), params_file_overrides() reads them the same way into
the nodes' parameter_overrides.
"""

from __future__ import annotations

import array
import builtins
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
import math
import os
import pathlib
import re
import typing
from typing import Any, TypeVar

# Parameter types as `ros2 param describe` names them, and the Python type of their values.
SCALAR_TYPES: dict[str, type] = {'bool': bool, 'integer': int, 'double': float,
                                 'string': str}
TYPES = tuple(SCALAR_TYPES) + tuple(f'{name}[]' for name in SCALAR_TYPES)
ALL_NODES = '/**'   # the params-file key that applies to every node
DOC_DIGITS = 12     # significant digits of the defaults in the docs and params files
# rclpy's Node.PARAM_REL_TOL: a double this close to a bound of its range is within it.
RANGE_REL_TOL = 1e-6
ValuesType = TypeVar('ValuesType')


class ParameterError(ValueError):
    """A value that a parameter's spec refuses; the message names the parameter."""


@dataclass(frozen=True)
class FromDescription:
    """A default read from the robot description; `source` tells where, for the docs
    (e.g. '1 / `control.rate`')."""

    resolve: Callable[[Any], Any]   # RobotDescription -> value (kapvik_common does not
    source: str                     # depend on kapvik_description, hence Any)


@dataclass(frozen=True)
class AtStartUp:
    """A default only the running host knows (an installed path): resolved when the node
    starts, described by `text` in the docs and left out of the params files."""

    resolve: Callable[[], Any]
    text: str


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node. read_only parameters can only be set at start-up; a string
    parameter with choices takes one of them and nothing else."""

    name: str
    type: str                    # one of TYPES
    default: Any                 # a value, FromDescription or AtStartUp
    description: str
    range: tuple[float, float] | None = None   # inclusive, integer and double only
    read_only: bool = True
    choices: tuple[str, ...] = ()              # string only

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: type must be one of {TYPES}, got {self.type!r}')
        if self.range is not None and self.type not in ('integer', 'double'):
            raise ValueError(f'{self.name}: only integer and double parameters have a range')
        if self.choices and self.type != 'string':
            raise ValueError(f'{self.name}: only string parameters have choices')
        if not isinstance(self.default, (FromDescription, AtStartUp)):
            self.check(self._coerce(self.default))

    def check(self, value: Any) -> None:
        """Raise ParameterError when value is not of this parameter's type, not finite, out
        of its range or not one of its choices (each element of an array)."""
        if not self.is_array:
            self._check_element(value)
            return
        if not isinstance(value, (list, tuple, array.array)):
            raise ParameterError(f'{self.name} must be an array ({self.type}), got {value!r}')
        for element in value:
            self._check_element(element)

    def _check_element(self, value: Any) -> None:
        kind = self.element_type
        accepted = (int, float) if kind is float else kind
        if not isinstance(value, accepted) or (isinstance(value, bool) and kind is not bool):
            raise ParameterError(f'{self.name} must be of type {self.type}, got {value!r}')
        if kind is float and not math.isfinite(value):
            raise ParameterError(f'{self.name} must be finite, got {value!r}')
        if self.range is not None and not _within(value, self.range):
            raise ParameterError(f'{self.name} must be within {describe_range(self)}, '
                                 f'got {value!r}')
        if self.choices and value not in self.choices:
            raise ParameterError(f'{self.name} must be one of {describe_choices(self)}, '
                                 f'got {value!r}')

    @property
    def is_array(self) -> bool:
        return self.type.endswith('[]')

    @property
    def element_type(self) -> builtins.type[Any]:   # `type` is a field here
        """The Python type of the value (of each element of an array)."""
        return SCALAR_TYPES[self.type.removesuffix('[]')]

    @property
    def value_type(self) -> Any:
        """The type of a typed value (declare_values): the element type, tuple[it, ...] for
        an array."""
        kind = self.element_type
        return tuple[kind, ...] if self.is_array else kind  # type: ignore[valid-type]

    @property
    def host_dependent(self) -> bool:
        return isinstance(self.default, AtStartUp)

    def resolve_default(self, robot: Any = None) -> Any:
        """The default value; robot (a RobotDescription) is needed by FromDescription."""
        default = self.default
        if isinstance(default, FromDescription):
            if robot is None:
                raise ValueError(f'the default of {self.name} comes from the robot '
                                 'description: pass robot')
            default = default.resolve(robot)
        elif isinstance(default, AtStartUp):
            default = default.resolve()
        value = self._coerce(default)
        self.check(value)
        return value

    def _coerce(self, value: Any) -> Any:
        convert = self.element_type
        if self.is_array:
            return [convert(item) for item in value]
        return convert(value)


def _within(value: float, bounds: tuple[float, float]) -> bool:
    low, high = bounds
    return low <= value <= high or any(math.isclose(value, bound, rel_tol=RANGE_REL_TOL)
                                       for bound in bounds)


@dataclass(frozen=True)
class NodeParameters:
    """The parameter table of one node."""

    node: str                    # node name, the key of its params file
    package: str                 # the package that installs config/<node>.params.yaml
    specs: tuple[ParameterSpec, ...]

    def __post_init__(self) -> None:
        names = [spec.name for spec in self.specs]
        if len(set(names)) != len(names):
            raise ValueError(f'{self.node}: a parameter is listed twice in {names}')

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.specs)

    def __getitem__(self, name: str) -> ParameterSpec:
        for spec in self.specs:
            if spec.name == name:
                return spec
        raise KeyError(f'{self.node} has no parameter {name!r}')

    def defaults(self, robot: Any = None) -> dict[str, Any]:
        return {spec.name: spec.resolve_default(robot) for spec in self.specs}

    @property
    def params_file_name(self) -> str:
        return f'{self.node}.params.yaml'


# -- declaration ---------------------------------------------------------------------------

def descriptor(spec: ParameterSpec) -> Any:
    """The rcl_interfaces ParameterDescriptor of a spec."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    result = ParameterDescriptor(type=_parameter_type(spec).value,
                                 description=spec.description, read_only=spec.read_only)
    if spec.range is not None:
        low, high = spec.range
        if spec.type == 'double':
            result.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
        else:
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=0)]
    return result


def declare_parameters(node: Any, parameters: NodeParameters, robot: Any = None
                       ) -> dict[str, Any]:
    """Declare every parameter of the table on node; their values (overrides applied).

    A value its spec refuses raises ParameterError; from then on every change is checked the
    same way (refuse_invalid_changes). A node's reactions to a change belong in a post-set
    callback (add_post_set_parameters_callback), which runs only after the checks passed."""
    values: dict[str, Any] = {}
    for spec in parameters.specs:
        default = spec.resolve_default(robot)
        # An empty array alone would be declared a byte array: declare the type instead.
        declared = _parameter_type(spec) if spec.is_array and not default else default
        value = node.declare_parameter(spec.name, declared, descriptor(spec)).value
        if spec.is_array:
            value = [] if value is None else list(value)   # rclpy gives array.array too
        spec.check(value)
        values[spec.name] = value
    refuse_invalid_changes(node, parameters)
    return values


def declare_values(node: Any, parameters: NodeParameters, values_type: type[ValuesType],
                   robot: Any = None) -> ValuesType:
    """declare_parameters, the values as values_type (typed_values)."""
    return typed_values(parameters, declare_parameters(node, parameters, robot), values_type)


def typed_values(parameters: NodeParameters, values: Mapping[str, Any],
                 values_type: type[ValuesType]) -> ValuesType:
    """values as values_type: a (frozen) dataclass with one field per parameter of the
    table, named as the parameter and annotated with its value_type (arrays as tuples).
    A values_type that does not match the table raises TypeError."""
    hints = typing.get_type_hints(values_type)
    expected = {spec.name: spec.value_type for spec in parameters.specs}
    if hints != expected:
        differ = sorted(name for name in hints.keys() | expected.keys()
                        if hints.get(name) != expected.get(name))
        raise TypeError(f'{values_type.__name__} does not match the parameters of '
                        f'{parameters.node}: {", ".join(differ)}')
    return values_type(**{name: tuple(value) if parameters[name].is_array else value
                          for name, value in values.items()})


def refuse_invalid_changes(node: Any, parameters: NodeParameters) -> None:
    """Refuse (with the spec's message) every change of a parameter of the table that its
    spec refuses: type, range, choices, finiteness. declare_parameters registers it."""
    from rcl_interfaces.msg import SetParametersResult

    def check(changes: list[Any]) -> Any:
        for change in changes:
            if change.name in parameters.names:
                try:
                    parameters[change.name].check(change.value)
                except ParameterError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def _parameter_type(spec: ParameterSpec) -> Any:
    from rclpy.parameter import Parameter

    scalar = {'bool': 'BOOL', 'integer': 'INTEGER', 'double': 'DOUBLE', 'string': 'STRING'}
    name = scalar[spec.type.removesuffix('[]')] + ('_ARRAY' if spec.is_array else '')
    return Parameter.Type[name]


# -- docs and params files -------------------------------------------------------------------

def format_value(value: Any, digits: int | None = None) -> str:
    """A value in YAML flow style, as rcl reads it from a params file or a `-p name:=value`;
    floats exact, or to `digits` significant digits (the docs: 0.003, not the tail of
    math.degrees(math.radians(0.003)))."""
    if hasattr(value, 'tolist'):
        value = value.tolist()   # numpy scalars and arrays
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value) if digits is None else f'{value:.{digits}g}'
        if not any(character in text for character in '.en'):   # n: nan, inf
            text += '.0'
        elif 'e' in text and '.' not in text:
            text = text.replace('e', '.0e')   # YAML 1.1 (PyYAML) reads 1e-05 as a string
        return text
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(item, digits) for item in value) + ']'
    raise TypeError(f'no parameter value: {value!r}')


def describe_range(spec: ParameterSpec) -> str:
    if spec.range is None:
        return ''
    low, high = spec.range
    if spec.type == 'double':
        return f'[{float(low):g}, {float(high):g}]'
    return f'[{int(low)}, {int(high)}]'


def describe_choices(spec: ParameterSpec) -> str:
    return ', '.join(format_value(choice) for choice in spec.choices)


def describe_limits(spec: ParameterSpec) -> list[str]:
    """The range and the choices of a spec as the docs write them (none, one or both)."""
    return ([describe_range(spec)] if spec.range else []) + \
        ([f'one of {describe_choices(spec)}'] if spec.choices else [])


def describe_default(spec: ParameterSpec, robot: Any) -> str:
    """The default column of the docs: the value, and where it comes from."""
    default = spec.default
    if isinstance(default, AtStartUp):
        return default.text
    text = f'`{format_value(spec.resolve_default(robot), DOC_DIGITS)}`'
    if isinstance(default, FromDescription):
        text += f' (the description: {default.source})'
    return text


def markdown_table(parameters: NodeParameters, robot: Any) -> str:
    """The docs' table of a node's parameters."""
    rows = ['| parameter | type | meaning | default |', '|---|---|---|---|']
    for spec in parameters.specs:
        kind = spec.type + (', ro' if spec.read_only else '')
        meaning = ', '.join([spec.description, *describe_limits(spec)])
        meaning = meaning.replace('|', r'\|')   # a table cell
        rows.append(f'| `{spec.name}` | {kind} | {meaning} | {describe_default(spec, robot)} |')
    return '\n'.join(rows) + '\n'


def params_file_text(parameters: NodeParameters, robot: Any, generator: str) -> str:
    """The node's defaults as a ROS 2 params file; defaults from the description are
    written resolved, host-dependent ones as comments."""
    import textwrap

    def comment(text: str, indent: str) -> list[str]:
        return textwrap.wrap(text, 99, initial_indent=f'{indent}# ',
                             subsequent_indent=f'{indent}#   ', break_on_hyphens=False)

    lines = comment(f'Defaults of {parameters.node} (package {parameters.package}), generated '
                    f'by {generator} from its parameter table: do not edit. Pass a copy to '
                    '`--ros-args --params-file FILE` or `kapvik sim --params-file FILE`.', '')
    lines.append(f'{parameters.node}:')
    body: list[str] = []
    for spec in parameters.specs:
        notes = [spec.type, *describe_limits(spec), *(['read-only'] if spec.read_only else [])]
        if isinstance(spec.default, FromDescription):
            notes.append(f'from the description: {spec.default.source}')
        body += comment(f'{spec.description} ({", ".join(notes)})', '    ')
        if isinstance(spec.default, AtStartUp):
            body += comment(f'{spec.name}: {spec.default.text}', '    ')
        else:
            value = format_value(spec.resolve_default(robot), DOC_DIGITS)
            body.append(f'    {spec.name}: {value}')
    if any(not line.lstrip().startswith('#') for line in body):
        lines += ['  ros__parameters:', *body]
    else:   # rcl refuses a ros__parameters key without a value
        lines += ['  ros__parameters: {}', *body]
    return '\n'.join(lines) + '\n'


# -- reading params files --------------------------------------------------------------------

def _yaml_loader() -> Any:
    """PyYAML's safe loader, reading numbers as rcl does (1e-5 is a double, not a string)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        'tag:yaml.org,2002:float',
        re.compile(r'^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
        list('-+0123456789'))
    return Loader


def read_params_file(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The parameters of each node key (a node name, `/name` or `/**`) of a params file;
    nested parameter maps are flattened with '.' as ROS does (`a: {b: 1}` is `a.b`)."""
    import yaml

    text = pathlib.Path(path).read_text()
    try:
        document = yaml.load(text, Loader=_yaml_loader())  # noqa: S506 (a safe loader)
    except yaml.YAMLError as error:
        raise ValueError(f'{path}: not YAML: {error}') from None
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise ValueError(f'{path}: expected node names at the top level')
    result: dict[str, dict[str, Any]] = {}
    for node, entry in document.items():
        if not isinstance(entry, dict) or not isinstance(entry.get('ros__parameters'), dict):
            raise ValueError(f'{path}: {node}: expected a map with ros__parameters')
        result[str(node)] = _flatten(entry['ros__parameters'], '', f'{path}: {node}')
    return result


def _flatten(values: Mapping[Any, Any], prefix: str, where: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.', where))
        elif isinstance(value, list) and any(isinstance(item, (dict, list)) for item in value):
            raise ValueError(f'{where}: {name}: arrays hold scalars only')
        elif value is None:
            raise ValueError(f'{where}: {name} has no value')
        else:
            flat[name] = value
    return flat


def _node_key(key: str) -> str:
    """A params-file node key as rcl stores it: `node`, `/node` and `//node` are one key."""
    return '/' + key.lstrip('/')


def params_file_values(paths: Iterable[str | os.PathLike[str]], node_name: str,
                       namespace: str = '/') -> dict[str, Any]:
    """What the params files set for one node, as rcl and rclpy apply them: the node keys
    (`/**`, the node's full name) in the order they first appear across the files, each
    key's values merged file after file, a later key winning. (So a `/**` that first
    appears after the node's own key beats it, even from an earlier file.)"""
    entries: dict[str, dict[str, Any]] = {}
    for path in paths:
        for key, parameters in read_params_file(path).items():
            entries.setdefault(_node_key(key), {}).update(parameters)
    full_name = _node_key(namespace.rstrip('/') + '/' + node_name)
    values: dict[str, Any] = {}
    for key, parameters in entries.items():
        if key in (ALL_NODES, full_name):
            values.update(parameters)
    return values


def params_file_overrides(paths: Sequence[str | os.PathLike[str]], node_name: str,
                          namespace: str = '/') -> list[Any]:
    """The params files' values for one node as rclpy parameter_overrides. An empty array
    is an unset override, as rcl reads it (the node's typed declaration makes it [])."""
    from rclpy.parameter import Parameter

    overrides = []
    for name, value in params_file_values(paths, node_name, namespace).items():
        if isinstance(value, list) and not value:
            overrides.append(Parameter(name, Parameter.Type.NOT_SET))
        else:
            overrides.append(Parameter(name, value=value))
    return overrides
