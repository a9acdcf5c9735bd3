"""Sweeps: many `kapvik sim` runs over combinations of parameters, as Dask tasks.

A spec (YAML) names the scenarios and the dimensions to combine, as a grid (every
combination) or as N random draws per scenario:

    name: robustness
    scenarios: all                  # or a list of scenario names
    description: null               # a description YAML, relative to the spec (null: installed)
    combine: random                 # grid (default) or random
    runs: 100                       # random: draws per scenario
    draw_seed: 1                    # random: seed of the draws
    dimensions:
      seed: [1, 2, 3]               # encoder noise seed
      mass_scale: [0.9, 1.1]        # uniform plant scales (sim --mass-scale / --friction-scale)
      friction_scale: {low: 0.9, high: 1.1}   # random only: a uniform range
      kp: [100.0]                   # controller gains
      kv: [20.0]
      encoder_noise_deg: [0.025]
      sample_mass: [0.07, 0.14, 0.28]  # kg in the scoop (sim --sample-mass)
      mismatch: {spread: 0.1, draws: 100}     # per-joint factors within +-spread; grid:
                                              # draws 1..N, random: a draw per run
      cases:                        # grid: points of several parameters, one dimension
        - {mass_scale: 1.1, friction_scale: 1.1}
      node_parameters:              # any node parameters, as a params file per run
        - {controller_node: {acceleration_noise: 2.0e-3, disturbance_drift: 6.0e-4}}

A grid combines the dimensions in the order written, the first outermost, the scenario
innermost; Dask starts the runs in that order, so a sweep stopped early has covered the
first values of the first dimension (put the seeds first for a table of fewer seeds).

Each run is `kapvik sim SCENARIO --json ...` in a process of its own on a ROS domain of its
own (domain_coordinator, discovery on the worker's host only), as one Dask task: on a
LocalCluster of one worker per core, or on an existing cluster (`--scheduler`). Rows are
appended to results.jsonl and results.csv as runs finish, so a killed sweep keeps what it
did; a run key (the hash of its parameters and of the description) lets the same spec
skip the runs already done. A failed or crashed run is recorded and retried once.

Spec parsing and run expansion are pure (no Dask, no ROS); Dask is imported by run_sweep.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
import csv
import dataclasses
from dataclasses import dataclass
import hashlib
import itertools
import json
import math
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any, TextIO

import numpy as np
import yaml

COMBINE_MODES = ('grid', 'random')
MAX_ATTEMPTS = 2                # a failed run is retried once
RUN_TIMEOUT = 900.0             # wall s for one run's process
RESULTS_JSONL = 'results.jsonl'
RESULTS_CSV = 'results.csv'
# The acceptance of a run (docs/control.md): true error after the first second.
MAX_ERROR_BOUND_DEG = 0.075
RMS_ERROR_BOUND_DEG = 0.0125
JOINT_METRICS = ('max_error_deg', 'rms_error_deg', 'final_error_deg', 'max_torque',
                 'saturations')
RUN_METRICS = ('ticks', 'sim_duration', 'wall_duration', 'real_time_factor')
# The metrics that depend on the wall clock, not on the run's parameters.
WALL_CLOCK_METRICS = ('wall_duration', 'real_time_factor')


class SpecError(ValueError):
    """The sweep spec is malformed; the message names the field."""


# -- runs ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunParameters:
    """One run of a sweep: `kapvik sim` options; None leaves the description's value."""

    scenario: str
    seed: int = 1
    mass_scale: float = 1.0
    friction_scale: float = 1.0
    kp: float | None = None
    kv: float | None = None
    encoder_noise_deg: float | None = None
    sample_mass: float | None = None   # kg (sim --sample-mass); None: as kapvik sim
    mismatch_spread: float = 0.0
    mismatch_seed: int | None = None   # None: no per-joint mismatch
    # (node, parameter, value) triples, sorted: a params file for the run's nodes
    node_parameters: tuple[tuple[str, str, Any], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, 'node_parameters', tuple(sorted(
            tuple(entry) for entry in self.node_parameters)))

    def as_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values['node_parameters'] = [list(entry) for entry in self.node_parameters]
        return values

    def params_file(self) -> dict[str, Any]:
        """The ROS 2 params file document of node_parameters."""
        document: dict[str, Any] = {}
        for node, name, value in self.node_parameters:
            document.setdefault(node, {'ros__parameters': {}})['ros__parameters'][name] = value
        return document

    def key(self, salt: str = '') -> str:
        """The run's identity: a hash of its parameters and of salt (the description)."""
        text = json.dumps({'parameters': self.as_dict(), 'salt': salt}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def sim_arguments(self) -> list[str]:
        """`kapvik sim` arguments after the scenario."""
        arguments = ['--seed', str(self.seed), '--mass-scale', repr(self.mass_scale),
                     '--friction-scale', repr(self.friction_scale)]
        for flag, value in (('--kp', self.kp), ('--kv', self.kv),
                            ('--encoder-noise-deg', self.encoder_noise_deg),
                            ('--sample-mass', self.sample_mass)):
            if value is not None:
                arguments += [flag, repr(value)]
        if self.mismatch_seed is not None:
            arguments += ['--mismatch-seed', str(self.mismatch_seed),
                          '--mismatch-spread', repr(self.mismatch_spread)]
        return arguments


@dataclass(frozen=True)
class SweepSpec:
    name: str
    scenarios: tuple[str, ...]
    combine: str
    runs: tuple[RunParameters, ...]
    description: pathlib.Path | None   # None: the installed description


SCALAR_DIMENSIONS: Mapping[str, type] = {
    'seed': int, 'mass_scale': float, 'friction_scale': float, 'kp': float, 'kv': float,
    'encoder_noise_deg': float, 'sample_mass': float}
DIMENSIONS = tuple(SCALAR_DIMENSIONS) + ('mismatch', 'cases', 'node_parameters')


def load_spec(path: pathlib.Path, scenario_names: Sequence[str] | None = None) -> SweepSpec:
    """Read and expand a spec; scenario names default to those of its description."""
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SpecError(f'{path}: {error}') from None
    if scenario_names is None:
        from kapvik_description import DescriptionError, load_description

        description = document.get('description') if isinstance(document, Mapping) else None
        try:
            robot = load_description(None if not isinstance(description, str)
                                     else path.parent / description)
        except DescriptionError as error:
            raise SpecError(f'description: {error}') from None
        scenario_names = robot.scenario_names
    return parse_spec(document, scenario_names, base=path.parent)


def parse_spec(document: Any, scenario_names: Sequence[str],
               base: pathlib.Path = pathlib.Path('.')) -> SweepSpec:
    """A validated spec with its runs expanded (scenario names: of the description)."""
    if not isinstance(document, Mapping):
        raise SpecError('a sweep spec must be a mapping')
    unknown = set(document) - {'name', 'scenarios', 'description', 'combine', 'runs',
                               'draw_seed', 'dimensions'}
    if unknown:
        raise SpecError(f'unknown keys {sorted(unknown)}')
    name = document.get('name', 'sweep')
    if not isinstance(name, str) or not name or '/' in name:
        raise SpecError(f'name must be a file-name-like string, got {name!r}')
    scenarios = _scenarios(document.get('scenarios', 'all'), scenario_names)
    combine = document.get('combine', 'grid')
    if combine not in COMBINE_MODES:
        raise SpecError(f'combine must be one of {COMBINE_MODES}, got {combine!r}')
    dimensions = document.get('dimensions') or {}
    if not isinstance(dimensions, Mapping) or set(dimensions) - set(DIMENSIONS):
        raise SpecError(f'dimensions must map some of {DIMENSIONS} to values, got '
                        f'{dimensions!r}')
    description = document.get('description')
    if description is not None and not isinstance(description, str):
        raise SpecError(f'description must be a path, got {description!r}')
    if combine == 'grid':
        if 'runs' in document or 'draw_seed' in document:
            raise SpecError('runs and draw_seed are for combine: random')
        runs = _grid(scenarios, dimensions)
    else:
        count = document.get('runs')
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise SpecError(f'combine: random needs runs (draws per scenario) >= 1, '
                            f'got {count!r}')
        draw_seed = document.get('draw_seed', 0)
        if isinstance(draw_seed, bool) or not isinstance(draw_seed, int):
            raise SpecError(f'draw_seed must be an integer, got {draw_seed!r}')
        runs = _random(scenarios, dimensions, count, draw_seed)
    return SweepSpec(name=name, scenarios=scenarios, combine=combine, runs=tuple(runs),
                     description=None if description is None
                     else (base / description).resolve())


def _scenarios(value: Any, known: Sequence[str]) -> tuple[str, ...]:
    names = list(known) if value == 'all' else value
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, list) or not names \
            or not all(isinstance(item, str) for item in names):
        raise SpecError(f"scenarios must be 'all' or a list of names, got {value!r}")
    missing = [item for item in names if item not in known]
    if missing:
        raise SpecError(f'unknown scenarios {missing}; known: {", ".join(known)}')
    return tuple(names)


