"""`kapvik plan`: an LSPB plan between named configurations, validated, without moving.

`kapvik plan FROM TO` plans the described route of the pair (or the default fold-turn-unfold
route), `kapvik plan --scenario NAME` one of the report's scenarios, `kapvik plan --mission NAME`
every leg of a described mission (checked for clearance too), with the model's prediction of
each leg's energy, peak power and current, base force and moment (the payload in the scoop
between its events). It prints the via
points, the segment times, tc per joint and segment, the peak velocity, acceleration and
torque per joint and the feasibility verdict; `--csv PATH` writes the trajectory sampled at
the control rate. An unknown name or an infeasible plan exits with 2 and one line.
`kapvik plan --from A --to B` and `--to-pose x,y,z[,pitch]` show what the path planner
would do (plan_goals).
"""

from __future__ import annotations

import argparse
import math
import pathlib
from typing import TYPE_CHECKING, Any

import numpy as np

from kapvik_bringup.cli_support import (
    TILT_HELP,
    CliError,
    add_common_flags,
    angle_out,
    format_vector,
    parse_tilt,
    print_json,
    robot_from_args,
)
from kapvik_bringup.commands import plan_goals
from kapvik_description import RobotDescription
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    Plan,
    check_feasibility,
    dynamics_torque_model,
    plan_between,
    plan_route,
)

if TYPE_CHECKING:
    from kapvik_planner.missions import PlannedLeg


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'plan', help='plan an LSPB motion between named configurations and validate it',
        description='Plan FROM -> TO (named configurations) or a report scenario, validate it '
                    '(eq. 18, joint limits along the path, speed and torque limits) and '
                    'print it. Exit code 2 for an unknown name or an infeasible plan.')
    parser.add_argument('start', nargs='?', metavar='FROM', help='start configuration')
    parser.add_argument('goal', nargs='?', metavar='TO', help='goal configuration')
    parser.add_argument('--scenario', metavar='NAME', default=None,
                        help='plan a scenario of the description instead of FROM TO')
    parser.add_argument('--mission', metavar='NAME', default=None,
                        help='plan every leg of a described mission (sample_return) and '
                             'predict its loads')
    parser.add_argument('--accel-scale', type=float, default=None, metavar='S',
                        help='fraction of the motor-limited acceleration tau_m / (Jm G) '
                             '(default: the route acceleration_scale, or '
                             'planning.default_acceleration_scale)')
    parser.add_argument('--duration-scale', type=float, default=1.0, metavar='D',
                        help='multiply every segment time by D (> 0, default 1)')
    parser.add_argument('--csv', metavar='PATH', default=None,
                        help='write t, q, qd, qdd per joint sampled at the control rate '
                             '(s, rad; deg with --deg)')
    parser.add_argument('--timing', choices=('lspb', 'time_optimal'), default='lspb',
                        help="lspb: the route's own segment times (default); time_optimal: "
                             'the fastest timing of its via points within the speed limits and '
                             '(1 - --margin) of the motor torques (toppra)')
    parser.add_argument('--margin', type=float, default=0.1, metavar='M',
                        help='time_optimal: the fraction of each torque limit kept in reserve '
                             '(default 0.1)')
    parser.add_argument('--tilt', metavar='ROLL,PITCH', default=None,
                        help=f'plan on a slope: {TILT_HELP}')
    plan_goals.add_arguments(parser)
    add_common_flags(parser)
    parser.set_defaults(handler=run)


def timing_of(args: argparse.Namespace) -> tuple[Any, Any]:
    """(Timing, Attitude) of --timing, --margin and --tilt; CliError if out of range."""
    from kapvik_description.attitude import LEVEL
    from kapvik_planner.timing import Timing

    try:
        timing = Timing(args.timing, args.margin)
    except ValueError as error:
        raise CliError(str(error)) from None
    return timing, parse_tilt(args.tilt, degrees=args.deg) or LEVEL


