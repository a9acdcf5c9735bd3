"""The realtime graph holding 100 Hz, on a quiet machine and with a CPU hog (issues 16, 25).

Runs of `kapvik sim sample_retrieval_to_sample_transfer --mode realtime --json --bag B` (a
71 s motion, one process per node, SCHED_FIFO at ros2_control's 50 by default where
permitted), each in a fresh process: one as the machine is, HOG_RUNS with a process the
benchmark starts and stops itself busy on CPU 0. Per run, from the runner's view of the loop
(kapvik_bringup.loop_timing) and the true tracking error after 1 s: the control period p50 /
p99 / max, the reading -> command latency p50 / p99 / max, the runner's longest wait
between two commands' receipts, the control periods without a command,
the watchdog brakes, and the true error max and RMS over the joints; from the bag: the
longest gap in the /effort_command stamps beside the plant's own longest tick gap (which of
the two a gap is: the loop's, or the recorder's), how late each loop topic starts after the
first /plant/joint_states, and the messages the recorder lost (the bag's custom_data). A
run that misses a target keeps its bag and `kapvik sim`'s log (the nodes' output) in
output/bench_realtime/<run>, to find out why.

The targets (issues 16 and 25): with the hog, period p99 <= 11 ms, no gap >= 30 ms in the
runner's view nor in the bag's command stamps, no watchdog brake, true error within
0.075 deg (3 sigma) after 1 s, every loop topic in the bag from the first tick, no message
lost; quiet, period p99 <= 10.5 ms. The machines here are shared, so "quiet" is the machine
as the others leave it.

The baselines, measured just before the runs in the same conditions: a bare 100 Hz loop
on SCHED_FIFO at the same priority with a frozen heap, BARE_SECONDS long, in two kinds:
an rclpy timer on the SingleThreadedExecutor doing nothing (what the plant's tick is,
kapvik_common.node_main's wall_clock_loop) and a plain
sleep to absolute deadlines (the floor of any loop on this machine). Their period p99 is
what the scheduler and the virtual machine allow; ours against it is what the graph adds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
from typing import Any

from benchmarks.common import Row, time_per_call
from kapvik_common.realtime import ROS2_CONTROL_PRIORITY

SCENARIO = 'sample_retrieval_to_sample_transfer'
PRIORITY = ROS2_CONTROL_PRIORITY   # the bare loops'; kapvik sim's default where permitted
HOG_CPU = 0
HOG_RUNS = 5
LOOP_TOPICS = ('/plant/joint_states', '/joint_states', '/effort_command', '/controller/state')
ERROR_BOUND_DEG = 0.075  # 3 sigma of one encoder reading
HOG = 'while True: pass'
BARE_SECONDS = 30.0
KEPT = pathlib.Path(__file__).resolve().parent.parent / 'output' / 'bench_realtime'   # missed runs
BARE_KINDS = {'rclpy_timer': 'bare rclpy 100 Hz timer (SingleThreadedExecutor), same priority',
              'sleep': 'bare 100 Hz sleep-to-deadline loop, same priority'}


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


def realtime_run(label: str, misses: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
    """One `kapvik sim --mode realtime --json --bag` run in its own process: its JSON row,
    with the bag's figures under 'bag' (bag_figures). A run that misses(row) a target keeps
    its bag and the nodes' log in KEPT/<label> (what the figures cannot tell, the bag can)."""
    kapvik = pathlib.Path(sys.prefix) / 'bin' / 'kapvik'
    with tempfile.TemporaryDirectory() as folder:
        bag = pathlib.Path(folder) / 'bag'
        command = [str(kapvik), 'sim', SCENARIO, '--mode', 'realtime', '--json',
                   '--bag', str(bag)]
        result = subprocess.run(command, stdin=subprocess.DEVNULL, capture_output=True,
                                text=True, timeout=600, check=False)
        if not result.stdout.strip():
            raise RuntimeError(f'kapvik sim failed (exit {result.returncode}): '
                               f'{result.stderr[-2000:]}')
        row: dict[str, Any] = json.loads(result.stdout)
        row['bag'] = bag_figures(bag)
        if misses(row):
            kept = KEPT / label.replace(' ', '_').replace(',', '')
            shutil.rmtree(kept, ignore_errors=True)
            shutil.copytree(bag, kept / 'bag')
            (kept / 'kapvik_sim.log').write_text(result.stderr)
            row['kept'] = str(kept)
    return row


