"""The sortie's envelope in slope and speed, from a sweep over `slope`, `heading`, `timing`
and `margin` (docs/sweeps/envelope.yaml): envelope.md (per timing and slope, over every
heading: how many runs succeeded within the tracking bounds and without saturating, the
worst error, the peak torque as a fraction of each joint's limit, the peak current, the
energy and the sortie's time; and the maximum feasible slope per heading),
envelope_polar.png (that maximum slope, a polar map over the heading) and energy_time.png
(the energy-time trade-off). `kapvik sweep --report DIR` writes them when the runs were
swept in slope. matplotlib is imported by the plots only.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
import math
import pathlib
from typing import Any

MAX_ERROR_BOUND_DEG = 0.075
RMS_ERROR_BOUND_DEG = 0.0125
ENVELOPE_MD = 'envelope.md'
ENVELOPE_POLAR_PNG = 'envelope_polar.png'
ENERGY_TIME_PNG = 'energy_time.png'


@dataclass(frozen=True)
class EnvelopeRun:
    """One sortie of the sweep, as the envelope reads it."""

    timing: str                  # 'lspb', or 'time_optimal m=0.1'
    slope: float                 # deg
    heading: float               # deg
    completed: bool              # the run ended with a result
    feasible: bool               # succeeded, within the tracking bounds, nothing saturated
    max_error_deg: float         # worst joint, after each leg's first second
    torque_fraction: float       # largest peak |torque| / limit of any joint
    peak_current: float          # A, largest of any joint
    energy: float                # J, positive work of every joint
    time: float                  # s, the sortie's simulated time


def envelope_runs(rows: Iterable[Mapping[str, Any]], torque_limits: Sequence[float]
                  ) -> list[EnvelopeRun]:
    """The final rows of a sweep swept in slope, as EnvelopeRuns (completed or not)."""
    runs = []
    for row in rows:
        parameters, result = row['parameters'], row.get('result') or {}
        timing = parameters.get('timing') or 'lspb'
        if timing != 'lspb':
            timing += f' m={parameters.get("torque_margin") or 0.1:g}'
        joints = result.get('joints') or {}
        loads = result.get('loads') or {}
        completed = bool(joints)
        within = completed and all(
            metrics['max_error_deg'] <= MAX_ERROR_BOUND_DEG
            and metrics['rms_error_deg'] <= RMS_ERROR_BOUND_DEG
            and metrics['saturations'] == 0 for metrics in joints.values())
        runs.append(EnvelopeRun(
            timing=timing, slope=float(parameters.get('slope') or 0.0),
            heading=float(parameters.get('heading') or 0.0), completed=completed,
            feasible=bool(row['success']) and within,
            max_error_deg=max((metrics['max_error_deg'] for metrics in joints.values()),
                              default=math.nan),
            torque_fraction=max((metrics['max_torque'] / limit for metrics, limit
                                 in zip(joints.values(), torque_limits, strict=False)),
                                default=math.nan),
            peak_current=max((loads.get('peak_current_a') or {}).values(), default=math.nan),
            energy=float(loads.get('total_positive_work_j', math.nan)),
            time=float(result.get('sim_duration', math.nan))))
    return runs


def max_feasible_slope(runs: Sequence[EnvelopeRun], timing: str, heading: float) -> float:
    """deg: the largest slope up to which every swept slope of that heading is feasible (the
    level runs of any heading count for each); NaN where the heading was not swept."""
    if not any(run.timing == timing and run.heading == heading for run in runs):
        return math.nan
    by_slope = {run.slope: run.feasible for run in runs
                if run.timing == timing and (run.heading == heading or run.slope == 0.0)}
    best = math.nan
    for slope in sorted(by_slope):
        if not by_slope[slope]:
            break
        best = slope
    return best


def swept_headings(runs: Sequence[EnvelopeRun], timing: str) -> list[float]:
    """The headings a timing was swept at off the level."""
    return sorted({run.heading for run in runs if run.timing == timing and run.slope > 0.0})


def worst_heading(runs: Sequence[EnvelopeRun], timing: str) -> str:
    """'S deg at H deg' (or 'at every heading'): the maximum feasible slope where it is least,
    with '>= ' where that is the largest slope swept (no limit found)."""
    headings = swept_headings(runs, timing)
    slopes = {heading: max_feasible_slope(runs, timing, heading) for heading in headings}
    known = [slope for slope in slopes.values() if math.isfinite(slope)]
    if not known:
        return '-'
    least = min(known)
    steepest = max(run.slope for run in runs if run.timing == timing)
    where = [heading for heading, slope in slopes.items() if slope == least]
    at = 'at every heading' if len(where) == len(headings) \
        else 'at ' + ', '.join(f'{heading:g}' for heading in where) + ' deg'
    return f'{">= " if least == steepest else ""}{least:g} deg {at}'


def envelope_table(runs: Sequence[EnvelopeRun]) -> str:
    """The markdown of envelope.md."""
    timings = sorted({run.timing for run in runs})
    headings = sorted({run.heading for run in runs})
    lines = ['| timing | slope (deg) | feasible | max error (deg) | peak torque / limit | '
             'peak current (A) | energy (J) | sortie time (s) |',
             '|---|---|---|---|---|---|---|---|']
    for timing in timings:
        for slope in sorted({run.slope for run in runs if run.timing == timing}):
            group = [run for run in runs if run.timing == timing and run.slope == slope]
            done = [run for run in group if run.completed]
            lines.append(
                f'| {timing} | {slope:g} | {sum(run.feasible for run in group)}/{len(group)} | '
                f'{_worst(done, "max_error_deg", 4)} | {_worst(done, "torque_fraction", 3)} | '
                f'{_worst(done, "peak_current", 3)} | {_span(done, "energy", 1)} | '
                f'{_span(done, "time", 1)} |')
    lines += ['', 'The largest feasible slope (deg) per downhill heading (0: the nose '
              'downhill, 90: the left side; -: not swept):', '',
              '| timing | ' + ' | '.join(f'{heading:g} deg' for heading in headings)
              + ' | in the worst heading |', '|---|' + '---|' * (len(headings) + 1)]
    for timing in timings:
        slopes = [max_feasible_slope(runs, timing, heading) for heading in headings]
        lines.append(f'| {timing} | ' + ' | '.join(
            f'{slope:g}' if math.isfinite(slope) else '-' for slope in slopes)
            + f' | {worst_heading(runs, timing)} |')
    return '\n'.join(lines) + '\n'


def _worst(runs: Sequence[EnvelopeRun], field: str, digits: int) -> str:
    values = [getattr(run, field) for run in runs if math.isfinite(getattr(run, field))]
    return f'{max(values):.{digits}f}' if values else '-'


def _span(runs: Sequence[EnvelopeRun], field: str, digits: int) -> str:
    values = [getattr(run, field) for run in runs if math.isfinite(getattr(run, field))]
    if not values:
        return '-'
    return f'{min(values):.{digits}f}-{max(values):.{digits}f}'


def write_envelope(folder: pathlib.Path, rows: Sequence[Mapping[str, Any]],
                   torque_limits: Sequence[float]) -> str:
    """envelope.md and its two plots in folder; the table's text."""
    runs = envelope_runs(rows, torque_limits)
    text = envelope_table(runs)
    (folder / ENVELOPE_MD).write_text(f"# The sortie's envelope ({folder.name})\n\n{text}")
    plot_polar(runs, folder / ENVELOPE_POLAR_PNG)
    plot_energy_time(runs, folder / ENERGY_TIME_PNG)
    return text


