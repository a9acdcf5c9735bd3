"""`kapvik workspace --out DIR`: the map of ground sites the scoop can reach.

A grid of sites over the scene from above (kapvik_planner.workspace); per site reachable or
the reason, and for reachable sites the sortie's predicted time and energy. Writes
DIR/workspace.csv (x, y, reachable, reason, time_s, energy_j) and DIR/workspace.png (the
sites over the deck, the container and the arm's reach, coloured by time and by energy).
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
import pathlib
import sys
from typing import Any

from kapvik_bringup.cli_support import CliError, add_common_flags, print_json, robot_from_args
from kapvik_description import RobotDescription

CSV_NAME, PLOT_NAME = 'workspace.csv', 'workspace.png'


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'workspace', help='map the ground sites the scoop can reach (CSV and plot)',
        description='Every site of a grid over the scene from above: reachable by the sortie '
                    "(every leg planned and checked) or the reason; the sortie's predicted "
                    'time and energy from each reachable one. Writes DIR/workspace.csv and '
                    'DIR/workspace.png.')
    parser.add_argument('--out', metavar='DIR', required=True, help='output folder')
    parser.add_argument('--spacing', type=float, default=None, metavar='M',
                        help="grid spacing in m (default: kapvik_planner.workspace's "
                             'DEFAULT_SPACING)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    add_common_flags(parser, deg=False)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from kapvik_planner.workspace import DEFAULT_SPACING, csv_rows, workspace_map

    robot = robot_from_args(args)
    spacing = DEFAULT_SPACING if args.spacing is None else args.spacing
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise CliError(f'--spacing must be a positive number of metres, got {spacing}')
    out = pathlib.Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CliError(f'cannot create {out}: {error.strerror}') from None

    def progress(done: int, total: int) -> None:
        if not args.quiet and (done == total or done % 50 == 0):
            print(f'workspace: {done}/{total} sites', file=sys.stderr, flush=True)

    records = workspace_map(robot, spacing, progress=progress)
    with open(out / CSV_NAME, 'w', newline='') as stream:
        csv.writer(stream).writerows(csv_rows(records))
    plot_map(robot, records, out / PLOT_NAME)
    reachable = [record for record in records if record.reachable]
    reasons = collections.Counter(record.reason.split(':')[0] for record in records
                                  if not record.reachable)
    summary: dict[str, Any] = {
        'spacing_m': spacing, 'sites': len(records), 'reachable': len(reachable),
        'csv': str(out / CSV_NAME), 'plot': str(out / PLOT_NAME),
        'time_s': _range(record.time_s for record in reachable),
        'energy_j': _range(record.energy_j for record in reachable),
        'unreachable_reasons': dict(reasons.most_common())}
    if args.json:
        print_json(summary)
        return 0
    print(f'{len(reachable)} of {len(records)} sites reachable ({spacing:g} m grid); wrote '
          f'{summary["csv"]} and {summary["plot"]}')
    if reachable:
        print(f'sortie time {summary["time_s"][0]:.0f}-{summary["time_s"][1]:.0f} s, energy '
              f'{summary["energy_j"][0]:.2f}-{summary["energy_j"][1]:.2f} J')
    return 0


def _range(values: Any) -> list[float] | None:
    items = list(values)
    return [min(items), max(items)] if items else None


def plot_map(robot: RobotDescription, records: list[Any], path: pathlib.Path) -> None:
    """The sites over the scene from above: time and energy of each reachable one."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    from kapvik_planner.workspace import ground_reach
    from kapvik_recording.animate import COLORS

    def color(name: str) -> tuple[float, float, float, float]:
        red, green, blue, alpha = (float(value) for value in COLORS[name].split())
        return red, green, blue, alpha

    figure = Figure(figsize=(12.0, 5.6), layout='constrained')
    FigureCanvasAgg(figure)
    reachable = [record for record in records if record.reachable]
    refused = [record for record in records if not record.reachable]
    for index, (field, label) in enumerate((('time_s', 'sortie time (s)'),
                                            ('energy_j', 'sortie energy, positive work (J)'))):
        axis = figure.add_subplot(1, 2, index + 1)
        axis.set_facecolor(color('ground'))
        scene = robot.scene
        if scene is not None:
            for name, box in (('deck', scene.deck), ('container', scene.container)):
                axis.add_patch(Rectangle(box.lower[:2], box.size[0], box.size[1],
                                         color=color(name), zorder=1, label=name))
        axis.add_patch(Circle((robot.joints[0].mdh.a, 0.0), ground_reach(robot), fill=False,
                              ls='--', color=color('skeleton'), lw=0.8,
                              label='reach at the ground'))
        axis.plot([record.x for record in refused], [record.y for record in refused], 'x',
                  color='0.45', ms=3, zorder=2, label='not reachable')
        if reachable:
            points = axis.scatter([record.x for record in reachable],
                                  [record.y for record in reachable],
                                  c=[getattr(record, field) for record in reachable],
                                  s=28, marker='s', cmap='viridis', zorder=3)
            figure.colorbar(points, ax=axis, label=label)
        axis.plot([0.0], [0.0], '+', color=color('skeleton'), ms=10, zorder=4)
        axis.set_aspect('equal')
        axis.set_xlabel('x (m, arm_base, forward)')
        axis.set_ylabel('y (m, left)')
        axis.set_title(label.split(',')[0])
        axis.legend(loc='lower left', fontsize=7)
    figure.suptitle(f'{robot.name}: ground sites the scoop can reach '
                    f'({len(reachable)} of {len(records)})')
    figure.savefig(path, dpi=110)
