"""builtin_interfaces Time and Duration <-> integer nanoseconds, for every node and the runner.

Integer nanoseconds compare exactly (the lockstep ring matches commands to readings by
stamp), where floating-point seconds would not.
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time

from kapvik_common.cdr import NANOSECONDS

__all__ = ['NANOSECONDS', 'nanoseconds', 'time_msg']


def nanoseconds(stamp: Any) -> int:
    """A builtin_interfaces Time or Duration (anything with sec, nanosec) in nanoseconds."""
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def time_msg(nanoseconds_: int) -> Time:
    """A builtin_interfaces/Time of this many nanoseconds."""
    sec, nanosec = divmod(nanoseconds_, NANOSECONDS)
    return Time(sec=sec, nanosec=nanosec)
