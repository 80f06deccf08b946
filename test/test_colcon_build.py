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


"""Build the package with colcon into a temporary workspace and check what it installs.

This is the ``colcon build`` of a ROS 2 workspace, run with the venv's colcon and environment;
build/, install/ and log/ all go to a temporary folder, never into the source tree.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = 'biped_control'


def console_scripts() -> dict[str, str]:
    """Return {script name: module} from setup.py's module-level ENTRY_POINTS list."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'ENTRY_POINTS' for t in node.targets):
            specs = ast.literal_eval(node.value)
            break
    else:  # pragma: no cover - setup.py was restructured
        raise AssertionError('setup.py has no module-level ENTRY_POINTS list')
    out = {}
    for spec in specs:
        name, target = (s.strip() for s in spec.split('=', 1))
        out[name] = target.split(':', 1)[0].strip()
    return out


SCRIPTS = console_scripts()


def module_in_source(module: str) -> bool:
    """Tell whether ``module`` (dotted) has a source file or package in the source tree."""
    base = REPO.joinpath(*module.split('.'))
    return base.with_suffix('.py').is_file() or (base / '__init__.py').is_file()


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run colcon build into a temporary workspace; return the workspace folder."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    before = {d: (REPO / d).exists() for d in ('build', 'install', 'log', f'{PKG}.egg-info')}
    env = dict(os.environ, COLCON_HOME=str(ws / 'colcon_home'))  # no user defaults.yaml
    cmd = [sys.executable, '-m', 'colcon', '--log-base', str(ws / 'log'), 'build',
           '--base-paths', str(REPO), '--build-base', str(ws / 'build'),
           '--install-base', str(ws / 'install'), '--event-handlers', 'console_direct-']
    proc = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'
    assert f'Finished <<< {PKG}' in proc.stdout, proc.stdout
    for d, existed in before.items():
        assert existed or not (REPO / d).exists(), f'colcon build wrote {d} into the source tree'
    return ws


def installed_env(ws: Path) -> dict[str, str]:
    """Return the environment of the sourced install/ overlay, minus the source tree."""
    prefix = ws / 'install' / PKG
    site = prefix / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}' / 'site-packages'

    def prepend(var: str, first: Path) -> str:
        rest = [p for p in os.environ.get(var, '').split(os.pathsep)
                if p and Path(p).resolve() != REPO]
        return os.pathsep.join([str(first)] + rest)

    return dict(os.environ, PYTHONPATH=prepend('PYTHONPATH', site),
                AMENT_PREFIX_PATH=prepend('AMENT_PREFIX_PATH', prefix))


@pytest.mark.slow
def test_install_layout(workspace: Path) -> None:
    """Check the ament index marker, package.xml, the parameter files and the launch file."""
    prefix = workspace / 'install' / PKG
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    assert (prefix / 'share' / PKG / 'package.xml').is_file()
    assert (prefix / 'share' / PKG / 'config' / 'biped.yaml').is_file()
    assert (prefix / 'share' / PKG / 'config' / 'nodes.yaml').is_file()
    assert (prefix / 'share' / PKG / 'launch' / 'graph.launch.py').is_file()


@pytest.mark.slow
def test_installed_package_finds_its_share(workspace: Path) -> None:
    """Check that the installed package (not the source tree) finds config/ via the ament index."""
    code = ('import biped_control.params as p; print(p.__file__); '
            'print(p.default_config_path()); print(p.load_params().body_mass)')
    proc = subprocess.run([sys.executable, '-c', code], cwd=workspace,
                          env=installed_env(workspace), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    module, config, mass = proc.stdout.split()
    install = workspace / 'install' / PKG
    assert Path(module).is_relative_to(install), module
    assert Path(config) == install / 'share' / PKG / 'config' / 'biped.yaml'
    assert float(mass) > 0.0


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(SCRIPTS))
def test_console_script_installed(workspace: Path, name: str) -> None:
    """Check that every console script of setup.py is an executable in lib/biped_control/."""
    exe = workspace / 'install' / PKG / 'lib' / PKG / name
    assert exe.is_file(), f'{exe} not installed'
    assert os.access(exe, os.X_OK), f'{exe} is not executable'


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(SCRIPTS))
def test_console_script_help(workspace: Path, name: str) -> None:
    """Check that every installed console script answers ``--help`` with exit status 0."""
    module = SCRIPTS[name]
    assert module_in_source(module), f'{module} (entry point of {name}) has no source'
    exe = workspace / 'install' / PKG / 'lib' / PKG / name
    proc = subprocess.run([str(exe), '--help'], cwd=workspace, env=installed_env(workspace),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f'{name} --help exited {proc.returncode}:\n{proc.stderr}'
    assert proc.stdout.strip(), f'{name} --help printed nothing'
