"""Realtime execution of a node's loop, the way ros2_control's controller manager does it.

- Scheduling: with `realtime_priority` N > 0 the process's threads go on SCHED_FIFO at
  priority N (ros2_control uses 50) when the process may; where it may not (no
  CAP_SYS_NICE, RLIMIT_RTPRIO too low, an RT-throttled cgroup), one warning and the node
  runs on under the default scheduler. Every thread, not only the executor's: a reading
  reaches the executor through the middleware's receive thread, which a busy core delays
  as much as the executor itself. Threads started later inherit the policy (a helper
  thread whose work must not compete with the loop leaves it: leave_realtime).
- `cpu_affinity`: the CPUs the process may run on (empty: any).
- `lock_memory`: mlockall(MCL_CURRENT | MCL_FUTURE), so that no page fault stalls the loop.
- The heap (LoopHeap, one per process: HEAP): the start-up heap is frozen (gc.freeze: the
  collector never scans it again) and automatic collection is off, so no collection can
  start inside a loop callback; a node collects what the loop left when it is idle (the
  arm at rest, between motions).

Pure standard library: no rclpy, so the parameter specs load without ROS and the
mechanism is testable on its own. node_main.run_node applies both to the nodes that
declare REALTIME_PARAMETERS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import ctypes
import ctypes.util
from dataclasses import dataclass, field
import gc
import os
import threading
from typing import Any

from kapvik_common.parameters import ParameterSpec

MODES = ('lockstep', 'realtime')   # the `mode` of the loop nodes
# realtime: a loop node answers each message as it arrives, or runs on a timer of its own
REALTIME_TRIGGERS = ('arrival', 'timer')
ROS2_CONTROL_PRIORITY = 50   # the controller manager's SCHED_FIFO priority
IDLE_GARBAGE = 1000          # containers allocated since the last collection worth one
MCL_CURRENT, MCL_FUTURE = 1, 2   # <sys/mman.h> on Linux

REALTIME_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('realtime_priority', 'integer', 0,
                  'realtime: SCHED_FIFO priority of the process threads (ros2_control: 50); '
                  'where not permitted, one warning and the default scheduler; 0: off',
                  (0, 99)),
    ParameterSpec('cpu_affinity', 'integer[]', [],
                  'CPUs the process may run on (realtime mode); empty: any'),
    ParameterSpec('lock_memory', 'bool', False,
                  'realtime: lock the process memory (mlockall), as ros2_control does by '
                  'default; off here because tests run many nodes'),
)


@dataclass(frozen=True)
class RealtimeValues:
    """The values of REALTIME_PARAMETERS, typed: the base of a loop node's typed values
    (kapvik_common.parameters.declare_values)."""

    realtime_priority: int
    cpu_affinity: tuple[int, ...]
    lock_memory: bool


@dataclass(frozen=True)
class RealtimeSettings:
    priority: int = 0                 # SCHED_FIFO priority, 0: leave the scheduler alone
    cpu_affinity: tuple[int, ...] = ()
    lock_memory: bool = False

    @staticmethod
    def from_values(values: dict[str, Any]) -> RealtimeSettings:
        return RealtimeSettings(int(values.get('realtime_priority', 0)),
                                tuple(int(cpu) for cpu in values.get('cpu_affinity') or ()),
                                bool(values.get('lock_memory', False)))

    @property
    def requested(self) -> bool:
        return self.priority > 0 or bool(self.cpu_affinity) or self.lock_memory


@dataclass
class RealtimeReport:
    """What apply_realtime did: the applied settings and a warning per refusal."""

    fifo_threads: int = 0                 # threads put on SCHED_FIFO
    affinity: tuple[int, ...] = ()
    memory_locked: bool = False
    warnings: list[str] = field(default_factory=list)


def process_threads() -> list[int]:
    """Thread ids of this process (Linux /proc), the calling thread first."""
    own = threading.get_native_id()
    try:
        tids = sorted(int(name) for name in os.listdir('/proc/self/task'))
    except OSError:
        return [own]
    if own in tids:
        tids.remove(own)
        tids.insert(0, own)
    return tids


def apply_realtime(settings: RealtimeSettings, *,
                   threads: Callable[[], Sequence[int]] = process_threads,
                   set_scheduler: Callable[[int, int, Any], None] | None = None,
                   set_affinity: Callable[[int, Any], None] | None = None,
                   lock_all: Callable[[], None] | None = None) -> RealtimeReport:
    """Apply settings to this process; refusals become warnings, never exceptions.

    The system calls are parameters for the tests (a refusal without dropping privileges).
    """
    set_scheduler = set_scheduler or os.sched_setscheduler
    set_affinity = set_affinity or os.sched_setaffinity
    lock_all = lock_all or _mlockall
    report = RealtimeReport()
    if settings.lock_memory:
        try:
            lock_all()
            report.memory_locked = True
        except OSError as error:
            report.warnings.append(f'cannot lock memory (mlockall: {error.strerror}); '
                                   'running with pageable memory')
    if settings.cpu_affinity:
        try:
            for tid in threads():
                set_affinity(tid, set(settings.cpu_affinity))
            report.affinity = settings.cpu_affinity
        except OSError as error:
            report.warnings.append(f'cannot pin to CPUs {list(settings.cpu_affinity)} '
                                   f'({error.strerror}); running on any CPU')
    if settings.priority > 0:
        parameters = os.sched_param(settings.priority)
        for tid in threads():
            try:
                set_scheduler(tid, os.SCHED_FIFO, parameters)
                report.fifo_threads += 1
            except ProcessLookupError:
                continue     # the thread ended meanwhile
            except OSError as error:
                report.warnings.append(
                    f'SCHED_FIFO priority {settings.priority} not permitted '
                    f'({error.strerror}); running on the default scheduler (give the '
                    'process CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority)')
                break        # one warning: the others would be refused alike
    return report


def leave_realtime(set_scheduler: Callable[[int, int, Any], None] | None = None) -> None:
    """The calling thread on SCHED_OTHER: a helper thread started by a loop thread on
    SCHED_FIFO inherits its policy, and its work must never take the loop's CPU
    (kapvik_controller.check_thread). Lowering one's own policy is always permitted."""
    set_scheduler = set_scheduler or getattr(os, 'sched_setscheduler', None)
    if set_scheduler is None or os.sched_getscheduler(0) == os.SCHED_OTHER:
        return
    set_scheduler(0, os.SCHED_OTHER, os.sched_param(0))   # 0: the calling thread