def _scalar(name: str, value: Any) -> Any:
    kind = SCALAR_DIMENSIONS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or (kind is int and not isinstance(value, int)) or not math.isfinite(value):
        what = 'an integer' if kind is int else 'a number'
        raise SpecError(f'dimensions.{name}: {value!r} is not {what}')
    return kind(value)


def _values(name: str, value: Any) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise SpecError(f'dimensions.{name} must be a non-empty list, got {value!r}')
    return [_scalar(name, item) for item in value]


def _mismatch(value: Any, random: bool) -> tuple[float, int | None]:
    """(spread, draws): draws is None in random mode (a draw per run)."""
    if not isinstance(value, Mapping) or 'spread' not in value:
        raise SpecError(f'dimensions.mismatch must be {{spread: X, draws: N}}, got {value!r}')
    spread = value['spread']
    if isinstance(spread, bool) or not isinstance(spread, (int, float)) \
            or not 0.0 <= spread < 1.0:
        raise SpecError(f'dimensions.mismatch.spread must be in [0, 1), got {spread!r}')
    if random:
        if set(value) != {'spread'}:
            raise SpecError('dimensions.mismatch in combine: random takes only spread')
        return float(spread), None
    draws = value.get('draws')
    if set(value) != {'spread', 'draws'} or isinstance(draws, bool) \
            or not isinstance(draws, int) or draws < 1:
        raise SpecError(f'dimensions.mismatch needs draws >= 1 in a grid, got {value!r}')
    return float(spread), draws