def bag_figures(bag: pathlib.Path) -> dict[str, Any]:
    """The longest gap between /effort_command stamps (ms), how late each loop topic starts
    after the first /plant/joint_states (ms), the messages the recorder lost."""
    import numpy as np
    import yaml

    from kapvik_recording import mcap_schema
    from kapvik_recording.bag_reader import iter_raw_messages

    stamps: dict[str, list[int]] = {topic: [] for topic in LOOP_TOPICS}
    for message in iter_raw_messages(bag, list(LOOP_TOPICS)):
        stamp = mcap_schema.header_stamp_ns(message.data)
        if stamp is not None:
            stamps[message.topic].append(stamp)
    first = stamps['/plant/joint_states'][0]
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    custom = metadata['rosbag2_bagfile_information'].get('custom_data') or {}
    return {'command_gap_max_ms': float(np.diff(stamps['/effort_command']).max() / 1e6),
            'late_ms': {topic: (values[0] - first) / 1e6 if values else float('inf')
                        for topic, values in stamps.items()},
            'messages_lost': int(custom.get('messages_lost', -1))}


def bare_loop_periods(kind: str, seconds: float) -> list[int]:
    """Wall ns between the ticks of a bare 100 Hz loop (run in a process of its own)."""
    import gc
    import time

    from kapvik_common.realtime import RealtimeSettings, apply_realtime

    apply_realtime(RealtimeSettings(priority=PRIORITY))
    gc.freeze()
    gc.disable()
    ticks: list[int] = []
    period_ns = 10_000_000
    if kind == 'sleep':
        deadline = time.monotonic_ns()
        end = deadline + round(seconds * 1e9)
        while deadline < end:
            deadline += period_ns
            delay = deadline - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
            ticks.append(time.monotonic_ns())
    else:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        rclpy.init()
        node = rclpy.create_node('bench_bare_loop')
        node.create_timer(period_ns / 1e9, lambda: ticks.append(time.monotonic_ns()))
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end_s = time.monotonic() + seconds
        while time.monotonic() < end_s:
            executor.spin_once(timeout_sec=0.1)
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return [later - earlier for earlier, later in zip(ticks, ticks[1:], strict=False)]


def bare_loop(kind: str) -> tuple[float, float]:
    """The bare loop's period p99 and max (ms), in a fresh process."""
    import numpy as np

    code = ('import json, sys; from benchmarks.bench_realtime import bare_loop_periods; '
            f'print(json.dumps(bare_loop_periods({kind!r}, {BARE_SECONDS})))')
    result = subprocess.run([sys.executable, '-c', code], stdin=subprocess.DEVNULL,
                            capture_output=True, text=True, timeout=300, check=True,
                            cwd=pathlib.Path(__file__).resolve().parent.parent)
    periods = np.array(json.loads(result.stdout.splitlines()[-1])) / 1e6
    return float(np.percentile(periods, 99)), float(periods.max())


