"""Shared fixtures: the robot description and an isolated ROS 2 context per test; the run's
own ROS domain; no ROS context in the tests of the pure cores."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import gc
import os
import pathlib
import sys

import domain_coordinator
import pytest

os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
sys.path.insert(0, str(pathlib.Path(__file__).parent))

from kapvik_common.executors import end_nodes  # noqa: E402
from kapvik_description import RobotDescription, load_description  # noqa: E402
from ros_helpers import (  # noqa: E402
    PURE_TEST_MODULES,
    executors_of,
    install_context_guard,
    no_ros_context,
)

# Held until the session ends: domain_coordinator (what ament's isolated test runner uses)
# reserves a domain host-wide by keeping the local port 32768 + id bound.
_domain_reservation = contextlib.ExitStack()


def claim_test_domain_id() -> str:
    """KAPVIK_TEST_DOMAIN_ID if set, else a domain no other run on this host holds."""
    forced = os.environ.get('KAPVIK_TEST_DOMAIN_ID')
    if forced:
        return forced
    return str(_domain_reservation.enter_context(domain_coordinator.domain_id()))


# Isolation: discovery stays on this host, and this pytest process holds a domain of its own,
# so that parallel runs never cross-talk. The nodes it spawns as processes inherit it.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ['ROS_DOMAIN_ID'] = claim_test_domain_id()
install_context_guard()


def pytest_unconfigure(config: pytest.Config) -> None:
    _domain_reservation.close()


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