def _cases(value: Any) -> list[dict[str, Any]]:
    if not isinstance(value, list) or not value:
        raise SpecError(f'dimensions.cases must be a non-empty list of mappings, got {value!r}')
    result = []
    for index, case in enumerate(value):
        if not isinstance(case, Mapping) or not case or set(case) - set(SCALAR_DIMENSIONS):
            raise SpecError(f'dimensions.cases[{index}] must map some of '
                            f'{tuple(SCALAR_DIMENSIONS)} to values, got {case!r}')
        result.append({name: _scalar(name, item) for name, item in case.items()})
    return result


def _grid(scenarios: Sequence[str], dimensions: Mapping[str, Any]) -> list[RunParameters]:
    """Every combination, the dimensions in the order written (the first outermost), the
    scenario innermost."""
    axes: list[list[dict[str, Any]]] = []
    for name, value in dimensions.items():
        if name in SCALAR_DIMENSIONS:
            axes.append([{name: item} for item in _values(name, value)])
        elif name == 'cases':
            cases = _cases(value)
            clash = {key for case in cases for key in case} & set(dimensions)
            if clash:
                raise SpecError(f'{sorted(clash)} are both a dimension and in cases')
            axes.append(cases)
        elif name == 'mismatch':
            spread, draws = _mismatch(value, random=False)
            assert draws is not None
            axes.append([{'mismatch_spread': spread, 'mismatch_seed': draw}
                         for draw in range(1, draws + 1)])
        else:
            axes.append([{'node_parameters': entry} for entry in _node_parameters(value)])
    axes.append([{'scenario': scenario} for scenario in scenarios])
    runs = []
    for combination in itertools.product(*axes):
        fields: dict[str, Any] = {}
        for part in combination:
            fields.update(part)
        runs.append(RunParameters(**fields))
    return runs


