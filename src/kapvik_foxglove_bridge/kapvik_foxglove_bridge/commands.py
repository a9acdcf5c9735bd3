"""The bridge's commands core, without rclpy or a server: what the official foxglove_bridge
(C++) offers beyond channels, mapped to and from ROS 2.

- ServiceTable: the graph's services (discovered periodically, like the topics), each with
  the `ros2msg` schemas of its request and response: `pkg/srv/Type_Request` and
  `pkg/srv/Type_Response`, the halves of its .srv file with their dependencies, as
  foxglove_bridge names and writes them.
- Parameters: a node's parameter `name` is `/node.name` to a client (foxglove_bridge's
  spelling: the fully qualified node name, a dot, the parameter's name, which may have dots
  of its own); ROS values (rcl_interfaces/ParameterValue, by its type code) to native
  values with the type hint the protocol needs (a float 1.0 must not become an integer),
  and back, converted to the parameter's current ROS type where that loses nothing.
- Client publishing: which encodings a client may publish in (`cdr` passed through,
  `json` encoded to CDR from the type's ros2msg schema), the QoS that matches the
  topic's endpoints.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
import functools
import json
from typing import Any

from kapvik_foxglove_bridge.channels import differences, is_hidden
from kapvik_recording import mcap_schema

REQUEST_SUFFIX = '_Request'
RESPONSE_SUFFIX = '_Response'
SERVICE_SEPARATOR = '---'
PARAMETER_SEPARATOR = '.'
CLIENT_ENCODINGS = ('cdr', 'json')   # advertised in this order, as foxglove_bridge does

# rcl_interfaces/msg/ParameterType, and the ParameterValue field of each type
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY = 0, 1, 2, 3, 4, 5
BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 6, 7, 8, 9
VALUE_FIELDS = {BOOL: 'bool_value', INTEGER: 'integer_value', DOUBLE: 'double_value',
                STRING: 'string_value', BYTE_ARRAY: 'byte_array_value',
                BOOL_ARRAY: 'bool_array_value', INTEGER_ARRAY: 'integer_array_value',
                DOUBLE_ARRAY: 'double_array_value', STRING_ARRAY: 'string_array_value'}
# the protocol's type hints (foxglove.ParameterType), only where the value alone is ambiguous
FLOAT64, FLOAT64_ARRAY, BYTES = 'float64', 'float64_array', 'byte_array'
HINTS = {DOUBLE: FLOAT64, DOUBLE_ARRAY: FLOAT64_ARRAY, BYTE_ARRAY: BYTES}


class CommandError(ValueError):
    """A client's request that cannot be turned into a ROS one (the reason is its text)."""


# -- services --------------------------------------------------------------------------------

def split_service_definition(text: str) -> tuple[str, str]:
    """The request and response halves of a .srv text (split at its `---` line)."""
    halves: list[list[str]] = [[]]
    for line in text.splitlines():
        if line.strip() == SERVICE_SEPARATOR:
            halves.append([])
        else:
            halves[-1].append(line)
    if len(halves) != 2:
        raise mcap_schema.SchemaError(f'a service definition has one {SERVICE_SEPARATOR} line, '
                                      f'this one {len(halves) - 1}')
    request, response = ('\n'.join(lines).strip() for lines in halves)
    return (request + '\n' if request else ''), (response + '\n' if response else '')


def service_schemas(type_name: str, read: Callable[[str], str] | None = None
                    ) -> tuple[str, str]:
    """The complete ros2msg schemas (dependencies included, as channels have them) of a
    service type's request and response. read: the .srv text of a type name (default: the
    installed file)."""
    package, kind, name = mcap_schema.split_type_name(type_name)
    if kind != 'srv':
        raise mcap_schema.SchemaError(f'not a service type: {type_name}')
    text = (read or _installed_service_text)(type_name)
    request, response = split_service_definition(text)
    own = {f'{package}/srv/{name}{REQUEST_SUFFIX}': request,
           f'{package}/srv/{name}{RESPONSE_SUFFIX}': response}
    request_type, response_type = own
    return (mcap_schema.message_definition(request_type, extra_definitions=own),
            mcap_schema.message_definition(response_type, extra_definitions=own))


