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

"""The layout the docs promise: a pure core, nodes that import no other node, folder docs."""

import ast
from pathlib import Path

import pytest

from biped_control.nodes import EXECUTABLES

PKG = Path(__file__).resolve().parents[1] / 'biped_control'
CORE = ('synthesis', 'blocks', 'plant', 'params.py', 'stamps.py', 'synergy_file.py')
ROS = ('rclpy', 'rosidl', 'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
       'trajectory_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
       'visualization_msgs')


def imports(path: Path) -> set[str]:
    """Return the modules a file imports, relative ones resolved under biped_control."""
    mod = path.relative_to(PKG.parent).with_suffix('').parts
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(mod[:len(mod) - node.level])
                name = '.'.join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            out.add(name)
            out.update(f'{name}.{a.name}' for a in node.names)
    return out


def _files(*where):
    for w in where:
        p = PKG / w
        yield from ([p] if p.suffix == '.py' else sorted(p.rglob('*.py')))


@pytest.mark.parametrize('path', list(_files(*CORE)), ids=lambda p: str(p.relative_to(PKG)))
def test_the_core_imports_no_ros(path):
    """The paper's mathematics and the plant run without ROS."""
    ros = sorted(m for m in imports(path) if m.split('.')[0] in ROS)
    assert not ros, f'{path.relative_to(PKG)} imports {ros}'


@pytest.mark.parametrize('node', EXECUTABLES)
def test_a_node_imports_no_other_node(node):
    """Nodes share nodes/common.py and nodes/programs.py, never each other."""
    others = {f'biped_control.nodes.{n}' for n in EXECUTABLES if n != node}
    used = sorted(m for m in imports(PKG / 'nodes' / f'{node}.py')
                  if any(m == o or m.startswith(o + '.') for o in others))
    assert not used, f'{node} imports {used}'


@pytest.mark.parametrize('folder', ['synthesis', 'blocks', 'plant', 'nodes', 'run'])
def test_every_folder_says_what_it_holds(folder):
    """Each folder's __init__.py has a docstring of at least a sentence or two."""
    doc = ast.get_docstring(ast.parse((PKG / folder / '__init__.py').read_text()))
    assert doc and len(doc) > 80, folder


def test_every_module_is_in_the_architecture():
    """docs/architecture.md links every module of the package (a newcomer finds each one)."""
    text = (PKG.parent / 'docs' / 'architecture.md').read_text()
    modules = sorted(p.relative_to(PKG).as_posix() for p in PKG.rglob('*.py')
                     if p.name != '__init__.py')
    assert len(modules) > 30
    missing = [m for m in modules if f'(../biped_control/{m})' not in text]
    assert not missing, missing


def test_the_checks_catch_a_violation(tmp_path, monkeypatch):
    """A node importing another, or the core importing rclpy, is found."""
    fake = PKG / 'nodes' / 'joint_servo.py'
    text = fake.read_text()
    probe = tmp_path / 'biped_control' / 'nodes' / 'joint_servo.py'
    probe.parent.mkdir(parents=True)
    probe.write_text(text + '\nfrom .load_feedforward import PARAMS\nimport rclpy\n')
    monkeypatch.setattr(__import__(__name__), 'PKG', tmp_path / 'biped_control')
    got = imports(probe)
    assert 'biped_control.nodes.load_feedforward' in got and 'rclpy' in got


def test_the_generators_servos_and_launcher_load_without_mujoco():
    """The nodes that only pass arrays along, and the launcher, import neither MuJoCo nor scipy.

    Each node runs in its own process in processes mode: the physics engine (about 0.15 s of
    CPU to import) is loaded only where a block computes with the model (names.py).
    """
    import subprocess
    import sys
    code = ('import sys\n'
            'import biped_control.nodes.function_generator, biped_control.nodes.joint_servo\n'
            'import biped_control.run.launch_graph\n'
            'print(sorted(m for m in ("mujoco", "scipy") if m in sys.modules))\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == '[]', r.stdout
