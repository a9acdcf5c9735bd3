"""`kapvik sim SCENARIO|MISSION|all` or `kapvik sim --to ...`: run the closed-loop graph on
a scenario, a mission (at a sample site), or a goal from anywhere, and print its figures."""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
from typing import Any

from kapvik_bringup.cli_support import (
    TILT_HELP,
    CliError,
    add_common_flags,
    parse_pose,
    parse_tilt,
    parse_vector,
    print_json,
    robot_from_args,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'sim', help='run a scenario on the simulated graph',
        description='Start the node graph, drive the scenario through the planner action, '
                    'and print per-joint tracking metrics.')
    parser.add_argument('scenario', nargs='?', default=None,
                        help="a scenario or mission name (sample_return), or 'all' (every "
                             'scenario, then every mission); none: a goal of --to, '
                             '--to-joints or --to-pose')
    _add_goal_flags(parser)
    parser.add_argument('--seed', type=int, default=1, help='encoder noise seed (default 1)')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                        help='lockstep: simulated /clock, as fast as the graph allows '
                             '(default); realtime: wall clock')
    parser.add_argument('--processes', action='store_true',
                        help='run each node in its own process (always in realtime: in one '
                             "process the planner, recorder and runner share the loop's "
                             'thread)')
    parser.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                        help='realtime: SCHED_FIFO priority N (1-99) for the plant, '
                             "encoder, controller and the runner (default: ros2_control's "
                             '50 where the process may, said in one line; 0: off)')
    parser.add_argument('--no-intra-process', dest='intra_process', action='store_false',
                        help='one process: pass the loop messages through DDS too, not the '
                             'intra-process bus (slower; for comparison)')
    output = parser.add_mutually_exclusive_group()
    output.add_argument('--bag', type=pathlib.Path, default=None,
                        help='record to this bag folder (one scenario only)')
    output.add_argument('--out', type=pathlib.Path, default=None,
                        help='record each scenario to OUT/bags/<scenario> (replacing it)')
    parser.add_argument('--mass-scale', type=float, default=1.0,
                        help="plant masses vs the controller's model (default 1)")
    parser.add_argument('--friction-scale', type=float, default=1.0,
                        help="plant friction vs the controller's model (default 1)")
    mismatch = parser.add_mutually_exclusive_group()
    mismatch.add_argument('--mismatch', type=pathlib.Path, default=None, metavar='YAML',
                          help='per-joint plant factors: link_mass, friction_positive, '
                               'friction_negative, efficiency per joint, tool_mass, '
                               'rotor_inertia (kapvik_dynamics.mismatch)')
    mismatch.add_argument('--mismatch-seed', type=int, default=None, metavar='N',
                          help='draw every plant factor uniformly within '
                               '+-(--mismatch-spread) from this seed')
    parser.add_argument('--mismatch-spread', type=float, default=0.1, metavar='X',
                        help='half-width of the drawn factors (default 0.1: +-10 %%)')
    parser.add_argument('--kp', type=float, default=None,
                        help="controller position gain (1/s^2; default: the description's)")
    parser.add_argument('--kv', type=float, default=None,
                        help="controller velocity gain (1/s; default: the description's)")
    parser.add_argument('--encoder-noise-deg', type=float, default=None, metavar='SIGMA',
                        help="encoder noise per reading (deg; default: the description's)")
    parser.add_argument('--sample-mass', type=float, default=None, metavar='KG',
                        help='the described sample at another fill (kg): a scenario carries '
                             "it in the scoop from the start, a mission's attach scoops it "
                             '(default: scenarios empty, missions the described mass)')
    parser.add_argument('--lean', action='store_true',
                        help='leave derivable topics (/tf, /clock, /rosout) out of the bags')
    parser.add_argument('--loads', action='store_true',
                        help='the plant publishes /plant/power and /arm/base_wrench every '
                             'period (always for missions; costs about 15 %% of the speed)')
    parser.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None,
                        metavar='PORT',
                        help='serve the graph live to Foxglove on ws://127.0.0.1:PORT '
                             '(default port 8765; 0: any free port); see --mode realtime')
    parser.add_argument('--foxglove-commands', action='store_true',
                        help="with --foxglove: offer Foxglove's command capabilities (call "
                             'services, set parameters, publish topics): anyone who reaches '
                             'the port can then move the arm (the protocol has no '
                             'authentication)')
    parser.add_argument('--params-file', dest='params_files', action='append', default=[],
                        type=pathlib.Path, metavar='FILE',
                        help='ROS 2 params file for the nodes (keys: node names or /**; '
                             'e.g. a copy of share/<package>/config/<node>.params.yaml); '
                             "repeatable, the later wins; the run's own settings (mode, "
                             'seed, start configuration, the flags given) win over it')
    _add_slope_and_timing_flags(parser)
    add_common_flags(parser, deg=True)   # --deg: angles in degrees
    parser.set_defaults(handler=run)


