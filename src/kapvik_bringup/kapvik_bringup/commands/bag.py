"""`kapvik bag info`, `kapvik replay` and `kapvik plot`: look at, replay and plot bags."""

from __future__ import annotations

import argparse
import datetime
import math
import pathlib
from typing import TYPE_CHECKING

from kapvik_bringup.cli_support import CliError, print_json, robot_from_args
from kapvik_common.cdr import NANOSECONDS

if TYPE_CHECKING:
    from kapvik_recording.bag_reader import BagInfo


def register(subparsers: argparse._SubParsersAction) -> None:
    bag = subparsers.add_parser('bag', help='inspect recorded bags')
    bag_commands = bag.add_subparsers(dest='bag_command', required=True, metavar='SUBCOMMAND')
    info = bag_commands.add_parser('info', help='topics, types, counts and duration of a bag '
                                   '(like ros2 bag info)')
    info.add_argument('bag', metavar='BAG', help='bag folder or .mcap file')
    info.add_argument('--json', action='store_true', help='machine-readable JSON output')
    info.set_defaults(handler=run_info)

    replay = subparsers.add_parser('replay', help='publish a bag on its topics, paced by its '
                                   'recorded times')
    replay.add_argument('bag', metavar='BAG', help='bag folder or .mcap file')
    replay.add_argument('--rate', type=float, default=1.0, metavar='R',
                        help='speed factor (default 1: recorded speed)')
    replay.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                        help='replay only these topics (default: all)')
    replay.add_argument('--clock', action='store_true',
                        help='publish /clock from the recorded times (for use_sim_time nodes)')
    replay.add_argument('--loop', action='store_true', help='start over when the bag ends')
    replay.add_argument('--start-delay', type=float, default=1.0, metavar='S',
                        help='wall s for subscribers to connect before the first message')
    replay.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the first message, wait until every replayed topic has '
                        'N matched subscriptions (default 0: do not wait)')
    replay.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None,
                        metavar='PORT',
                        help='also serve the replayed topics live to Foxglove on '
                             'ws://127.0.0.1:PORT (default port 8765; 0: any free port)')
    replay.set_defaults(handler=run_replay)

    plot = subparsers.add_parser('plot', help="PNG figures of a bag (the report's figures "
                                 '8-17: tracking error, joint trajectories, torques)')
    plot.add_argument('bag', metavar='BAG', help='bag folder, .mcap file, or folder of bags')
    plot.add_argument('--out', default='plots', metavar='DIR',
                      help='output folder (default: ./plots)')
    plot.add_argument('--description', metavar='PATH', default=None,
                      help='robot description YAML (default: the installed kapvik.yaml)')
    plot.add_argument('--from', dest='start', type=float, default=None, metavar='S',
                      help="plot from S seconds on the figures' time axis (default: the "
                           'start); only that part of the bag is read')
    plot.add_argument('--to', dest='end', type=float, default=None, metavar='S',
                      help='plot up to S seconds (default: the end)')
    plot.set_defaults(handler=run_plot)


def _format_time(nanoseconds: int) -> str:
    sec, nanosec = divmod(nanoseconds, NANOSECONDS)
    moment = datetime.datetime.fromtimestamp(sec, tz=datetime.UTC)
    return f'{moment:%b %d %Y %H:%M:%S}.{nanosec:09d} ({sec}.{nanosec:09d})'


def _size(size: int) -> str:
    if size < 1024:
        return f'{size} B'
    value = size / 1024.0
    for unit in ('KiB', 'MiB'):
        if value < 1024.0:
            return f'{value:.1f} {unit}'
        value /= 1024.0
    return f'{value:.1f} GiB'


