"""A sweep's execution: each run is `kapvik sim SCENARIO --json ...` in a process of its own
on a ROS domain of its own (domain_coordinator, discovery on the worker's host only), as
one Dask task: on a LocalCluster of one worker per core, or on an existing cluster
(`--scheduler`). Rows go to the store as runs finish; a failed or crashed run is recorded
and retried once. Dask is imported by run_sweep only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import contextlib
from dataclasses import dataclass
import json
import math
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import time
from typing import TYPE_CHECKING, Any, TextIO

import yaml

from kapvik_bringup.sweeps.dimensions import RunParameters
from kapvik_bringup.sweeps.spec import SweepSpec
from kapvik_bringup.sweeps.store import MAX_ATTEMPTS, ResultStore, Row, description_salt

if TYPE_CHECKING:
    from distributed import Client

RUN_TIMEOUT = 900.0             # wall s for one run's process


# -- one run (the Dask task) -----------------------------------------------------------------

def sim_command(run: RunParameters, description: pathlib.Path | None,
                params_file: pathlib.Path | None = None) -> list[str]:
    """The `kapvik sim` command line of a run (the venv's Python, so workers need no PATH);
    params_file holds run.params_file() when the run has node parameters."""
    command = [sys.executable, '-m', 'kapvik_bringup.cli', 'sim', run.scenario, '--json',
               *run.sim_arguments()]
    if description is not None:
        command += ['--description', str(description)]
    if params_file is not None:
        command += ['--params-file', str(params_file)]
    return command


def execute_run(run: RunParameters, description: pathlib.Path | None, key: str,
                attempt: int, timeout: float = RUN_TIMEOUT) -> Row:
    """Run one `kapvik sim` in a process of its own on a ROS domain of its own; its row.

    The domain is held (domain_coordinator's port lock) for the whole run, so runs on one
    host never share one, nor a launched graph's (claim_domain); discovery stays on this
    host.
    """
    from kapvik_bringup.domain_lock import claim_domain

    started = time.monotonic()
    row: Row = {'key': key, 'attempt': attempt, 'parameters': run.as_dict(),
                'success': False, 'error': '', 'result': None, 'host': socket.gethostname()}
    with claim_domain() as domain, \
            tempfile.TemporaryDirectory(prefix='kapvik_run_') as folder:
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                           ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        params_file = None
        if run.node_parameters:
            params_file = pathlib.Path(folder) / 'parameters.yaml'
            params_file.write_text(yaml.safe_dump(run.params_file()))
        try:
            completed = subprocess.run(sim_command(run, description, params_file),
                                       env=environment, stdin=subprocess.DEVNULL,
                                       capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            row.update(error=f'timed out after {timeout:.0f} s',
                       wall_time=time.monotonic() - started)
            return row
    row['wall_time'] = time.monotonic() - started
    row.update(_outcome(completed))
    return row


def _outcome(completed: subprocess.CompletedProcess[str]) -> Row:
    """success, error and result of a finished `kapvik sim --json`."""
    try:
        result = json.loads(completed.stdout) if completed.stdout.strip() else None
    except json.JSONDecodeError:
        result = None
    if isinstance(result, dict):
        success = bool(result.get('success')) and completed.returncode == 0
        return {'result': result, 'success': success,
                'error': '' if success
                else f'the goal was not reached: {result.get("message", "")}'}
    lines = [line for line in completed.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if 'error' in line.lower()]
    return {'error': (errors or lines or [''])[-1].strip()
            or f'exit code {completed.returncode}, no output'}


def crash_row(run: RunParameters, key: str, attempt: int, error: BaseException,
              wall_time: float) -> Row:
    """The row of a task that did not return (its worker died, the cluster failed it)."""
    return {'key': key, 'attempt': attempt, 'parameters': run.as_dict(), 'success': False,
            'error': f'{type(error).__name__}: {error}', 'result': None, 'host': '',
            'wall_time': wall_time}


# -- the sweep -------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepOutcome:
    total: int       # runs in the spec
    skipped: int     # done by an earlier sweep into the same folder
    succeeded: int   # this time
    failed: int      # this time, after the retry


class Progress:
    """Runs done, failed and the estimated time left, on one line (stderr)."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.started = time.monotonic()
        self.stream = stream
        self.tty = stream is not None and stream.isatty()

    def update(self, success: bool) -> None:
        self.done += 1
        self.failed += not success
        self.show()

    def text(self) -> str:
        elapsed = time.monotonic() - self.started
        left = (self.total - self.done) * elapsed / self.done if self.done else math.nan
        width = 30
        filled = width * self.done // max(self.total, 1)
        eta = '?' if math.isnan(left) else _duration(left)
        return (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} runs, '
                f'{self.failed} failed, {_duration(elapsed)} elapsed, ~{eta} left')

    def show(self) -> None:
        if self.stream is None:
            return
        end = '' if self.tty and self.done < self.total else '\n'
        self.stream.write(('\r' if self.tty else '') + self.text() + end)
        self.stream.flush()


def _duration(seconds: float) -> str:
    minutes, seconds = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f'{hours}h{minutes:02d}m' if hours else f'{minutes}m{seconds:02d}s'


def run_sweep(spec: SweepSpec, out: pathlib.Path, joint_names: Sequence[str], *,
              workers: int | None = None, scheduler: str | None = None,
              timeout: float = RUN_TIMEOUT, progress: TextIO | None = None,
              on_row: Callable[[Row], None] | None = None) -> SweepOutcome:
    """Run the spec's runs not done yet in out; rows are written as they finish.

    workers: LocalCluster size (default: one per core); scheduler: the address of an
    existing Dask scheduler instead (its workers need this package installed).
    """
    store = ResultStore.for_spec(spec, out, joint_names)
    pending = store.pending(spec.runs, description_salt(spec.description))
    skipped = len(spec.runs) - len(pending)
    succeeded = failed = 0
    if pending:
        with dask_client(workers, scheduler) as client:
            rows = _finished_rows(client, spec.description, pending, store, timeout)
            bar = Progress(len(pending), progress)
            for row in rows:
                if on_row is not None:
                    on_row(row)
                if row['success'] or row['attempt'] >= MAX_ATTEMPTS:
                    succeeded += bool(row['success'])
                    failed += not row['success']
                    bar.update(bool(row['success']))
    return SweepOutcome(total=len(spec.runs), skipped=skipped, succeeded=succeeded,
                        failed=failed)


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Iterator[Client]:
    """A client of a new LocalCluster of workers processes (default: one per core), or of
    the existing scheduler; both closed on exit."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    # No dashboard; the scheduler's HTTP routes (health, metrics) on a free local port
    # rather than 8787 (another sweep or test may hold it).
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                      processes=True, dashboard_address=None,
                      scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def _finished_rows(client: Client, description: pathlib.Path | None,
                   pending: Sequence[tuple[RunParameters, str]], store: ResultStore,
                   timeout: float) -> Iterator[Row]:
    """Submits the pending runs in order and yields each row as it is stored, the failed
    ones resubmitted until MAX_ATTEMPTS."""
    from distributed import as_completed

    tasks: dict[Any, tuple[RunParameters, str, int, float]] = {}

    def submit(run: RunParameters, key: str, attempt: int) -> Any:
        future = client.submit(execute_run, run, description, key, attempt, timeout,
                               key=f'kapvik-run-{key}-{attempt}', pure=False)
        tasks[future] = (run, key, attempt, time.monotonic())
        return future

    queue = as_completed([submit(run, key, store.attempts(key) + 1) for run, key in pending])
    for future in queue:
        run, key, attempt, submitted = tasks.pop(future)
        try:
            row = future.result()
        except Exception as error:   # the worker died or the cluster gave up on it
            row = crash_row(run, key, attempt, error, time.monotonic() - submitted)
        store.append(row)
        if not row['success'] and attempt < MAX_ATTEMPTS:
            queue.add(submit(run, key, attempt + 1))
        yield row
