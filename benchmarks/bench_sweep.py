"""Sweep throughput: runs per minute of `kapvik sweep` on a LocalCluster of 1 and 2 workers.

The same short sweep (a 2 s motion, RUNS encoder seeds; each run is `kapvik sim` in a
process of its own on a domain of its own) into a fresh folder each time, timed from
the call to the last row, cluster start-up included, REPEATS times each, alternating 1
and 2 workers (the machine is shared), the best of each kept. The 1-worker rate is the
baseline: the ratio says how much of the second core the runs get (2 at best, idle).
"""

from __future__ import annotations

import pathlib
import tempfile
import time

import yaml

from benchmarks.common import Row

RUNS = 6
REPEATS = 2
SCENARIO = 'stowage_to_nudge'
SCALING_TARGET = 1.5   # 2 workers against 1, on 2 cores


def _short_description(folder: pathlib.Path) -> pathlib.Path:
    from kapvik_description.model import default_description_path

    document = yaml.safe_load(default_description_path().read_text())
    document['configurations'].append({'name': 'nudge', 'description': 'two degrees off',
                                       'positions_deg': [0.0, 88.0, 2.0, 0.0],
                                       'source': 'benchmarks/bench_sweep.py'})
    document['scenarios'].append({
        'name': SCENARIO, 'start': 'stowage', 'goal': 'nudge',
        'via_points_deg': [[0.0, 90.0, 0.0, 0.0], [0.0, 88.0, 2.0, 0.0]],
        'segment_times': [2.0], 'acceleration_scale': 0.05,
        'source': 'benchmarks/bench_sweep.py'})
    path = folder / 'short.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _runs_per_minute(folder: pathlib.Path, workers: int) -> float:
    from kapvik_bringup.sweeps.engine import run_sweep
    from kapvik_bringup.sweeps.spec import SweepSpec, parse_spec
    from kapvik_description import load_description

    description = _short_description(folder)
    spec = parse_spec({'name': f'bench-{workers}', 'scenarios': [SCENARIO],
                       'dimensions': {'seed': list(range(1, RUNS + 1))}},
                      load_description(description).scenario_names)
    spec = SweepSpec(name=spec.name, scenarios=spec.scenarios, combine=spec.combine,
                     runs=spec.runs, description=description)
    started = time.perf_counter()
    outcome = run_sweep(spec, folder / 'out', load_description(description).joint_names,
                        workers=workers)
    elapsed = time.perf_counter() - started
    if outcome.succeeded != RUNS:
        raise RuntimeError(f'{workers}-worker bench sweep: {outcome}')
    return RUNS / elapsed * 60.0


def run() -> list[Row]:
    rates: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(REPEATS):
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as folder:
                rates[workers].append(_runs_per_minute(pathlib.Path(folder), workers))
    single, double = max(rates[1]), max(rates[2])
    ratio = double / single
    return [
        Row(f'sweep, 1 worker ({RUNS} short runs, cluster start included)', single,
            'runs/min'),
        Row(f'sweep, 2 workers ({RUNS} short runs, cluster start included)', double,
            'runs/min', baseline_name='the same sweep on 1 worker', baseline_value=single,
            target=f'>= {SCALING_TARGET}x 1 worker', met=ratio >= SCALING_TARGET),
    ]
