"""Timing of a realtime control loop from what an observer received (pure numpy).

`kapvik sim --mode realtime` and `make bench` judge the loop by these figures: the control
period (intervals between the stamps of successive commands: a command carries the stamp
of the plant state it answers, the plant's tick on the wall clock, so the figure does not
depend on when the observer happened to run), the reading -> command latency (receipt of
a command minus receipt of the reading of the same stamp, the observer's view) and the
longest wait between two commands' receipts, the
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
    period_max_at_s: float         # where the longest gap ends: s after the first command
    latency_p50_ms: float          # reading received -> command of its stamp received
    # (periods: from the commands' stamps, the plant ticks they answer)
    latency_p99_ms: float
    latency_max_ms: float
    # the longest wait between two commands' receipts: a command held up on its way shows
    # here (and may trip the plant's watchdog) while its stamp keeps the period
    receipt_gap_max_ms: float
    periods_without_command: int   # whole periods missing in the gaps between commands
    watchdog_brakes: int           # times the plant braked after its first release
    # the plant's own ticks (its state stamps): a long gap here is the plant's timer held
    # up; a long gap between commands only is the encoder, the controller or the link
    plant_period_max_ms: float
    unanswered_states: int         # plant states (after the first command) with no command

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def loop_timing(command_receipts: Sequence[tuple[int, int]],
                reading_receipts: Mapping[int, int], braking: Sequence[bool],
                period_ns: int, state_stamps: Sequence[int] = ()) -> LoopTiming:
    """command_receipts: (stamp ns, received ns) per command, in arrival order;
    reading_receipts: received ns by stamp ns; braking: the plant's braking flag per
    status message, in order; period_ns: the nominal control period; state_stamps: the
    plant's state stamps (ns) seen."""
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
    received = np.sort(np.array([receipt for _, receipt in command_receipts], dtype=np.int64))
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
    states = np.unique(np.array(state_stamps, dtype=np.int64))
    states = states[(states >= stamps[0]) & (states <= stamps[-1])]
    plant_gaps = np.diff(states) / MILLISECONDS if states.size > 1 else np.array([np.nan])
    unanswered = int(np.count_nonzero(~np.isin(states, stamps)))
    return LoopTiming(
        commands=len(command_receipts),
        period_p50_ms=float(np.percentile(periods, 50)),
        period_p99_ms=float(np.percentile(periods, 99)),
        period_max_ms=float(np.max(periods)),
        period_max_at_s=float(stamps[int(np.argmax(periods)) + 1] - stamps[0]) / 1e9,
        latency_p50_ms=float(np.percentile(latencies, 50)),
        latency_p99_ms=float(np.percentile(latencies, 99)),
        latency_max_ms=float(np.max(latencies)),
        receipt_gap_max_ms=float(np.max(np.diff(received))) / MILLISECONDS,
        periods_without_command=missing, watchdog_brakes=brakes,
        plant_period_max_ms=float(np.max(plant_gaps)), unanswered_states=unanswered)