def format_info(info: BagInfo) -> str:
    """The layout of `ros2 bag info` (Jazzy), plus this reader's completeness check."""
    lines = [
        f'Files:             {", ".join(path.name for path in info.files)}',
        f'Bag size:          {_size(info.size_bytes)}',
        f'Storage id:        {info.storage_identifier}',
        f'ROS Distro:        {info.ros_distro or "unknown"}',
        f'Duration:          {info.duration:.9f}s',
        f'Start:             {_format_time(info.start_ns)}',
        f'End:               {_format_time(info.end_ns)}',
        f'Messages:          {info.message_count}',
        f'Compression:       {", ".join(info.compression) or "none"} '
        f'({info.chunk_count} chunks)',
        'Complete:          ' + ('yes (summary present)' if info.complete
                                 else 'NO: no summary (recorder killed?); finished chunks read'),
    ]
    width = max((len(topic.name) for topic in info.topics), default=0)
    type_width = max((len(topic.type) for topic in info.topics), default=0)
    for index, topic in enumerate(info.topics):
        label = 'Topic information: ' if index == 0 else ' ' * 19
        lines.append(f'{label}Topic: {topic.name:<{width}} | Type: {topic.type:<{type_width}} '
                     f'| Count: {topic.message_count} | Serialization Format: '
                     f'{topic.serialization_format}')
    if not info.topics:
        lines.append('Topic information: (none)')
    return '\n'.join(lines)


def run_info(args: argparse.Namespace) -> int:
    from kapvik_recording import bag_reader

    try:
        info = bag_reader.bag_info(args.bag)
    except bag_reader.BagError as error:
        raise CliError(str(error)) from None
    if args.json:
        print_json(info.as_dict())
    else:
        print(format_info(info))
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter

    from kapvik_recording import bag_reader
    from kapvik_recording.bag_writer import BagError
    from kapvik_recording.replay_node import run_replay as replay

    if not args.rate > 0.0:
        raise CliError(f'--rate must be > 0, got {args.rate}')
    if not args.start_delay >= 0.0:
        raise CliError(f'--start-delay must be >= 0, got {args.start_delay}')
    if not 0 <= args.wait_for_subscribers <= 1000:
        raise CliError(f'--wait-for-subscribers must be in [0, 1000], got '
                       f'{args.wait_for_subscribers}')
    try:
        known = {topic.name for topic in bag_reader.bag_info(args.bag).topics}
    except BagError as error:
        raise CliError(str(error)) from None
    unknown = [topic for topic in args.topics if topic not in known]
    if unknown:
        raise CliError(f'{args.bag} has no topic {", ".join(unknown)}; '
                       f'it has {", ".join(sorted(known))}')
    overrides = [Parameter('bag', value=str(args.bag)), Parameter('rate', value=args.rate),
                 Parameter('clock', value=args.clock), Parameter('loop', value=args.loop),
                 Parameter('start_delay', value=float(args.start_delay)),
                 Parameter('wait_for_subscribers', value=args.wait_for_subscribers)]
    if args.topics:
        overrides.append(Parameter('topics', value=list(args.topics)))
    if args.foxglove is not None:
        if not 0 <= args.foxglove <= 65535:
            raise CliError(f'--foxglove PORT must be in [0, 65535], got {args.foxglove}')
        from kapvik_foxglove_bridge.replay import run_replay_with_bridge
        return run_replay_with_bridge(overrides, args.foxglove)
    return replay(overrides)


def run_plot(args: argparse.Namespace) -> int:
    from kapvik_recording import bag_reader
    from kapvik_recording.plot import plot_bag

    robot = robot_from_args(args)
    window = None
    if args.start is not None or args.end is not None:
        window = (-math.inf if args.start is None else args.start,
                  math.inf if args.end is None else args.end)
        if math.isnan(window[0]) or math.isnan(window[1]) or window[0] >= window[1]:
            raise CliError(f'--from must be less than --to, got {args.start} and {args.end}')
    try:
        bags = bag_reader.find_bags(args.bag)
    except bag_reader.BagError as error:
        raise CliError(str(error)) from None
    out = pathlib.Path(args.out)
    for bag in bags:
        try:
            written = plot_bag(bag, out, robot, window)
        except bag_reader.BagError as error:
            raise CliError(str(error)) from None
        for path in written:
            print(path)
    return 0
