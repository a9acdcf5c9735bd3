"""Helpers for in-process rclpy tests: executors that end with their test, spinning until
something holds."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

# The EventsExecutors of each context (by id), shut down when the ros_context fixture ends.
_executors: dict[int, list[Any]] = {}


def events_executor(context: Any) -> Any:
    """An EventsExecutor on context, shut down with the test's context at the latest.

    Until an EventsExecutor is shut down (or collected), it keeps every node it ever
    spun alive underneath, even after remove_node() and destroy_node(): the node stays in
    the DDS graph and serves its latched messages to later tests."""
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor(context=context)
    _executors.setdefault(id(context), []).append(executor)
    return executor


def shutdown_executors_of(context: Any) -> None:
    for executor in _executors.pop(id(context), []):
        executor.shutdown()


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = 10.0,
               step: float = 0.01) -> bool:
    """Spin until condition() is true or timeout (wall seconds) passes; returns condition()."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return condition()
        executor.spin_once(timeout_sec=step)
    return True


def spin_until_future(executor: Any, future: Any, timeout: float = 10.0) -> Any:
    """Spin until the future is done; return its result or raise TimeoutError."""
    if not spin_until(executor, future.done, timeout):
        raise TimeoutError(f'future not done after {timeout} s')
    return future.result()
