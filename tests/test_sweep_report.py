"""A sweep's results store and report (pure): skipping done runs, the summary tables, a
mission's row beside a scenario's."""

from __future__ import annotations

import pathlib
from typing import Any

import pytest

from kapvik_bringup.sweeps.dimensions import RunParameters
from kapvik_bringup.sweeps.report import (
    ReportError,
    grouped_table,
    summarize,
    summary_table,
    swept_parameters,
    write_report,
)
from kapvik_bringup.sweeps.store import RESULTS_CSV, RESULTS_JSONL, ResultStore, flat_row

SHORT = 'stowage_to_nudge'


def _row(key: str, attempt: int, success: bool, max_error: float = 0.01,
         scenario: str = SHORT) -> dict[str, Any]:
    metrics = {'max_error_deg': max_error, 'rms_error_deg': 0.005, 'final_error_deg': -0.002,
               'max_torque': 1.0, 'saturations': 0}
    return {'key': key, 'attempt': attempt, 'parameters': RunParameters(scenario).as_dict(),
            'success': success, 'error': '' if success else 'boom', 'wall_time': 1.0,
            'result': {'joints': {'a_joint': metrics}} if success else None}


def test_store_skips_what_is_done_and_survives_a_cut_line(tmp_path: pathlib.Path) -> None:
    store = ResultStore(tmp_path, ['a_joint'])
    store.append(_row('ok', 1, True))
    store.append(_row('failed_twice', 1, False))
    store.append(_row('failed_twice', 2, False))
    store.append(_row('failed_once', 1, False))
    with (tmp_path / RESULTS_JSONL).open('a') as stream:
        stream.write('{"key": "killed", "att')   # the sweep was killed mid-write
    reopened = ResultStore(tmp_path, ['a_joint'])
    assert [reopened.done(key) for key in ('ok', 'failed_twice', 'failed_once', 'killed')] \
        == [True, True, False, False]
    assert reopened.attempts('failed_once') == 1
    lines = (tmp_path / RESULTS_CSV).read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith('key,attempt,scenario,')


def test_summary_counts_failures_and_runs_out_of_bound() -> None:
    rows = [_row('a', 1, True, 0.02), _row('b', 1, True, 0.08), _row('c', 1, False),
            _row('c', 2, True, 0.03), _row('d', 1, False), _row('d', 2, False)]
    [summary] = summarize(rows)
    assert (summary.runs, summary.failed, summary.out_of_bound) == (4, 1, 1)
    [joint] = summary.joints
    assert joint.worst_max_deg == 0.08 and joint.p50_max_deg == 0.03
    assert '| stowage_to_nudge | 4 | 1 | 1 | a_joint | 0.0800 |' in summary_table([summary])


def test_the_report_tabulates_the_worst_by_the_columns_asked_for() -> None:
    rows = [_row('a', 1, True, 0.02), _row('b', 1, True, 0.08), _row('c', 1, False)]
    rows[1]['parameters']['seed'] = 2
    rows[2]['parameters']['seed'] = 2
    lines = grouped_table(rows, ['seed']).splitlines()
    assert lines[0].startswith('| seed | runs | failed | out of bound | worst max (deg) |')
    assert lines[2:] == ['| 1 | 1 | 0 | 0 | 0.0200 | 0.0050 | 0.0020 |',
                         '| 2 | 2 | 1 | 1 | 0.0800 | 0.0050 | 0.0020 |']
    with pytest.raises(ReportError, match="no column kq in the results; the runs' "
                                              'parameters: scenario, seed,'):
        grouped_table(rows, ['kq'])




def _mission_row(key: str, seed: int, max_error: float) -> dict[str, Any]:
    """A row as `kapvik sim MISSION --json` gives it: the whole sortie's metrics, then each
    leg's and the loads."""
    row = _row(key, 1, True, max_error, scenario='sample_return')
    row['parameters']['seed'] = seed
    result = row['result']
    result.update(message='2 legs done', ticks=900, sim_duration=9.0,
                  legs=[{'leg': 'stowage -> nudge', 'goal': 'nudge', 'payload_event': None,
                         'joints': result['joints'], 'loads': {'peak_base_force_n': 30.0}}],
                  loads={'total_positive_work_j': 1.5, 'peak_base_force_n': 30.0})
    return row


def test_a_mission_row_is_reported_like_a_scenario_row(tmp_path: pathlib.Path) -> None:
    store = ResultStore(tmp_path, ['a_joint'])
    rows = [_row('a', 1, True, 0.02), _mission_row('m1', 1, 0.03), _mission_row('m2', 2, 0.09)]
    for row in rows:
        store.append(row)
    text = write_report(tmp_path, ['scenario'])
    assert '| sample_return | 2 | 0 | 1 | a_joint | 0.0900 |' in text
    assert f'| {SHORT} | 1 | 0 | 0 | a_joint | 0.0200 |' in text
    assert '| sample_return | 2 | 0 | 1 | 0.0900 | 0.0050 | 0.0020 |' in text
    assert list(swept_parameters(rows)) == ['seed']   # not the mission's loads
    assert 'a_joint.max_error_deg' in flat_row(rows[1])
    assert not any(name.startswith(('legs', 'loads')) for name in flat_row(rows[1]))
    assert (tmp_path / 'summary.md').read_text().startswith(f'# Sweep {tmp_path.name}\n')
    assert (tmp_path / 'max_error.png').stat().st_size > 1000


def test_a_report_of_no_results_is_refused(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ReportError, match='results.jsonl: no results'):
        write_report(tmp_path)
