"""The layering of the packages and their package.xml, read from the sources (nothing of
theirs is imported here):

- the pure cores reach nothing of the node runtime (kapvik_common), the recording, the
  bringup, rclpy or any message package, not even through the modules they import;
- kapvik_common is the bottom of our graph; kapvik_description imports rclpy only in its node;
- every package.xml declares what its modules import (lazy imports inside functions and
  module paths written out for importlib count too), and nothing they do not.

And the guard of conftest: the tests of the pure modules run without an rclpy Context.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import os
import pathlib
import re
import sys
import xml.etree.ElementTree as ElementTree

import pytest

from ros_helpers import PURE_TEST_MODULES, RosContextInPureTest, ros_contexts_forbidden

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / 'src'
TESTS = ROOT / 'tests'

PURE_CORES = (
    'kapvik_dynamics.kinematics', 'kapvik_dynamics.dynamics', 'kapvik_dynamics.pinocchio_model',
    'kapvik_dynamics.plant', 'kapvik_encoder_sim.encoder_model', 'kapvik_planner.lspb',
    'kapvik_planner.trajectory', 'kapvik_planner.planning', 'kapvik_controller.control_law',
    'kapvik_controller.estimator', 'kapvik_controller.reference', 'kapvik_description.model',
    'kapvik_description.arrays', 'kapvik_description.mass_model', 'kapvik_description.urdf',
    'kapvik_dynamics.power', 'kapvik_dynamics.mismatch', 'kapvik_planner.clearance',
    'kapvik_planner.stopping', 'kapvik_description.generated', 'kapvik_description.moveit_config',
    'kapvik_planner.path_planning', 'kapvik_planner.goals', 'kapvik_planner.workspace',
    'kapvik_description.attitude', 'kapvik_planner.time_optimal', 'kapvik_planner.timing',
    'kapvik_planner.missions',
    'kapvik_planner.mission_sequencer', 'kapvik_planner.motion_monitor', 'kapvik_planner.motions',
)
# What a pure core must not reach: the node runtime and everything above it, and ROS.
NOT_FOR_PURE_CORES = frozenset({'kapvik_common', 'kapvik_recording', 'kapvik_bringup', 'rclpy'})
MESSAGE_PACKAGE = re.compile(r'.+_(msgs|srvs|interfaces)$')   # builtin_interfaces too

# Python libraries by import name -> their rosdep key, as package.xml names them.
PYTHON_DEPENDENCY_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'pinocchio': 'pinocchio',
    'matplotlib': 'python3-matplotlib',
    'mpl_toolkits': 'python3-matplotlib',     # matplotlib's 3D axes
    'imageio': 'python3-imageio',
    'PIL': 'python3-pil',                     # Pillow (animate's GIF palette)
    'dask': 'python3-dask',
    'distributed': 'python3-distributed',     # dask's scheduler and workers
    'foxglove': 'python3-foxglove-sdk-pip',   # foxglove-sdk: PyPI only, a pip rosdep key
    'toppra': 'python3-toppra-pip',           # PyPI only, a pip rosdep key
    'mcap': 'python3-mcap',
    'mcap_ros2': 'python3-mcap-ros2-support',
    'ompl': 'python3-ompl-pip',               # OMPL's Python wheel: PyPI only, a pip key
}
RUNTIME_DEPENDENCY_TAGS = ('depend', 'exec_depend')
DOTTED_MODULE = re.compile(r'[A-Za-z_]\w*(\.[A-Za-z_]\w*)+')


@dataclasses.dataclass(frozen=True)
class Package:
    name: str
    path: pathlib.Path
    build_type: str
    runtime_dependencies: frozenset[str]   # <depend> and <exec_depend>

    def modules(self) -> dict[str, pathlib.Path]:
        """Dotted module name -> source file (a package's __init__.py under its own name)."""
        top = self.path / self.name
        found = {}
        for path in sorted(top.rglob('*.py')) if top.is_dir() else ():
            parts = path.relative_to(self.path).with_suffix('').parts
            found['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
        return found


def read_package(manifest: pathlib.Path) -> Package:
    root = ElementTree.parse(manifest).getroot()
    build_type = root.findtext('export/build_type', default='').strip()
    dependencies = frozenset(element.text.strip() for tag in RUNTIME_DEPENDENCY_TAGS
                             for element in root.iter(tag) if element.text)
    return Package(root.findtext('name', default='').strip(), manifest.parent, build_type,
                   dependencies)


@functools.cache
def packages() -> dict[str, Package]:
    found = [read_package(manifest) for manifest in sorted(SRC.glob('*/package.xml'))]
    return {package.name: package for package in found}


@functools.cache
def python_packages() -> tuple[Package, ...]:
    return tuple(package for package in packages().values()
                 if package.build_type == 'ament_python')


@functools.cache
def all_modules() -> dict[str, pathlib.Path]:
    return {name: path for package in python_packages()
            for name, path in package.modules().items()}


@functools.cache
def ros_packages() -> frozenset[str]:
    """Ours, and every package in the ament index of the prefixes (read, not imported)."""
    prefixes = [sys.prefix] + os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    indexed = {entry.name for prefix in prefixes if prefix
               for index in [pathlib.Path(prefix, 'share/ament_index/resource_index/packages')]
               if index.is_dir() for entry in index.iterdir()}
    return frozenset(indexed | set(packages()))


@functools.cache
def syntax_nodes(path: pathlib.Path) -> tuple[ast.AST, ...]:
    """Every node of a file's syntax tree, parsed once for all the scans of the session."""
    return tuple(ast.walk(ast.parse(path.read_text(), filename=str(path))))


@dataclasses.dataclass(frozen=True)
class ModuleImports:
    imports: frozenset[str]        # dotted names of every import statement, anywhere
    module_strings: frozenset[str]   # string constants that look like dotted module paths


@functools.cache
def scan(path: pathlib.Path, module: str) -> ModuleImports:
    is_package = path.name == '__init__.py'
    imports: set[str] = set()
    strings: set[str] = set()
    for node in syntax_nodes(path):
        if isinstance(node, ast.Import):
            imports.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                # relative to the module's package (a package is its own first level)
                anchor = module.split('.')
                anchor = anchor[:len(anchor) - node.level + (1 if is_package else 0)]
                base = '.'.join(anchor + ([base] if base else []))
            imports.add(base)
            # `from package import name` may import the submodule package.name
            imports.update(f'{base}.{alias.name}' for alias in node.names
                           if f'{base}.{alias.name}' in all_modules())
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and DOTTED_MODULE.fullmatch(node.value):
            strings.add(node.value)
    return ModuleImports(frozenset(imports), frozenset(strings))


def imports_of(module: str) -> frozenset[str]:
    return scan(all_modules()[module], module).imports


def top(name: str) -> str:
    return name.split('.')[0]


def executed_with(module: str) -> list[str]:
    """Importing module runs its parent packages' __init__ first."""
    parts = module.split('.')
    return ['.'.join(parts[:index]) for index in range(1, len(parts) + 1)
            if '.'.join(parts[:index]) in all_modules()]


def reached_from(module: str) -> dict[str, list[str]]:
    """Every import reached when module is imported -> the chain of our modules to it."""
    chains: dict[str, list[str]] = {}
    stack = [(name, [name]) for name in executed_with(module)]
    seen: set[str] = set()
    while stack:
        current, chain = stack.pop()
        if current in seen:
            continue
        seen.add(current)
        for imported in imports_of(current):
            chains.setdefault(imported, chain)
            for ours in executed_with(imported):
                stack.append((ours, chain + [ours]))
    return chains


def is_message_package(name: str) -> bool:
    return MESSAGE_PACKAGE.fullmatch(name) is not None


# -- the layering -----------------------------------------------------------------------------

def test_every_pure_core_and_every_package_is_found():
    assert {'kapvik_common', 'kapvik_description', 'kapvik_dynamics', 'kapvik_planner',
            'kapvik_controller', 'kapvik_encoder_sim', 'kapvik_recording',
            'kapvik_bringup'} <= {package.name for package in python_packages()}
    missing = [module for module in PURE_CORES if module not in all_modules()]
    assert not missing, f'pure cores without a source file: {missing}'


@pytest.mark.parametrize('module', PURE_CORES)
def test_a_pure_core_reaches_no_node_runtime_and_no_ros(module):
    offending = {name: chain for name, chain in reached_from(module).items()
                 if top(name) in NOT_FOR_PURE_CORES or is_message_package(top(name))}
    assert not offending, '\n'.join(f'{module} reaches {name} through {" -> ".join(chain)}'
                                    for name, chain in sorted(offending.items()))


def test_kapvik_description_imports_rclpy_only_in_its_node():
    package = packages()['kapvik_description']
    importing = sorted(module for module in package.modules()
                       if any(top(name) == 'rclpy' for name in imports_of(module)))
    assert importing == ['kapvik_description.description_node']


def test_kapvik_common_imports_nothing_of_ours():
    ours = set(packages()) - {'kapvik_common'}
    offending = sorted(f'{module} imports {name}'
                       for module in packages()['kapvik_common'].modules()
                       for name in imports_of(module) if top(name) in ours)
    assert not offending, offending


# -- package.xml ------------------------------------------------------------------------------

def dependency_keys(package: Package) -> tuple[dict[str, set[str]], list[str]]:
    """{rosdep key: the modules that need it} for what the package's modules import, and
    the imports with no key known."""
    needed: dict[str, set[str]] = {}
    unknown: list[str] = []
    for module, path in package.modules().items():
        found = scan(path, module)
        names = {top(name) for name in found.imports}
        # module paths for importlib (kapvik sim's table of nodes), if they name a ROS package
        names |= {top(name) for name in found.module_strings if top(name) in ros_packages()}
        for name in names - {package.name} - set(sys.stdlib_module_names):
            key = PYTHON_DEPENDENCY_KEYS.get(name, name if name in ros_packages() else None)
            if key is None:
                unknown.append(f'{module} imports {name}')
            else:
                needed.setdefault(key, set()).add(module)
    return needed, sorted(unknown)


@pytest.mark.parametrize('name', sorted(package.name for package in python_packages()))
def test_package_xml_declares_what_its_modules_import_and_nothing_else(name):
    package = packages()[name]
    needed, unknown = dependency_keys(package)
    assert not unknown, (f'no rosdep key known for {unknown}: add the library to '
                         'PYTHON_DEPENDENCY_KEYS')
    missing = {key: sorted(modules) for key, modules in needed.items()
               if key not in package.runtime_dependencies}
    assert not missing, f'{name}/package.xml lacks <exec_depend> for {missing}'
    unused = sorted(package.runtime_dependencies - set(needed))
    assert not unused, f'{name}/package.xml declares what none of its modules imports: {unused}'


def test_the_scan_sees_lazy_relative_and_importlib_imports(tmp_path):
    source = tmp_path / 'example.py'
    source.write_text('from . import sibling\n'
                      'from .. import cousin\n'
                      'def later():\n'
                      '    import numpy.linalg\n'
                      "NODES = {'plant': 'kapvik_dynamics.plant_node'}\n")
    found = scan(source, 'kapvik_x.sub.example')
    assert {'kapvik_x.sub', 'kapvik_x', 'numpy.linalg'} <= found.imports
    assert found.module_strings == {'kapvik_dynamics.plant_node'}


# -- the pure tests run without ROS -----------------------------------------------------------

def test_the_pure_test_modules_exist():
    missing = sorted(name for name in PURE_TEST_MODULES if not (TESTS / f'{name}.py').is_file())
    assert not missing, f'ros_helpers.PURE_TEST_MODULES names no file: {missing}'


def test_a_pure_test_may_create_no_ros_context():
    # this module is one of them: conftest has put its tests under the guard
    from rclpy.context import Context

    assert ros_contexts_forbidden()
    with pytest.raises(RosContextInPureTest, match='created an rclpy Context'):
        Context()


# -- kapvik_bringup: the commander is the one way in -----------------------------------------

COMMANDER = 'kapvik_bringup.commander'


def import_cycle(package: str) -> list[str]:
    """An import circle among the package's modules (lazy imports count), or []."""
    modules = set(packages()[package].modules())
    edges = {module: sorted(name for name in imports_of(module)
                            if name in modules and name != package and name != module)
             for module in modules}
    state: dict[str, str] = {}
    path: list[str] = []

    def visit(module: str) -> list[str]:
        state[module] = 'open'
        path.append(module)
        for imported in edges[module]:
            if state.get(imported) == 'open':
                return path[path.index(imported):] + [imported]
            if imported not in state:
                found = visit(imported)
                if found:
                    return found
        state[module] = 'done'
        path.pop()
        return []

    for module in sorted(modules):
        if module not in state:
            found = visit(module)
            if found:
                return found
    return []


def test_the_cycle_finder_finds_a_circle(monkeypatch):
    fake = {'kapvik_bringup.a': frozenset({'kapvik_bringup.b'}),
            'kapvik_bringup.b': frozenset({'kapvik_bringup.a'})}
    monkeypatch.setattr(Package, 'modules', lambda self: dict.fromkeys(fake, pathlib.Path()))
    monkeypatch.setitem(globals(), 'imports_of', fake.__getitem__)
    assert import_cycle('kapvik_bringup') in (
        ['kapvik_bringup.a', 'kapvik_bringup.b', 'kapvik_bringup.a'],
        ['kapvik_bringup.b', 'kapvik_bringup.a', 'kapvik_bringup.b'])


def test_kapvik_bringup_has_no_import_circle():
    cycle = import_cycle('kapvik_bringup')
    assert not cycle, ' -> '.join(cycle)


def private_names(path: pathlib.Path) -> set[str]:
    """The private names a module defines: module-level, in its classes, on self."""
    names: set[str] = set()
    for node in syntax_nodes(path):
        if isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
    return {name for name in names if name.startswith('_') and not name.startswith('__')}


def uses_of(path: pathlib.Path, names: set[str]) -> list[str]:
    """Where a file imports one of names from the commander, or reads it off an object
    other than self/cls."""
    found = []
    for node in syntax_nodes(path):
        if isinstance(node, ast.ImportFrom) and node.module == COMMANDER:
            found += [f'{path.name}:{node.lineno} imports {alias.name}'
                      for alias in node.names if alias.name in names]
        elif isinstance(node, ast.Attribute) and node.attr in names and not (
                isinstance(node.value, ast.Name) and node.value.id in ('self', 'cls')):
            found.append(f'{path.name}:{node.lineno} reads .{node.attr}')
    return found


def test_nothing_outside_the_commander_uses_its_private_names():
    commander_path = all_modules()[COMMANDER]
    names = private_names(commander_path) - {'_'}
    assert {'_task', '_paced'} <= names   # the scan sees what the module keeps private
    sources = [path for folder in ('src', 'tests', 'benchmarks', 'tools')
               for path in sorted((ROOT / folder).rglob('*.py'))
               if path != commander_path and 'build' not in path.parts]
    offending = [use for path in sources for use in uses_of(path, names)]
    # the names other modules define privately for themselves are theirs to use
    own = {name for path in sources for name in private_names(path)}
    offending = [use for use in offending if use.rsplit(' ', 1)[-1].lstrip('.') not in own]
    assert not offending, offending


def test_the_private_name_scan_sees_a_use(tmp_path):
    user = tmp_path / 'user.py'
    user.write_text('from kapvik_bringup.commander import _GoalKind\n'
                    'def peek(arm):\n    return arm._task, self._task\n')
    assert uses_of(user, {'_task', '_GoalKind'}) == [
        'user.py:1 imports _GoalKind', 'user.py:3 reads ._task']
