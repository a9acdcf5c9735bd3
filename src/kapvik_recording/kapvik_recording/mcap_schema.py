"""ROS 2 type names and their complete `ros2msg` definitions, as rosbag2 stores them in MCAP.

Pure Python (no rclpy). A bag's schema for a type is the type's own .msg file, verbatim,
followed by every type it depends on, recursively, each after a two-line delimiter::

    ================================================================================
    MSG: std_msgs/Header

This module follows rosbag2_cpp's LocalMessageDefinitionSource (the code behind
`ros2 bag record`), so a bag written here carries byte-for-byte the schema rosbag2 writes:

- the .msg files come from the ament index: `<prefix>/share/<pkg>/msg/<Type>.msg` for each
  prefix of AMENT_PREFIX_PATH (this process's prefix when the variable is unset);
- a dependency is the type of any field line (`pkg/Type name`, `Type[] name`, `pkg/Type[<=3]
  name`); a type without a package is in the package of the file that names it; primitive
  types (and constants, which are always primitive) add nothing;
- each file's dependencies are visited in sorted order, depth first, each type once;
- the delimiter names the dependency as its field names it (`std_msgs/Header`, without the
  `msg/` that the top-level schema name has), exactly as rosbag2 does (its docs show
  `pkg/msg/Type`, its code and its own tests write `pkg/Type`; every reader accepts both);
- `wstring` counts as primitive (rosbag2's list forgets it and would look for a
  `pkg/wstring` message).

Types without an installed .msg (tf2_msgs has no wheel here) can be given as text:
`FALLBACK_DEFINITIONS` holds the ones this stack writes itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import functools
import importlib
import os
import pathlib
import re
import sys
from typing import Any, Literal

from kapvik_common.cdr import NANOSECONDS

SCHEMA_ENCODING = 'ros2msg'
DELIMITER = '=' * 80

# rosbag2's primitive field types, plus wstring (see the module docstring).
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

# Definitions of types that have no .msg file in this environment, verbatim from their
# packages (tf2_msgs/msg/TFMessage.msg of ROS 2 Jazzy).
FALLBACK_DEFINITIONS: Mapping[str, str] = {
    'tf2_msgs/msg/TFMessage': 'geometry_msgs/TransformStamped[] transforms\n',
}

# rosbag2's field-type pattern: at the start of a line, a type (optionally with an array
# suffix) followed by white space. Comment lines never match: '#' is not a type character.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')
_HEADER_TYPES = frozenset({'std_msgs/Header', 'std_msgs/msg/Header', 'Header'})


class SchemaError(LookupError):
    """A type name is malformed, or its definition (or one of its dependencies) is missing."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """('pkg', 'msg', 'Type') of 'pkg/msg/Type' or 'pkg/Type' (the `msg` is then implied)."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise SchemaError(f'not a ROS type name: {type_name!r} (expected pkg/msg/Type)')
    package, kind, name = match.groups()
    return package, kind or 'msg', name


def full_type_name(type_name: str) -> str:
    """The canonical 'pkg/msg/Type' form of a type name."""
    return '/'.join(split_type_name(type_name))


def ament_prefixes() -> tuple[pathlib.Path, ...]:
    """The install prefixes of the ament index: AMENT_PREFIX_PATH, else this interpreter's."""
    configured = os.environ.get('AMENT_PREFIX_PATH', '')
    prefixes = [pathlib.Path(item) for item in configured.split(os.pathsep) if item]
    return tuple(prefixes) if prefixes else (pathlib.Path(sys.prefix),)


def find_definition_file(type_name: str, prefixes: Sequence[pathlib.Path] | None = None
                         ) -> pathlib.Path | None:
    """The installed .msg file of a type, or None when no prefix has it."""
    package, kind, name = split_type_name(type_name)
    for prefix in ament_prefixes() if prefixes is None else prefixes:
        candidate = prefix / 'share' / package / kind / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


def field_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of one .msg text, sorted, as rosbag2 names them."""
    dependencies = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(dependencies)


def definition_text(type_name: str, prefixes: Sequence[pathlib.Path] | None = None,
                    extra_definitions: Mapping[str, str] | None = None) -> str:
    """The text of one type's own definition: its .msg file, or a known fallback."""
    canonical = full_type_name(type_name)
    for definitions in (extra_definitions or {}, FALLBACK_DEFINITIONS):
        for key, text in definitions.items():
            if full_type_name(key) == canonical:
                return text
    path = find_definition_file(type_name, prefixes)
    if path is None:
        searched = ', '.join(str(prefix) for prefix in (prefixes or ament_prefixes()))
        raise SchemaError(f'no .msg definition of {type_name} under {searched} '
                          '(is its package installed and AMENT_PREFIX_PATH set?)')
    return path.read_text(encoding='utf-8')


def message_definition(type_name: str, prefixes: Sequence[pathlib.Path] | None = None,
                       extra_definitions: Mapping[str, str] | None = None) -> str:
    """The complete `ros2msg` schema text of a type, dependencies included (rosbag2 layout)."""
    seen: set[str] = set()
    max_depth = 50   # rosbag2's recursion limit guards against cyclic definitions

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f'definition of {type_name} nests deeper than {max_depth} types')
        text = definition_text(name, prefixes, extra_definitions)
        package = split_type_name(name)[0]
        result = text
        for dependency in field_dependencies(text, package):
            if dependency in seen:
                continue
            seen.add(dependency)
            try:
                result += f'\n{DELIMITER}\nMSG: {dependency}\n' + append(dependency, depth - 1)
            except SchemaError as error:
                raise SchemaError(f'{type_name}: {error}') from None
        return result

    return append(type_name, max_depth)


@functools.lru_cache(maxsize=256)
def cached_message_definition(type_name: str) -> str:
    """message_definition() of the default ament prefixes, computed once per type."""
    return message_definition(type_name)


def first_field_type(text: str) -> str | None:
    """The type of the first field (not constant) of a .msg text, or None if it has none."""
    for line in text.splitlines():
        content = line.split('#', 1)[0].strip()
        if not content:
            continue
        parts = content.split()
        if len(parts) >= 2 and '=' not in content:
            return parts[0]
    return None


def starts_with_header(type_name: str) -> bool:
    """True when the type's first field is a std_msgs/Header (its stamp leads the CDR data)."""
    try:
        own_text = definition_text(type_name)
    except SchemaError:
        return False
    return first_field_type(own_text) in _HEADER_TYPES


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """The header stamp (ns) of a serialized message whose first field is a std_msgs/Header.

    Reads only 12 bytes: the 4-byte CDR encapsulation header (byte 1: 0 big endian, 1 little
    endian), then builtin_interfaces/Time, int32 sec and uint32 nanosec, at offset 0 of the
    body (both 4-byte aligned, so no padding). None when the data is too short, the
    encapsulation is not plain CDR, or the stamp is negative or not normalised.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    byteorder: Literal['little', 'big'] = 'little' if data[1] == 1 else 'big'
    sec = int.from_bytes(data[4:8], byteorder, signed=True)
    nanosec = int.from_bytes(data[8:12], byteorder, signed=False)
    if sec < 0 or nanosec >= NANOSECONDS:
        return None
    return sec * NANOSECONDS + nanosec


def import_message_class(type_name: str) -> Any:
    """The generated Python class of a message type (its package must be importable)."""
    package, kind, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f'{package}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise SchemaError(f'no Python message class for {type_name}: is the {package} '
                          'package installed in this environment?') from None
