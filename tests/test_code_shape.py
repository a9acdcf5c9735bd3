"""The shape of the code under src/: no function longer than MAX_FUNCTION_LINES.

A function's length is what the AST gives it, end_lineno - lineno + 1: its signature,
docstring and body, nested functions included (and counted again on their own).
Read from the sources; nothing of theirs is imported.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
import dataclasses
import pathlib
import textwrap

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / 'src'
MAX_FUNCTION_LINES = 80


@dataclasses.dataclass(frozen=True)
class Function:
    path: str            # relative to the root
    qualified_name: str  # Class.method, outer.inner
    line: int
    length: int

    def __str__(self) -> str:
        return f'{self.path}:{self.line} {self.qualified_name} ({self.length} lines)'


def functions(tree: ast.AST, path: str) -> Iterator[Function]:
    """Every def and async def of a module, with its qualified name and length."""
    def walk(node: ast.AST, prefix: str) -> Iterator[Function]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                assert child.end_lineno is not None
                yield Function(path, name, child.lineno, child.end_lineno - child.lineno + 1)
                yield from walk(child, name + '.')
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, prefix + child.name + '.')
            else:
                yield from walk(child, prefix)
    yield from walk(tree, '')


def source_files() -> list[pathlib.Path]:
    return sorted(path for path in SRC.rglob('*.py')
                  if not {'build', 'install', 'log'} & set(path.relative_to(SRC).parts))


def long_functions(limit: int = MAX_FUNCTION_LINES) -> list[Function]:
    found = []
    for path in source_files():
        relative = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text(), filename=relative)
        found.extend(function for function in functions(tree, relative)
                     if function.length > limit)
    return found


def test_no_function_in_src_is_longer_than_the_limit():
    offenders = long_functions()
    assert not offenders, (
        f'functions over {MAX_FUNCTION_LINES} lines (split them where they do several '
        'things):\n' + '\n'.join(str(function) for function in offenders))


def test_lengths_count_every_line_of_a_def_nested_ones_too():
    body = '\n'.join(f'        x{index} = {index}' for index in range(76))
    source = textwrap.dedent('''\
        class Node:
            def method(self):
                """Docstring."""
                def inner():
                    return 1
        {body}
                return inner


        async def short():
            return 2
        ''').format(body=body)
    found = {function.qualified_name: (function.line, function.length)
             for function in functions(ast.parse(source), 'example.py')}
    assert found == {'Node.method': (2, 81), 'Node.method.inner': (4, 2), 'short': (85, 2)}
