# Copyright 2026 The biped_control Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Keep docs/equations.md from rotting: every code link resolves, every equation has a row.

A link ``[module.attr.attr](../biped_control/module.py)`` is checked by importing
``biped_control.module`` and resolving the attribute chain with ``getattr``; every other
relative link must point at an existing file.  The first column of the tables must name each
equation 1..84 (as ``eq. N`` or inside a range ``eqs. N-M``) and each figure 1..18.
"""

from __future__ import annotations

import importlib
from pathlib import Path
import re

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'docs' / 'equations.md'
N_EQUATIONS = 84
N_FIGURES = 18

_LINK = re.compile(r'\[([^\]]+)\]\(([^)\s]+)\)')
_CODE_TARGET = re.compile(r'\.\./biped_control/((?:\w+/)*\w+)\.py')
_DOTTED = re.compile(r'[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*')
_EQ = re.compile(r'\beqs?\.\s*(\d+)(?:\s*[-\u2013]\s*(\d+))?', re.IGNORECASE)
_FIG = re.compile(r'\bfigs?\.\s*(\d+)(?:\s*[-\u2013]\s*(\d+))?', re.IGNORECASE)


def _text() -> str:
    return DOC.read_text(encoding='utf-8')


def code_links(text: str) -> list[tuple[int, str, str]]:
    """Return (line number, link text, module) for every link into biped_control/*.py."""
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for label, target in _LINK.findall(line):
            m = _CODE_TARGET.fullmatch(target)
            if m:
                out.append((lineno, label, m.group(1).replace('/', '.')))
    return out


def first_cells(text: str) -> list[str]:
    """Return the first cell of every table body row (header and separator rows excluded)."""
    cells = []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.startswith('|') or re.fullmatch(r'\|[\s|:-]+\|?', line):
            continue
        nxt = lines[i + 1] if i + 1 < len(lines) else ''
        if re.fullmatch(r'\|[\s|:-]+\|?', nxt):     # a header row: the separator follows
            continue
        cells.append(line.split('|')[1].strip())
    return cells


def numbers(cells: list[str], pattern: re.Pattern) -> set[int]:
    """Return the numbers named by ``pattern`` (single or ranges N-M) in the cells."""
    found = set()
    for cell in cells:
        for a, b in pattern.findall(cell):
            lo, hi = int(a), int(b or a)
            found.update(range(lo, hi + 1))
    return found


def resolve(module: str, dotted: str) -> str | None:
    """Return None if ``dotted`` resolves in biped_control.<module>, else the reason.

    ``module`` is dotted below biped_control (``synthesis.zmp``); the link text starts with
    its last part (``zmp.ZmpDynamics``).
    """
    parts = dotted.split('.')
    leaf = module.rpartition('.')[2]
    if parts[0] != leaf:
        return f'link text starts with {parts[0]!r} but the link points at {leaf}.py'
    try:
        obj = importlib.import_module(f'biped_control.{module}')
    except Exception as exc:  # noqa: BLE001 - report any import failure with the name
        return f'cannot import biped_control.{module}: {type(exc).__name__}: {exc}'
    for k, name in enumerate(parts[1:], 2):
        if not hasattr(obj, name):
            return f'{".".join(parts[:k - 1])} has no attribute {name!r}'
        obj = getattr(obj, name)
    return None


def test_doc_exists() -> None:
    """Check that docs/equations.md is there and has code links."""
    assert DOC.is_file(), f'{DOC} is missing'
    assert len(code_links(_text())) > 50


def test_code_links_resolve() -> None:
    """Check that every [module.attr...](../biped_control/module.py) link names a real object."""
    broken = []
    for lineno, label, module in code_links(_text()):
        if not _DOTTED.fullmatch(label):
            broken.append(f'line {lineno}: [{label}]: link text is not a dotted name')
            continue
        why = resolve(module, label)
        if why:
            broken.append(f'line {lineno}: [{label}]: {why}')
    assert not broken, 'broken code links in docs/equations.md:\n' + '\n'.join(broken)


def test_relative_links_exist() -> None:
    """Check that every relative link of the document points at an existing file."""
    missing = []
    for lineno, line in enumerate(_text().splitlines(), 1):
        for label, target in _LINK.findall(line):
            if re.match(r'[a-z]+:', target) or target.startswith('#'):
                continue
            path = (DOC.parent / target.split('#')[0]).resolve()
            if not path.exists():
                missing.append(f'line {lineno}: [{label}]({target})')
    assert not missing, 'links to missing files:\n' + '\n'.join(missing)


@pytest.mark.parametrize('kind, pattern, count',
                         [('equation', _EQ, N_EQUATIONS), ('figure', _FIG, N_FIGURES)])
def test_every_number_has_a_row(kind: str, pattern: re.Pattern, count: int) -> None:
    """Check that the first column names every equation 1..84 and every figure 1..18."""
    found = numbers(first_cells(_text()), pattern)
    missing = sorted(set(range(1, count + 1)) - found)
    extra = sorted(n for n in found if n > count)
    assert not missing, f'{kind}s without a row in docs/equations.md: {missing}'
    assert not extra, f'{kind} numbers beyond the paper ({count}): {extra}'


def test_parsers_catch_rot() -> None:
    """Check that the checks themselves detect a broken name and a missing equation."""
    sample = ('| # | what | where | notes |\n|---|---|---|---|\n'
              '| eq. 1 | x | [zmp.ZmpDynamics.no_such](../biped_control/synthesis/zmp.py) | |\n'
              '| eqs. 3-5 | y | [zmp.ZmpDynamics](../biped_control/synthesis/zmp.py) | |\n')
    (_, label, module), (_, label2, module2) = code_links(sample)
    assert "no attribute 'no_such'" in resolve(module, label)
    assert resolve(module2, label2) is None
    assert 'points at zmp.py' in resolve('synthesis.zmp', 'gait.KinematicProgram')
    assert numbers(first_cells(sample), _EQ) == {1, 3, 4, 5}
