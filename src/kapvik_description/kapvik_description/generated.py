"""The command line of the files generated from kapvik.yaml (the URDF, the MoveIt config).

`--write` rewrites the committed copies, `--check` exits 1 when one differs from what the
description gives now (the tests run it), no flag prints them.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
import pathlib
import sys

GeneratedFiles = Callable[[], Mapping[pathlib.Path, str]]


def run(argv: Sequence[str] | None, *, prog: str, description: str, files: GeneratedFiles,
        target: str) -> int:
    """Write, check or print `files()` (path -> text); `target` is the make target that
    regenerates them, named in the message of a stale copy."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--write', action='store_true', help='write the committed copies')
    group.add_argument('--check', action='store_true',
                       help='exit 1 if a committed copy differs from the generated text')
    args = parser.parse_args(argv)
    generated = files()
    stale = False
    for path, text in generated.items():
        if args.write:
            path.write_text(text)
            print(f'wrote {path}')
        elif args.check:
            if (path.read_text() if path.is_file() else '') != text:
                print(f'{path} is stale: run `{target}`', file=sys.stderr)
                stale = True
            else:
                print(f'{path} is up to date')
        else:
            if len(generated) > 1:
                print(f'==> {path} <==')
            sys.stdout.write(text)
    return 1 if stale else 0
