"""builtin_interfaces Time and Duration <-> integer nanoseconds, for every node and the runner.

Integer nanoseconds compare exactly (the lockstep ring matches commands to readings by
stamp), where floating-point seconds would not.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time

from kapvik_common.cdr import NANOSECONDS

__all__ = ['NANOSECONDS', 'clock_reader', 'nanoseconds', 'time_msg']


def nanoseconds(stamp: Any) -> int:
    """A builtin_interfaces Time or Duration (anything with sec, nanosec) in nanoseconds."""
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def time_msg(nanoseconds_: int) -> Time:
    """A builtin_interfaces/Time of this many nanoseconds."""
    sec, nanosec = divmod(nanoseconds_, NANOSECONDS)
    return Time(sec=sec, nanosec=nanosec)


def clock_reader(clock: Any) -> Callable[[], int]:
    """A function reading an rclpy Clock's time in integer nanoseconds, for callbacks that
    run on every message: Clock.now() builds an rclpy Time around the same read, several
    times the cost of the read itself."""
    handle = clock.handle   # the clock's rcl clock; it lives as long as its node
    return lambda: int(handle.get_now().nanoseconds)
