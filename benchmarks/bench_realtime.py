"""The realtime graph holding 100 Hz, on a quiet machine and with a CPU hog (issue 16).

Two runs of `kapvik sim sample_retrieval_to_sample_transfer --mode realtime --processes
--json --realtime-priority 50` (a 71 s motion, one process per node), each in a fresh
process: one as the machine is, one with a process the benchmark starts and stops itself
busy on CPU 0. Per run, from the runner's view of the loop (kapvik_bringup.loop_timing)
and the true tracking error after 1 s: the control period p50 / p99 / max, the reading ->
command latency p50 / p99, the control periods without a command, the watchdog brakes,
and the true error max and RMS over the joints.

The targets (issue 16): with the hog, period p99 <= 11 ms, no gap >= 30 ms, no watchdog
brake, true error within 0.075 deg (3 sigma) after 1 s; quiet, period p99 <= 10.5 ms. The
machines here are shared, so "quiet" is the machine as the others leave it.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import json
import os
import pathlib
import subprocess
import sys
from typing import Any

from benchmarks.common import Row
from kapvik_common.realtime import ROS2_CONTROL_PRIORITY

SCENARIO = 'sample_retrieval_to_sample_transfer'
PRIORITY = ROS2_CONTROL_PRIORITY
HOG_CPU = 0
ERROR_BOUND_DEG = 0.075  # 3 sigma of one encoder reading
HOG = 'while True: pass'


@contextlib.contextmanager
def cpu_hog(cpu: int) -> Iterator[None]:
    """A process spinning on one CPU for the duration of the block."""
    hog = subprocess.Popen([sys.executable, '-c', HOG], stdin=subprocess.DEVNULL,
                           preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    try:
        yield
    finally:
        hog.kill()
        hog.wait(timeout=10)


def realtime_run() -> dict[str, Any]:
    """One `kapvik sim --mode realtime --json` run in its own process; its JSON row."""
    kapvik = pathlib.Path(sys.prefix) / 'bin' / 'kapvik'
    command = [str(kapvik), 'sim', SCENARIO, '--mode', 'realtime', '--processes', '--json',
               '--realtime-priority', str(PRIORITY)]
    result = subprocess.run(command, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                            timeout=600, check=False)
    if not result.stdout.strip():
        raise RuntimeError(f'kapvik sim failed (exit {result.returncode}): '
                           f'{result.stderr[-2000:]}')
    row: dict[str, Any] = json.loads(result.stdout)
    return row


def rows_of(label: str, row: dict[str, Any], *, hog: bool) -> list[Row]:
    loop = row['loop']
    joints = row['joints'].values()
    max_error = max(joint['max_error_deg'] for joint in joints)
    rms_error = max(joint['rms_error_deg'] for joint in joints)
    p99_target = 11.0 if hog else 10.5
    prefix = f'realtime {label}: '
    rows = [
        Row(prefix + 'control period p50', loop['period_p50_ms'], 'ms'),
        Row(prefix + 'control period p99', loop['period_p99_ms'], 'ms',
            target=f'<= {p99_target:g} ms', met=loop['period_p99_ms'] <= p99_target),
        Row(prefix + 'control period max (longest gap)', loop['period_max_ms'], 'ms',
            target='< 30 ms' if hog else None,
            met=loop['period_max_ms'] < 30.0 if hog else None),
        Row(prefix + 'reading -> command latency p50', loop['latency_p50_ms'], 'ms'),
        Row(prefix + 'reading -> command latency p99', loop['latency_p99_ms'], 'ms'),
        Row(prefix + 'control periods without a command', loop['periods_without_command'],
            'periods'),
        Row(prefix + 'watchdog brakes', loop['watchdog_brakes'], 'brakes', target='0',
            met=loop['watchdog_brakes'] == 0),
        # where a long gap comes from: the plant's own timer, or the chain after it
        Row(prefix + "plant tick max gap (its states' stamps)", loop['plant_period_max_ms'],
            'ms'),
        Row(prefix + 'plant states without a command', loop['unanswered_states'], 'states'),
        Row(prefix + 'true error max after 1 s (worst joint)', max_error, 'deg',
            target=f'<= {ERROR_BOUND_DEG:g} deg' if hog else None,
            met=max_error <= ERROR_BOUND_DEG if hog else None),
        Row(prefix + 'true error RMS after 1 s (worst joint)', rms_error, 'deg'),
    ]
    if not row['success']:
        rows.append(Row(prefix + f'FAILED: {row["message"]}', 0.0, ''))
    return rows


def run() -> list[Row]:
    quiet = realtime_run()
    with cpu_hog(HOG_CPU):
        busy = realtime_run()
    return (rows_of('quiet', quiet, hog=False)
            + rows_of(f'with a CPU hog on CPU {HOG_CPU}', busy, hog=True))
