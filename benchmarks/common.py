"""Timing helpers shared by the benchmark modules.

Each benchmark module exposes `run() -> list[Row]`. A row is one measured quantity with,
where there is one, the baseline measured in the same run on the same machine, so the
ratio is meaningful on a shared, noisy machine even when the absolute numbers are not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import time


@dataclass(frozen=True)
class Row:
    name: str                          # what was measured
    value: float                       # ours
    unit: str                          # 'us/call', 'x real time', ...
    baseline_name: str | None = None   # e.g. 'pinocchio rnea'
    baseline_value: float | None = None
    target: str | None = None          # e.g. '< 20 us'
    met: bool | None = None            # whether the target holds

    @property
    def ratio(self) -> float | None:
        """ours / baseline (for times: < 1 means we are faster)."""
        if self.baseline_value is None or self.baseline_value == 0.0:
            return None
        return self.value / self.baseline_value


def time_per_call(function: Callable[[], object], *, min_time: float = 0.2,
                  repeats: int = 5) -> float:
    """Best-of-repeats wall time per call in microseconds (the least disturbed estimate)."""
    function()  # warm up caches and lazy imports
    calls = 1
    while True:  # find a batch size that takes about min_time / repeats
        start = time.perf_counter()
        for _ in range(calls):
            function()
        elapsed = time.perf_counter() - start
        if elapsed >= min_time / repeats:
            break
        calls *= 2
    best = elapsed / calls
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best * 1e6
