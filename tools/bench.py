"""`make bench`: every benchmark of the project in one run, with its same-run baselines.

Benchmarks are not tests: the machines are shared and noisy, so each number is printed
next to a baseline measured in the same run on the same machine (Pinocchio, Robotics
Toolbox, a bare rclpy ring), and the verdict on a target is information, not a failure.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import pathlib
import platform
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.common import Row  # noqa: E402
from kapvik_bringup.domain_lock import claim_domain  # noqa: E402
from kapvik_bringup.graph import isolate_ros_environment  # noqa: E402

MODULES = ('bench_kinematics', 'bench_dynamics', 'bench_control', 'bench_recorder',
           'bench_graph', 'bench_sweep', 'bench_foxglove', 'bench_realtime', 'bench_path_planning')


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in pathlib.Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return (f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, '
            f'{platform.system()} {platform.release()}')


def format_row(row: Row) -> str:
    baseline = ''
    if row.baseline_value is not None:
        baseline = f'{row.baseline_value:12.3f}  {row.ratio:8.3f}  {row.baseline_name}'
    target = '' if row.target is None else f'{row.target} {"met" if row.met else "NOT met"}'
    # differences and other small figures in exponent form, the rest with 3 decimals
    small = row.value != 0.0 and abs(row.value) < 0.01
    value = f'{row.value:12.2e}' if small else f'{row.value:12.3f}'
    return f'{row.name:<62}{value} {row.unit:<12}{target:<20}{baseline}'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--only', nargs='*', default=None, help='benchmark modules to run')
    parser.add_argument('--json', type=pathlib.Path, default=None, help='also write rows here')
    args = parser.parse_args()
    isolate_ros_environment()   # as kapvik sim: this host only, the Fast DDS profile
    # Closed, not left by an exception: domain_coordinator's context manager takes an OSError
    # thrown into it for a busy port and would hide a benchmark's.
    domain_reservation = contextlib.ExitStack()
    try:
        if 'ROS_DOMAIN_ID' not in os.environ:
            # a domain no other run nor graph on this host holds (claim_domain, as the tests)
            os.environ['ROS_DOMAIN_ID'] = str(domain_reservation.enter_context(claim_domain()))
        return run_benchmarks(args)
    finally:
        domain_reservation.close()


def run_benchmarks(args: argparse.Namespace) -> int:
    print(f'machine: {machine()}')
    print(f'{"quantity":<62}{"ours":>12} {"unit":<12}{"target":<20}'
          f'{"baseline":>12}  {"ratio":>8}  baseline name')
    rows: list[Row] = []
    for name in args.only or MODULES:
        started = time.perf_counter()
        module = importlib.import_module(f'benchmarks.{name}')
        module_rows = module.run()
        for row in module_rows:
            print(format_row(row), flush=True)
        rows.extend(module_rows)
        print(f'  ({name}: {time.perf_counter() - started:.1f} s)', flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps([row.__dict__ | {'ratio': row.ratio} for row in rows],
                                        indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
