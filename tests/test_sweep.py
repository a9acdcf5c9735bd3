"""kapvik sweep: spec expansion (pure), and short sweeps on a LocalCluster and on a separate
scheduler and worker, each row checked against `kapvik sim` run by itself."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import json
import os
import pathlib
import socket
import subprocess
import sys
import time
from typing import Any

import domain_coordinator
import pytest
import yaml

from kapvik_bringup import sweep
from kapvik_bringup.sweep import RunParameters, SpecError, parse_spec
from kapvik_description import RobotDescription
from kapvik_description.model import default_description_path

SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval')
SHORT = 'stowage_to_nudge'   # a 2 s motion: a whole run takes a few seconds
DASK = pathlib.Path(sys.executable).with_name('dask')


# -- the spec, pure ------------------------------------------------------------------------

def test_grid_expands_every_combination_per_scenario() -> None:
    spec = parse_spec({'name': 'grid', 'scenarios': list(SCENARIOS), 'dimensions': {
        'seed': [1, 2], 'kp': [90.0, 110.0],
        'cases': [{'mass_scale': 1.1, 'friction_scale': 0.9}, {'mass_scale': 0.9}],
        'mismatch': {'spread': 0.05, 'draws': 3}}}, SCENARIOS)
    assert len(spec.runs) == 2 * 2 * 2 * 2 * 3
    assert len(set(spec.runs)) == len(spec.runs)
    assert spec.runs[0] == RunParameters(scenario=SCENARIOS[0], seed=1, kp=90.0,
                                         mass_scale=1.1, friction_scale=0.9,
                                         mismatch_spread=0.05, mismatch_seed=1)
    assert {run.mismatch_seed for run in spec.runs} == {1, 2, 3}
    assert {run.friction_scale for run in spec.runs if run.mass_scale == 0.9} == {1.0}
    assert [run.scenario for run in spec.runs].count(SCENARIOS[1]) == 24


def test_grid_order_is_the_order_written_with_the_scenario_innermost() -> None:
    spec = parse_spec({'scenarios': list(SCENARIOS), 'dimensions': {
        'seed': [1, 2],
        'node_parameters': [{'controller_node': {'acceleration_noise': 1e-3}},
                            {'controller_node': {'acceleration_noise': 2e-3,
                                                 'disturbance_drift': 6e-4}}]}}, SCENARIOS)
    assert [(run.seed, run.node_parameters[0][2], run.scenario) for run in spec.runs] == [
        (seed, noise, scenario) for seed in (1, 2) for noise in (1e-3, 2e-3)
        for scenario in SCENARIOS]
    assert spec.runs[-1].params_file() == {'controller_node': {'ros__parameters': {
        'acceleration_noise': 2e-3, 'disturbance_drift': 6e-4}}}
    assert spec.runs[0].key() != spec.runs[2].key()
    with pytest.raises(SpecError, match='node_parameters'):
        parse_spec({'dimensions': {'node_parameters': [{'controller_node': 3}]}}, SCENARIOS)


def test_random_draws_are_reproducible_and_within_their_ranges() -> None:
    document = {'scenarios': 'all', 'combine': 'random', 'runs': 50, 'draw_seed': 4,
                'dimensions': {'seed': {'low': 1, 'high': 5}, 'kv': [18.0, 22.0],
                               'friction_scale': {'low': 0.9, 'high': 1.1},
                               'mismatch': {'spread': 0.1}}}
    spec = parse_spec(document, SCENARIOS)
    assert spec.runs == parse_spec(document, SCENARIOS).runs
    assert spec.runs != parse_spec(document | {'draw_seed': 5}, SCENARIOS).runs
    assert len(spec.runs) == 100 and spec.scenarios == SCENARIOS
    assert {run.seed for run in spec.runs} == {1, 2, 3, 4, 5}
    assert {run.kv for run in spec.runs} == {18.0, 22.0}
    assert all(0.9 <= run.friction_scale <= 1.1 for run in spec.runs)
    assert len({run.mismatch_seed for run in spec.runs}) == 100
    assert {run.mismatch_spread for run in spec.runs} == {0.1}
    assert {run.mass_scale for run in spec.runs} == {1.0}   # not swept: the default


@pytest.mark.parametrize('document, problem', [
    ({'scenarios': ['nowhere']}, 'unknown scenarios'),
    ({'dimensions': {'payload_mass': [1.0]}}, 'dimensions must map'),
    ({'dimensions': {'seed': [1.5]}}, 'not an integer'),
    ({'dimensions': {'kp': []}}, 'non-empty list'),
    ({'dimensions': {'mismatch': {'spread': 0.1}}}, 'draws'),
    ({'dimensions': {'mismatch': {'spread': 1.5, 'draws': 2}}}, 'spread'),
    ({'dimensions': {'seed': [1], 'cases': [{'seed': 2}]}}, 'both a dimension and in cases'),
    ({'combine': 'random'}, 'runs'),
    ({'combine': 'random', 'runs': 2, 'dimensions': {'cases': [{'kp': 1.0}]}}, 'grid'),
    ({'combine': 'random', 'runs': 2, 'dimensions': {'kp': {'low': 2.0, 'high': 1.0}}},
     'low'),
    ({'runs': 3}, 'combine: random'),
    ({'combine': 'sobol'}, 'combine'),
    ({'unknown': 1}, 'unknown keys'),
])
def test_bad_specs_are_refused_naming_the_field(document: dict, problem: str) -> None:
    with pytest.raises(SpecError, match=problem):
        parse_spec(document, SCENARIOS)


def test_run_key_and_sim_arguments() -> None:
    run = RunParameters(scenario=SHORT, seed=3, kp=90.0, mismatch_spread=0.1, mismatch_seed=7)
    assert run.key('a') == RunParameters(**run.as_dict()).key('a')
    assert run.key('a') != run.key('b')   # another description
    assert run.key('a') != RunParameters(**run.as_dict() | {'seed': 4}).key('a')
    assert run.sim_arguments() == ['--seed', '3', '--mass-scale', '1.0', '--friction-scale',
                                   '1.0', '--kp', '90.0', '--mismatch-seed', '7',
                                   '--mismatch-spread', '0.1']
    loaded = RunParameters(scenario=SHORT, sample_mass=0.2)
    assert loaded.sim_arguments()[-2:] == ['--sample-mass', '0.2']
    assert loaded.key('a') != RunParameters(scenario=SHORT).key('a')


def test_the_committed_campaign_specs_expand(robot: RobotDescription) -> None:
    folder = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'sweeps'
    robustness = sweep.load_spec(folder / 'robustness.yaml', robot.scenario_names)
    assert len(robustness.runs) == 3 * 100
    assert all(run.mismatch_spread == 0.1 for run in robustness.runs)
    tuning = sweep.load_spec(folder / 'tuning.yaml', robot.scenario_names)
    assert len(tuning.runs) == 5 * 120
    assert {run.seed for run in tuning.runs[:5 * 5 * 3]} == {1}   # the seeds outermost


def _row(key: str, attempt: int, success: bool, max_error: float = 0.01,
         scenario: str = SHORT) -> dict[str, Any]:
    metrics = {'max_error_deg': max_error, 'rms_error_deg': 0.005, 'final_error_deg': -0.002,
               'max_torque': 1.0, 'saturations': 0}
    return {'key': key, 'attempt': attempt, 'parameters': RunParameters(scenario).as_dict(),
            'success': success, 'error': '' if success else 'boom', 'wall_time': 1.0,
            'result': {'joints': {'a_joint': metrics}} if success else None}


def test_store_skips_what_is_done_and_survives_a_cut_line(tmp_path: pathlib.Path) -> None:
    store = sweep.ResultStore(tmp_path, ['a_joint'])
    store.append(_row('ok', 1, True))
    store.append(_row('failed_twice', 1, False))
    store.append(_row('failed_twice', 2, False))
    store.append(_row('failed_once', 1, False))
    with (tmp_path / sweep.RESULTS_JSONL).open('a') as stream:
        stream.write('{"key": "killed", "att')   # the sweep was killed mid-write
    reopened = sweep.ResultStore(tmp_path, ['a_joint'])
    assert [reopened.done(key) for key in ('ok', 'failed_twice', 'failed_once', 'killed')] \
        == [True, True, False, False]
    assert reopened.attempts('failed_once') == 1
    lines = (tmp_path / sweep.RESULTS_CSV).read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith('key,attempt,scenario,')


def test_summary_counts_failures_and_runs_out_of_bound() -> None:
    rows = [_row('a', 1, True, 0.02), _row('b', 1, True, 0.08), _row('c', 1, False),
            _row('c', 2, True, 0.03), _row('d', 1, False), _row('d', 2, False)]
    [summary] = sweep.summarize(rows)
    assert (summary.runs, summary.failed, summary.out_of_bound) == (4, 1, 1)
    [joint] = summary.joints
    assert joint.worst_max_deg == 0.08 and joint.p50_max_deg == 0.03
    assert '| stowage_to_nudge | 4 | 1 | 1 | a_joint | 0.0800 |' in sweep.summary_table([summary])


def test_the_report_tabulates_the_worst_by_the_columns_asked_for() -> None:
    rows = [_row('a', 1, True, 0.02), _row('b', 1, True, 0.08), _row('c', 1, False)]
    rows[1]['parameters']['seed'] = 2
    rows[2]['parameters']['seed'] = 2
    lines = sweep.grouped_table(rows, ['seed']).splitlines()
    assert lines[0].startswith('| seed | runs | failed | out of bound | worst max (deg) |')
    assert lines[2:] == ['| 1 | 1 | 0 | 0 | 0.0200 | 0.0050 | 0.0020 |',
                         '| 2 | 2 | 1 | 1 | 0.0800 | 0.0050 | 0.0020 |']
    with pytest.raises(sweep.SpecError, match="no column kq in the results; the runs' "
                                              'parameters: scenario, seed,'):
        sweep.grouped_table(rows, ['kq'])


# -- sweeps of real runs -------------------------------------------------------------------

@pytest.fixture(scope='module')
def short_description(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """The installed description plus a 2 s motion, so that a run takes seconds."""
    document = yaml.safe_load(default_description_path().read_text())
    document['configurations'].append({'name': 'nudge', 'description': 'two degrees off',
                                       'positions_deg': [0.0, 88.0, 2.0, 0.0],
                                       'source': 'tests/test_sweep.py'})
    document['scenarios'].append({
        'name': SHORT, 'start': 'stowage', 'goal': 'nudge',
        'via_points_deg': [[0.0, 90.0, 0.0, 0.0], [0.0, 88.0, 2.0, 0.0]],
        'segment_times': [2.0], 'acceleration_scale': 0.05, 'source': 'tests/test_sweep.py'})
    path = tmp_path_factory.mktemp('description') / 'short.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _spec_file(folder: pathlib.Path, description: pathlib.Path, document: dict) -> pathlib.Path:
    path = folder / 'spec.yaml'
    path.write_text(yaml.safe_dump({'scenarios': [SHORT], 'description': str(description),
                                    **document}))
    return path


def kapvik_sim(description: pathlib.Path, arguments: list[str]) -> subprocess.CompletedProcess:
    """`kapvik sim` by itself, on a domain of its own, as a user would run it."""
    with domain_coordinator.domain_id() as domain:
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        return subprocess.run([sys.executable, '-m', 'kapvik_bringup.cli', 'sim', SHORT,
                               '--json', '--description', str(description), *arguments],
                              env=environment, capture_output=True, text=True, timeout=300)


def without_wall_clock(result: dict[str, Any]) -> dict[str, Any]:
    return {name: value for name, value in result.items()
            if name not in sweep.WALL_CLOCK_METRICS}


def check_rows_equal_kapvik_sim(rows: list[dict[str, Any]], description: pathlib.Path,
                                arguments: dict[int, list[str]]) -> None:
    """Each run's final row has the metrics `kapvik sim` gives alone, bit for bit."""
    by_seed = {row['parameters']['seed']: row for row in sweep.final_rows(rows)}
    for seed, sim_arguments in arguments.items():
        alone = kapvik_sim(description, sim_arguments)
        row = by_seed[seed]
        if alone.returncode == 0:
            assert row['success'], row['error']
            assert without_wall_clock(row['result']) \
                == without_wall_clock(json.loads(alone.stdout))
        else:
            assert not row['success'] and row['result'] is None
            assert row['error'] in alone.stderr


