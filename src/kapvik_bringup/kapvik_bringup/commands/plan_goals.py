"""`kapvik plan --from A --to B` and `kapvik plan --to-pose x,y,z[,pitch]`: what the path
planner would do, without moving.

A and B are configuration names or joint vectors `q1,q2,q3,q4` (rad; deg with --deg). The
plan is the described route of a named pair with one, else the direct joint-space motion
when it is clear, else a path planned with OMPL around the scene
(kapvik_planner.path_planning). --to-pose solves the closed-form IK for the tool point in
arm_base (m) and the tool pitch (free when left out): the branch within the limits that is
clear and nearest to A (default: stowage), then plans to it. Printed: the route kind, the
via points, the segment times, the duration, the clearance verdict, the planning time.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_bringup.cli_support import (
    CliError,
    angle_out,
    format_vector,
    parse_pose,
    parse_vector,
)
from kapvik_description import RobotDescription

FloatArray = npt.NDArray[np.float64]
DEFAULT_POSE_START = 'stowage'
KIND_TEXT = {'described': 'the described route', 'direct': 'direct (one joint-space segment)',
             'planned': 'planned with OMPL RRTConnect, shortcut'}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--from', dest='from_', metavar='A', default=None,
                        help='start: a configuration name or q1,q2,q3,q4 (rad; deg with --deg)')
    parser.add_argument('--to', metavar='B', default=None,
                        help='goal: a configuration name or q1,q2,q3,q4')
    parser.add_argument('--to-pose', metavar='X,Y,Z[,PITCH]', default=None,
                        help='goal: the tool point in arm_base (m) and the tool pitch (rad; deg '
                             'with --deg; left out: free), solved by the closed-form IK')
    parser.add_argument('--seed', type=int, default=None, metavar='N',
                        help="OMPL seed of a planned path (default: the planner's)")


def requested(args: argparse.Namespace) -> bool:
    """True when the arguments ask for the path planner (--from, --to or --to-pose)."""
    return any(getattr(args, name, None) is not None for name in ('from_', 'to', 'to_pose'))


def configuration_argument(robot: RobotDescription, text: str, degrees: bool, flag: str
                           ) -> tuple[str, FloatArray]:
    """(name, q) of a configuration name or a comma-separated joint vector."""
    if text in robot.configuration_names:
        return text, np.array(robot.configuration(text).positions)
    if ',' not in text:
        raise CliError(f'{flag} {text!r} is neither a configuration name '
                       f'({", ".join(robot.configuration_names)}) nor q1,...,q{robot.dof}')
    values = parse_vector(text.split(','), robot.dof, flag, degrees=degrees)
    return 'joints', values


def resolve_ends(robot: RobotDescription, args: argparse.Namespace, resolver: Any
                 ) -> tuple[str, FloatArray, str, FloatArray, dict[str, Any] | None]:
    """(start name, start q, goal name, goal q, the IK choice of a pose goal or None)."""
    degrees = args.deg
    if args.from_ is None and args.to_pose is None:
        raise CliError('give --from A with --to B')
    start, start_q = configuration_argument(robot, args.from_ or DEFAULT_POSE_START,
                                            degrees, '--from')
    if args.to_pose is None:
        goal, goal_q = configuration_argument(robot, args.to, degrees, '--to')
        if goal == 'joints':
            goal_q = resolver.joint_goal(goal_q, name='--to')
        return start, start_q, goal, goal_q, None
    position, pitch = parse_pose(args.to_pose, '--to-pose', degrees=degrees)
    solution = resolver.pose_goal(np.array(position), pitch, current=start_q)
    ik = {'position': list(solution.pose.position),
          'pitch': float(angle_out(solution.pose.pitch, degrees)), 'pitch_free': pitch is None,
          'branch': solution.branch, 'positions': angle_out(solution.positions, degrees),
          'distance_rad': solution.distance, 'rejected': list(solution.rejected)}
    return start, start_q, 'pose', solution.positions, ik


def goal_summary(robot: RobotDescription, args: argparse.Namespace) -> dict[str, Any]:
    """Everything the command prints, as plain data (angles in the output unit)."""
    from kapvik_planner.goals import GoalError, GoalResolver
    from kapvik_planner.path_planning import PathPlanner, PathPlanningError
    from kapvik_planner.trajectory import InfeasibleTrajectory

    if args.to is not None and args.to_pose is not None:
        raise CliError('give --to or --to-pose, not both')
    if args.to is None and args.to_pose is None:
        raise CliError('give --to B or --to-pose X,Y,Z[,PITCH]')
    if args.start or args.goal or args.scenario or args.mission:
        raise CliError('give --from/--to (or --to-pose) instead of FROM TO, --scenario or '
                       '--mission')
    try:
        planner = PathPlanner(robot, **({} if args.seed is None else {'seed': args.seed}))
        start, start_q, goal, goal_q, ik = resolve_ends(
            robot, args, GoalResolver(robot, planner.checker))
        if start != 'joints' and goal in robot.configuration_names:
            result = planner.plan_named(start, goal, duration_scale=args.duration_scale)
        else:
            result = planner.plan(start_q, goal_q, start=start, goal=goal,
                                  duration_scale=args.duration_scale)
    except (GoalError, PathPlanningError, InfeasibleTrajectory, ValueError) as error:
        raise CliError(str(error)) from None
    except KeyError as error:
        raise CliError(str(error.args[0])) from None
    trajectory = result.plan.trajectory
    boundaries = trajectory.segment_boundaries
    return {
        'start': start, 'goal': goal, 'kind': result.kind, 'route': result.route.name,
        'source': result.route.source, 'angle_unit': 'deg' if args.deg else 'rad',
        'joint_names': list(robot.joint_names),
        'via_points': [{'time': boundaries[index], 'positions': angle_out(point, args.deg)}
                       for index, point in enumerate(trajectory.via_points)],
        'segment_times': trajectory.segment_times, 'duration': result.duration,
        'feasible': result.plan.feasible, 'clearance_ok': True,
        'clearance_rate_hz': robot.control.rate, 'planning_time_s': result.planning_time,
        'ompl_runs': result.attempts, 'seed': result.seed if result.attempts else None,
        'warnings': list(result.warnings), 'ik': ik}


def print_goal_summary(robot: RobotDescription, result: dict[str, Any]) -> None:
    unit = result['angle_unit']
    names = robot.joint_names
    width = max(len(name) for name in names) + 2
    ik = result['ik']
    if ik is not None:
        pitch = f'{ik["pitch"]:.4g} {unit}' + (' (free: nearest to the start)'
                                               if ik['pitch_free'] else '')
        print(f'pose {format_vector(ik["position"], 4)} m, pitch {pitch}: IK branch '
              f'{ik["branch"]}, q = {format_vector(ik["positions"], 5)} {unit} '
              f'({ik["distance_rad"]:.4g} rad from {result["start"]})')
        for line in ik['rejected']:
            print(f'  rejected: {line}')
    runs = f', {result["ompl_runs"]} OMPL run(s), seed {result["seed"]}' \
        if result['ompl_runs'] else ''
    print(f'{result["start"]} -> {result["goal"]}: {KIND_TEXT[result["kind"]]}{runs}; route '
          f'{result["route"]} ({result["source"]})')
    print(f'via points ({unit}):')
    print(f'{"#":>4}{"t (s)":>9}' + ''.join(f'{name:>{width}}' for name in names))
    for index, point in enumerate(result['via_points']):
        print(f'{index:>4}{point["time"]:>9g}'
              + ''.join(f'{float(value) + 0.0:>{width}.5g}' for value in point['positions']))
    print('segment times (s): ' + ', '.join(f'{value:g}' for value in result['segment_times']))
    print(f'duration {result["duration"]:g} s; feasible (joint, speed and torque limits); '
          f'clearance OK at {result["clearance_rate_hz"]:g} Hz; planning time '
          f'{result["planning_time_s"]:.2f} s')
    for warning in result['warnings']:
        print(f'warning: {warning}')

