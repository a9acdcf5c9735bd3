"""Write each node's parameter table (docs/nodes/NODE.md) and params file from its spec table.

Every node's parameters are one table (`<node>_parameters.py` beside the node, see
kapvik_common.parameters). From it this writes
- the table between `<!-- parameters: NODE -->` and `<!-- end parameters -->` in
  docs/nodes/NODE.md (the rest of the page, its topics and services, is written by hand);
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
NODE_DOCS = REPOSITORY / 'docs' / 'nodes'
GENERATOR = 'tools/node_docs.py (make docs)'
# The parameter table of every node, in the order of docs/nodes/README.md: 'module:ATTRIBUTE'.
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


def node_doc_path(parameters: NodeParameters) -> pathlib.Path:
    return NODE_DOCS / f'{parameters.node}.md'


def marked_text(current: str, table: NodeParameters, robot: Any, where: str = '') -> str:
    """current (the text of a node's page) with its marked parameter table regenerated; the
    page needs the markers of its own node, and of no other."""
    found: list[str] = []

    def regenerated(match: re.Match[str]) -> str:
        if match['node'] != table.node:
            raise ValueError(f'{where or "the page"} of {table.node} marks the parameters of '
                             f'{match["node"]!r}')
        found.append(match['node'])
        return f'{match[1]}{markdown_table(table, robot)}{match[4]}'

    text = _SECTION.sub(regenerated, current)
    if not found:
        raise ValueError(f'{where or "the page"} has no <!-- parameters: {table.node} --> '
                         'markers')
    return text


def generated_files(robot: Any = None) -> dict[pathlib.Path, str]:
    """Every generated file and the text it should have."""
    from kapvik_description import load_description

    robot = robot if robot is not None else load_description()
    files: dict[pathlib.Path, str] = {}
    for table in node_tables():
        page = node_doc_path(table)
        if not page.is_file():
            raise ValueError(f'{page.relative_to(REPOSITORY)} is missing: write its reference '
                             f'and the <!-- parameters: {table.node} --> markers')
        files[page] = marked_text(page.read_text(), table, robot, str(
            page.relative_to(REPOSITORY)))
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
