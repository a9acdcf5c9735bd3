"""Shared fixtures: the robot description and an isolated ROS 2 context per test."""

from __future__ import annotations

import gc
import os
import pathlib
import sys
from collections.abc import Iterator

import pytest

os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
sys.path.insert(0, str(pathlib.Path(__file__).parent))

from kapvik_bringup.domain import claim_domain_id  # noqa: E402
from ros_helpers import shutdown_executors_of  # noqa: E402
from kapvik_description import RobotDescription, load_description  # noqa: E402
from kapvik_common.node_main import destroy_waitables  # noqa: E402

# Isolation: discovery stays on this host, and this pytest process claims a domain of its
# own (locked on this host, silent when probed) so that parallel runs never cross-talk.
# The nodes it spawns as processes inherit it.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ['ROS_DOMAIN_ID'] = os.environ.get('KAPVIK_TEST_DOMAIN_ID') or str(claim_domain_id())


@pytest.fixture(scope='session')
def robot() -> RobotDescription:
    return load_description()


def destroy_nodes_of(context: object) -> int:
    """Destroy every node still alive on context; returns how many there were.

    Shutting a context down does not remove its nodes from the DDS graph: the participant
    lives until its last node is destroyed, and a node kept alive by a reference cycle (its
    callbacks) or by a failed test's traceback keeps answering discovery and serving its
    transient-local messages. The next test would then receive the previous test's latched
    trajectory or count its subscribers, so each test's nodes go with its context. (Its
    EventsExecutors must be shut down too: see ros_helpers.events_executor.)"""
    from rclpy.node import Node

    nodes = [obj for obj in gc.get_objects()
             if isinstance(obj, Node) and obj.context is context]
    for node in nodes:
        destroy_waitables(node)
        node.destroy_node()              # a second destroy_node() is harmless
    return len(nodes)


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A private rclpy Context, initialised for one test; after it, its executors are shut
    down, its nodes destroyed and the context shut down."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        shutdown_executors_of(context)
        destroy_nodes_of(context)
        rclpy.try_shutdown(context=context)