def _installed_service_text(type_name: str) -> str:
    package, _, name = mcap_schema.split_type_name(type_name)
    for prefix in mcap_schema.ament_prefixes():
        path = prefix / 'share' / package / 'srv' / f'{name}.srv'
        if path.is_file():
            return path.read_text(encoding='utf-8')
    raise mcap_schema.SchemaError(f'no .srv definition of {type_name} (is its package '
                                  'installed and AMENT_PREFIX_PATH set?)')


@functools.lru_cache(maxsize=256)
def cached_service_schemas(type_name: str) -> tuple[str, str]:
    return service_schemas(type_name)


@dataclass(frozen=True)
class ServiceSpec:
    """One service of the graph as a client sees it."""

    name: str                 # /planner/move_to_configuration
    type_name: str            # pkg/srv/Type
    request_schema: str       # ros2msg, dependencies included
    response_schema: str

    @property
    def request_type(self) -> str:
        return self.type_name + REQUEST_SUFFIX

    @property
    def response_type(self) -> str:
        return self.type_name + RESPONSE_SUFFIX


@dataclass(frozen=True)
class ServiceChanges:
    added: tuple[ServiceSpec, ...]
    removed: tuple[ServiceSpec, ...]


@dataclass
class ServiceTable:
    """The advertised services, kept in step with the graph by update(): every visible
    service (hidden ones, such as an action's `_action/...`, are left out) whose type has
    one definition."""

    schemas_of: Callable[[str], tuple[str, str]] = cached_service_schemas
    services: dict[str, ServiceSpec] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)   # service: why not advertised
    refused: set[str] = field(default_factory=set)          # skipped once: not tried again

    def update(self, graph: Iterable[tuple[str, Sequence[str]]]) -> ServiceChanges:
        """graph: (service name, types) as rclpy's get_service_names_and_types gives them."""
        desired: dict[str, ServiceSpec] = {}
        for name, types in graph:
            if is_hidden(name) or name in self.refused:
                continue
            known = self.services.get(name)
            if known is not None and (known.type_name,) == tuple(types):
                desired[name] = known
                continue
            spec = self._spec(name, types)
            if spec is not None:
                desired[name] = spec
        added, removed = differences(self.services, desired)
        self.services = desired
        return ServiceChanges(added=added, removed=removed)

    def _spec(self, name: str, types: Sequence[str]) -> ServiceSpec | None:
        if len(types) != 1:
            self._skip(name, f'it has several types: {", ".join(types)}')
            return None
        try:
            request, response = self.schemas_of(types[0])
        except mcap_schema.SchemaError as error:
            self._skip(name, str(error))
            return None
        return ServiceSpec(name=name, type_name=mcap_schema.full_type_name(types[0]),
                           request_schema=request, response_schema=response)

    def _skip(self, name: str, reason: str) -> None:
        self.skipped[name] = reason
        self.refused.add(name)


# -- parameters ------------------------------------------------------------------------------

def parameter_name(node: str, name: str) -> str:
    """A client's name of a node's parameter: `/node.name` (node fully qualified)."""
    return f'{node}{PARAMETER_SEPARATOR}{name}'


def split_parameter_name(full_name: str) -> tuple[str, str]:
    """(fully qualified node, parameter) of `/node.name`; CommandError if it is not one."""
    node, separator, name = full_name.partition(PARAMETER_SEPARATOR)
    if not separator or not name or not node.startswith('/') or node.endswith('/'):
        raise CommandError(f'{full_name!r} is not a parameter name (/node_name.parameter)')
    return node, name


def names_by_node(full_names: Iterable[str]) -> dict[str, list[str]]:
    """The parameter names of each node, in the order given; CommandError for a bad one."""
    result: dict[str, list[str]] = {}
    for full_name in full_names:
        node, name = split_parameter_name(full_name)
        result.setdefault(node, []).append(name)
    return result