LOCAL_CASES = [{'seed': 1},
               {'seed': 2, 'kp': 80.0, 'kv': 18.0},
               {'seed': 3, 'mass_scale': 1.1, 'encoder_noise_deg': 0.02},
               {'seed': 4, 'mass_scale': 50.0}]   # refused by kapvik sim: a failing run
LOCAL_ARGUMENTS = {1: ['--seed', '1'],
                   2: ['--seed', '2', '--kp', '80', '--kv', '18'],
                   3: ['--seed', '3', '--mass-scale', '1.1', '--encoder-noise-deg', '0.02'],
                   4: ['--seed', '4', '--mass-scale', '50']}


def test_local_cluster_sweep_matches_kapvik_sim_and_resumes(
        short_description: pathlib.Path, tmp_path: pathlib.Path,
        robot: RobotDescription) -> None:
    spec_path = _spec_file(tmp_path, short_description,
                           {'name': 'local', 'dimensions': {'cases': LOCAL_CASES}})
    spec = sweep.load_spec(spec_path)
    out = tmp_path / 'out'
    finished: list[str] = []
    outcome = sweep.run_sweep(spec, out, robot.joint_names, workers=2,
                              on_row=lambda row: finished.append(row['key']))
    assert (outcome.total, outcome.skipped, outcome.succeeded, outcome.failed) == (4, 0, 3, 1)
    rows = sweep.read_rows(out)
    failing = [row for row in rows if row['parameters']['seed'] == 4]
    assert [row['attempt'] for row in failing] == [1, 2]   # recorded, retried once
    assert all('--mass-scale must be in (0, 10)' in row['error'] for row in failing)
    assert len(finished) == len(rows) == 5
    # the CSV has the same rows, written as they finished
    assert len((out / sweep.RESULTS_CSV).read_text().splitlines()) == 1 + 5
    check_rows_equal_kapvik_sim(rows, short_description, LOCAL_ARGUMENTS)

    again = sweep.run_sweep(spec, out, robot.joint_names, workers=2)
    assert (again.skipped, again.succeeded, again.failed) == (4, 0, 0)
    assert sweep.read_rows(out) == rows

    report = subprocess.run([sys.executable, '-m', 'kapvik_bringup.cli', 'sweep', '--report',
                             str(out)], capture_output=True, text=True, timeout=120)
    assert report.returncode == 0, report.stderr
    assert f'| {SHORT} | 4 | 1 | 0 |' in report.stdout
    assert (out / 'summary.md').is_file() and (out / 'max_error.png').stat().st_size > 1000


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


