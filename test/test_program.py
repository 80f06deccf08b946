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

"""Program windows, the load program and the drives' servo parameters (no ROS)."""

import numpy as np
import pytest

from biped_control.blocks.program import ProgramWindow


def test_hermite_window_is_exact_for_cubics():
    """Cubic Hermite interpolation reproduces a cubic and its derivative exactly."""
    t = np.linspace(1.0, 1.2, 5)
    f = lambda x: 2 * x ** 3 - x + 0.5        # noqa: E731
    df = lambda x: 6 * x ** 2 - 1             # noqa: E731
    w = ProgramWindow(t, f(t), df(t))
    for x in np.linspace(1.0, 1.2, 17):
        q, dq = w.at(x)
        assert q[0] == pytest.approx(f(x), abs=1e-12)
        assert dq[0] == pytest.approx(df(x), abs=1e-10)
    assert w.covers(1.1) and not w.covers(1.3)


def test_scalar_value_is_the_same_interpolant():
    """ProgramWindow.value (the servo's per-tick path) agrees with at() on and off the knots."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.002, 0.01, 12))
    w = ProgramWindow(t, np.sin(7 * t), 7 * np.cos(7 * t))
    for x in np.concatenate([t, rng.uniform(t[0] - 0.01, t[-1] + 0.01, 50)]):
        assert w.value(float(x)) == pytest.approx(float(w.at(float(x))[0][0]), abs=1e-14)


@pytest.mark.parametrize('times, q, why', [
    ([0.0], [0.0], 'at least two'),
    ([0.0, 0.1], [0.0, float('nan')], 'NaN'),
    ([0.1, 0.0], [0.0, 0.0], 'increase'),
])
def test_bad_windows_are_refused(times, q, why):
    """A window with one point, a NaN or unordered times raises ValueError with the reason."""
    with pytest.raises(ValueError, match=why):
        ProgramWindow(times, q, [0.0] * len(q))
