"""Timing of a realtime control loop from what an observer received (pure numpy).

`kapvik sim --mode realtime` and `make bench` judge the loop by these figures: the control
period (intervals between the stamps of successive commands: a command carries the stamp
of the plant state it answers, the plant's tick on the wall clock, so the figure does not
depend on when the observer happened to run), the reading -> command latency (receipt of
a command minus receipt of the reading of the same stamp, the observer's view), the
control periods without a command (the whole periods missing in those gaps), and the
watchdog brakes of the plant.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

MILLISECONDS = 1e6   # ns per ms


@dataclass(frozen=True)
class LoopTiming:
    commands: int
    period_p50_ms: float
    period_p99_ms: float
    period_max_ms: float
    latency_p50_ms: float          # reading received -> command of its stamp received
    # (periods: from the commands' stamps, the plant ticks they answer)
    latency_p99_ms: float
    periods_without_command: int   # whole periods missing in the gaps between commands
    watchdog_brakes: int           # times the plant braked after its first release

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def loop_timing(command_receipts: Sequence[tuple[int, int]],
                reading_receipts: Mapping[int, int], braking: Sequence[bool],
                period_ns: int) -> LoopTiming:
    """command_receipts: (stamp ns, received ns) per command, in arrival order;
    reading_receipts: received ns by stamp ns; braking: the plant's braking flag per
    status message, in order; period_ns: the nominal control period."""
    if len(command_receipts) < 2:
        raise ValueError('fewer than two commands: no control period to measure')
    stamps = np.unique(np.array([stamp for stamp, _ in command_receipts], dtype=np.int64))
    if stamps.size < 2:
        raise ValueError('fewer than two command stamps: no control period to measure')
    periods = np.diff(stamps) / MILLISECONDS
    latencies = np.array([receipt - reading_receipts[stamp]
                          for stamp, receipt in command_receipts
                          if stamp in reading_receipts], dtype=float) / MILLISECONDS
    if latencies.size == 0:
        latencies = np.array([np.nan])
    period_ms = period_ns / MILLISECONDS
    missing = int(np.sum(np.maximum(np.round(periods / period_ms) - 1, 0)))
    released = False
    brakes = 0
    for flag in braking:
        if not flag:
            released = True
        elif released:
            brakes += 1
            released = False
    return LoopTiming(
        commands=len(command_receipts),
        period_p50_ms=float(np.percentile(periods, 50)),
        period_p99_ms=float(np.percentile(periods, 99)),
        period_max_ms=float(np.max(periods)),
        latency_p50_ms=float(np.percentile(latencies, 50)),
        latency_p99_ms=float(np.percentile(latencies, 99)),
        periods_without_command=missing, watchdog_brakes=brakes)