def time_optimal_summary(robot: RobotDescription, plan: Plan, args: argparse.Namespace
                         ) -> dict[str, Any] | None:
    """--timing time_optimal: the retimed reference of the plan, checked, as plain data."""
    from kapvik_planner.timing import LSPB, timed_reference

    timing, attitude = timing_of(args)
    if timing.kind == LSPB:
        return None
    tilted = robot.with_attitude(attitude)
    try:
        reference = timed_reference(tilted, plan, timing,
                                    torque_model=dynamics_torque_model(tilted),
                                    attitude=attitude)
    except (InfeasibleTrajectory, ValueError) as error:
        raise CliError(str(error)) from None
    _, peaks = check_feasibility(tilted, reference, dynamics_torque_model(tilted))
    return {'duration': reference.duration, 'lspb_duration': plan.duration,
            'torque_margin': timing.torque_margin,
            'attitude_deg': [math.degrees(attitude.roll), math.degrees(attitude.pitch)],
            'peak_torque_fraction': dict(zip(robot.joint_names,
                                             (peaks / robot.torque_limits).tolist(),
                                             strict=True))}


def make_plan(robot: RobotDescription, args: argparse.Namespace) -> Plan:
    """The validated plan the arguments ask for; CliError with one line otherwise."""
    if args.scenario is not None and (args.start or args.goal):
        raise CliError('give either FROM TO or --scenario NAME, not both')
    if args.scenario is None and not (args.start and args.goal):
        raise CliError('give FROM and TO (named configurations) or --scenario NAME')
    try:
        if args.scenario is not None:
            return plan_route(robot, robot.scenario(args.scenario),
                              acceleration_scale=args.accel_scale,
                              duration_scale=args.duration_scale)
        return plan_between(robot, args.start, args.goal, acceleration_scale=args.accel_scale,
                            duration_scale=args.duration_scale)
    except KeyError as error:
        raise CliError(error.args[0]) from None
    except (InfeasibleTrajectory, ValueError) as error:
        raise CliError(str(error)) from None


def summary(robot: RobotDescription, plan: Plan, degrees: bool) -> dict[str, Any]:
    """Everything the command prints, as plain data (angles in the output unit)."""
    boundaries = plan.trajectory.segment_boundaries
    via_points = plan.trajectory.via_points
    return {
        'start': plan.route.start,
        'goal': plan.route.goal,
        'route': plan.route.name,
        'source': plan.route.source,
        'angle_unit': 'deg' if degrees else 'rad',
        'joint_names': list(robot.joint_names),
        'acceleration_scale': plan.acceleration_scale,
        'duration_scale': plan.duration_scale,
        'accelerations': angle_out(plan.accelerations, degrees),
        'duration': plan.duration,
        'feasible': plan.feasible,
        'via_points': [{'time': boundaries[index], 'positions': angle_out(point, degrees)}
                       for index, point in enumerate(via_points)],
        'segments': [{
            'index': index,
            'start_time': boundaries[index],
            'duration': plan.segment_times[index],
            'blend_times': plan.blend_times[index],
            'peak_velocities': angle_out(plan.trajectory.segment_peak_velocities[index],
                                         degrees),
        } for index in range(plan.trajectory.segment_count)],
        'peaks': {
            'velocity': angle_out(plan.peak_velocities, degrees),
            'acceleration': angle_out(plan.peak_accelerations, degrees),
            'torque': plan.peak_torques,
        },
        'limits': {
            'velocity': angle_out(robot.velocity_limits, degrees),
            'torque': robot.torque_limits,
        },
    }


def write_csv(path: str, robot: RobotDescription, plan: Plan, degrees: bool) -> int:
    """The trajectory at the control rate as CSV; the number of rows written."""
    times, q, qd, qdd = plan.sample_at_rate(robot.control.rate)
    columns = ['t'] + [f'{prefix}_{name}' for prefix in ('q', 'qd', 'qdd')
                       for name in robot.joint_names]
    # + 0.0 turns the -0.0 of a blend towards negative angles into 0
    table = np.column_stack([times, angle_out(q, degrees), angle_out(qd, degrees),
                             angle_out(qdd, degrees)]) + 0.0
    try:
        np.savetxt(pathlib.Path(path), table, delimiter=',', header=','.join(columns),
                   comments='', fmt='%.12g')
    except OSError as error:
        raise CliError(f'cannot write {path}: {error.strerror}') from None
    return len(times)


