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

"""S and T changed at a step boundary: when, and how smoothly (no ROS)."""

import numpy as np
import pytest

from biped_control.blocks.schedule import GaitSchedule
from biped_control.synergy_file import Synergy


@pytest.fixture(scope='module')
def pair(synergy_file, synergy09_file):
    """Return the session's coarse level synergies at S = 1 and S = 0.9 (conftest)."""
    return [Synergy.load(synergy_file), Synergy.load(synergy09_file)]


def test_switch_at_the_next_step_boundary_and_smooth(pair):
    """A request at 1.2 s switches at 1.5 s (a right heel strike), C2 across the blend."""
    a, b = pair
    sch = GaitSchedule(a, t0=0.0)
    ts = sch.request(1.2, b)
    assert ts == pytest.approx(1.5)
    assert sch.segments[-1][2] == pytest.approx(b.period / 2)      # starts at the right heel
    t = np.array([1.0, 1.4999999, 1.5, 1.5000001])
    q, dq, ddq = sch.evaluate(t)
    np.testing.assert_allclose(q[0], a.evaluate(1.0), atol=1e-12)
    np.testing.assert_allclose(q[1], q[2], atol=1e-5)
    np.testing.assert_allclose(dq[1], dq[2], atol=1e-3)
    # the legs' accelerations are continuous; psi'' and theta'' jump at every support
    # exchange (eq. 1 changes its anchor foot there) in the synergy itself, and the blend
    # (weight 0 at the switch) passes that jump on unchanged
    np.testing.assert_allclose(ddq[1][:6], ddq[3][:6], atol=0.5)
    np.testing.assert_allclose(ddq[1], a.evaluate(1.4999999, 2), atol=1e-3)
    np.testing.assert_allclose(ddq[3], a.evaluate(1.5000001, 2), atol=1e-3)
    # after the blend (half a period of the new synergy) it is the new synergy
    t_late = 1.5 + b.period / 2 + 0.1
    q, _, _ = sch.evaluate(np.array([t_late]))
    np.testing.assert_allclose(q[0], b.evaluate(t_late - 1.5 + b.period / 2), atol=1e-12)
    # the derivative is the derivative: finite differences inside the blend
    h = 1e-5
    tm = 1.5 + 0.2
    qp, _, _ = sch.evaluate(np.array([tm + h]))
    qm, _, _ = sch.evaluate(np.array([tm - h]))
    _, d1, _ = sch.evaluate(np.array([tm]))
    np.testing.assert_allclose((qp - qm) / (2 * h), d1, atol=1e-5)


def test_same_request_same_switch_everywhere(pair):
    """Two generators given the same request compute the same switch time (no messages)."""
    a, b = pair
    s1, s2 = GaitSchedule(a, 0.3), GaitSchedule(a, 0.3)
    assert s1.request(2.01, b) == s2.request(2.01, b)


def test_boundary_after_is_where_a_request_switches(pair):
    """boundary_after: the next heel strike of the active segment, and which heel it is."""
    a, b = pair
    sch = GaitSchedule(a, 0.0)
    assert sch.boundary_after(1.2) == (pytest.approx(1.5), 1)       # a right heel strike
    assert sch.boundary_after(1.5) == (pytest.approx(2.0), 0)       # strictly after
    t_sw = sch.request(1.2, b)
    assert t_sw == pytest.approx(1.5)
    # after the switch the boundaries are the new synergy's half periods from it
    t, parity = sch.boundary_after(1.6)
    assert t == pytest.approx(1.5 + b.period / 2) and parity == 0
    assert sch.request(1.6, a) == pytest.approx(t)
