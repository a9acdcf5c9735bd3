"""kapvik sweep on Dask: short sweeps on a LocalCluster and on a separate scheduler and
worker, each row checked against `kapvik sim` run by itself (the spec, the store and the
report alone: test_sweep_spec.py, test_sweep_report.py)."""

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

from kapvik_bringup.sweeps.engine import run_sweep
from kapvik_bringup.sweeps.report import write_report
from kapvik_bringup.sweeps.spec import load_spec
from kapvik_bringup.sweeps.store import RESULTS_CSV, WALL_CLOCK_METRICS, final_rows, read_rows
from kapvik_description import RobotDescription
from kapvik_description.model import default_description_path

SHORT = 'stowage_to_nudge'   # a 2 s motion: a whole run takes a few seconds
SHORT_MISSION = 'nudge_and_back'   # its two legs: SHORT and back
DASK = pathlib.Path(sys.executable).with_name('dask')


# -- sweeps of real runs -------------------------------------------------------------------

@pytest.fixture(scope='module')
def short_description(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """The installed description plus a 2 s motion and a mission there and back, so that a
    run takes seconds."""
    document = yaml.safe_load(default_description_path().read_text())
    document['configurations'].append({'name': 'nudge', 'description': 'two degrees off',
                                       'positions_deg': [0.0, 88.0, 2.0, 0.0],
                                       'source': 'tests/test_sweep.py'})
    document['scenarios'].append({
        'name': SHORT, 'start': 'stowage', 'goal': 'nudge',
        'via_points_deg': [[0.0, 90.0, 0.0, 0.0], [0.0, 88.0, 2.0, 0.0]],
        'segment_times': [2.0], 'acceleration_scale': 0.05, 'source': 'tests/test_sweep.py'})
    document['missions'].append({
        'name': SHORT_MISSION, 'description': 'two degrees off and back', 'start': 'stowage',
        'legs': [{'goal': 'nudge'}, {'goal': 'stowage'}], 'source': 'tests/test_sweep.py'})
    path = tmp_path_factory.mktemp('description') / 'short.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _spec_file(folder: pathlib.Path, description: pathlib.Path, document: dict) -> pathlib.Path:
    path = folder / 'spec.yaml'
    path.write_text(yaml.safe_dump({'scenarios': [SHORT], 'description': str(description)}
                                   | document))
    return path


def kapvik_sim(description: pathlib.Path, arguments: list[str],
               scenario: str = SHORT) -> subprocess.CompletedProcess:
    """`kapvik sim` by itself, on a domain of its own, as a user would run it."""
    with domain_coordinator.domain_id() as domain:
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        return subprocess.run([sys.executable, '-m', 'kapvik_bringup.cli', 'sim', scenario,
                               '--json', '--description', str(description), *arguments],
                              env=environment, capture_output=True, text=True, timeout=300)


def without_wall_clock(result: dict[str, Any]) -> dict[str, Any]:
    """The result without its wall-clock metrics, nor those of a mission's legs."""
    return {name: [without_wall_clock(leg) for leg in value] if name == 'legs' else value
            for name, value in result.items() if name not in WALL_CLOCK_METRICS}


def check_rows_equal_kapvik_sim(rows: list[dict[str, Any]], description: pathlib.Path,
                                arguments: dict[int, list[str]],
                                scenario: str = SHORT) -> None:
    """Each run's final row has the metrics `kapvik sim` gives alone, bit for bit."""
    by_seed = {row['parameters']['seed']: row for row in final_rows(rows)}
    for seed, sim_arguments in arguments.items():
        alone = kapvik_sim(description, sim_arguments, scenario)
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
    spec = load_spec(spec_path)
    out = tmp_path / 'out'
    finished: list[str] = []
    outcome = run_sweep(spec, out, robot.joint_names, workers=2,
                        on_row=lambda row: finished.append(row['key']))
    assert (outcome.total, outcome.skipped, outcome.succeeded, outcome.failed) == (4, 0, 3, 1)
    rows = read_rows(out)
    failing = [row for row in rows if row['parameters']['seed'] == 4]
    assert [row['attempt'] for row in failing] == [1, 2]   # recorded, retried once
    assert all('--mass-scale must be in (0, 10)' in row['error'] for row in failing)
    assert len(finished) == len(rows) == 5
    # the CSV has the same rows, written as they finished
    assert len((out / RESULTS_CSV).read_text().splitlines()) == 1 + 5
    check_rows_equal_kapvik_sim(rows, short_description, LOCAL_ARGUMENTS)

    again = run_sweep(spec, out, robot.joint_names, workers=2)
    assert (again.skipped, again.succeeded, again.failed) == (4, 0, 0)
    assert read_rows(out) == rows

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
    spec = load_spec(spec_path)
    assert len({run.seed for run in spec.runs}) == 2
    out = tmp_path / 'out'
    with dask_cluster() as address:
        outcome = run_sweep(spec, out, robot.joint_names, scheduler=address)
    assert (outcome.succeeded, outcome.failed) == (2, 0)
    rows = read_rows(out)
    for row in rows:   # the drawn plant went into the run, and into its JSON
        mismatch = row['result']['parameters']['mismatch']
        assert mismatch['tool_mass'] != 1.0
        assert row['parameters']['mismatch_spread'] == 0.1
    check_rows_equal_kapvik_sim(rows, short_description, {
        run.seed: ['--seed', str(run.seed), '--mismatch-seed', str(run.mismatch_seed)]
        for run in spec.runs})


def test_a_mission_sweeps_like_a_scenario(short_description: pathlib.Path,
                                          tmp_path: pathlib.Path,
                                          robot: RobotDescription) -> None:
    spec = load_spec(_spec_file(tmp_path, short_description, {
        'name': 'mission', 'scenarios': [SHORT_MISSION], 'dimensions': {'seed': [5]}}))
    out = tmp_path / 'out'
    outcome = run_sweep(spec, out, robot.joint_names, workers=1)
    assert (outcome.succeeded, outcome.failed) == (1, 0)
    [row] = read_rows(out)
    assert row['parameters']['scenario'] == SHORT_MISSION
    assert [leg['goal'] for leg in row['result']['legs']] == ['nudge', 'stowage']
    check_rows_equal_kapvik_sim([row], short_description, {5: ['--seed', '5']},
                                SHORT_MISSION)
    assert f'| {SHORT_MISSION} | 1 | 0 | 0 |' in write_report(out)
