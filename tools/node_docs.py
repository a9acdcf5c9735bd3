"""Write the README's node parameter tables and each node's params file from its spec table.

Every node's parameters are one table (`<node>_parameters.py` beside the node, see
kapvik_common.parameters). From it this writes
- the table between `<!-- parameters: NODE -->` and `<!-- end parameters -->` in README.md;
- src/<package>/config/<node>.params.yaml, the defaults as a ROS 2 params file (installed
  to share/<package>/config), with the defaults from the robot description resolved.

    python tools/node_docs.py          # rewrite what differs (`make docs`)
    python tools/node_docs.py --check  # exit 1, naming the files, if any is out of date

tests/test_parameter_docs.py fails when a generated file is out of date.
"""

from __future__ import annotations

import argparse
import importlib
import pathlib
import re
import sys
from typing import Any

from kapvik_common.parameters import NodeParameters, markdown_table, params_file_text

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
README = REPOSITORY / 'README.md'
GENERATOR = 'tools/node_docs.py (make docs)'
# The parameter table of every node, in the README's order: 'module:ATTRIBUTE'.
TABLES = (
    'kapvik_description.description_parameters:DESCRIPTION_PARAMETERS',
    'kapvik_dynamics.plant_parameters:PLANT_PARAMETERS',
    'kapvik_encoder_sim.encoder_parameters:ENCODER_PARAMETERS',
    'kapvik_controller.controller_parameters:CONTROLLER_PARAMETERS',
    'kapvik_planner.planner_parameters:PLANNER_PARAMETERS',
    'kapvik_recording.recorder_parameters:RECORDER_PARAMETERS',
    'kapvik_recording.replay_parameters:REPLAY_PARAMETERS',
    'kapvik_foxglove_bridge.bridge_parameters:BRIDGE_PARAMETERS',
)
_SECTION = re.compile(
    r'(<!-- parameters: (?P<node>\w+) -->\n)(?P<table>.*?)(<!-- end parameters -->)', re.DOTALL)


def node_tables() -> list[NodeParameters]:
    tables = []
    for reference in TABLES:
        module, attribute = reference.split(':')
        tables.append(getattr(importlib.import_module(module), attribute))
    return tables


def params_file_path(parameters: NodeParameters) -> pathlib.Path:
    return REPOSITORY / 'src' / parameters.package / 'config' / parameters.params_file_name


def readme_text(current: str, tables: list[NodeParameters], robot: Any) -> str:
    """current with every marked table regenerated; every node needs its markers."""
    by_node = {table.node: table for table in tables}
    found: list[str] = []

    def table(match: re.Match[str]) -> str:
        node = match['node']
        if node not in by_node:
            raise ValueError(f'README.md marks parameters of an unknown node {node!r}')
        found.append(node)
        return f'{match[1]}{markdown_table(by_node[node], robot)}{match[4]}'

    text = _SECTION.sub(table, current)
    missing = [node for node in by_node if node not in found]
    if missing:
        raise ValueError(f'README.md has no <!-- parameters: NODE --> markers for '
                         f'{", ".join(missing)}')
    return text


def generated_files(robot: Any = None) -> dict[pathlib.Path, str]:
    """Every generated file and the text it should have."""
    from kapvik_description import load_description

    robot = robot if robot is not None else load_description()
    tables = node_tables()
    files = {README: readme_text(README.read_text(), tables, robot)}
    for table in tables:
        files[params_file_path(table)] = params_file_text(table, robot, GENERATOR)
    return files


def out_of_date(files: dict[pathlib.Path, str]) -> list[pathlib.Path]:
    return [path for path, text in files.items()
            if not path.is_file() or path.read_text() != text]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='only report the files that are out of date (exit 1)')
    args = parser.parse_args(argv)
    files = generated_files()
    stale = out_of_date(files)
    for path in stale:
        relative = path.relative_to(REPOSITORY)
        if args.check:
            print(f'out of date: {relative} (run `make docs`)', file=sys.stderr)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(files[path])
            print(f'wrote {relative}')
    return 1 if args.check and stale else 0


if __name__ == '__main__':
    raise SystemExit(main())
