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


"""Flake8 over the package, as the test_flake8.py of ``ros2 pkg create`` runs ament_flake8.

ament_flake8 is not installable here, so this runs the installed flake8 with the project's
setup.cfg [flake8] section (max-line-length 99) over biped_control/, launch/, test/, bench/
and setup.py.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest

from lint_targets import REPO, TARGETS


def flake8_report(paths: list[Path]) -> list[str]:
    """Run flake8 (setup.cfg config, cwd REPO) on ``paths``; return one line per violation."""
    proc = subprocess.run(
        [sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'), '--jobs', '1',
         *map(str, paths)],
        cwd=REPO, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if proc.returncode != 0 and not lines:  # flake8 itself failed (bad config, crash)
        lines = [f'flake8 exited {proc.returncode}: {proc.stderr.strip()}']
    return lines


@pytest.mark.linter
def test_flake8() -> None:
    """Check that the package, its tests, benchmarks and setup.py pass flake8."""
    paths = [Path(t) for t in TARGETS if (REPO / t).exists()]  # relative to REPO
    report = flake8_report(paths)
    assert not report, f'{len(report)} flake8 violation(s):\n' + '\n'.join(report)


@pytest.mark.linter
def test_flake8_reports_violations(tmp_path: Path) -> None:
    """Check that the checker really reports an unused import and an over-long line."""
    bad = tmp_path / 'bad.py'
    bad.write_text('"""Bad module."""\nimport os\n\nX = ' + repr('x' * 100) + '\n')
    report = flake8_report([bad])
    assert any(':2:1: F401' in ln for ln in report), report
    assert any(':4:100: E501' in ln for ln in report), report
