"""`kapvik follow FILE`: send a joint trajectory (YAML or CSV) to a running graph's controller
as a FollowJointTrajectory goal (joint_trajectory_controller's contract) through the
commander, and print how it ended."""

from __future__ import annotations

import argparse
import pathlib

from kapvik_bringup.cli_support import CliError, robot_from_args
from kapvik_bringup.commands.move import (
    add_running_graph_flags,
    event_printer,
    send_to_running_graph,
)
from kapvik_bringup.trajectory_files import TrajectoryFile

DESCRIPTION = ('Join the running graph, send FILE (a trajectory: see '
               'kapvik_bringup.trajectory_files; `kapvik plan --csv` writes one) to '
               '/arm_controller/follow_joint_trajectory and wait for the result. Exit code 0 '
               'on SUCCESSFUL, 1 otherwise; the error code and string are printed.')


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser('follow', description=DESCRIPTION,
                                   help='follow a trajectory file on a running graph')
    parser.add_argument('file', type=pathlib.Path, help='the trajectory (.yaml or .csv)')
    add_running_graph_flags(parser, "the graph's mode (default realtime)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    trajectory = read_file(args.file, args.deg)
    say = event_printer(args.json)
    result = send_to_running_graph(args, robot, lambda arm: arm.follow_trajectory(trajectory),
                                   say, wait_until_ready=False)
    say('result', status=result.status, success=result.success, message=result.message,
        error_code=int(getattr(result.result, 'error_code', 0)))
    return 0 if result.success else 1


def read_file(path: pathlib.Path, degrees: bool) -> TrajectoryFile:
    """The trajectory of the file; CliError saying what is wrong with it."""
    from kapvik_bringup.trajectory_files import TrajectoryFileError, read_trajectory_file

    try:
        return read_trajectory_file(path, degrees=degrees)
    except TrajectoryFileError as error:
        raise CliError(str(error)) from None