def mission_summary(robot: RobotDescription, name: str, duration_scale: float,
                    timing: Any = None, attitude: Any = None) -> dict[str, Any]:
    """Every leg of the mission planned and checked (feasibility, clearance) as the planner
    node checks it, with the model's loads along it (kapvik_planner.missions)."""
    from kapvik_planner.clearance import ClearanceChecker
    from kapvik_planner.missions import plan_mission

    try:
        mission = robot.mission(name)
    except KeyError as error:
        raise CliError(error.args[0]) from None
    checker = ClearanceChecker(robot) if robot.scene and robot.clearance else None
    tilted = robot.with_attitude(attitude)
    try:
        planned = plan_mission(tilted, mission, duration_scale=duration_scale,
                               checker=checker, with_loads=True, timing=timing,
                               attitude=attitude)
    except KeyError as error:
        raise CliError(error.args[0]) from None
    except (InfeasibleTrajectory, ValueError) as error:
        raise CliError(str(error)) from None
    names = list(robot.joint_names)
    legs = [leg_summary(names, leg) for leg in planned.legs]
    return {'mission': mission.name, 'start': mission.start, 'joint_names': names,
            'legs': legs, 'total': mission_total(legs)}


def leg_summary(names: list[str], leg: PlannedLeg) -> dict[str, Any]:
    """One planned leg and its predicted loads, as plain data (per joint: by name)."""
    loads = leg.loads
    assert loads is not None, "plan_mission(with_loads=True) predicts every leg's loads"

    def per_joint(values: Any) -> dict[str, float]:
        return dict(zip(names, np.asarray(values, dtype=float).tolist(), strict=True))

    return {
        'leg': leg.name, 'route': leg.plan.route.name, 'duration': leg.trajectory.duration,
        'payload_event': leg.goal.payload_event,
        'payload_mass_kg': leg.payload.mass if leg.payload is not None else 0.0,
        'positive_work_j': per_joint(loads.positive_work),
        'net_work_j': per_joint(loads.net_work),
        'peak_power_w': per_joint(loads.peak_power),
        'peak_current_a': per_joint(loads.peak_current),
        'peak_torque_nm': per_joint(loads.peak_torque),
        'peak_base_force_n': loads.peak_base_force,
        'peak_base_moment_nm': loads.peak_base_moment,
        'min_clearance_m': loads.min_clearance,
        'min_manipulability_m3': loads.min_manipulability,
        'warnings': list(leg.warnings)}


def mission_total(legs: list[dict[str, Any]]) -> dict[str, float]:
    """The whole mission from its legs' summaries: sums of time and work, largest peaks."""
    return {
        'duration': math.fsum(leg['duration'] for leg in legs),
        'total_positive_work_j': math.fsum(sum(leg['positive_work_j'].values())
                                           for leg in legs),
        'total_net_work_j': math.fsum(sum(leg['net_work_j'].values()) for leg in legs),
        'peak_power_w': max(max(leg['peak_power_w'].values()) for leg in legs),
        'peak_current_a': max(max(leg['peak_current_a'].values()) for leg in legs),
        'peak_base_force_n': max(leg['peak_base_force_n'] for leg in legs),
        'peak_base_moment_nm': max(leg['peak_base_moment_nm'] for leg in legs),
        'payload_mass_kg': max(leg['payload_mass_kg'] for leg in legs)}


def print_mission(result: dict[str, Any]) -> None:
    """mission_summary's result as a table, one row per leg, warnings under their leg."""
    print(f'mission {result["mission"]} from {result["start"]}: {len(result["legs"])} '
          f'legs, all feasible and clear of the scene (model prediction)')
    print(f'  {"leg":<34}{"t (s)":>7}{"E+ (J)":>8}{"E net":>8}{"P (W)":>7}{"I (A)":>7}'
          f'{"F (N)":>7}{"M (N m)":>8}{"clear (m)":>10}{"payload":>8}')
    for leg in result['legs']:
        print(f'  {leg["leg"]:<34}{leg["duration"]:>7.0f}'
              f'{sum(leg["positive_work_j"].values()):>8.2f}'
              f'{sum(leg["net_work_j"].values()):>8.2f}'
              f'{max(leg["peak_power_w"].values()):>7.3f}'
              f'{max(leg["peak_current_a"].values()):>7.3f}'
              f'{leg["peak_base_force_n"]:>7.2f}{leg["peak_base_moment_nm"]:>8.2f}'
              f'{leg["min_clearance_m"] or 0.0:>10.4f}{leg["payload_mass_kg"]:>8.3f}')
        for warning in leg['warnings']:
            print(f'    warning: {warning}')
    total = result['total']
    print(f'  {"total":<34}{total["duration"]:>7.0f}{total["total_positive_work_j"]:>8.2f}'
          f'{total["total_net_work_j"]:>8.2f}{total["peak_power_w"]:>7.3f}'
          f'{total["peak_current_a"]:>7.3f}{total["peak_base_force_n"]:>7.2f}'
          f'{total["peak_base_moment_nm"]:>8.2f}{"":>10}{total["payload_mass_kg"]:>8.3f}')


