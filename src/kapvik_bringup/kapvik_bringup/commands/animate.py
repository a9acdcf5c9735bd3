"""`kapvik animate BAG`: a GIF or MP4 of a recorded run (the arm, its scene, the tool's trail)."""

from __future__ import annotations

import argparse
import pathlib
import sys

from kapvik_bringup.cli_support import CliError, robot_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'animate', help='an animation (GIF or MP4) of a recorded run',
        description="Draw the arm from the bag's true joint states (forward kinematics) on "
                    'the deck, the ground and the sample container, one frame every '
                    "SPEED / FPS s of simulated time; GIF or MP4 by the file's extension.")
    parser.add_argument('bag', metavar='BAG', help='bag folder, .mcap file, or folder of bags')
    parser.add_argument('--out', type=pathlib.Path, default=None, metavar='FILE',
                        help='a .gif or .mp4 file, or a folder for <bag>.gif '
                             '(default: ./<bag>.gif)')
    parser.add_argument('--fps', type=float, default=None, metavar='N',
                        help='frames per second of the animation (default 10)')
    parser.add_argument('--speed', type=float, default=None, metavar='X',
                        help='simulated seconds per second of animation (default 10)')
    parser.add_argument('--view', default=None, metavar='AZIMUTH,ELEVATION',
                        help='camera direction in degrees (default -55,22; write --view=-40,30 '
                             'when the azimuth is negative)')
    parser.add_argument('--size', default=None, metavar='WIDTHxHEIGHT',
                        help='frame size in px, multiples of 16 (default 480x368)')
    parser.add_argument('--description', metavar='PATH', default=None,
                        help='robot description YAML (default: the installed kapvik.yaml)')
    parser.set_defaults(handler=run)


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split('x'))
    except ValueError:
        raise CliError(f'--size must be WIDTHxHEIGHT in px, got {text!r}') from None
    return width, height


class _ProgressBar:
    """A one-line bar on stderr, redrawn in place on a terminal; one final line otherwise."""

    WIDTH = 30

    def __init__(self, label: str) -> None:
        self.label = label
        self.terminal = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        if not self.terminal and done < total:
            return
        filled = self.WIDTH * done // max(total, 1)
        bar = '#' * filled + '-' * (self.WIDTH - filled)
        end = '\n' if done >= total else ''
        print(f'\r  {self.label} [{bar}] {done}/{total} frames', end=end, file=sys.stderr,
              flush=True)


def run(args: argparse.Namespace) -> int:
    from kapvik_recording import animate, bag_reader

    robot = robot_from_args(args)
    options: dict[str, object] = {}
    try:
        if args.fps is not None:
            options['fps'] = args.fps
        if args.speed is not None:
            options['speed'] = args.speed
        if args.view is not None:
            options['view'] = animate.parse_view(args.view)
        if args.size is not None:
            options['size'] = _size(args.size)
        bags = bag_reader.find_bags(args.bag)
        for bag in bags:
            out = animate.output_path(bag, args.out, several=len(bags) > 1)
            result = animate.animate_bag(bag, out, robot, progress=_ProgressBar(out.name),
                                         **options)  # type: ignore[arg-type]
            print(f'{result.path} ({result.frames} frames, {result.duration:.1f} s simulated)')
    except (animate.AnimationError, bag_reader.BagError) as error:
        raise CliError(str(error)) from None
    return 0
