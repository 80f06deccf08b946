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


"""Docstring check, as the test_pep257.py of ``ros2 pkg create`` runs ament_pep257.

ament_pep257 is not installable here, so this drives the installed pydocstyle the way
ament_pep257 (ament_lint, Jazzy) does by default: its "ament" convention is ``--ignore`` of the
list below, i.e. every pydocstyle code is checked except D100-D107 (missing docstrings), D203,
D212 and D404.  One deviation: D213 is ignored too, because this package puts the summary on the
first line of a multi-line docstring (D212 style, as in biped_control/params.py), which the
ament convention would reject; PEP 257 itself allows either placement.
"""

from __future__ import annotations

from pathlib import Path

import pydocstyle
from pydocstyle.config import ConfigurationParser
import pytest

from lint_targets import python_files, REPO

#: ament_pep257's default ignore list (ament_pep257/main.py, ``_ament_ignore``).
AMENT_IGNORE = ('D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107',
                'D203', 'D212', 'D404')
#: The codes this package ignores: ament's, plus D213 (see the module docstring).
IGNORE = AMENT_IGNORE + ('D213',)
#: pydocstyle's CLI default (ament_pep257 gets it through pydocstyle's ConfigurationParser).
PROPERTY_DECORATORS = set(ConfigurationParser.DEFAULT_PROPERTY_DECORATORS.split(','))


def pep257_report(files: list[Path]) -> list[str]:
    """Run pydocstyle with the ament ignore list on ``files``; return one line per violation."""
    out = []
    for err in pydocstyle.check([str(f) for f in files], ignore=IGNORE,
                                property_decorators=PROPERTY_DECORATORS):
        if isinstance(err, pydocstyle.Error):
            out.append(f'{err.filename}:{err.line} {err.definition}: {err.message}')
        else:  # a file pydocstyle cannot parse
            out.append(f'{type(err).__name__}: {err}')
    return out


@pytest.mark.linter
def test_pep257() -> None:
    """Check the docstrings of the package, its tests, benchmarks and setup.py."""
    files = python_files()
    assert REPO / 'setup.py' in files and REPO / 'biped_control' / 'params.py' in files
    report = pep257_report(files)
    assert not report, f'{len(report)} pep257 violation(s):\n' + '\n'.join(report)


@pytest.mark.linter
def test_pep257_reports_violations(tmp_path: Path) -> None:
    """Check that the checker really reports a non-imperative summary without a period."""
    bad = tmp_path / 'bad.py'
    bad.write_text('"""Bad module."""\n\n\ndef f():\n    """Returns one"""\n    return 1\n')
    report = '\n'.join(pep257_report([bad]))
    assert 'D400' in report and 'D401' in report, report
