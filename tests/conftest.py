"""Shared fixtures: the robot description and an isolated ROS 2 context per test; the run's
own ROS domain (one per pytest-xdist worker); no ROS context in the tests of the pure cores;
the order and the groups of a parallel run."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import gc
import json
import os
import pathlib
import sys
import tempfile

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from kapvik_bringup.domain_lock import claim_domain  # noqa: E402
from kapvik_bringup.graph import isolate_ros_environment  # noqa: E402
from kapvik_common.executors import end_nodes  # noqa: E402
from kapvik_description import RobotDescription, load_description  # noqa: E402
from ros_helpers import (  # noqa: E402
    PURE_TEST_MODULES,
    executors_of,
    install_context_guard,
    no_ros_context,
)

# Held until the session ends: domain_coordinator (what ament's isolated test runner uses)
# reserves a domain host-wide by keeping the local port 32768 + id bound; claim_domain
# passes over the domains a launched graph holds.
_domain_reservation = contextlib.ExitStack()


def claim_test_domain_id() -> str:
    """KAPVIK_TEST_DOMAIN_ID if set (plus the xdist worker's number: gw0 keeps it, gw1 the
    next...), else a domain no other run and no launched graph on this host holds."""
    forced = os.environ.get('KAPVIK_TEST_DOMAIN_ID')
    if forced:
        worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
        return str(int(forced) + int(worker.removeprefix('gw')))
    return str(_domain_reservation.enter_context(claim_domain()))


# Isolation: discovery stays on this host, and this pytest process holds a domain of its own,
# so that parallel runs never cross-talk. Each pytest-xdist worker is a pytest process of its
# own and imports this file: one domain per worker. The nodes it spawns as processes inherit
# it.
# As `kapvik sim` does: the host only, its Fast DDS profile, the venv's ament prefix.
isolate_ros_environment()
os.environ['ROS_DOMAIN_ID'] = claim_test_domain_id()
install_context_guard()


def pytest_unconfigure(config: pytest.Config) -> None:
    _domain_reservation.close()
    path = os.environ.get(GROUPS_FILE)
    if path and not hasattr(config, 'workerinput'):
        pathlib.Path(path).unlink(missing_ok=True)


def is_pure(item_or_module: pytest.Item | pytest.Collector) -> bool:
    return item_or_module.path.stem in PURE_TEST_MODULES


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> object:
    """Importing a pure test module creates no rclpy Context either."""
    if not (isinstance(collector, pytest.Module) and is_pure(collector)):
        return (yield)
    with no_ros_context(f'importing {collector.path.name}'):
        return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> object:
    """A test of a pure module, with its fixtures (autouse ones too), creates no rclpy
    Context, unless it is a node test that asks for ros_context."""
    if not is_pure(item) or 'ros_context' in getattr(item, 'fixturenames', ()):
        return (yield)
    with no_ros_context(item.nodeid):
        return (yield)


# -- a parallel run (make test: pytest-xdist, --dist loadgroup) -----------------------------

# The longest tests and groups, longest first (wall s on the 2-core machine, `--durations`):
# they start first, so that the run does not end waiting for one of them. Node id prefixes.
LONGEST_FIRST = (
    'test_colcon.py',                                          # colcon build, then 9 nodes
    'test_graph_integration.py',                               # the report scenarios
    'test_multi_host.py',
    'test_goals_graph.py::test_after_a_watchdog',              # realtime, two motions
    'test_goals_graph.py::test_the_sample_legs',               # three site fetches
    'test_sim_slope.py',                                       # two sorties on a slope
    'test_sortie.py::test_the_sortie_tracks',                  # three 505 s sorties, cores
    'test_goals_graph.py::test_realtime',
    'test_goals_graph.py::test_from_initial_positions',
    'test_sweep.py',
    'test_faults.py',
    'test_control_law.py::test_closed_loop',
    'test_sortie.py',
    'test_realtime.py',
    'test_mission.py',
    'test_path_planning.py',
    'test_plot.py',
    'test_commander.py',
    'test_trajectory_controller.py',
)
# Which worker runs what. pytest-xdist's own loadgroup marks a group with an `@group` suffix
# it writes into item._nodeid, which this pytest no longer takes for the node id: its
# groups never form. Here the workers write each grouped test's group into a file of the
# run (its path in this variable, set by the controller before it starts them), and the
# controller's scheduler (pytest_xdist_make_scheduler) makes one unit of work of a group.
GROUPS_FILE = 'KAPVIK_XDIST_GROUPS'


def _rank(item: pytest.Item) -> int:
    nodeid = item.nodeid.removeprefix('tests/')
    return next((rank for rank, prefix in enumerate(LONGEST_FIRST)
                 if nodeid.startswith(prefix)), len(LONGEST_FIRST))


def _shares_a_module_fixture(item: pytest.Item) -> bool:
    """The item uses a fixture of its own module that outlives a test (module, class or
    session scope: a graph run, a build), which another worker would compute again."""
    info = getattr(item, '_fixtureinfo', None)
    module = item.nodeid.split('::')[0]
    return info is not None and any(
        definition.scope != 'function' and definition.baseid == module
        for definitions in info.name2fixturedefs.values() for definition in definitions)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Longest first; the tests that share a fixture of their module in one group, so that
    one worker computes it once (the others never need it); the pure tests (those of
    PURE_TEST_MODULES without a ros_context) marked `pure` (make test-fast)."""
    items.sort(key=_rank)
    groups = {item.nodeid: item.path.stem for item in items if _shares_a_module_fixture(item)}
    for item in items:
        if is_pure(item) and 'ros_context' not in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.pure)
    if config.getoption('pure'):
        config.hook.pytest_deselected(
            items=[item for item in items if not item.get_closest_marker('pure')])
        items[:] = [item for item in items if item.get_closest_marker('pure')]
    path = os.environ.get(GROUPS_FILE)
    if path and hasattr(config, 'workerinput'):   # every worker writes the same groups
        written = pathlib.Path(f'{path}.{os.getpid()}')
        written.write_text(json.dumps(groups))
        written.replace(path)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption('--pure', action='store_true',
                     help='only the tests of the pure cores, without ROS (make test-fast)')


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line('markers', 'pure: a test of a pure core, without ROS')
    if not hasattr(config, 'workerinput') and config.getoption('numprocesses', None):
        os.environ[GROUPS_FILE] = str(pathlib.Path(tempfile.gettempdir())
                                      / f'kapvik-xdist-groups-{os.getpid()}.json')


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """-n auto: one worker more than the cores for the whole suite, whose realtime runs and
    node processes wait on wall time and leave a core idle meanwhile (on 2 cores: 4 min 27 s
    with three workers, 5 min 12 s with two, 4 min 29 s with four); one per core for the
    pure tests (--pure), bound by CPU alone."""
    cores = len(os.sched_getaffinity(0))
    return cores if config.getoption('pure') else cores + 1


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log: object) -> object:
    """--dist loadgroup: LoadScopeScheduling with one scope per group, else per test."""
    if config.getoption('dist') != 'loadgroup':
        return None
    from xdist.scheduler import LoadScopeScheduling

    groups: dict[str, str] = {}

    class GroupScheduling(LoadScopeScheduling):   # type: ignore[misc]
        def _split_scope(self, nodeid: str) -> str:
            if not groups:
                groups.update(json.loads(pathlib.Path(os.environ[GROUPS_FILE]).read_text())
                              or {'': ''})
            return groups.get(nodeid, nodeid)

    return GroupScheduling(config, log)


def pytest_ignore_collect(collection_path: pathlib.Path, config: pytest.Config) -> bool | None:
    """--pure: the other test modules are not even imported."""
    if config.getoption('pure') and collection_path.suffix == '.py' \
            and collection_path.name.startswith('test_') \
            and collection_path.stem not in PURE_TEST_MODULES:
        return True
    return None


@pytest.fixture(scope='session')
def robot() -> RobotDescription:
    return load_description()


def nodes_of(context: object) -> list[object]:
    """Every node still alive on context.

    Shutting a context down does not remove its nodes from the DDS graph: the participant
    lives until its last node is destroyed, and a node kept alive by a reference cycle (its
    callbacks) or by a failed test's traceback keeps answering discovery and serving its
    transient-local messages. The next test would then receive the previous test's latched
    trajectory or count its subscribers, so each test's nodes go with its context. (Its
    EventsExecutors must be shut down too: see ros_helpers.events_executor.)"""
    from rclpy.node import Node

    return [obj for obj in gc.get_objects() if isinstance(obj, Node) and obj.context is context]


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A private rclpy Context, initialised for one test; after it, its executors, its
    nodes and the context are ended (kapvik_common.executors.end_nodes)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        end_nodes(executors_of(context), nodes_of(context), context)