def fully_qualified(name: str, namespace: str) -> str:
    """A node's fully qualified name from get_node_names_and_namespaces's pair."""
    return f'{namespace.rstrip("/")}/{name}'


@dataclass(frozen=True)
class NativeValue:
    """A parameter value as a client sees it: a Python value (None: not set), and the type
    hint that keeps it what it is on the wire (FLOAT64, FLOAT64_ARRAY, BYTES or None)."""

    value: Any
    hint: str | None = None


def native_value(type_code: int, ros_value: Any) -> NativeValue:
    """A native value from an rcl_interfaces/ParameterValue (anything with its fields)."""
    if type_code == NOT_SET:
        return NativeValue(None)
    if type_code not in VALUE_FIELDS:
        raise CommandError(f'unknown parameter type {type_code}')
    value = getattr(ros_value, VALUE_FIELDS[type_code])
    if type_code == BYTE_ARRAY:
        value = b''.join(bytes(item) for item in value)
    elif type_code == DOUBLE:
        value = float(value)
    elif type_code == DOUBLE_ARRAY:
        value = [float(item) for item in value]
    elif type_code in (BOOL_ARRAY, INTEGER_ARRAY, STRING_ARRAY):
        value = list(value)
    return NativeValue(value, HINTS.get(type_code))


def ros_value(value: NativeValue, current_type: int = NOT_SET) -> tuple[int, Any]:
    """(type code, value of its ParameterValue field) for a client's value. An integer (or
    integer array) becomes a double where the hint or the parameter's current type says so,
    as foxglove_bridge reads the hint; anything else keeps the type its value has (the node
    refuses a change of type). CommandError for a value no parameter can hold."""
    item = value.value
    wants_double = value.hint in (FLOAT64, FLOAT64_ARRAY) or current_type in (DOUBLE,
                                                                              DOUBLE_ARRAY)
    if item is None:
        return NOT_SET, None
    if isinstance(item, bool):
        return BOOL, item
    if isinstance(item, int):
        return (DOUBLE, float(item)) if wants_double else (INTEGER, item)
    if isinstance(item, float):
        return DOUBLE, item
    if isinstance(item, str):
        return STRING, item
    if isinstance(item, (bytes, bytearray)):
        return BYTE_ARRAY, [bytes([byte]) for byte in item]
    if isinstance(item, (list, tuple)):
        return _ros_array(list(item), wants_double, current_type)
    raise CommandError(f'a parameter cannot hold {type(item).__name__} values ({item!r})')


ARRAY_TYPES = (BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY)


def _ros_array(items: list[Any], wants_double: bool, current_type: int) -> tuple[int, Any]:
    if not items:   # an empty array says nothing of its type: the parameter's, if an array
        return (current_type if current_type in ARRAY_TYPES else STRING_ARRAY), []
    if all(isinstance(item, bool) for item in items):
        return BOOL_ARRAY, items
    if all(isinstance(item, int) and not isinstance(item, bool) for item in items):
        return (DOUBLE_ARRAY, [float(item) for item in items]) if wants_double \
            else (INTEGER_ARRAY, items)
    if all(isinstance(item, (int, float)) and not isinstance(item, bool) for item in items):
        return DOUBLE_ARRAY, [float(item) for item in items]
    if all(isinstance(item, str) for item in items):
        return STRING_ARRAY, items
    raise CommandError(f'a parameter array holds one type of bool, int, float or str, not '
                       f'{items!r}')


@dataclass
class ParameterSubscriptions:
    """The parameter names clients watch; /parameter_events is read only while there are
    any: subscribe says when the first came, unsubscribe when the last one left."""

    names: set[str] = field(default_factory=set)

    def subscribe(self, names: Iterable[str]) -> bool:
        first = not self.names
        self.names.update(names)
        return first and bool(self.names)

    def unsubscribe(self, names: Iterable[str]) -> bool:
        if not self.names:
            return False
        self.names.difference_update(names)
        return not self.names

    def updates(self, node: str, parameters: Iterable[tuple[str, int, Any]]
                ) -> list[tuple[str, NativeValue]]:
        """The watched ones of a node's new or changed parameters (name, type code, value)."""
        result = []
        for name, type_code, value in parameters:
            full_name = parameter_name(node, name)
            if full_name in self.names:
                result.append((full_name, native_value(type_code, value)))
        return result


