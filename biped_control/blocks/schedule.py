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

"""Which synergy the generators follow at each clock time: S and T changed at step boundaries.

The program family of eq. 46 is a set of synergies synthesized for several (S, T).  A request
for another member takes effect at the next step boundary (a heel strike: a multiple of T/2 of
the current gait time) after the request's stamp, so every generator that receives the same
request switches at the same instant, with no message between them; the new synergy starts at
the same heel (left or right) and is blended in over its first half period (a C3 step of the
weight), which keeps phi, phi' and phi'' continuous.  Eq. 45's gradual approach to a new ideal
synergy is the same idea.
"""

from __future__ import annotations

import math

import numpy as np

from ..blend import smoothstep


class GaitSchedule:
    """Segments (t_start, synergy, gait-time offset) of the program on the clock."""

    def __init__(self, syn, t0: float = 0.0):
        """Start with ``syn`` whose first left heel strike is at clock time ``t0``."""
        self.segments = [(float(t0), syn, 0.0)]

    def _segment(self, t: float) -> int:
        k = 0
        for i, (ts, _, _) in enumerate(self.segments):
            if ts <= t + 1e-12:
                k = i
        return k

    def boundary_after(self, t: float) -> tuple:
        """Return (time, parity) of the first step boundary after clock time ``t``.

        A step boundary is a heel strike of the segment active at ``t``: parity 0 a left one,
        1 a right one.  This is where :meth:`request` switches.
        """
        i = self._segment(t)
        ts, cur, off = self.segments[i]
        half = cur.period / 2
        tau = max(t - ts + off, 0.0)
        k = math.floor(tau / half + 1e-9) + 1
        return ts + k * half - off, k % 2

    def request(self, t_cmd: float, syn) -> float:
        """Switch to ``syn`` at the first step boundary after ``t_cmd``; return that time."""
        i = self._segment(t_cmd)
        t_switch, parity = self.boundary_after(t_cmd)   # parity 0: a left heel strike
        self.segments = self.segments[:i + 1] + [(t_switch, syn, parity * syn.period / 2)]
        return t_switch

    def _eval(self, seg, t: np.ndarray, index):
        ts, syn, off = seg
        tau = np.maximum(t - ts + off, 0.0)
        live = (t - ts + off >= 0).astype(float)
        if not isinstance(index, (int, np.integer)):     # a column per coordinate
            live = live[..., None]
        return [syn.evaluate(tau, nu, index) * (live if nu else 1.0) for nu in range(3)]

    def evaluate(self, t, index=slice(None)) -> tuple:
        """Return (phi, phi', phi'') of the scheduled program at clock times ``t``."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        outs = None
        for i, seg in enumerate(self.segments):
            t_end = self.segments[i + 1][0] if i + 1 < len(self.segments) else math.inf
            sel = (tt >= seg[0] - 1e-12) & (tt < t_end - 1e-12) if i else (tt < t_end - 1e-12)
            if not np.any(sel):
                continue
            ts = tt[sel]
            vals = self._eval(seg, ts, index)
            if i > 0:                      # blend in from the previous segment
                prev = self._eval(self.segments[i - 1], ts, index)
                h = seg[1].period / 2
                x = (ts - seg[0]) / h
                s0 = smoothstep(x)
                xc = np.clip(x, 0.0, 1.0)           # derivatives of the septic step
                s1 = 140.0 * xc ** 3 * (1 - xc) ** 3 / h
                s2 = 420.0 * xc ** 2 * (1 - xc) ** 2 * (1 - 2 * xc) / h ** 2
                if np.ndim(vals[0]) > 1:
                    s0, s1, s2 = s0[:, None], s1[:, None], s2[:, None]
                d = [v - p for v, p in zip(vals, prev)]
                vals = [prev[0] + s0 * d[0],
                        prev[1] + s0 * d[1] + s1 * d[0],
                        prev[2] + s0 * d[2] + 2 * s1 * d[1] + s2 * d[0]]
            if outs is None:
                outs = [np.zeros(tt.shape + np.shape(v)[1:]) for v in vals]
            for o, v in zip(outs, vals):
                o[sel] = v
        if np.ndim(t) == 0:
            return tuple(o[0] for o in outs)
        return tuple(outs)

    def parts(self, t: float) -> list:
        """Return [(synergy, gait time, weight)] that make up the program at clock time t."""
        i = self._segment(t)
        ts, syn, off = self.segments[i]
        cur = (syn, max(t - ts + off, 0.0))
        if i == 0:
            return [(*cur, 1.0)]
        pts, psyn, poff = self.segments[i - 1]
        w = float(smoothstep((t - ts) / (syn.period / 2)))
        return [(psyn, max(t - pts + poff, 0.0), 1.0 - w), (*cur, w)]

    def gait_time(self, t: float) -> tuple:
        """Return (synergy, gait time) of the segment active at clock time ``t``."""
        ts, syn, off = self.segments[self._segment(t)]
        return syn, max(t - ts + off, 0.0)