def _add_slope_and_timing_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--tilt', metavar='ROLL,PITCH', default=None,
                        help=f'run on a slope: {TILT_HELP}')
    parser.add_argument('--gravity-source', choices=('imu', 'level'), default=None,
                        help="where the controller and the planner take gravity from: 'imu' "
                             "(default: the rover's attitude from /rover/imu) or 'level' (the "
                             'level deck of the description: on a slope, a model mismatch)')
    parser.add_argument('--timing', choices=('lspb', 'time_optimal'), default=None,
                        help="the planner's timing of each path (default: its own, lspb)")
    parser.add_argument('--margin', type=float, default=None, metavar='M',
                        help="time_optimal: the fraction of each joint's torque limit kept in "
                             "reserve, in [0, 0.9] (default: the planner's)")


def _add_goal_flags(parser: argparse.ArgumentParser) -> None:
    start = parser.add_mutually_exclusive_group()
    start.add_argument('--from', dest='start', default=None, metavar='CONFIGURATION',
                       help='a goal run: the arm starts at this configuration (default '
                            'stowage)')
    start.add_argument('--from-joints', default=None, metavar='Q1,Q2,Q3,Q4',
                       help='a goal run: the arm starts at these joint positions (rad; deg '
                            'with --deg)')
    goal = parser.add_mutually_exclusive_group()
    goal.add_argument('--to', dest='goal', default=None, metavar='CONFIGURATION',
                      help='a goal run to a named configuration, from anywhere')
    goal.add_argument('--to-joints', default=None, metavar='Q1,Q2,Q3,Q4',
                      help='a goal run to joint positions (rad; deg with --deg)')
    goal.add_argument('--follow', type=pathlib.Path, default=None, metavar='FILE',
                      help='a goal run: the trajectory of FILE (YAML or CSV, '
                           'kapvik_bringup.trajectory_files) as a FollowJointTrajectory '
                           "goal to the controller (joint_trajectory_controller's contract)")
    goal.add_argument('--to-pose', default=None, metavar='X,Y,Z[,PITCH]',
                      help='a goal run of the tool point to X,Y,Z m in arm_base at PITCH '
                           '(rad; deg with --deg; left out: the reachable pitch nearest '
                           'the current wrist)')
    parser.add_argument('--site', default=None, metavar='X,Y',
                        help='a mission: scoop the sample at this ground site (m, arm_base; '
                             "the IK's retrieval and scoop poses there)")


def run(args: argparse.Namespace) -> int:
    from kapvik_bringup.graph import isolate_ros_environment
    from kapvik_bringup.sim import SimError, SimOptions, run_goal, run_scenarios

    robot = robot_from_args(args)
    if args.description is not None:   # the nodes load the description too
        os.environ['KAPVIK_DESCRIPTION'] = str(pathlib.Path(args.description).resolve())
    mismatch = _mismatch(args, robot)
    goal = _goal_run(args, robot)
    names = _names(args, robot) if goal is None else [goal.name]
    _check_flags(args, robot, names)
    attitude = _attitude(args)
    priority = _realtime_priority(args)
    processes = args.processes or args.mode == 'realtime'
    if processes and not args.processes:
        print('kapvik: realtime: one process per node (in one process the planner, the '
              "recorder and the runner would run on the loop's thread and delay its ticks)",
              file=sys.stderr)
    isolate_ros_environment()
    options = SimOptions(seed=args.seed, mode=args.mode, processes=processes,
                         intra_process=args.intra_process,
                         bag=args.bag, mass_scale=args.mass_scale,
                         friction_scale=args.friction_scale, lean_bag=args.lean,
                         mismatch=mismatch, kp=args.kp, kv=args.kv,
                         encoder_noise_deg=args.encoder_noise_deg,
                         sample_mass=args.sample_mass,
                         params_files=_params_files(args.params_files),
                         realtime_priority=priority,
                         foxglove_port=args.foxglove,
                         foxglove_commands=args.foxglove_commands,
                         publish_loads=args.loads, site=_site(args),
                         rover_roll=0.0 if attitude is None else attitude.roll,
                         rover_pitch=0.0 if attitude is None else attitude.pitch,
                         gravity_source=args.gravity_source, timing=args.timing,
                         torque_margin=args.margin,
                         progress=None if args.json else _progress)
    try:
        if goal is not None:
            results = [run_goal(robot, goal, _with_bag(options, args.out, goal.name))]
        else:
            results = run_scenarios(robot, names, options, out_dir=args.out)
    except SimError as error:
        raise CliError(str(error)) from None
    if args.json:
        rows = [result.as_dict() | {'parameters': result.parameters} for result in results]
        print_json(rows if len(rows) > 1 else rows[0])
    else:
        for result in results:
            _print_result(result)
    return 0 if all(result.success for result in results) else 1


