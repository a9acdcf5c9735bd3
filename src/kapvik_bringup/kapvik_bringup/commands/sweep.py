"""`kapvik sweep SPEC.yaml`: many `kapvik sim` runs on Dask; `kapvik sweep --report DIR`."""

from __future__ import annotations

import argparse
import pathlib
import sys

from kapvik_bringup.cli_support import CliError, print_json

DEFAULT_OUT = pathlib.Path('output') / 'sweeps'


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'sweep', help='run a sweep of simulations on Dask, or report on one',
        description='Expand a sweep spec (scenarios x seeds, scales, per-joint mismatch, '
                    'gains, encoder noise) into runs of `kapvik sim`, each in its own '
                    'process on its own ROS domain, as Dask tasks; rows go to '
                    'OUT/results.csv and results.jsonl as runs finish, and runs already '
                    'there are skipped.')
    parser.add_argument('spec', nargs='?', type=pathlib.Path, default=None,
                        help='the sweep spec (YAML; see kapvik_bringup.sweeps.spec)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster workers (default: one per core)')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='an existing Dask scheduler, e.g. tcp://host:8786, instead of '
                             'a LocalCluster')
    parser.add_argument('--out', type=pathlib.Path, default=None,
                        help=f'results folder (default: {DEFAULT_OUT}/<spec name>)')
    parser.add_argument('--timeout', type=float, default=900.0,
                        help='wall s one run may take (default 900)')
    parser.add_argument('--report', type=pathlib.Path, default=None, metavar='DIR',
                        help='write DIR/summary.md and DIR/max_error.png from its results')
    parser.add_argument('--by', default='', metavar='NAME[,NAME...]',
                        help='--report: also tabulate the worst runs per combination of '
                             'these results columns (e.g. controller_node.kp,seed)')
    parser.add_argument('--dry-run', action='store_true',
                        help='list the runs the spec expands to, and run nothing')
    parser.add_argument('--json', action='store_true', help='machine-readable output')
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.report is not None:
        if args.spec is not None:
            raise CliError('give a spec to run or --report DIR, not both')
        return _report(args.report, [name.strip() for name in args.by.split(',')
                                     if name.strip()])
    if args.spec is None:
        raise CliError('give a sweep spec (or --report DIR)')
    if args.by:
        raise CliError('--by goes with --report DIR')
    if args.workers is not None and args.workers < 1:
        raise CliError(f'--workers must be >= 1, got {args.workers}')
    if args.workers is not None and args.scheduler is not None:
        raise CliError('--workers sizes a LocalCluster; an existing --scheduler has its own')
    from kapvik_bringup.sweeps.dimensions import SpecError
    from kapvik_bringup.sweeps.engine import run_sweep
    from kapvik_bringup.sweeps.spec import load_spec
    from kapvik_description import DescriptionError, load_description

    try:
        spec = load_spec(args.spec)
        robot = load_description(spec.description)
    except (SpecError, DescriptionError) as error:
        raise CliError(f'{args.spec}: {error}') from None
    if args.dry_run:
        if args.json:
            print_json([run.as_dict() for run in spec.runs])
        else:
            for index, planned in enumerate(spec.runs):
                extra = ' '.join(f'{node}.{name}:={value}'
                                 for node, name, value in planned.node_parameters)
                print(f'{index:4d} {" ".join([planned.scenario, *planned.sim_arguments()])}'
                      + (f' (params file: {extra})' if extra else ''))
        return 0
    out = args.out or DEFAULT_OUT / spec.name
    print(f'sweep {spec.name}: {len(spec.runs)} runs into {out}', file=sys.stderr)
    outcome = run_sweep(spec, out, robot.joint_names, workers=args.workers,
                        scheduler=args.scheduler, timeout=args.timeout, progress=sys.stderr)
    if args.json:
        print_json(outcome.__dict__)
    else:
        print(f'{outcome.total} runs: {outcome.skipped} done before, {outcome.succeeded} '
              f'succeeded, {outcome.failed} failed; results in {out}')
    return 0 if outcome.failed == 0 else 1


def _report(folder: pathlib.Path, by: list[str]) -> int:
    from kapvik_bringup.sweeps.report import MAX_ERROR_PNG, SUMMARY_MD, ReportError, write_report

    try:
        text = write_report(folder, by)
    except ReportError as error:
        raise CliError(str(error)) from None
    print(text, end='')
    print(f'written: {folder / SUMMARY_MD}, {folder / MAX_ERROR_PNG}')
    return 0
