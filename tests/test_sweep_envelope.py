"""The sortie's envelope from a sweep in slope, heading and timing
(kapvik_bringup.sweeps.envelope): which slopes are feasible per heading, the table, the
plots; synthetic rows, pure."""

from __future__ import annotations

import math

from kapvik_bringup.sweeps.envelope import (
    ENERGY_TIME_PNG,
    ENVELOPE_MD,
    ENVELOPE_POLAR_PNG,
    envelope_runs,
    envelope_table,
    max_feasible_slope,
    write_envelope,
)

LIMITS = [72.8, 72.8, 46.0, 58.1]
JOINTS = ('azimuth_joint', 'shoulder_joint', 'elbow_joint', 'wrist_joint')


def row(slope, heading, timing='lspb', margin=None, *, error=0.02, saturations=0,
        success=True):
    joints = {name: {'max_error_deg': error, 'rms_error_deg': 0.005, 'final_error_deg': 0.0,
                     'max_torque': 0.5 * limit, 'saturations': saturations}
              for name, limit in zip(JOINTS, LIMITS, strict=True)}
    return {'parameters': {'slope': slope, 'heading': heading, 'timing': timing,
                           'torque_margin': margin},
            'success': success,
            'result': {'joints': joints, 'sim_duration': 500.0 - slope,
                       'loads': {'peak_current_a': dict.fromkeys(JOINTS, 0.1),
                                 'total_positive_work_j': 40.0 + slope}}}


def rows():
    grid = []
    for slope in (0.0, 10.0, 20.0, 30.0):
        for heading in (0.0, 90.0, 180.0, 270.0):
            # on the 90 deg heading the arm saturates from 20 deg, and errs from 30 deg at 180
            grid.append(row(slope, heading, saturations=int(heading == 90.0 and slope >= 20.0),
                            error=0.1 if heading == 180.0 and slope == 30.0 else 0.02))
            grid.append(row(slope, heading, 'time_optimal', 0.1))
    return grid


def test_the_largest_feasible_slope_per_heading_stops_at_the_first_failure():
    runs = envelope_runs(rows(), LIMITS)
    assert max_feasible_slope(runs, 'lspb', 0.0) == 30.0
    assert max_feasible_slope(runs, 'lspb', 90.0) == 10.0
    assert max_feasible_slope(runs, 'lspb', 180.0) == 20.0
    assert max_feasible_slope(runs, 'time_optimal m=0.1', 90.0) == 30.0
    failed = [row(10.0, 0.0, success=False), row(0.0, 0.0)]
    assert max_feasible_slope(envelope_runs(failed, LIMITS), 'lspb', 0.0) == 0.0
    assert math.isnan(max_feasible_slope(envelope_runs([row(0.0, 0.0, success=False)],
                                                       LIMITS), 'lspb', 0.0))


def test_a_heading_a_timing_was_not_swept_at_is_no_slope_of_zero():
    grid = [row(slope, heading) for slope in (0.0, 10.0) for heading in (0.0, 90.0)]
    grid += [row(slope, 0.0, 'time_optimal', 0.1) for slope in (0.0, 10.0)]
    runs = envelope_runs(grid, LIMITS)
    assert math.isnan(max_feasible_slope(runs, 'time_optimal m=0.1', 90.0))
    assert max_feasible_slope(runs, 'time_optimal m=0.1', 0.0) == 10.0
    assert '| time_optimal m=0.1 | 10 | - | >= 10 deg at every heading |' in envelope_table(runs)


def test_the_table_and_the_plots_are_written(tmp_path):
    text = write_envelope(tmp_path, rows(), LIMITS)
    assert (tmp_path / ENVELOPE_MD).read_text().endswith(text)
    assert '| lspb | 20 | 3/4 | 0.0200 | 0.500 | 0.100 | 60.0-60.0 | 480.0-480.0 |' in text
    assert '| lspb | 30 | 10 | 20 | 30 | 10 deg at 90 deg |' in text
    assert '| time_optimal m=0.1 | 30 | 30 | 30 | 30 | >= 30 deg at every heading |' in text
    assert (tmp_path / ENVELOPE_POLAR_PNG).stat().st_size > 0
    assert (tmp_path / ENERGY_TIME_PNG).stat().st_size > 0
    assert envelope_table([]).startswith('| timing |')
