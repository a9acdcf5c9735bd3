"""Start every node of the graph and SIGINT it, many times, at random moments (not in CI).

Each run starts one node from its installed executable (what `ros2 run` and `kapvik sim
--processes` execute), waits for one of three moments, sends SIGINT and waits for the
process to end:
- start: right after the node's main has begun, a random 0 to 0.5 s after rclpy.init made
  its log file (in the constructor, or as the executor takes the node on);
- up: as soon as the node logs its first INFO line (its constructor is through);
- running: up, then a random 0.1 to 2 s of spinning.
Earlier than `start`, in the interpreter's own start-up and imports, a SIGINT ends any
Python program with the interpreter's KeyboardInterrupt traceback; that is not tried.
A run fails when the process exits with a code other than 0, or its output holds
'Traceback', 'FATAL' or 'Destroying callback manager' (rclpy's EventsExecutor aborting on
callbacks it still holds), or it does not end within STOP_TIMEOUT s.

    .venv/bin/python tools/stress_nodes.py                  # every node 200 times
    .venv/bin/python tools/stress_nodes.py --runs 20 --nodes controller plant --jobs 3

Each job runs its nodes on a ROS domain of its own (domain_coordinator), so that two
nodes of one kind never meet. The figures go to stdout, one line per node and moment, and
the output of every failed run to --failures (a folder).
"""

from __future__ import annotations

import argparse
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
import contextlib
import os
import pathlib
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time

from kapvik_bringup.domain_lock import claim_domain
from kapvik_bringup.graph import NODES, isolate_ros_environment

MOMENTS = ('start', 'up', 'running')
FAILURE_MARKS = ('Traceback', 'FATAL', 'Destroying callback manager')
START_TIMEOUT = 120.0   # s for the first INFO line (a busy machine)
STOP_TIMEOUT = 30.0     # s from the SIGINT to the process's end


def node_command(role: str, folder: pathlib.Path) -> list[str]:
    entry = NODES[role]
    command = [str(pathlib.Path(sys.prefix) / 'lib' / entry.package / entry.executable)]
    if role == 'recorder':
        command += ['--ros-args', '-p', f'output:={folder / "bag"}']
    elif role == 'foxglove_bridge':
        command += ['--ros-args', '-p', 'port:=0']   # any free port
    return command


def one_run(role: str, moment: str, domain: int, seed: int) -> tuple[bool, str]:
    """(passed, the process's output) of one start and SIGINT."""
    chance = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix='kapvik-stress-') as name:
        folder = pathlib.Path(name)
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1',
                           ROS_LOG_DIR=str(folder / 'log'),
                           RCUTILS_LOGGING_BUFFERED_STREAM='0')
        process = subprocess.Popen(node_command(role, folder), stdin=subprocess.DEVNULL,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   env=environment)
        lines: list[bytes] = []
        up = threading.Event()

        def read() -> None:
            assert process.stdout is not None
            for line in process.stdout:
                lines.append(line)
                if b'[INFO]' in line:
                    up.set()
            up.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        if moment == 'start':
            logs = folder / 'log'
            deadline = time.monotonic() + START_TIMEOUT
            while not (logs.is_dir() and any(logs.iterdir())) and not up.is_set() \
                    and time.monotonic() < deadline:
                time.sleep(0.005)
            time.sleep(chance.uniform(0.0, 0.5))
        else:
            up.wait(START_TIMEOUT)
            if moment == 'running':
                time.sleep(chance.uniform(0.1, 2.0))
        process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            code = None
        reader.join(10.0)
        output = b''.join(lines).decode(errors='replace')
    passed = code == 0 and not any(mark in output for mark in FAILURE_MARKS)
    return passed, f'exit {code}\n{output}'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=200, help='runs per node (default 200)')
    parser.add_argument('--nodes', nargs='+', choices=sorted(NODES), default=sorted(NODES))
    parser.add_argument('--jobs', type=int, default=2, help='runs at a time (default 2)')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--failures', type=pathlib.Path,
                        default=pathlib.Path(tempfile.gettempdir()) / 'kapvik-stress-failures')
    args = parser.parse_args(argv)
    isolate_ros_environment()   # the node processes as kapvik sim starts them
    chance = random.Random(args.seed)
    plan = [(role, chance.choice(MOMENTS), chance.randrange(1 << 30))
            for role in args.nodes for _ in range(args.runs)]
    chance.shuffle(plan)
    counts: Counter[tuple[str, str, bool]] = Counter()
    failed: list[str] = []
    lock = threading.Lock()
    started = time.monotonic()

    def job(share: list[tuple[str, str, int]]) -> None:
        with claim_domain() as domain:
            for role, moment, seed in share:
                passed, output = one_run(role, moment, domain, seed)
                with lock:
                    counts[role, moment, passed] += 1
                    if not passed:
                        failed.append(role)
                        args.failures.mkdir(parents=True, exist_ok=True)
                        (args.failures / f'{len(failed):03d}_{role}_{moment}.log').write_text(
                            output)
                        print(f'FAILED: {role} SIGINT at {moment}: {output[:200]!r}',
                              flush=True)

    with ThreadPoolExecutor(args.jobs) as pool:
        for future in [pool.submit(job, plan[index::args.jobs]) for index in range(args.jobs)]:
            future.result()
    failures = 0
    for role in args.nodes:
        for moment in MOMENTS:
            ok, bad = counts[role, moment, True], counts[role, moment, False]
            failures += bad
            print(f'{role:<16} SIGINT at {moment:<8} {ok + bad:4d} runs, {bad} failed')
    print(f'{len(plan)} runs, {failures} failed, in {time.monotonic() - started:.0f} s'
          + ('' if not failures else f' (their output in {args.failures})'))
    return 1 if failures else 0


if __name__ == '__main__':
    with contextlib.suppress(KeyboardInterrupt):
        raise SystemExit(main())
