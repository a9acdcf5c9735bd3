"""Shared fixtures: the robot description and an isolated ROS 2 context per test."""

from __future__ import annotations

import os
import pathlib
import sys
from collections.abc import Iterator

import pytest

# Isolation: discovery stays on this host, and this pytest process gets a domain of its
# own so that parallel runs (two checkouts, CI next to a developer) never cross-talk.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if 'KAPVIK_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['KAPVIK_TEST_DOMAIN_ID']
else:
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from kapvik_description import RobotDescription, load_description  # noqa: E402


@pytest.fixture(scope='session')
def robot() -> RobotDescription:
    return load_description()


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A private rclpy Context, initialised for one test and shut down after it."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