# -- client publishing -----------------------------------------------------------------------

@dataclass(frozen=True)
class Publication:
    """A client's channel, checked: the ROS topic and type it publishes to, and how its
    messages become CDR."""

    topic: str
    type_name: str           # pkg/msg/Type
    encoding: str            # 'cdr' or 'json'


def publication(topic: str, encoding: str, schema_name: str) -> Publication:
    """Check a client's advertisement; CommandError says why it cannot be published."""
    if encoding not in CLIENT_ENCODINGS:
        raise CommandError(f'{topic}: encoding {encoding!r} is not one of '
                           f'{", ".join(CLIENT_ENCODINGS)}')
    if not topic.startswith('/') or is_hidden(topic):
        raise CommandError(f'{topic!r}: a client publishes to a visible absolute topic')
    try:
        type_name = mcap_schema.full_type_name(schema_name)
    except mcap_schema.SchemaError as error:
        raise CommandError(f'{topic}: {error}') from None
    if mcap_schema.split_type_name(type_name)[1] != 'msg':
        raise CommandError(f'{topic}: {schema_name} is not a message type')
    return Publication(topic=topic, type_name=type_name, encoding=encoding)


@functools.lru_cache(maxsize=64)
def json_encoder(type_name: str) -> Callable[[Any], bytes]:
    """JSON object -> CDR of a message type, from its ros2msg schema (mcap_ros2's dynamic
    serializer: fields left out take their defaults, numbers are converted to the field's
    type; the serializer behind mcap_ros2's Writer)."""
    from mcap_ros2._dynamic import serialize_dynamic

    try:
        encoders = serialize_dynamic(type_name, mcap_schema.cached_message_definition(
            type_name))
    except mcap_schema.SchemaError as error:
        raise CommandError(str(error)) from None
    encode = encoders[type_name]
    return lambda message: bytes(encode(message))


def cdr_message(publication: Publication, data: bytes) -> bytes:
    """The CDR bytes to publish for one client message; CommandError if it is malformed."""
    if publication.encoding == 'cdr':
        return data
    try:
        message = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CommandError(f'{publication.topic}: not a JSON message: {error}') from None
    if not isinstance(message, dict):
        raise CommandError(f'{publication.topic}: a JSON message is an object, not {message!r}')
    try:
        return json_encoder(publication.type_name)(message)
    except (ValueError, TypeError, KeyError, OverflowError) as error:
        raise CommandError(f'{publication.topic}: not a {publication.type_name}: '
                           f'{error}') from None


@dataclass(frozen=True)
class PublisherQos:
    """reliable, transient_local and depth of a client channel's publisher."""

    reliable: bool
    transient_local: bool
    depth: int


DEFAULT_DEPTH = 10


def publisher_qos(publishers: Sequence[tuple[bool, bool]],
                  subscribers: Sequence[tuple[bool, bool]]) -> PublisherQos:
    """The QoS of a client's publisher, from the (reliable, transient local) of the topic's
    other endpoints: as its other publishers offer (foxglove_bridge copies one of theirs),
    else what every subscriber accepts (a latched subscriber takes only a transient local
    publisher, which serves volatile ones too; reliable serves best effort ones)."""
    if publishers:
        latched = all(transient for _, transient in publishers)
        return PublisherQos(reliable=all(reliable for reliable, _ in publishers),
                            transient_local=latched, depth=1 if latched else DEFAULT_DEPTH)
    latched = any(transient for _, transient in subscribers)
    return PublisherQos(reliable=True, transient_local=latched,
                        depth=1 if latched else DEFAULT_DEPTH)