def print_plan(robot: RobotDescription, plan: Plan, result: dict[str, Any]) -> None:
    """summary's result as text: via points, segments, peaks against limits, the verdict."""
    unit = result['angle_unit']
    names = robot.joint_names
    width = max(len(name) for name in names) + 2
    header = ''.join(f'{name:>{width}}' for name in names)

    def row(values: Any, precision: int = 5) -> str:
        return ''.join(f'{float(value) + 0.0:>{width}.{precision}g}' for value in values)

    print(f'{result["start"]} -> {result["goal"]}: route {result["route"]} ({result["source"]})')
    print(f'acceleration scale {plan.acceleration_scale:g}, a = '
          f'{format_vector(result["accelerations"], 4)} {unit}/s^2; duration scale '
          f'{plan.duration_scale:g}; duration {plan.duration:g} s')
    print(f'via points ({unit}):')
    print(f'{"#":>4}{"t (s)":>9}{header}')
    for index, point in enumerate(result['via_points']):
        print(f'{index:>4}{point["time"]:>9g}{row(point["positions"])}')
    print('segments: time tf and blend time tc per joint (s)')
    print(f'{"#":>4}{"tf (s)":>9}{header}')
    for segment in result['segments']:
        print(f'{segment["index"]:>4}{segment["duration"]:>9g}{row(segment["blend_times"])}')
    print('peaks per joint:')
    print(f'{"":<24}{header}')
    peaks, limits = result['peaks'], result['limits']
    for label, values in ((f'velocity ({unit}/s)', peaks['velocity']),
                          (f'  limit ({unit}/s)', limits['velocity']),
                          (f'acceleration ({unit}/s^2)', peaks['acceleration']),
                          ('torque (N m)', peaks['torque']),
                          ('  limit (N m)', limits['torque'])):
        print(f'{label:<24}{row(values, 4)}')
    usage = {(quantity, joint): float(peak / limit)
             for quantity, peaks_of, limits_of in (
                 ('speed', plan.peak_velocities, robot.velocity_limits),
                 ('torque', plan.peak_torques, robot.torque_limits))
             for joint, peak, limit in zip(names, peaks_of, limits_of, strict=True)}
    (quantity, joint), highest = max(usage.items(), key=lambda item: item[1])
    print(f'feasible: eq. 18, joint limits along the path, speed and torque limits hold '
          f'(highest use: {100.0 * highest:.3g} % of the {joint} {quantity} limit)')


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    if plan_goals.requested(args):
        return run_goal(robot, args)
    if args.mission is not None:
        if args.scenario or args.start or args.goal:
            raise CliError('give --mission NAME alone')
        result = mission_summary(robot, args.mission, args.duration_scale, *timing_of(args))
        if args.json:
            print_json(result)
        else:
            print_mission(result)
        return 0
    plan = make_plan(robot, args)
    result = summary(robot, plan, args.deg)
    rows = write_csv(args.csv, robot, plan, args.deg) if args.csv else None
    result['time_optimal'] = time_optimal_summary(robot, plan, args)
    if args.json:
        if rows is not None:
            result['csv'] = {'path': args.csv, 'rows': rows}
        print_json(result)
        return 0
    print_plan(robot, plan, result)
    timed = result['time_optimal']
    if timed is not None:
        fractions = ', '.join(f'{name} {value:.2f}'
                              for name, value in timed['peak_torque_fraction'].items())
        print(f'time-optimal (margin {timed["torque_margin"]:g}): {timed["duration"]:.2f} s '
              f'against {timed["lspb_duration"]:g} s; peak torque / limit: {fractions}')
    if rows is not None:
        print(f'wrote {rows} samples at {robot.control.rate:g} Hz to {args.csv}')
    return 0


def run_goal(robot: RobotDescription, args: argparse.Namespace) -> int:
    """--from/--to/--to-pose: what the path planner would do (plan_goals)."""
    if args.csv:
        raise CliError('--csv writes FROM TO and --scenario plans only')
    result = plan_goals.goal_summary(robot, args)
    if args.json:
        print_json(result)
    else:
        plan_goals.print_goal_summary(robot, result)
    return 0
