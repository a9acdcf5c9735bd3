"""A sweep's results folder: spec.yaml, results.jsonl (each row as it came) and results.csv
(flat), appended as runs finish so that a killed sweep keeps what it did; run keys (a hash
of a run's parameters and of the description) let the same spec skip the runs done."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import csv
import hashlib
import json
import pathlib
from typing import Any

import yaml

from kapvik_bringup.sweeps.dimensions import RunParameters
from kapvik_bringup.sweeps.spec import SweepSpec

MAX_ATTEMPTS = 2                # a failed run is retried once
RESULTS_JSONL = 'results.jsonl'
RESULTS_CSV = 'results.csv'
SPEC_YAML = 'spec.yaml'
JOINT_METRICS = ('max_error_deg', 'rms_error_deg', 'final_error_deg', 'max_torque',
                 'saturations')
RUN_METRICS = ('ticks', 'sim_duration', 'wall_duration', 'real_time_factor')
# The metrics that depend on the wall clock, not on the run's parameters.
WALL_CLOCK_METRICS = ('wall_duration', 'real_time_factor')
# The model factors of a drawn mismatch that are not per joint.
MISMATCH_FACTORS = ('tool_mass', 'rotor_inertia')

Row = dict[str, Any]


def description_salt(description: pathlib.Path | None) -> str:
    """The hash of the description the runs use (the installed one when None): a changed
    robot makes every run new."""
    if description is None:
        from kapvik_description.model import default_description_path
        description = default_description_path()
    return hashlib.sha256(description.read_bytes()).hexdigest()[:16]


def flat_row(row: Mapping[str, Any]) -> Row:
    """A row as CSV columns: parameters, outcome, every metric, the drawn factors."""
    parameters = dict(row['parameters'])
    for node, name, value in parameters.pop('node_parameters', []):
        parameters[f'{node}.{name}'] = value
    flat: Row = {'key': row['key'], 'attempt': row['attempt'],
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
    for name in MISMATCH_FACTORS:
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
    return columns + [f'mismatch.{name}' for name in MISMATCH_FACTORS]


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

    @classmethod
    def for_spec(cls, spec: SweepSpec, folder: pathlib.Path,
                 joint_names: Sequence[str]) -> ResultStore:
        """The store of the spec's runs in folder, with the spec (expanded) as spec.yaml."""
        store = cls(folder, joint_names, sorted({
            f'{node}.{name}' for run in spec.runs for node, name, _ in run.node_parameters}))
        (folder / SPEC_YAML).write_text(yaml.safe_dump(
            {'name': spec.name, 'scenarios': list(spec.scenarios), 'combine': spec.combine,
             'description': None if spec.description is None else str(spec.description),
             'runs': [run.as_dict() for run in spec.runs]}, sort_keys=False))
        return store

    def attempts(self, key: str) -> int:
        return max((row['attempt'] for row in self.rows if row['key'] == key), default=0)

    def done(self, key: str) -> bool:
        """Succeeded, or failed on its last allowed attempt: nothing left to do."""
        return any(row['key'] == key and (row['success'] or row['attempt'] >= MAX_ATTEMPTS)
                   for row in self.rows)

    def pending(self, runs: Iterable[RunParameters],
                salt: str) -> list[tuple[RunParameters, str]]:
        """The runs not done yet, each with its key (salt: the description's)."""
        keyed = [(run, run.key(salt)) for run in runs]
        return [(run, key) for run, key in keyed if not self.done(key)]

    def append(self, row: Row) -> None:
        with self.jsonl_path.open('a') as stream:
            stream.write(json.dumps(row) + '\n')
        with self.csv_path.open('a', newline='') as stream:
            csv.DictWriter(stream, self.columns, extrasaction='ignore').writerow(
                {name: _csv_value(value) for name, value in flat_row(row).items()})
        self.rows.append(row)


def _csv_value(value: Any) -> Any:
    return repr(value) if isinstance(value, float) else value   # round-trips bit for bit


def read_rows(folder: pathlib.Path) -> list[Row]:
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