def rows_of(label: str, row: dict[str, Any], *, hog: bool,
            bare: dict[str, tuple[float, float]]) -> list[Row]:
    loop = row['loop']
    joints = row['joints'].values()
    max_error = max(joint['max_error_deg'] for joint in joints)
    rms_error = max(joint['rms_error_deg'] for joint in joints)
    p99_target = 11.0 if hog else 10.5
    prefix = f'realtime {label}: '
    rows = [
        Row(prefix + 'control period p50', loop['period_p50_ms'], 'ms'),
        Row(prefix + 'control period p99', loop['period_p99_ms'], 'ms',
            baseline_name=BARE_KINDS['rclpy_timer'], baseline_value=bare['rclpy_timer'][0],
            target=f'<= {p99_target:g} ms', met=loop['period_p99_ms'] <= p99_target),
        Row(prefix + 'control period max (longest gap)', loop['period_max_ms'], 'ms',
            baseline_name=BARE_KINDS['rclpy_timer'], baseline_value=bare['rclpy_timer'][1],
            target='< 30 ms' if hog else None,
            met=loop['period_max_ms'] < 30.0 if hog else None),
        Row(prefix + 'the longest gap ends at (after the first command)',
            loop['period_max_at_s'], 's'),
        Row(prefix + "the bag's longest /effort_command stamp gap",
            row['bag']['command_gap_max_ms'], 'ms',
            baseline_name="the plant's longest tick gap", baseline_value=loop[
                'plant_period_max_ms'], target='< 30 ms' if hog else None,
            met=row['bag']['command_gap_max_ms'] < 30.0 if hog else None),
        Row(prefix + 'the latest loop topic of the bag starts after the first tick ('
            + max(row['bag']['late_ms'], key=row['bag']['late_ms'].get) + ')',
            max(row['bag']['late_ms'].values()), 'ms', target='0 ms',
            met=max(row['bag']['late_ms'].values()) == 0.0),
        Row(prefix + 'messages the recorder lost', row['bag']['messages_lost'], 'messages',
            target='0', met=row['bag']['messages_lost'] == 0),
        Row(prefix + 'the floor: period p99 of a bare sleep loop', bare['sleep'][0], 'ms',
            baseline_name=BARE_KINDS['sleep'] + ', max', baseline_value=bare['sleep'][1]),
        Row(prefix + 'reading -> command latency p50', loop['latency_p50_ms'], 'ms'),
        Row(prefix + 'reading -> command latency p99', loop['latency_p99_ms'], 'ms'),
        Row(prefix + 'reading -> command latency max', loop['latency_max_ms'], 'ms'),
        # a watchdog brake without a gap in the stamps: a command held up on its way
        Row(prefix + "the runner's longest wait between two commands",
            loop['receipt_gap_max_ms'], 'ms'),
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
    if 'kept' in row:
        rows.append(Row(prefix + f'missed a target: its bag and log kept in {row["kept"]}',
                        0.0, ''))
    return rows


def message_row() -> Row:
    """A loop message on the hot path: refilled in place (JointStateMessages with reuse, as
    where publish() serializes) against built anew each period."""
    from builtin_interfaces.msg import Time
    import numpy as np

    from kapvik_common.joint_state_io import JointStateMessages

    names = [f'joint_{index}' for index in range(4)]
    torque, stamp = np.array([0.1, 2.0, -1.5, 0.3]), Time(sec=1)
    refilled = JointStateMessages(names, reuse=True)
    built = JointStateMessages(names, reuse=False)
    ours = time_per_call(lambda: refilled.make(stamp, effort=torque))
    baseline = time_per_call(lambda: built.make(stamp, effort=torque))
    return Row('a 4-joint JointState command, refilled in place', ours, 'us/call',
               baseline_name='built anew (joint_state_msg)', baseline_value=baseline)


def measured_rows(label: str, *, hog: bool, bare: dict[str, tuple[float, float]]
                  ) -> list[Row]:
    """One run's rows; the run's bag kept where one of them misses its target."""
    def misses(row: dict[str, Any]) -> bool:
        return not row['success'] or any(
            entry.met is False for entry in rows_of(label, row, hog=hog, bare=bare))

    return rows_of(label, realtime_run(label, misses), hog=hog, bare=bare)


def run() -> list[Row]:
    rows = [message_row()]
    bare = {kind: bare_loop(kind) for kind in BARE_KINDS}
    rows += measured_rows('quiet', hog=False, bare=bare)
    with cpu_hog(HOG_CPU):
        bare = {kind: bare_loop(kind) for kind in BARE_KINDS}
        for index in range(HOG_RUNS):
            rows += measured_rows(f'with a CPU hog on CPU {HOG_CPU}, run {index + 1}',
                                  hog=True, bare=bare)
    return rows