def _node_parameters(value: Any) -> list[tuple[tuple[str, str, Any], ...]]:
    """Each {node: {parameter: value}} of the list as sorted (node, parameter, value)."""
    if not isinstance(value, list) or not value:
        raise SpecError(f'dimensions.node_parameters must be a non-empty list, got {value!r}')
    result = []
    for index, entry in enumerate(value):
        field = f'dimensions.node_parameters[{index}]'
        if not isinstance(entry, Mapping) or not all(
                isinstance(node, str) and isinstance(values, Mapping) and values
                for node, values in entry.items()):
            raise SpecError(f'{field} must map node names to {{parameter: value}}, '
                            f'got {entry!r}')
        triples = []
        for node, values in entry.items():
            for name, item in values.items():
                if not isinstance(name, str) or not isinstance(item, (bool, int, float, str)):
                    raise SpecError(f'{field}.{node}.{name}: {item!r} is not a parameter '
                                    f'value (bool, number, string)')
                triples.append((node, name, item))
        result.append(tuple(sorted(triples)))
    return result


def _random(scenarios: Sequence[str], dimensions: Mapping[str, Any], count: int,
            draw_seed: int) -> list[RunParameters]:
    if 'cases' in dimensions:
        raise SpecError('dimensions.cases is for combine: grid')
    generator = np.random.default_rng(draw_seed)
    spread = _mismatch(dimensions['mismatch'], random=True)[0] \
        if 'mismatch' in dimensions else None
    runs = []
    for scenario in scenarios:
        for _ in range(count):
            fields: dict[str, Any] = {}
            for name in SCALAR_DIMENSIONS:
                if name in dimensions:
                    fields[name] = _draw(name, dimensions[name], generator)
            if spread is not None:
                fields.update(mismatch_spread=spread,
                              mismatch_seed=int(generator.integers(0, 2 ** 31)))
            if 'node_parameters' in dimensions:
                choices = _node_parameters(dimensions['node_parameters'])
                fields['node_parameters'] = choices[int(generator.integers(0, len(choices)))]
            runs.append(RunParameters(scenario=scenario, **fields))
    return runs


def _draw(name: str, value: Any, generator: np.random.Generator) -> Any:
    """One value: a list is chosen from uniformly, {low, high} drawn uniformly (integers
    inclusive)."""
    if isinstance(value, Mapping):
        if set(value) != {'low', 'high'}:
            raise SpecError(f'dimensions.{name} must be a list or {{low, high}}, got {value!r}')
        low, high = _scalar(name, value['low']), _scalar(name, value['high'])
        if low > high:
            raise SpecError(f'dimensions.{name}: low {low} > high {high}')
        if SCALAR_DIMENSIONS[name] is int:
            return int(generator.integers(low, high + 1))
        return float(generator.uniform(low, high))
    values = _values(name, value)
    return values[int(generator.integers(0, len(values)))]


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
                attempt: int, timeout: float = RUN_TIMEOUT) -> dict[str, Any]:
    """Run one `kapvik sim` in a process of its own on a ROS domain of its own; its row.

    The domain is held (domain_coordinator's port lock) for the whole run, so runs on one
    host never share one; discovery stays on this host.
    """
    import domain_coordinator

    started = time.monotonic()
    row: dict[str, Any] = {'key': key, 'attempt': attempt, 'parameters': run.as_dict(),
                           'success': False, 'error': '', 'result': None,
                           'host': socket.gethostname()}
    with domain_coordinator.domain_id() as domain, \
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
    try:
        result = json.loads(completed.stdout) if completed.stdout.strip() else None
    except json.JSONDecodeError:
        result = None
    if isinstance(result, dict):
        row['result'] = result
        row['success'] = bool(result.get('success')) and completed.returncode == 0
        if not row['success']:
            row['error'] = f'the goal was not reached: {result.get("message", "")}'
    else:
        lines = [line for line in completed.stderr.splitlines() if line.strip()]
        errors = [line for line in lines if 'error' in line.lower()]
        row['error'] = (errors or lines or [''])[-1].strip() \
            or f'exit code {completed.returncode}, no output'
    return row


