"""`kapvik workspace`: the CSV and the plot of a coarse map, and bad requests."""

from __future__ import annotations

import csv
import json
import pathlib

import pytest

from kapvik_bringup.cli import main


def test_a_coarse_map_writes_the_csv_and_the_plot(tmp_path: pathlib.Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['workspace', '--out', str(tmp_path), '--spacing', '0.4', '--json',
                 '--quiet']) == 0
    summary = json.loads(capsys.readouterr().out)
    with open(tmp_path / 'workspace.csv', newline='') as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ['x', 'y', 'reachable', 'reason', 'time_s', 'energy_j']
    assert len(rows) - 1 == summary['sites']
    assert sum(row[2] == 'true' for row in rows[1:]) == summary['reachable']
    assert sum(summary['unreachable_reasons'].values()) == summary['sites'] - summary['reachable']
    assert (tmp_path / 'workspace.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, message', [
    (['--spacing', '0'], '--spacing must be a positive number'),
    (['--spacing', 'nan'], '--spacing must be a positive number'),
])
def test_bad_spacing_exits_2(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
                             argv: list[str], message: str) -> None:
    assert main(['workspace', '--out', str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
