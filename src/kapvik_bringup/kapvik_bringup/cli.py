"""`kapvik`: the human and script edge of the Kapvik arm stack.

Radians and SI by default; `--deg` reads and prints joint angles in degrees; `--json`
prints machine-readable output. Bad arguments or infeasible requests exit with code 2 and
a one-line message on stderr.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys
from typing import NoReturn

from kapvik_bringup.cli_support import CliError
from kapvik_bringup.commands import (
    animate,
    bag,
    describe,
    dynamics,
    follow,
    kinematics,
    move,
    plan,
    sim,
    sweep,
    workspace,
)

# Each module defines register(subparsers): one or more subcommands whose handler takes
# the parsed arguments and returns the exit code.
COMMAND_MODULES = (describe, kinematics, dynamics, plan, workspace, sim, move, follow, bag,
                   animate, sweep)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2 (as argparse does)
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='kapvik', description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                       parser_class=_Parser)
    for module in COMMAND_MODULES:
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CliError as error:
        print(f'kapvik {args.command}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