def fifo_refusal(priority: int = ROS2_CONTROL_PRIORITY) -> str | None:
    """Why this process may not put a thread on SCHED_FIFO at priority, or None if it may.

    Tried, not guessed from the uid: root in a container may lack CAP_SYS_NICE, a user may
    have an RLIMIT_RTPRIO, a cgroup may have no realtime budget. A thread of its own tries
    and goes back to the default scheduler, so no thread of the caller changes."""
    refusal: list[str | None] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as error:
            refusal.append(error.strerror or str(error))
            return
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        refusal.append(None)

    thread = threading.Thread(target=probe, name='kapvik-fifo-probe')
    thread.start()
    thread.join()
    return refusal[0] if refusal else 'the probe thread failed'


def _mlockall() -> None:
    libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))


class LoopHeap:
    """Garbage collection kept out of the loop: one per process (HEAP).

    start() collects, freezes the start-up heap and turns automatic collection off; from
    then on nothing is collected unless a node calls collect_idle() while no node of the
    process has marked itself moving (mark(): the arm at rest, between motions), and gc
    callbacks count every collection, so that a test can check that none happened in a
    motion. Without start() (a node in a test process) collect_idle() does
    nothing: the process's own collector goes on as usual.
    """

    def __init__(self) -> None:
        self.active = False
        self.idle_collections = 0     # collections that collect_idle() ran
        self.collections = 0          # every collection seen while active (incl. idle)
        self.busy_collections = 0     # collections that started while in_motion
        self._moving: dict[str, bool] = {}   # per node of the process: in a motion

    @property
    def in_motion(self) -> bool:
        return any(self._moving.values())

    def mark(self, owner: str, moving: bool) -> None:
        """owner (a node's name) is in a motion or idle; in_motion while any one is."""
        self._moving[owner] = moving

    def start(self) -> None:
        if self.active:
            return
        gc.collect()
        gc.freeze()
        gc.disable()
        gc.callbacks.append(self._on_collection)
        self.active = True

    def stop(self) -> None:
        """Back to the interpreter's defaults (tests)."""
        if not self.active:
            return
        gc.callbacks.remove(self._on_collection)
        gc.unfreeze()
        gc.enable()
        self.active = False
        self._moving.clear()

    def collect_idle(self, minimum: int = 1) -> bool:
        """Collect now if the loop allocated at least `minimum` containers since the last
        collection; the node calls it when idle. True if it collected."""
        if not self.active or self.in_motion or gc.get_count()[0] < minimum:
            return False
        gc.collect()
        self.idle_collections += 1
        return True

    def _on_collection(self, phase: str, info: dict[str, int]) -> None:
        if phase != 'start':
            return
        self.collections += 1
        if self.in_motion:
            self.busy_collections += 1


HEAP = LoopHeap()