def _check_flags(args: argparse.Namespace, robot: Any, names: list[str]) -> None:
    """CliError for a flag out of its range; an old bag of --out removed."""
    for flag in ('kp', 'kv', 'encoder_noise_deg'):
        value = getattr(args, flag)
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise CliError(f'--{flag.replace("_", "-")} must be a finite number >= 0, '
                           f'got {value}')
    if args.bag is not None and len(names) > 1:
        raise CliError('--bag records one scenario; use --out DIR for several')
    for flag in ('mass_scale', 'friction_scale'):
        value = getattr(args, flag)
        if not 0.0 < value < 10.0:
            raise CliError(f'--{flag.replace("_", "-")} must be in (0, 10), got {value}')
    if args.sample_mass is not None:
        if robot.sample is None:
            raise CliError("--sample-mass needs the description's `payload` record")
        from kapvik_dynamics.plant_parameters import PLANT_PARAMETERS

        _, heaviest = PLANT_PARAMETERS['payload_mass'].range or (0.0, math.inf)
        if not 0.0 < args.sample_mass <= heaviest:
            raise CliError(f'--sample-mass must be in (0, {heaviest:g}] kg, '
                           f'got {args.sample_mass}')
    if args.out is not None:  # generated output: a new run replaces the old bags
        for name in names:
            if (args.out / 'bags' / name).exists():
                _remove_bag(args.out / 'bags' / name)
    if args.bag is not None and args.bag.exists():
        raise CliError(f'{args.bag} exists; choose another --bag path')
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        raise CliError(f'--foxglove PORT must be in [0, 65535], got {args.foxglove}')
    if args.foxglove_commands and args.foxglove is None:
        raise CliError('--foxglove-commands needs --foxglove')


def _names(args: argparse.Namespace, robot: Any) -> list[str]:
    """The scenarios and missions to run (a scenario is needed without a goal)."""
    runnable = list(robot.scenario_names) + list(robot.mission_names)
    if args.scenario is None:
        raise CliError('give a scenario, a mission or all, or a goal: --to, --to-joints or '
                       '--to-pose')
    names = runnable if args.scenario == 'all' else [args.scenario]
    for name in names:
        if name not in runnable:
            raise CliError(f'unknown scenario {name!r}; known: all, {", ".join(runnable)}')
    if args.site is not None and not all(name in robot.mission_names for name in names):
        raise CliError('--site is for a mission (sample_return)')
    return names


