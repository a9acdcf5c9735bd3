"""The README points the way and every link of the docs leads somewhere.

Reads README.md and docs/**/*.md only (no ROS): the README stays short, starts with the two
commands, and every relative link (a file, or a file and a heading) resolves.
"""

from __future__ import annotations

import collections
import pathlib
import re

import pytest

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
README = REPOSITORY / 'README.md'
README_LINE_LIMIT = 220
PAGES = sorted([README, *(REPOSITORY / 'docs').rglob('*.md')])
_FENCE = re.compile(r'^```.*?^```', re.DOTALL | re.MULTILINE)
_INLINE_CODE = re.compile(r'`[^`\n]*`')
_LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
_HEADING = re.compile(r'^#{1,6}\s+(.+?)\s*#*$', re.MULTILINE)


def prose(text: str) -> str:
    """text without its code: fenced blocks and inline code hold no links."""
    return _INLINE_CODE.sub('', _FENCE.sub('', text))


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives the headings of a page: lower case, punctuation dropped,
    spaces as hyphens, a repeated heading numbered -1, -2, ..."""
    seen: collections.Counter[str] = collections.Counter()
    result = set()
    for heading in _HEADING.findall(_FENCE.sub('', text)):
        slug = re.sub(r'[^\w\- ]', '', _INLINE_CODE.sub(
            lambda code: code[0].strip('`'), heading).lower()).replace(' ', '-')
        result.add(slug if not seen[slug] else f'{slug}-{seen[slug]}')
        seen[slug] += 1
    return result


def relative_links(page: pathlib.Path) -> list[str]:
    return [target for target in _LINK.findall(prose(page.read_text()))
            if not re.match(r'^[a-z][a-z0-9+.-]*:', target)]   # http:, mailto:, ...


def test_anchors_are_made_as_github_makes_them() -> None:
    text = ("# Title\n## Realtime: the loop's timing\n## 5. Results\n## `kapvik sim` runs\n"
            '## Results\n## Results\n```\n# not a heading\n```\n')
    assert anchors(text) == {'title', 'realtime-the-loops-timing', '5-results',
                             'kapvik-sim-runs', 'results', 'results-1'}


def test_links_in_code_are_not_links() -> None:
    text = 'see [a](a.md) and `[b](b.md)`\n```\n[c](c.md)\n```\n![d](img/d.png)\n'
    assert _LINK.findall(prose(text)) == ['a.md', 'img/d.png']


@pytest.mark.parametrize('page', PAGES, ids=lambda page: str(page.relative_to(REPOSITORY)))
def test_every_relative_link_resolves(page: pathlib.Path) -> None:
    broken = []
    for target in relative_links(page):
        path, _, anchor = target.partition('#')
        linked = (page.parent / path).resolve() if path else page
        if not linked.exists():
            broken.append(f'{target}: no such file')
        elif anchor and linked.suffix == '.md' and anchor not in anchors(linked.read_text()):
            broken.append(f'{target}: no heading #{anchor} in {linked.name}')
    assert not broken, broken


def test_readme_is_short_and_starts_with_the_two_commands() -> None:
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= README_LINE_LIMIT, \
        f'README.md has {len(lines)} lines: move details to docs/ (limit {README_LINE_LIMIT})'
    first_block = _FENCE.search(text)
    assert first_block is not None
    assert 'make demo' in first_block[0] and 'make test' in first_block[0]
    assert '<!-- parameters:' not in text   # the node reference is in docs/nodes/


def test_every_docs_page_is_reachable_from_the_readme() -> None:
    reached = {README}
    queue = [README]
    while queue:
        page = queue.pop()
        for target in relative_links(page):
            linked = (page.parent / target.partition('#')[0]).resolve()
            if linked.suffix == '.md' and linked.is_file() and linked not in reached:
                reached.add(linked)
                queue.append(linked)
    unreached = [str(page.relative_to(REPOSITORY)) for page in PAGES if page not in reached]
    assert not unreached, unreached