@contextlib.contextmanager
def dask_cluster() -> Iterator[str]:
    """`dask scheduler` and one `dask worker` as processes of their own on 127.0.0.1."""
    from distributed import Client

    address = f'tcp://127.0.0.1:{_free_port()}'
    port = address.rsplit(':', 1)[1]
    processes = [subprocess.Popen([str(DASK), 'scheduler', '--host', '127.0.0.1', '--port',
                                   port, '--no-dashboard'],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        processes.append(subprocess.Popen(
            [str(DASK), 'worker', address, '--host', '127.0.0.1', '--nthreads', '1',
             '--nworkers', '1', '--no-dashboard'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=120)
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        deadline = time.monotonic() + 30
        for process in reversed(processes):
            try:
                process.wait(timeout=max(deadline - time.monotonic(), 1))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_sweep_on_a_separate_scheduler_and_worker(short_description: pathlib.Path,
                                                  tmp_path: pathlib.Path,
                                                  robot: RobotDescription) -> None:
    spec_path = _spec_file(tmp_path, short_description, {
        'name': 'remote', 'combine': 'random', 'runs': 2, 'draw_seed': 3,
        'dimensions': {'seed': [11, 12], 'mismatch': {'spread': 0.1}}})
    spec = sweep.load_spec(spec_path)
    assert len({run.seed for run in spec.runs}) == 2
    out = tmp_path / 'out'
    with dask_cluster() as address:
        outcome = sweep.run_sweep(spec, out, robot.joint_names, scheduler=address)
    assert (outcome.succeeded, outcome.failed) == (2, 0)
    rows = sweep.read_rows(out)
    for row in rows:   # the drawn plant went into the run, and into its JSON
        mismatch = row['result']['parameters']['mismatch']
        assert mismatch['tool_mass'] != 1.0
        assert row['parameters']['mismatch_spread'] == 0.1
    check_rows_equal_kapvik_sim(rows, short_description, {
        run.seed: ['--seed', str(run.seed), '--mismatch-seed', str(run.mismatch_seed)]
        for run in spec.runs})
