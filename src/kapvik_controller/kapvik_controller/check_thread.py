"""Trajectory checks beside the control loop, their outcomes back on the loop's thread.

A trajectory's checks (kapvik_controller.trajectory_validation) sample it at the control
rate: the joint limits, the torques by inverse dynamics and, for a trajectory from outside,
the scene. For a 71 s motion that is 20-30 ms of numpy, the scene 100-200 ms. Run in the
callback that received the trajectory, they hold the realtime loop's thread up as long: the
command of that period comes late and the plant's watchdog (50 ms) brakes the arm, which
`make bench`'s bench_realtime saw once in every run when the planner's goal arrived.
ros2_controllers' joint_trajectory_controller validates a goal in the action server's
callback, off its realtime update(), and hands the trajectory over through a realtime
buffer; CheckThread does the same: checks run on a thread of their own, at the normal
(SCHED_OTHER) priority whatever the loop's, one at a time in the order they came, and each
outcome (the checks' result, or the ValueError they raised) is handed to its continuation
through `post`, which runs a callable on the loop's thread (the node executor's
create_task, thread-safe in rclpy's executors). A continuation so runs between two ticks, as
the callback did, and the loop never waits for a check, only for the GIL: the thread hands
it over within Python's switch interval (5 ms) of its own running time, longer where it
waits for a CPU while holding it (bench_realtime with a CPU hog: the reading -> command
latency at most 11.3 ms, against 32-53 ms with the checks on the loop's thread).

InlineChecks runs them at once, in the caller (lockstep: the simulated clock waits for the
command anyway, and the trajectory starts at the tick it arrived, as runs must reproduce).

Pure Python: no rclpy.
"""

from __future__ import annotations

from collections.abc import Callable
import queue
import threading
from typing import Any, Generic, TypeVar

from kapvik_common.realtime import leave_realtime

T = TypeVar('T')

_STOP = object()


def _outcome(check: Callable[[], T]) -> T | ValueError:
    """What a check gives: its result, or the ValueError that refuses."""
    try:
        return check()
    except ValueError as error:
        return error


class InlineChecks:
    """Each check and its continuation at once, in the caller."""

    deferred = False   # a continuation runs in submit itself

    def submit(self, check: Callable[[], T], then: Callable[[T | ValueError], None]) -> None:
        then(_outcome(check))

    def close(self) -> None:
        """Nothing to end."""


class _Job(Generic[T]):
    __slots__ = ('check', 'then')

    def __init__(self, check: Callable[[], T], then: Callable[[T | ValueError], None]) -> None:
        self.check = check
        self.then = then


class CheckThread:
    """Checks on a thread of their own; post(callable) runs each continuation on the
    loop's thread. The thread starts with the first check (after the node has put its
    threads on SCHED_FIFO, kapvik_common.realtime) and ends with close()."""

    deferred = True    # a continuation runs later, on the loop's thread

    def __init__(self, post: Callable[[Callable[[], None]], Any],
                 name: str = 'trajectory_checks') -> None:
        self._post = post
        self._name = name
        self._jobs: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._closing = False
        self.pending = 0            # checks submitted whose continuation has not run yet

    def submit(self, check: Callable[[], T], then: Callable[[T | ValueError], None]) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
            self._thread.start()
        self.pending += 1
        self._jobs.put(_Job(check, then))

    def _run(self) -> None:
        leave_realtime()   # inherited from the loop's thread: a check never takes its CPU
        while True:
            job = self._jobs.get()
            if job is _STOP:
                return
            try:
                outcome: Any = _outcome(job.check)
            except Exception as error:   # a bug: raised on the loop's thread, as inline
                outcome = _Failure(error)
            try:
                self._post(self._continuation(job, outcome))
            except Exception:
                if not self._closing:
                    raise
                return   # the node is going: its executor takes nothing more

    def _continuation(self, job: _Job[Any], outcome: Any) -> Callable[[], None]:
        def run() -> None:
            self.pending -= 1
            if isinstance(outcome, _Failure):
                raise outcome.error
            job.then(outcome)
        return run

    def close(self, timeout: float = 5.0) -> None:
        """End the thread after the check it runs (the ones queued behind it are dropped)."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        self._closing = True
        while True:   # drop what waits: nobody will take its outcome
            try:
                self._jobs.get_nowait()
            except queue.Empty:
                break
        self._jobs.put(_STOP)
        thread.join(timeout)


class _Failure:
    __slots__ = ('error',)

    def __init__(self, error: Exception) -> None:
        self.error = error