def _goal_run(args: argparse.Namespace, robot: Any) -> Any:
    """The goal run of --from/--from-joints and --to/--to-joints/--to-pose, or None."""
    from kapvik_bringup.sim import GoalRun

    starts = args.start is not None or args.from_joints is not None
    if args.goal is None and args.to_joints is None and args.to_pose is None \
            and args.follow is None:
        if starts:
            raise CliError('--from and --from-joints need a goal: --to, --to-joints, '
                           '--to-pose or --follow')
        return None
    if args.scenario is not None or args.site is not None:
        raise CliError('a goal run (--to, --to-joints, --to-pose) takes no scenario or --site')
    start: Any = args.start or 'stowage'
    if args.from_joints is not None:
        start = tuple(parse_vector(args.from_joints.split(','), robot.dof, '--from-joints',
                                   degrees=args.deg).tolist())
    for name in (start, args.goal):
        if isinstance(name, str) and name not in robot.configuration_names:
            raise CliError(f'unknown configuration {name!r}; known: '
                           f'{", ".join(robot.configuration_names)}')
    if args.goal is not None:
        return GoalRun(start=start, kind='configuration', target=args.goal)
    if args.follow is not None:
        from kapvik_bringup.commands.follow import read_file

        return GoalRun(start=start, kind='follow', target=str(args.follow),
                       trajectory=read_file(args.follow, args.deg))
    if args.to_joints is not None:
        target = parse_vector(args.to_joints.split(','), robot.dof, '--to-joints',
                              degrees=args.deg)
        return GoalRun(start=start, kind='joints', target=tuple(target.tolist()))
    position, pitch = parse_pose(args.to_pose, '--to-pose', degrees=args.deg)
    return GoalRun(start=start, kind='pose', target=position, pitch=pitch)


def _site(args: argparse.Namespace) -> tuple[float, float] | None:
    if args.site is None:
        return None
    x, y = parse_vector(args.site.split(','), 2, '--site')
    return float(x), float(y)


def _with_bag(options: Any, out: pathlib.Path | None, name: str) -> Any:
    """A goal run recorded to OUT/bags/<name> with --out."""
    import dataclasses

    from kapvik_bringup.sim import default_bag_path

    if out is None or options.bag is not None:
        return options
    bag = default_bag_path(out, name)
    bag.parent.mkdir(parents=True, exist_ok=True)
    return dataclasses.replace(options, bag=bag)


def _attitude(args: argparse.Namespace) -> Any:
    """The Attitude of --tilt (None: level), within the plant's range; --margin checked too."""
    from kapvik_common.parameters import ParameterError
    from kapvik_dynamics.plant_parameters import PLANT_PARAMETERS
    from kapvik_planner.planner_parameters import PLANNER_PARAMETERS

    checks = [('--margin', 'torque_margin', PLANNER_PARAMETERS, args.margin)]
    attitude = parse_tilt(args.tilt, degrees=args.deg)
    if attitude is not None:
        checks += [('--tilt', 'rover_roll', PLANT_PARAMETERS, attitude.roll),
                   ('--tilt', 'rover_pitch', PLANT_PARAMETERS, attitude.pitch)]
    for flag, name, table, value in checks:
        try:
            if value is not None:
                table[name].check(value)
        except ParameterError as error:
            raise CliError(f'{flag}: {error}') from None
    return attitude


def _realtime_priority(args: argparse.Namespace) -> int:
    """The loop's SCHED_FIFO priority: the flag's; in realtime without it, ros2_control's
    where this process may (one line says so), else 0 (one line says what that costs)."""
    from kapvik_common.realtime import ROS2_CONTROL_PRIORITY, fifo_refusal

    if args.realtime_priority is not None:
        if not 0 <= args.realtime_priority <= 99:
            raise CliError(f'--realtime-priority must be in [0, 99], '
                           f'got {args.realtime_priority}')
        return int(args.realtime_priority)
    if args.mode != 'realtime':
        return 0
    refusal = fifo_refusal(ROS2_CONTROL_PRIORITY)
    if refusal is None:
        print(f'kapvik: realtime: the loop nodes on SCHED_FIFO priority '
              f'{ROS2_CONTROL_PRIORITY} (--realtime-priority 0: off)', file=sys.stderr)
        return ROS2_CONTROL_PRIORITY
    print(f'kapvik: realtime: SCHED_FIFO not permitted ({refusal}): the loop runs on the '
          'default scheduler, and other busy processes stretch its control periods (give '
          f'the process CAP_SYS_NICE or an RLIMIT_RTPRIO of {ROS2_CONTROL_PRIORITY})',
          file=sys.stderr)
    return 0


def _mismatch(args: argparse.Namespace, robot: Any) -> Any:
    """The plant's ModelMismatch of --mismatch or --mismatch-seed, or None."""
    import yaml

    from kapvik_description import yaml_io
    from kapvik_dynamics.mismatch import ModelMismatch

    try:
        if args.mismatch is not None:
            document = yaml_io.safe_load(args.mismatch.read_text())
            return ModelMismatch.from_mapping(document, robot.joint_names)
        if args.mismatch_seed is not None:
            return ModelMismatch.uniform(robot.dof, args.mismatch_spread, args.mismatch_seed)
    except (OSError, ValueError, yaml.YAMLError) as error:
        raise CliError(f'--mismatch: {error}') from None
    return None


