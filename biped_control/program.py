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

"""Programs along the synergy for the blocks of Fig. 18: windows, loads, servo parameters.

* :class:`ProgramWindow` — a stretch of a program published ahead of time (positions and
  velocities at known times), evaluated by cubic Hermite interpolation: what a servo does with
  the function generator's and the load feedforward's messages.
* :class:`LoadProgram` — the nominal servo loads F_Lj(t) of the synergy (inverse dynamics
  along the program, "assuming that the system obeys the algorithm") and their rate, periodic
  in T, by trigonometric interpolation of the stored samples.
* :func:`drive_servo_params` — the servo parameters of the 8 drives, from one bandwidth and the
  reflected inertia of each drive (the diagonal of the sensitivity matrix A of eq. 28, averaged
  over the period), so that the servos and the load feedforward share one model.
"""

from __future__ import annotations

import numpy as np

from .servo import ServoParams


class ProgramWindow:
    """Positions and velocities of m channels at n increasing times (absolute, s)."""

    def __init__(self, times, positions, velocities):
        """Check shapes and finiteness; raise ValueError with the reason."""
        self.t = np.asarray(times, dtype=float)
        self.q = np.asarray(positions, dtype=float).reshape(len(self.t), -1)
        self.dq = np.asarray(velocities, dtype=float).reshape(len(self.t), -1)
        if len(self.t) < 2:
            raise ValueError('a program window needs at least two points')
        if self.q.shape != self.dq.shape:
            raise ValueError('positions and velocities differ in shape')
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.q))
                and np.all(np.isfinite(self.dq))):
            raise ValueError('a program window holds NaN or inf')
        if np.any(np.diff(self.t) <= 0):
            raise ValueError('the times of a program window must increase')

    def covers(self, t: float) -> bool:
        """Return whether t lies within the window."""
        return self.t[0] <= t <= self.t[-1]

    def at(self, t: float) -> tuple:
        """Return (positions, velocities) at t by cubic Hermite interpolation (clamped)."""
        t = min(max(t, self.t[0]), self.t[-1])
        k = int(np.clip(np.searchsorted(self.t, t) - 1, 0, len(self.t) - 2))
        h = self.t[k + 1] - self.t[k]
        s = (t - self.t[k]) / h
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        q0, q1, v0, v1 = self.q[k], self.q[k + 1], self.dq[k], self.dq[k + 1]
        q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
        d00, d10 = (6 * s ** 2 - 6 * s) / h, 3 * s ** 2 - 4 * s + 1
        d01, d11 = (-6 * s ** 2 + 6 * s) / h, 3 * s ** 2 - 2 * s
        dq = d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1
        return q, dq


class LoadProgram:
    """F_Lj(t) and F_Lj'(t) of a synergy, periodic in T (trigonometric interpolation)."""

    def __init__(self, syn):
        """Fit the series through every stored sample of ``syn.loads``."""
        n = len(syn.t)
        self.T = syn.period
        c = np.fft.rfft(syn.loads, axis=0) / n
        K = (n - 1) // 2                  # drop the Nyquist term: real, exact interpolation
        self.a0 = c[0].real
        self.a = 2 * c[1:K + 1].real
        self.b = -2 * c[1:K + 1].imag
        self.w = 2 * np.pi / self.T * np.arange(1, K + 1)

    def at(self, t) -> tuple:
        """Return (F_L, F_L') at time(s) t: shapes (8,) or (len(t), 8)."""
        ph = np.multiply.outer(np.asarray(t, dtype=float), self.w)
        cs, sn = np.cos(ph), np.sin(ph)
        F = self.a0 + cs @ self.a + sn @ self.b
        dF = -(sn @ (self.w[:, None] * self.a)) + cs @ (self.w[:, None] * self.b)
        return F, dF


def drive_servo_params(syn, bandwidth_hz: float = 2.5, zeta: float = 0.8, tau_a: float = 0.03,
                       tau_max: float = 300.0) -> ServoParams:
    """Return ServoParams for the 8 drives (COORDS order) sharing one bandwidth.

    The reflected inertia of drive k is the mean over the period of A[k, k] (eq. 28): the
    inertia the drive sees with the support foot fixed.
    """
    inertia = np.mean(syn.A[:, np.arange(8), np.arange(8)], axis=0)
    if np.any(inertia <= 0):
        raise ValueError('the synergy gives a non-positive reflected inertia')
    w = 2.0 * np.pi * bandwidth_hz       # ServoParams.from_bandwidth, for all drives at once
    return ServoParams(kp=inertia * w * w, kd=2.0 * zeta * inertia * w, tau_a=tau_a,
                       tau_max=tau_max)
