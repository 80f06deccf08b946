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

"""The files the linter tests read (shared by test_copyright, test_pep257, test_flake8)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGETS = ('biped_control', 'launch', 'test', 'bench', 'setup.py')


def python_files(targets: tuple = TARGETS) -> list[Path]:
    """Return the .py files under the existing ``targets`` of REPO (no caches, no hidden dirs)."""
    out = []
    for t in targets:
        p = REPO / t
        if p.is_file():
            out.append(p)
        elif p.is_dir():
            out.extend(f for f in sorted(p.rglob('*.py'))
                       if not any(part.startswith(('.', '__pycache__'))
                                  for part in f.relative_to(p).parts))
    return out
