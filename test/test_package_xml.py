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

"""package.xml declares exactly what the code imports, with rosdep keys; LICENSE is Apache-2.0.

Every top-level import of biped_control/ and launch/ (also those inside functions) must map to
an ``exec_depend``, every import of test/ and every tool the tests run with ``python -m`` to
an exec or test dependency, and every declared dependency must be used.  Python modules map to
their rosdep keys by PYTHON_KEYS, checked against rosdistro's rosdep/python.yaml (commit
8468e88, 2026-08-22); the other imports are ROS packages of Jazzy, whose key is their name.
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

REPO = Path(__file__).resolve().parents[1]

#: import name -> rosdep key (rosdistro rosdep/python.yaml).  mujoco and rosbags have no
#: system package; their ``-pip`` keys install them from PyPI on debian and ubuntu.
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'PIL': 'python3-pil',
    'mujoco': 'python3-mujoco-pip',
    'rosbags': 'python3-rosbags-pip',
    'pytest': 'python3-pytest',
    'flake8': 'python3-flake8',
    'pydocstyle': 'pydocstyle',
    'colcon': 'python3-colcon-common-extensions',
}
#: keys that are not rosdep keys although they look like one
NOT_KEYS = {'python3-mujoco', 'python3-rosbags', 'python3-pydocstyle', 'mujoco', 'rosbags'}


def dependencies(text: str) -> dict[str, set[str]]:
    """Return {tag: set of keys} of the dependency tags of a package.xml text."""
    root = ET.fromstring(text)
    out: dict[str, set[str]] = {}
    for el in root:
        if el.tag.endswith('depend'):
            out.setdefault(el.tag, set()).add(el.text.strip())
    return out


def imported(files: list[Path], local: set[str]) -> dict[str, set[str]]:
    """Return {top-level module: files} of the absolute imports and ``python -m`` tools."""
    out: dict[str, set[str]] = {}
    for f in files:
        tree = ast.parse(f.read_text(encoding='utf-8'))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.List):     # [sys.executable, '-m', 'flake8', ...]
                items = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
                names = [m for a, m in zip(items, items[1:]) if a == '-m' and isinstance(m, str)]
            for n in names:
                top = n.split('.')[0]
                if top not in sys.stdlib_module_names and top not in local:
                    out.setdefault(top, set()).add(str(f.relative_to(REPO)))
    return out


def key_of(module: str) -> str:
    """Return the rosdep key of a module: PYTHON_KEYS, else a ROS package of that name."""
    return PYTHON_KEYS.get(module, module)


def py_files(*folders: str) -> list[Path]:
    """Return the .py files below ``folders`` of the repository."""
    return [f for d in folders for f in sorted((REPO / d).rglob('*.py'))
            if '__pycache__' not in f.parts]


def missing_and_unused(xml_text: str) -> tuple[dict, dict, set]:
    """Return (run imports without exec_depend, test imports without a dependency, unused)."""
    deps = dependencies(xml_text)
    execd, testd = deps.get('exec_depend', set()), deps.get('test_depend', set())
    local = {'biped_control'} | {f.stem for f in py_files('test')}
    run = imported(py_files('biped_control') + py_files('launch'), local)
    test = imported(py_files('test'), local)
    run_keys = {key_of(m) for m in run}
    test_keys = {key_of(m) for m in test}
    missing_run = {m: fs for m, fs in run.items() if key_of(m) not in execd}
    missing_test = {m: fs for m, fs in test.items() if key_of(m) not in execd | testd}
    unused = (execd - run_keys) | (testd - test_keys) | (testd & execd)
    return missing_run, missing_test, unused


def test_package_xml_lists_exactly_the_imports() -> None:
    """Check that every import has its dependency and every dependency is imported."""
    missing_run, missing_test, unused = missing_and_unused((REPO / 'package.xml').read_text())
    assert not missing_run, f'imported but not exec_depend: {missing_run}'
    assert not missing_test, f'imported by tests but not declared: {missing_test}'
    assert not unused, f'declared but not imported (or declared twice): {sorted(unused)}'


def test_package_xml_check_can_fail() -> None:
    """Check that std_msgs (unused), a dropped rosbags and python3-mujoco are all reported."""
    text = (REPO / 'package.xml').read_text()
    bad = text.replace('<exec_depend>python3-rosbags-pip</exec_depend>',
                       '<exec_depend>std_msgs</exec_depend>')
    missing_run, _, unused = missing_and_unused(bad)
    assert 'rosbags' in missing_run and 'std_msgs' in unused
    bad = text.replace('python3-mujoco-pip', 'python3-mujoco')
    missing_run, _, unused = missing_and_unused(bad)
    assert 'mujoco' in missing_run and 'python3-mujoco' in unused


def test_package_xml_keys_and_format() -> None:
    """Check the format 3 header, the licence, no pinned middleware and no invalid keys."""
    text = (REPO / 'package.xml').read_text()
    root = ET.fromstring(text)
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == 'biped_control'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_python'
    keys = set().union(*dependencies(text).values())
    assert not {k for k in keys if k.startswith('rmw')}, 'a middleware is pinned'
    assert not keys & NOT_KEYS, keys & NOT_KEYS


@pytest.mark.parametrize('phrase', ['Apache License', 'Version 2.0, January 2004',
                                    'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND '
                                    'DISTRIBUTION', 'END OF TERMS AND CONDITIONS'])
def test_license_file(phrase: str) -> None:
    """Check that LICENSE holds the full Apache-2.0 text."""
    text = ' '.join((REPO / 'LICENSE').read_text().split())
    assert phrase in text
