"""Helpers for in-process rclpy tests: spin an executor until something holds."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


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