def _params_files(paths: list[pathlib.Path]) -> tuple[pathlib.Path, ...]:
    """The --params-file paths, each read once here so that a bad file fails before the run."""
    from kapvik_common.parameters import read_params_file

    for path in paths:
        try:
            read_params_file(path)
        except (OSError, ValueError) as error:
            raise CliError(f'--params-file: {error}') from None
    return tuple(path.resolve() for path in paths)


def _progress(text: str) -> None:
    print(f'  {text}', file=sys.stderr, flush=True)


def _remove_bag(path: pathlib.Path) -> None:
    if path.is_dir():
        for child in path.iterdir():
            child.unlink()
        path.rmdir()
    else:
        path.unlink()


def _print_result(result: object) -> None:
    from kapvik_bringup.sim import ScenarioResult

    assert isinstance(result, ScenarioResult)
    metrics = result.metrics
    verdict = 'done' if result.success else 'FAILED'
    print(f'{result.scenario}: {verdict} ({result.message}); {metrics.sim_duration:.2f} s '
          f'simulated in {metrics.wall_duration:.2f} s, real-time factor '
          f'{metrics.real_time_factor:.1f}, {metrics.ticks} ticks')
    print(f'  {"joint":<16}{"max err":>10}{"rms err":>10}{"final err":>11}{"max torque":>12}'
          f'{"saturated":>11}')
    print(f'  {"":<16}{"(deg)":>10}{"(deg)":>10}{"(deg)":>11}{"(N m)":>12}{"(ticks)":>11}')
    for joint in metrics.joints:
        print(f'  {joint.name:<16}{joint.max_error_deg:>10.4f}{joint.rms_error_deg:>10.4f}'
              f'{joint.final_error_deg:>11.4f}{joint.max_torque:>12.3f}{joint.saturations:>11d}')
    loop = result.loop
    if loop is not None:
        print(f'  loop: period p50 {loop.period_p50_ms:.2f} / p99 {loop.period_p99_ms:.2f} / '
              f'max {loop.period_max_ms:.2f} ms (at {loop.period_max_at_s:.2f} s), '
              f'reading -> command p50 '
              f'{loop.latency_p50_ms:.2f} / p99 {loop.latency_p99_ms:.2f} / max '
              f'{loop.latency_max_ms:.2f} ms, longest wait between commands '
              f'{loop.receipt_gap_max_ms:.2f} ms, '
              f'{loop.periods_without_command} periods without a command, '
              f'{loop.watchdog_brakes} watchdog brakes')
    legs = getattr(result, 'legs', ())
    if legs:
        print(f'  {"leg":<34}{"max err":>9}{"rms err":>9}{"E+":>8}{"E net":>8}{"P max":>7}'
              f'{"I max":>7}{"F max":>7}{"M max":>7}{"payload":>8}')
        print(f'  {"":<34}{"(deg)":>9}{"(deg)":>9}{"(J)":>8}{"(J)":>8}{"(W)":>7}'
              f'{"(A)":>7}{"(N)":>7}{"(N m)":>7}{"(kg)":>8}')
        for leg in [*legs, None]:
            row = leg.metrics if leg is not None else metrics
            loads = leg.loads if leg is not None else result.loads   # type: ignore[attr-defined]
            print(f'  {leg.name if leg is not None else "total":<34}'
                  f'{max(joint.max_error_deg for joint in row.joints):>9.4f}'
                  f'{max(joint.rms_error_deg for joint in row.joints):>9.4f}'
                  f'{sum(loads.positive_work):>8.2f}{sum(loads.net_work):>8.2f}'
                  f'{max(loads.peak_power):>7.2f}{max(loads.peak_current):>7.3f}'
                  f'{loads.peak_base_force:>7.2f}{loads.peak_base_moment:>7.2f}'
                  f'{loads.payload_mass:>8.3f}')
    pose = getattr(result, 'pose', None)
    if pose is not None:
        print(f'  tool point {1000.0 * pose.position_error:.3f} mm and pitch '
              f'{math.degrees(pose.pitch_error):.4f} deg from the target (true state, FK)')
    if result.bag is not None:
        print(f'  bag: {result.bag}')
