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


"""Session-wide test setup: DDS isolation for rclpy tests, markers, shared synergies, fixtures.

At import time (before any test imports rclpy) every test session gets its own ROS domain, so
concurrent sessions on one machine (other checkouts, CI jobs) never see each other's topics:
the base is ``BIPED_TEST_DOMAIN_ID`` when set, else derived from the controlling pytest's pid
in 1..101 (never 0, the default domain of interactive ROS work); each pytest-xdist worker
(``.ci/test`` runs ``-n auto``) takes the base plus its index, so the workers of one session
never see each other either; discovery is confined to localhost.

The synergies the tests walk are synthesized once per session, not once per worker: the first
worker that needs one builds it into the session's shared temporary folder under a file lock,
the others wait for it and load it (:func:`_shared_folder`).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import Callable, Iterator

import pytest


def _domain_id() -> int:
    """Return this process's ROS domain: the session's base plus the xdist worker's index."""
    base = os.environ.get('BIPED_TEST_DOMAIN_ID') or os.environ.get('_BIPED_TEST_DOMAIN_BASE')
    if not base:
        base = str(1 + os.getpid() % 101)
        os.environ['_BIPED_TEST_DOMAIN_BASE'] = base     # inherited by the xdist workers
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 1 + (int(base) - 1 + index) % 101


os.environ['ROS_DOMAIN_ID'] = str(_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


def _shared_folder(tmp_path_factory, name: str, make: Callable[[Path], None]) -> Path:
    """Return the session's folder ``name``, filled by ``make(folder)`` once for all workers.

    Under pytest-xdist the workers' temporary folders share a parent, which is the session's;
    without xdist the session's own temporary folder is used.  A lock file serializes the
    workers; a ``.done`` marker says the folder is complete (a worker that failed in ``make``
    leaves none, and the next one tries again).
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get('PYTEST_XDIST_WORKER'):
        root = root.parent
    folder = root / f'shared-{name}'
    with open(root / f'shared-{name}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (folder / '.done').exists():
                folder.mkdir(exist_ok=True)
                make(folder)
                (folder / '.done').touch()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return folder


def pytest_configure(config: pytest.Config) -> None:
    """Register the package's markers."""
    config.addinivalue_line('markers', 'ros: needs rclpy and a DDS middleware')
    config.addinivalue_line('markers', 'slow: takes more than a few seconds')
    config.addinivalue_line('markers', 'linter: a code style check (flake8, pep257, copyright)')


#: The test files that take longest, longest first, with their worker-seconds in
#: ``bash .ci/test`` on 2 cores (idle-machine figures, some estimated from each file's CPU time
#: measured on a loaded machine).
#: They run before the others (pytest_collection_modifyitems):
#: with ``--dist loadfile --no-loadscope-reorder`` (.ci/test) the workers take whole files in
#: this order, so a long file never starts last and leaves one worker alone at the end.  The
#: first two start together: test_synergy builds the session's level synergies while
#: test_synthesize_cli needs none, so neither worker waits for the other's lock at the start.
#: Files not listed follow in collection order; a wrong or stale list only costs time.
LONGEST_FIRST = (
    'test_synergy.py',                  # 70 s (level and coarse synergies, 5 syntheses, Fig. 7)
    'test_synthesize_cli.py',           # 35 s
    'test_graph_processes.py',          # 43 s (and more than one core: its node processes)
    'test_control_loop.py',             # 33 s (the 60 s walk)
    'test_graph_replanner.py',          # 30 s (3 quick syntheses, walks of 7 and 15 s)
    'test_graph.py',                    # 28 s
    'test_node_stability_monitor.py',   # 12 s
    'test_biometric.py',                # 10 s
    'test_graph_margins.py',            # 10 s
    'test_colcon_build.py',             # 8 s
    'test_replanning.py',               # 6 s
    'test_node_plant_simulator.py',     # 6 s
    'test_synergy_replanner.py',        # 5 s
    'test_flake8.py',                   # 4 s
    'test_robustness_nodes.py',         # 3 s (12 s when it builds the coarse synergies itself)
)


def pytest_collection_modifyitems(config: pytest.Config, items: list) -> None:
    """Run the files of LONGEST_FIRST first, in its order (each file's own order kept)."""
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture
def rclpy_context() -> Iterator[object]:
    """Yield a fresh initialised rclpy Context, shut down afterwards (as launch_ros tests do)."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='session')
def level_synergies(tmp_path_factory):
    """Synthesize the shipped level gait once per session: S = 1 (full resolution) and S = 0.9.

    Returns {S: path}; S = 0.9 starts from S = 1's solution; the
    graph tests walk them (a gait_change goes from S = 1 to 0.9); test_synergy checks S = 1.
    """
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synthesize import synthesize_gait

    def make(folder):
        bm = BipedModel()
        syn, _ = synthesize_gait(bm, 'level', 1.0)
        syn.save(folder / 'level.npz')
        # the gait change's target: 100 samples per half step (quick), which is all it needs
        syn09, _ = synthesize_gait(bm, 'level', 0.9, y0=syn.meta['Y0'], quick=True)
        syn09.save(folder / 'level_S0.9.npz')

    folder = _shared_folder(tmp_path_factory, 'level', make)
    return {1.0: folder / 'level.npz', 0.9: folder / 'level_S0.9.npz'}


@pytest.fixture(scope='session')
def level_file(level_synergies):
    """Return the shipped level synergy (full resolution, as `bash .ci/main` writes it)."""
    return level_synergies[1.0]


@pytest.fixture(scope='session')
def synergy_file(tmp_path_factory):
    """Synthesize a coarse level-gait synergy once per session; return its path.

    The solve (from rest) does not depend on the samples per half step: test_synergy's
    level_flat synergy at full resolution starts from this one's Y0.
    """
    from biped_control.synthesis.gait import KinematicProgram, load_gait
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synergy import synthesize

    def make(folder):
        bm = BipedModel()
        syn, _ = synthesize(bm, KinematicProgram(bm, load_gait('level_flat')),
                            samples_per_half=60)
        syn.save(folder / 'level.npz')

    return _shared_folder(tmp_path_factory, 'coarse', make) / 'level.npz'


@pytest.fixture(scope='session')
def coarse09(tmp_path_factory):
    """Synthesize a coarse level-gait synergy at S = 0.9 from rest; return its folder.

    It holds the synergy, ``level_S0.9.npz``, and the solver's report that synthesize
    returned with it (``SolveReport.as_dict()``), ``report.json`` (test_synergy checks that
    the synergy's meta carries it).
    """
    import json

    from biped_control.synthesis.gait import KinematicProgram, load_gait
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synergy import synthesize

    def make(folder):
        bm = BipedModel()
        syn, rep = synthesize(bm, KinematicProgram(bm, load_gait('level_flat'), S=0.9),
                              samples_per_half=60)
        syn.save(folder / 'level_S0.9.npz')
        (folder / 'report.json').write_text(json.dumps(rep.as_dict()))

    return _shared_folder(tmp_path_factory, 'coarse09', make)


@pytest.fixture(scope='session')
def synergy09_file(coarse09):
    """Return the coarse level-gait synergy at S = 0.9 (a gait_command's target)."""
    return coarse09 / 'level_S0.9.npz'


@pytest.fixture
def spin_until():
    """Return spin(executor, condition, timeout=10): spin until the condition holds."""
    import time

    def spin(ex, cond, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            ex.spin_once(timeout_sec=0.02)
        return cond()
    return spin
