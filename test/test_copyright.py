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


"""Licence header check, as the test_copyright.py of ``ros2 pkg create`` runs ament_copyright.

ament_copyright is not installable here, so this checks the one header the package uses, more
strictly than ament_copyright (which accepts any known licence anywhere in the first comment
block): every .py file of the package, launch/, test/, bench/ and setup.py must start with
``# Copyright <year> The biped_control Authors`` followed by the Apache-2.0 lines exactly as in
biped_control/params.py.  Like ament_copyright, empty files are skipped and a leading shebang or
coding line is allowed.
"""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from lint_targets import python_files, REPO

COPYRIGHT_RE = re.compile(r'# Copyright (\d{4})(-\d{4})? The biped_control Authors')
LICENCE = """#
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
# limitations under the License.""".splitlines()


def header_problem(path: Path) -> str | None:
    """Return what is wrong with the licence header of ``path``, or None if it is right."""
    text = path.read_text(encoding='utf-8')
    if not text.strip():
        return None
    lines = text.splitlines()
    while lines and lines[0].startswith('#') and (
            lines[0].startswith('#!') or re.search(r'coding[:=]', lines[0])):
        lines.pop(0)
    if not lines or not COPYRIGHT_RE.fullmatch(lines[0]):
        got = lines[0] if lines else '<nothing>'
        return f'first line must be "# Copyright <year> The biped_control Authors", got {got!r}'
    for k, want in enumerate(LICENCE, start=1):
        got = lines[k] if k < len(lines) else '<end of file>'
        if got != want:
            return f'licence line {k + 1}: expected {want!r}, got {got!r}'
    return None


def copyright_report(files: list[Path]) -> list[str]:
    """Return one line per file in ``files`` whose header is missing or wrong."""
    return [f'{f}: {msg}' for f in files if (msg := header_problem(f)) is not None]


@pytest.mark.linter
def test_copyright() -> None:
    """Check the licence header of every .py file of the package, tests, bench and setup.py."""
    files = python_files()
    assert REPO / 'setup.py' in files and REPO / 'biped_control' / 'params.py' in files
    report = copyright_report(files)
    assert not report, f'{len(report)} file(s) without the licence header:\n' + '\n'.join(report)


@pytest.mark.linter
def test_copyright_reports_violations(tmp_path: Path) -> None:
    """Check that a missing header, a wrong holder and a truncated licence are all reported."""
    good = (REPO / 'biped_control' / 'params.py').read_text().splitlines(keepends=True)
    cases = {
        'none.py': '"""No header."""\n',
        'holder.py': ''.join(['# Copyright 2026 Someone Else\n'] + good[1:]),
        'short.py': ''.join(good[:5]) + '\n"""Truncated licence."""\n',
        'ok.py': ''.join(['#!/usr/bin/env python3\n'] + good),
        'empty.py': '',
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    report = copyright_report(sorted(tmp_path.iterdir()))
    flagged = {Path(ln.split(':', 1)[0]).name for ln in report}
    assert flagged == {'none.py', 'holder.py', 'short.py'}, report