def crash_row(run: RunParameters, key: str, attempt: int, error: BaseException,
              wall_time: float) -> dict[str, Any]:
    """The row of a task that did not return (its worker died, the cluster failed it)."""
    return {'key': key, 'attempt': attempt, 'parameters': run.as_dict(), 'success': False,
            'error': f'{type(error).__name__}: {error}', 'result': None, 'host': '',
            'wall_time': wall_time}


# -- results ---------------------------------------------------------------------------------

def flat_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row as CSV columns: parameters, outcome, every metric, the drawn factors."""
    parameters = dict(row['parameters'])
    for node, name, value in parameters.pop('node_parameters', []):
        parameters[f'{node}.{name}'] = value
    flat: dict[str, Any] = {'key': row['key'], 'attempt': row['attempt'],
                            **parameters, 'success': row['success'],
                            'error': row['error'], 'wall_time': row.get('wall_time'),
                            'host': row.get('host', '')}
    result = row.get('result') or {}
    flat['message'] = result.get('message', '')
    for name in RUN_METRICS:
        flat[name] = result.get(name)
    for joint, metrics in (result.get('joints') or {}).items():
        for name in JOINT_METRICS:
            flat[f'{joint}.{name}'] = metrics.get(name)
    mismatch = (result.get('parameters') or {}).get('mismatch') or {}
    for joint, factors in (mismatch.get('joints') or {}).items():
        for name, value in factors.items():
            flat[f'mismatch.{joint}.{name}'] = value
    for name in ('tool_mass', 'rotor_inertia'):
        if name in mismatch:
            flat[f'mismatch.{name}'] = mismatch[name]
    return flat


def csv_columns(joint_names: Sequence[str], node_parameters: Sequence[str] = ()) -> list[str]:
    """node_parameters: the `node.parameter` columns the runs set."""
    from kapvik_dynamics.mismatch import JOINT_FACTORS

    fields = [name for name in RunParameters.__dataclass_fields__ if name != 'node_parameters']
    columns = ['key', 'attempt', *fields, *node_parameters, 'success', 'error',
               'wall_time', 'host', 'message', *RUN_METRICS]
    columns += [f'{joint}.{name}' for joint in joint_names for name in JOINT_METRICS]
    columns += [f'mismatch.{joint}.{name}' for joint in joint_names for name in JOINT_FACTORS]
    return columns + ['mismatch.tool_mass', 'mismatch.rotor_inertia']


class ResultStore:
    """results.jsonl (the rows as they are) and results.csv (flat), appended per row."""

    def __init__(self, folder: pathlib.Path, joint_names: Sequence[str],
                 node_parameters: Sequence[str] = ()) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = folder / RESULTS_JSONL
        self.csv_path = folder / RESULTS_CSV
        self.rows = read_rows(folder)
        if self.csv_path.is_file() and self.csv_path.stat().st_size:
            with self.csv_path.open(newline='') as stream:
                self.columns = next(csv.reader(stream))
        else:
            self.columns = csv_columns(joint_names, node_parameters)
            with self.csv_path.open('w', newline='') as stream:
                csv.writer(stream).writerow(self.columns)

    def attempts(self, key: str) -> int:
        return max((row['attempt'] for row in self.rows if row['key'] == key), default=0)

    def done(self, key: str) -> bool:
        """Succeeded, or failed on its last allowed attempt: nothing left to do."""
        return any(row['key'] == key and (row['success'] or row['attempt'] >= MAX_ATTEMPTS)
                   for row in self.rows)

    def append(self, row: dict[str, Any]) -> None:
        with self.jsonl_path.open('a') as stream:
            stream.write(json.dumps(row) + '\n')
        with self.csv_path.open('a', newline='') as stream:
            csv.DictWriter(stream, self.columns, extrasaction='ignore').writerow(
                {name: _csv_value(value) for name, value in flat_row(row).items()})
        self.rows.append(row)


def _csv_value(value: Any) -> Any:
    return repr(value) if isinstance(value, float) else value   # round-trips bit for bit


def read_rows(folder: pathlib.Path) -> list[dict[str, Any]]:
    """Every row of results.jsonl; a line cut short by a kill is skipped."""
    path = folder / RESULTS_JSONL
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return rows


def final_rows(rows: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """One row per run key: its last attempt."""
    latest: dict[str, Mapping[str, Any]] = {}
    for row in rows:
        if row['key'] not in latest or row['attempt'] >= latest[row['key']]['attempt']:
            latest[row['key']] = row
    return list(latest.values())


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


def description_salt(description: pathlib.Path | None) -> str:
    """The hash of the description the runs use (the installed one when None): a changed
    robot makes every run new."""
    if description is None:
        from kapvik_description.model import default_description_path
        description = default_description_path()
    return hashlib.sha256(description.read_bytes()).hexdigest()[:16]


def run_sweep(spec: SweepSpec, out: pathlib.Path, joint_names: Sequence[str], *,
              workers: int | None = None, scheduler: str | None = None,
              timeout: float = RUN_TIMEOUT, progress: TextIO | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None) -> SweepOutcome:
    """Run the spec's runs not done yet in out; rows are written as they finish.

    workers: LocalCluster size (default: one per core); scheduler: the address of an
    existing Dask scheduler instead (its workers need this package installed).
    """
    salt = description_salt(spec.description)
    store = ResultStore(out, joint_names, sorted({
        f'{node}.{name}' for run in spec.runs for node, name, _ in run.node_parameters}))
    (out / 'spec.yaml').write_text(yaml.safe_dump(
        {'name': spec.name, 'scenarios': list(spec.scenarios), 'combine': spec.combine,
         'description': None if spec.description is None else str(spec.description),
         'runs': [run.as_dict() for run in spec.runs]}, sort_keys=False))
    pending = [(run, run.key(salt)) for run in spec.runs]
    pending = [(run, key) for run, key in pending if not store.done(key)]
    skipped = len(spec.runs) - len(pending)
    if not pending:
        return SweepOutcome(total=len(spec.runs), skipped=skipped, succeeded=0, failed=0)

    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        # No dashboard; the scheduler's HTTP routes (health, metrics) on a free local port
        # rather than 8787 (another sweep or test may hold it).
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    bar = Progress(len(pending), progress)
    succeeded = failed = 0
    try:
        tasks: dict[Any, tuple[RunParameters, str, int, float]] = {}

        def submit(run: RunParameters, key: str, attempt: int) -> Any:
            future = client.submit(execute_run, run, spec.description, key, attempt, timeout,
                                   key=f'kapvik-run-{key}-{attempt}', pure=False)
            tasks[future] = (run, key, attempt, time.monotonic())
            return future

        queue = as_completed([submit(run, key, store.attempts(key) + 1)
                              for run, key in pending])
        for future in queue:
            run, key, attempt, submitted = tasks.pop(future)
            try:
                row = future.result()
            except Exception as error:   # the worker died or the cluster gave up on it
                row = crash_row(run, key, attempt, error, time.monotonic() - submitted)
            store.append(row)
            if on_row is not None:
                on_row(row)
            if not row['success'] and attempt < MAX_ATTEMPTS:
                queue.add(submit(run, key, attempt + 1))
                continue
            succeeded += bool(row['success'])
            failed += not row['success']
            bar.update(bool(row['success']))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepOutcome(total=len(spec.runs), skipped=skipped, succeeded=succeeded,
                        failed=failed)


# -- the report ------------------------------------------------------------------------------

@dataclass(frozen=True)
class JointSummary:
    name: str
    worst_max_deg: float
    p50_max_deg: float
    p95_max_deg: float
    worst_rms_deg: float
    worst_final_deg: float    # largest |final error|


@dataclass(frozen=True)
class ScenarioSummary:
    scenario: str
    runs: int
    failed: int
    out_of_bound: int         # completed runs beyond the max or the RMS bound on some joint
    joints: tuple[JointSummary, ...]


def within_bound(result: Mapping[str, Any]) -> bool:
    return all(metrics['max_error_deg'] <= MAX_ERROR_BOUND_DEG
               and metrics['rms_error_deg'] <= RMS_ERROR_BOUND_DEG
               for metrics in result['joints'].values())


def summarize(rows: Iterable[Mapping[str, Any]]) -> list[ScenarioSummary]:
    """Per scenario, over the final row of each run: worst and percentile errors per joint,
    the runs that failed and those out of bound."""
    by_scenario: dict[str, list[Mapping[str, Any]]] = {}
    for row in final_rows(rows):
        by_scenario.setdefault(row['parameters']['scenario'], []).append(row)
    summaries = []
    for scenario, group in by_scenario.items():
        results = [row['result'] for row in group if row['success'] and row['result']]
        joint_names = list(results[0]['joints']) if results else []
        joints = []
        for name in joint_names:
            maxima = np.array([result['joints'][name]['max_error_deg'] for result in results])
            joints.append(JointSummary(
                name=name, worst_max_deg=float(maxima.max()),
                p50_max_deg=float(np.percentile(maxima, 50)),
                p95_max_deg=float(np.percentile(maxima, 95)),
                worst_rms_deg=max(result['joints'][name]['rms_error_deg'] for result in results),
                worst_final_deg=max(abs(result['joints'][name]['final_error_deg'])
                                    for result in results)))
        summaries.append(ScenarioSummary(
            scenario=scenario, runs=len(group), failed=len(group) - len(results),
            out_of_bound=sum(not within_bound(result) for result in results),
            joints=tuple(joints)))
    return summaries


def summary_table(summaries: Sequence[ScenarioSummary]) -> str:
    """A Markdown table: one line per scenario and joint."""
    lines = [f'Bound: true error max {MAX_ERROR_BOUND_DEG} deg after 1 s, RMS '
             f'{RMS_ERROR_BOUND_DEG} deg.', '',
             '| scenario | runs | failed | out of bound | joint | worst max (deg) | '
             'median max | 95 % max | worst RMS (deg) | worst final (deg) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for summary in summaries:
        for index, joint in enumerate(summary.joints):
            head = (f'{summary.scenario} | {summary.runs} | {summary.failed} | '
                    f'{summary.out_of_bound}') if index == 0 else ' | | |'
            lines.append(f'| {head} | {joint.name} | {joint.worst_max_deg:.4f} | '
                         f'{joint.p50_max_deg:.4f} | {joint.p95_max_deg:.4f} | '
                         f'{joint.worst_rms_deg:.4f} | {joint.worst_final_deg:.4f} |')
        if not summary.joints:
            lines.append(f'| {summary.scenario} | {summary.runs} | {summary.failed} | 0 | '
                         '| | | | | |')
    return '\n'.join(lines) + '\n'


def swept_parameters(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[float]]:
    """Each numeric parameter (and drawn mismatch factor) that varies over the completed
    runs, with its value per run (in the order of the rows)."""
    columns: dict[str, list[float]] = {}
    flats = [flat_row(row) for row in rows]
    for name in flats[0] if flats else []:
        if name in ('attempt', 'wall_time', 'mismatch_seed', *RUN_METRICS) \
                or name.split('.')[-1] in JOINT_METRICS:
            continue
        values = [flat.get(name) for flat in flats]
        numbers = [float(value) for value in values
                   if isinstance(value, (int, float)) and not isinstance(value, bool)]
        if len(numbers) == len(values) and len(set(numbers)) > 1:
            columns[name] = numbers
    return columns


def grouped_table(rows: Iterable[Mapping[str, Any]], names: Sequence[str]) -> str:
    """A Markdown table of the worst over every joint and scenario per combination of the
    named columns (flat_row names, e.g. controller_node.kp), in the order first run."""
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in final_rows(rows):
        flat = flat_row(row)
        unknown = [name for name in names if name not in flat]
        if unknown:
            columns = list(flat)   # key, attempt, the run's parameters, success, ...
            known = columns[columns.index('attempt') + 1:columns.index('success')]
            raise SpecError(f'no column {", ".join(unknown)} in the results; the runs\' '
                            f'parameters: {", ".join(known)}')
        groups.setdefault(tuple(flat[name] for name in names), []).append(row)
    lines = [f'| {" | ".join(names)} | runs | failed | out of bound | worst max (deg) | '
             'worst RMS (deg) | worst final (deg) |',
             '|' + '---|' * (len(names) + 6)]
    for values, group in groups.items():
        results = [row['result'] for row in group if row['success'] and row['result']]
        joints = [metrics for result in results for metrics in result['joints'].values()]
        worst = [max((metrics[name] for metrics in joints), default=math.nan, key=abs)
                 for name in ('max_error_deg', 'rms_error_deg', 'final_error_deg')]
        cells = [f'{value:g}' if isinstance(value, float) else str(value) for value in values]
        lines.append(f'| {" | ".join(cells)} | {len(group)} | {len(group) - len(results)} | '
                     f'{sum(not within_bound(result) for result in results)} | '
                     f'{worst[0]:.4f} | {worst[1]:.4f} | {abs(worst[2]):.4f} |')
    return '\n'.join(lines) + '\n'


def write_report(folder: pathlib.Path, by: Sequence[str] = ()) -> str:
    """summary.md and max_error.png (max error per joint against each swept parameter) in
    folder; the summary's text. by: columns to tabulate the worst runs by as well."""
    rows = read_rows(folder)
    if not rows:
        raise SpecError(f'{folder / RESULTS_JSONL}: no results')
    summaries = summarize(rows)
    text = summary_table(summaries)
    if by:
        text += f'\nWorst by {", ".join(by)}:\n\n' + grouped_table(rows, by)
    (folder / 'summary.md').write_text(f'# Sweep {folder.name}\n\n{text}')
    completed = [row for row in final_rows(rows) if row['success'] and row['result']]
    parameters = swept_parameters(completed)
    if parameters:
        _plot(completed, parameters, folder / 'max_error.png')
    return text


def _plot(rows: Sequence[Mapping[str, Any]], parameters: Mapping[str, list[float]],
          path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    joint_names = list(rows[0]['result']['joints'])
    count = len(parameters)
    columns = min(4, count)
    lines = math.ceil(count / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.0 * columns, 3.0 * lines),
                                squeeze=False)
    for axis, (name, values) in zip(list(axes.flat)[:count], parameters.items(), strict=True):
        for joint in joint_names:
            errors = [row['result']['joints'][joint]['max_error_deg'] for row in rows]
            axis.scatter(values, errors, s=8, label=joint.removesuffix('_joint'))
        axis.axhline(MAX_ERROR_BOUND_DEG, color='red', linewidth=0.8)
        axis.set_xlabel(name, fontsize=8)
        axis.set_ylabel('max error (deg)', fontsize=8)
        axis.tick_params(labelsize=7)
    for axis in list(axes.flat)[count:]:
        axis.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
