"""`kapvik move`: send a goal to a graph that runs already (started by hand, on other hosts),
through the commander, and print how it ended. The graph's own `ros2 action send_goal`."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import sys
from typing import Any

from kapvik_bringup.cli_support import (
    CliError,
    add_common_flags,
    parse_pose,
    parse_vector,
    robot_from_args,
)

DESCRIPTION = ('Join the running graph (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE as any '
               'ROS 2 program), wait until the planner has seen the arm at rest, send the '
               'goal, print its progress and result. Exit code 0 when it succeeded, 1 when '
               'it failed or was canceled.')


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser('move', description=DESCRIPTION,
                                   help='send a goal to a running graph, wait for its result')
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument('--to', metavar='CONFIGURATION',
                        help='a named configuration (move_to_configuration)')
    target.add_argument('--joints', metavar='Q1,Q2,Q3,Q4',
                        help='joint positions (rad; deg with --deg) (move_to_joints)')
    target.add_argument('--pose', metavar='X,Y,Z[,PITCH]',
                        help='the tool point in arm_base (m) at PITCH (rad; deg with --deg; '
                             'left out: free) (move_to_pose)')
    target.add_argument('--mission', metavar='NAME', help='a described mission (run_mission)')
    parser.add_argument('--site', metavar='X,Y',
                        help='--mission: scoop the sample at this ground site (m)')
    parser.add_argument('--duration-scale', type=float, default=1.0,
                        help='stretch the planned segment times (default 1)')
    parser.add_argument('--preempt', action='store_true',
                        help='replace a running motion instead of being refused')
    add_running_graph_flags(parser, "the graph's mode; lockstep: start a plant that waits for "
                                    '/plant/run (default realtime)')
    parser.set_defaults(handler=run)


def add_running_graph_flags(parser: argparse.ArgumentParser, mode_help: str) -> None:
    """--mode, --timeout and the common flags of a command that joins a running graph."""
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='realtime',
                        help=mode_help)
    parser.add_argument('--timeout', type=float, default=900.0,
                        help='wall s to wait for the graph and the result (default 900)')
    add_common_flags(parser, deg=True)


def send_to_running_graph(args: argparse.Namespace, robot: Any,
                          send: Callable[[Any], None], say: Callable[..., None],
                          wait_until_ready: bool = True) -> Any:
    """Join the running graph, wait until it is ready (wait_until_ready), send(arm), tell
    say() the events; the task's result. CliError when the graph is not there."""
    from kapvik_bringup.commander import ArmCommander, CommanderError, GraphOptions
    from kapvik_bringup.graph import isolate_ros_environment

    isolate_ros_environment()
    try:
        with ArmCommander(robot, GraphOptions(mode=args.mode), launch=False,
                          progress=lambda text: say('progress', text=text)) as arm:
            if wait_until_ready:
                arm.wait_until_ready(timeout=args.timeout)
                say('ready')
            send(arm)
            say('accepted')
            return arm.wait_for_result(args.timeout)
    except CommanderError as error:
        raise CliError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    if args.to is not None and args.to not in robot.configuration_names:
        raise CliError(f'unknown configuration {args.to!r}; known: '
                       f'{", ".join(robot.configuration_names)}')
    if args.mission is not None and args.mission not in robot.mission_names:
        raise CliError(f'unknown mission {args.mission!r}; known: '
                       f'{", ".join(robot.mission_names) or "none"}')
    say = event_printer(args.json)
    result = send_to_running_graph(args, robot, lambda arm: _send(arm, args, robot), say)
    say('result', status=result.status, success=result.success, message=result.message)
    return 0 if result.success else 1


def _send(arm: Any, args: argparse.Namespace, robot: Any) -> None:
    """The goal the flags name."""
    scale = args.duration_scale
    if args.to is not None:
        arm.move_to_configuration(args.to, duration_scale=scale, preempt=args.preempt)
    elif args.joints is not None:
        positions = parse_vector(args.joints.split(','), robot.dof, '--joints',
                                 degrees=args.deg)
        arm.move_to_joints(positions.tolist(), duration_scale=scale, preempt=args.preempt)
    elif args.pose is not None:
        position, pitch = parse_pose(args.pose, '--pose', degrees=args.deg)
        arm.move_to_pose(list(position), pitch, duration_scale=scale, preempt=args.preempt)
    else:
        site = None if args.site is None \
            else parse_vector(args.site.split(','), 2, '--site').tolist()
        arm.run_mission(args.mission, duration_scale=scale, site=site)


def event_printer(as_json: bool) -> Any:
    """say(event, **fields): JSON lines with --json, else text (progress on stderr)."""
    def say(event: str, **fields: Any) -> None:
        if as_json:
            print(json.dumps({'event': event, **fields}), flush=True)
        elif event == 'result':
            print(f'{fields["status"]}: {fields["message"]}', flush=True)
        elif event == 'progress':
            print(f'  {fields["text"]}', file=sys.stderr, flush=True)
    return say
