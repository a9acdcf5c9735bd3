"""A sweep's report: summary.md (the worst and percentile errors per scenario and joint,
and, with `--by`, the worst per combination of results columns) and max_error.png (max
error per joint against each swept parameter); swept in slope, the sortie's envelope too
(kapvik_bringup.sweeps.envelope). A mission's row counts like a scenario's:
its errors are those over the whole sortie. matplotlib is imported by the plot only."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
import math
import pathlib
from typing import Any

import numpy as np

from kapvik_bringup.sweeps.store import (
    JOINT_METRICS,
    RESULTS_JSONL,
    RUN_METRICS,
    final_rows,
    flat_row,
    read_rows,
)

# The acceptance of a run (docs/control.md): true error after the first second.
MAX_ERROR_BOUND_DEG = 0.075
RMS_ERROR_BOUND_DEG = 0.0125
SUMMARY_MD = 'summary.md'
MAX_ERROR_PNG = 'max_error.png'


class ReportError(ValueError):
    """The results cannot be reported as asked; the message says why."""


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
    scenario: str             # a scenario or a mission
    runs: int
    failed: int
    out_of_bound: int         # completed runs beyond the max or the RMS bound on some joint
    joints: tuple[JointSummary, ...]


def within_bound(result: Mapping[str, Any]) -> bool:
    return all(metrics['max_error_deg'] <= MAX_ERROR_BOUND_DEG
               and metrics['rms_error_deg'] <= RMS_ERROR_BOUND_DEG
               for metrics in result['joints'].values())


def _results(rows: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The results of the rows that completed."""
    return [row['result'] for row in rows if row['success'] and row['result']]


def summarize(rows: Iterable[Mapping[str, Any]]) -> list[ScenarioSummary]:
    """Per scenario, over the final row of each run: worst and percentile errors per joint,
    the runs that failed and those out of bound."""
    by_scenario: dict[str, list[Mapping[str, Any]]] = {}
    for row in final_rows(rows):
        by_scenario.setdefault(row['parameters']['scenario'], []).append(row)
    summaries = []
    for scenario, group in by_scenario.items():
        results = _results(group)
        joint_names = list(results[0]['joints']) if results else []
        summaries.append(ScenarioSummary(
            scenario=scenario, runs=len(group), failed=len(group) - len(results),
            out_of_bound=sum(not within_bound(result) for result in results),
            joints=tuple(_joint_summary(name, results) for name in joint_names)))
    return summaries


def _joint_summary(name: str, results: Sequence[Mapping[str, Any]]) -> JointSummary:
    metrics = [result['joints'][name] for result in results]
    maxima = np.array([joint['max_error_deg'] for joint in metrics])
    return JointSummary(
        name=name, worst_max_deg=float(maxima.max()),
        p50_max_deg=float(np.percentile(maxima, 50)),
        p95_max_deg=float(np.percentile(maxima, 95)),
        worst_rms_deg=max(joint['rms_error_deg'] for joint in metrics),
        worst_final_deg=max(abs(joint['final_error_deg']) for joint in metrics))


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


def _groups(rows: Iterable[Mapping[str, Any]],
            names: Sequence[str]) -> dict[tuple[Any, ...], list[Mapping[str, Any]]]:
    """The final rows by their values of the named flat_row columns, in the order first
    run."""
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in final_rows(rows):
        flat = flat_row(row)
        unknown = [name for name in names if name not in flat]
        if unknown:
            columns = list(flat)   # key, attempt, the run's parameters, success, ...
            known = columns[columns.index('attempt') + 1:columns.index('success')]
            raise ReportError(f'no column {", ".join(unknown)} in the results; the runs\' '
                              f'parameters: {", ".join(known)}')
        groups.setdefault(tuple(flat[name] for name in names), []).append(row)
    return groups


def grouped_table(rows: Iterable[Mapping[str, Any]], names: Sequence[str]) -> str:
    """A Markdown table of the worst over every joint and scenario per combination of the
    named columns (flat_row names, e.g. controller_node.kp), in the order first run."""
    lines = [f'| {" | ".join(names)} | runs | failed | out of bound | worst max (deg) | '
             'worst RMS (deg) | worst final (deg) |',
             '|' + '---|' * (len(names) + 6)]
    for values, group in _groups(rows, names).items():
        results = _results(group)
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
        raise ReportError(f'{folder / RESULTS_JSONL}: no results')
    text = summary_table(summarize(rows))
    if by:
        text += f'\nWorst by {", ".join(by)}:\n\n' + grouped_table(rows, by)
    (folder / SUMMARY_MD).write_text(f'# Sweep {folder.name}\n\n{text}')
    completed = [row for row in final_rows(rows) if row['success'] and row['result']]
    parameters = swept_parameters(completed)
    if parameters:
        plot_max_error(completed, parameters, folder / MAX_ERROR_PNG)
    finals = final_rows(rows)
    if any(row['parameters'].get('slope') is not None for row in finals):
        from kapvik_bringup.sweeps.envelope import write_envelope
        from kapvik_description import load_description

        text += '\nThe envelope in slope and heading (envelope.md):\n\n' + write_envelope(
            folder, finals, load_description().torque_limits.tolist())
    return text


def plot_max_error(rows: Sequence[Mapping[str, Any]], parameters: Mapping[str, list[float]],
                   path: pathlib.Path) -> None:
    """A scatter of each joint's max error against each parameter (rows: completed)."""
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
