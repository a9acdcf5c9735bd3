"""`kapvik`: the human and script edge of the Kapvik arm stack.

Radians and SI by default; `--deg` reads and prints joint angles in degrees; `--json`
prints machine-readable output. Bad arguments or infeasible requests exit with code 2 and
a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from kapvik_bringup.cli_support import CliError

# Each module defines register(subparsers): one or more subcommands whose handler takes
# the parsed arguments and returns the exit code.
COMMAND_MODULES = (
    'kapvik_bringup.commands.describe',
    'kapvik_bringup.commands.kinematics',
    'kapvik_bringup.commands.dynamics',
    'kapvik_bringup.commands.plan',
    'kapvik_bringup.commands.sim',
    'kapvik_bringup.commands.bag',
    'kapvik_bringup.commands.sweep',
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2 (as argparse does)
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='kapvik', description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                       parser_class=_Parser)
    for module_name in COMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name == module_name:  # a command not written yet
                continue
            raise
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