def plot_polar(runs: Sequence[EnvelopeRun], path: pathlib.Path) -> None:
    """The maximum feasible slope per heading, one closed line per timing."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.projections.polar import PolarAxes
    import matplotlib.pyplot as plt

    figure = plt.figure(figsize=(5.5, 5.0))
    axis = figure.add_subplot(projection='polar')
    assert isinstance(axis, PolarAxes)
    for timing in sorted({run.timing for run in runs}):
        headings = swept_headings(runs, timing)
        slopes = [max_feasible_slope(runs, timing, heading) for heading in headings]
        angles = [math.radians(heading) for heading in headings]
        axis.plot(angles + angles[:1], slopes + slopes[:1], marker='o', label=timing)
    axis.set_theta_zero_location('N')   # 0: the nose downhill
    axis.set_theta_direction(1)         # counter-clockwise: towards the rover's left
    axis.set_rlim(0.0, max(run.slope for run in runs) * 1.05 or 1.0)
    axis.set_title('maximum feasible slope (deg) per downhill heading', fontsize=9)
    axis.legend(fontsize=7, loc='lower left', bbox_to_anchor=(-0.1, -0.12))
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_energy_time(runs: Sequence[EnvelopeRun], path: pathlib.Path) -> None:
    """Energy against sortie time of every completed run, coloured by slope."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.0, 4.0))
    markers = dict(zip(sorted({run.timing for run in runs}), 'os^vD', strict=False))
    done = [run for run in runs if run.completed]
    scatter = None
    for timing, marker in markers.items():
        group = [run for run in done if run.timing == timing]
        scatter = axis.scatter([run.time for run in group], [run.energy for run in group],
                               c=[run.slope for run in group], marker=marker, s=16,
                               cmap='viridis', label=timing)
    if scatter is not None:
        figure.colorbar(scatter, ax=axis, label='slope (deg)')
    axis.set_xlabel('sortie time (s)')
    axis.set_ylabel('positive work of the joints (J)')
    axis.set_title('the energy-time trade-off of the sortie', fontsize=9)
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
