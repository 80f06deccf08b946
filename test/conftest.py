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


"""Session-wide test setup: DDS isolation for rclpy tests, markers and the rclpy_context fixture.

At import time (before any test imports rclpy) every test session gets its own ROS domain, so
concurrent sessions on one machine (other checkouts, CI jobs) never see each other's topics:
``ROS_DOMAIN_ID`` is ``BIPED_TEST_DOMAIN_ID`` when set, else derived from the pid in 1..101
(never 0, the default domain of interactive ROS work); discovery is confined to localhost.
"""

from __future__ import annotations

import os
from typing import Iterator

import pytest

os.environ['ROS_DOMAIN_ID'] = os.environ.get('BIPED_TEST_DOMAIN_ID') or str(1 + os.getpid() % 101)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


def pytest_configure(config: pytest.Config) -> None:
    """Register the package's markers."""
    config.addinivalue_line('markers', 'ros: needs rclpy and a DDS middleware')
    config.addinivalue_line('markers', 'slow: takes more than a few seconds')
    config.addinivalue_line('markers', 'linter: a code style check (flake8, pep257, copyright)')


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

    bm = BipedModel()
    folder = tmp_path_factory.mktemp('level')
    out = {}
    syn, _ = synthesize_gait(bm, 'level', 1.0)
    out[1.0] = folder / 'level.npz'
    syn.save(out[1.0])
    # the gait change's target: 100 samples per half step (quick), which is all it needs
    syn09, _ = synthesize_gait(bm, 'level', 0.9, y0=syn.meta['Y0'], quick=True)
    out[0.9] = folder / 'level_S0.9.npz'
    syn09.save(out[0.9])
    return out


@pytest.fixture(scope='session')
def synergy_file(tmp_path_factory):
    """Synthesize a coarse level-gait synergy once per session; return its path."""
    from biped_control.synthesis.gait import KinematicProgram, load_gait
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synergy import synthesize

    bm = BipedModel()
    syn, _ = synthesize(bm, KinematicProgram(bm, load_gait('level_flat')), samples_per_half=60)
    path = tmp_path_factory.mktemp('synergy') / 'level.npz'
    syn.save(path)
    return path


@pytest.fixture(scope='session')
def synergy09_file(tmp_path_factory):
    """Synthesize a coarse level-gait synergy at S = 0.9 (a gait_command's target)."""
    from biped_control.synthesis.gait import KinematicProgram, load_gait
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synergy import synthesize

    bm = BipedModel()
    syn, _ = synthesize(bm, KinematicProgram(bm, load_gait('level_flat'), S=0.9),
                        samples_per_half=60)
    path = tmp_path_factory.mktemp('synergy') / 'level_S0.9.npz'
    syn.save(path)
    return path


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
