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

"""The replanning block: a new ideal synergy for a large deviation, then back (eqs. 40-67).

Vukobratovic & Stepanenko, Mathematical Biosciences 15 (1972): a deviation of the external
synergy too large for the compensating moments (eqs. 19-39) is met by passing "to a new ideal
internal synergy in the course of a time interval and then gradually return to the old one".
:class:`Replanner` does that on the gait schedule of the function generators
(:class:`biped_control.blocks.schedule.GaitSchedule`), with the synergies of a library
synthesized ahead (:class:`biped_control.synthesis.replanning.SynergyLibrary`):

1. **Measure** (eq. 25): ``beta = B[anchor] phi*``, ``phi* = (phi, xi_s, xi_f)``, with the
   measured joint angles and rates and the anchor foot's tipping xi from the IMU
   (:meth:`biped_control.blocks.compensation.GyroCompensation.tipping`); the anchor and the
   gait time (mod T) are the schedule's, as the synergy builds its own beta (with xi = 0).
   Only the samples of a flat single support enter (the anchor foot's programmed contact
   flat or sole, the other foot swinging): there the ideal xi is zero, B is constant and the
   external angles are those of one anchor.  The window is the last ``window`` seconds of
   them within the current half step.
2. **Trigger**: the RMS over the window of ``beta - beta*`` (beta* = B phi of the program the
   generators play now; all external angles, rad) above ``threshold``; or, when
   ``margin_threshold`` > 0, a stability margin below it (the ``stability_margin`` topic).
3. **Decide** (eqs. 41-44, 53-57): p^A = :func:`synthesis.replanning.nearest_parameters` on
   the window, with the family (eq. 52) about the library point of the synergy played now,
   precomputed at start; a singular system (eq. 57's determinant, :class:`SingularSystemError`)
   or a non-finite p^A makes no decision and is counted.
4. **Return** (eq. 45): :class:`synthesis.replanning.ReturnSchedule` (p^A clipped to the
   coverage) gives the working points ``p* = p^A + lambda (p° - p^A)``, lambda = k / n,
   k = 0..n (n = ``return_steps``).  Point k takes effect at the (k+1)-th step boundary after
   the decision, as the library's synergy nearest to it (the last one is p° itself); a
   point equal to the one before is no switch.  A gait_command switches every follower at
   the first step boundary after its stamp, so command k is stamped a quarter step after
   switch k-1 (the first ``lead`` after the decision) and due ``lead`` before its stamp: it
   reaches the followers before their clock does.  The block keeps a mirror of the
   followers' schedule, and a command found late (its stamp within ``lead / 2`` of the
   clock) is re-timed with the rest of the plan from the clock on, so the walk always ends
   back on p°.

Nothing slow runs per tick: a tick is a schedule evaluation, two 10 x 10 products and a
window update; a decision is one interpolation of the family over the window and a 2 x 2
solve.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from .compensation import GyroCompensation
from ..names import COORDS
from .schedule import GaitSchedule
from ..synergy_file import CONTACT_CODES
from ..synthesis.zmp import EXTERNAL_ANGLES
from ..synthesis.replanning import (nearest_parameters, ReturnSchedule, SingularSystemError,
                                    SynergyLibrary)

_N8 = len(COORDS)
#: Programmed contact codes of a flat single support: the anchor foot flat, the other swinging.
_FLAT = (CONTACT_CODES['flat'], CONTACT_CODES['sole'])
_SWING = CONTACT_CODES['swing']
#: Tolerance (on S and T) of two synergies being the same member of the family.
_SAME = 1e-6


def _key(S: float, T: float) -> tuple:
    return (round(float(S), 6), round(float(T), 6))


def _st(syn) -> tuple:
    return float(syn.meta['S']), float(syn.meta['T'])


#: The external angles of the default criterion of eqs. 41-42, 53-57: the anchor leg's pitch.
STANCE_LEG_ANGLES = ('anchor_foot_pitch', 'anchor_shank_pitch', 'anchor_thigh_pitch')


@dataclass(frozen=True)
class ReplannerParams:
    """The replanning block's settings (the synergy_replanner node's parameters).

    ``threshold``: RMS of beta - beta* over the window (rad) that triggers a replanning (0:
    no deviation trigger; the shipped level gait stays below 0.0105 rad, the default 0.015 is
    above it and fires in the first single support after a backward push of 50-80 N:
    docs/bench/replanner.md); ``margin_threshold``: a stability margin below it
    triggers (0: off); ``window``: s of flat single support the RMS and eqs. 53-57 use;
    ``min_samples``: the fewest samples of a window; ``return_steps``: eq. 45's lambda goes
    from 0 to 1 over this many steps; ``lead``: s a gait_command is sent ahead of its stamp;
    ``c0``, ``c1``: eq. 41's weights of the angle and rate deviations; ``margin_age``: s a
    margin reading stays valid; ``hold_steps``: steps after a return to p° during which
    nothing triggers (the rest of the same deviation would otherwise restart the excursion
    the return just ended; 8: a second excursion after the return made a rescued walk fall);
    ``angles``: comma-separated external angles (of ``synthesis.zmp.EXTERNAL_ANGLES``) the
    sums of eqs. 41-42 run over (empty: all ten; the trigger's RMS always takes all ten).
    The default, :data:`STANCE_LEG_ANGLES`, is the anchor leg's three pitch angles: eq. 46's
    S and T describe the legs (the lower part); with all ten, the trunk's lean after a
    backward push reads as a longer step (in this family a longer step has a more upright
    trunk) and the replanner lengthened the step where a shorter one saves the walk
    (docs/bench/replanner.md, docs/equations.md).
    """

    threshold: float = 0.015
    margin_threshold: float = 0.0
    window: float = 0.1
    min_samples: int = 10
    return_steps: int = 4
    lead: float = 0.05
    c0: float = 1.0
    c1: float = 0.1
    margin_age: float = 0.1
    hold_steps: int = 8
    angles: str = ','.join(STANCE_LEG_ANGLES)

    def __post_init__(self):
        """Check the values."""
        for k in ('threshold', 'margin_threshold', 'window', 'lead', 'c0', 'c1', 'margin_age'):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'{k} must be finite and >= 0, got {v}')
        if not self.window > 0 or not self.lead > 0:
            raise ValueError(f'window and lead must be positive, got {self.window}, {self.lead}')
        if self.hold_steps < 0:
            raise ValueError(f'hold_steps must be >= 0, got {self.hold_steps}')
        if self.min_samples < 2 or self.return_steps < 1:
            raise ValueError(f'min_samples must be >= 2 and return_steps >= 1, got '
                             f'{self.min_samples}, {self.return_steps}')
        if self.c0 == 0 and self.c1 == 0:
            raise ValueError('c0 and c1 must not both be zero (eq. 41)')
        bad = [a for a in self.fit_angles() if a not in EXTERNAL_ANGLES]
        if bad:
            raise ValueError(f'angles: unknown external angles {bad} (of {EXTERNAL_ANGLES})')

    def fit_angles(self) -> tuple:
        """Return the external angles of eqs. 53-57's criterion (``angles``; empty: all)."""
        return tuple(a.strip() for a in self.angles.split(',') if a.strip())


@dataclass
class Command:
    """A gait_command of a plan: (S, T) stamped ``stamp``, due at ``send_at``, lambda of eq. 45.

    ``t_switch`` is the step boundary where the followers switch to it; ``sent`` the clock
    time it was handed out (None: not yet).
    """

    stamp: float
    send_at: float
    S: float
    T: float
    lam: float
    t_switch: float
    sent: float | None = None


@dataclass
class Decision:
    """One replanning: when, why, the deviation, p^A (eq. 44) and the working points sent."""

    t: float
    why: str
    deviation: float
    p_a: np.ndarray                 #: p^A of eqs. 53-57, before clipping
    p_start: np.ndarray             #: p^A clipped to the coverage (lambda = 0 of eq. 45)
    commands: list


class Replanner:
    """Watch the external synergy; when it deviates too far, plan eq. 45 through gait commands.

    ``nominal``: the synergy the generators start with (p° = its S, T); ``library``: the
    :class:`SynergyLibrary` (coverage, families, the nearest stored synergy); ``synergies``:
    the loaded synergy files of the library's available points and of any other (S, T) a
    gait_command may select (the followers' ``synergy_library``); ``t0``: the clock time of
    the first left heel strike.  Per tick :meth:`observe`; then :meth:`triggered`,
    :meth:`decide` and :meth:`due` (the commands to publish now, already applied to the
    mirror schedule).  :meth:`follow` mirrors a gait_command from elsewhere.
    """

    def __init__(self, nominal, library: SynergyLibrary, synergies: Sequence = (),
                 t0: float = 0.0, params: ReplannerParams | None = None):
        """Index the synergies, precompute the families, start the mirror schedule."""
        self.p = params if params is not None else ReplannerParams()
        self.lib = library
        self.coverage = library.coverage()          # ValueError: no plausible synergy
        self.nominal = nominal
        self._syn = {_key(*_st(nominal)): nominal}
        for s in synergies:
            self._syn.setdefault(_key(*_st(s)), s)
        self._tip = GyroCompensation(nominal)
        self.schedule = GaitSchedule(nominal, t0)
        self.families = {}
        self.family_errors = {}
        for q in library.points:
            if not q.available:
                continue
            if self.find(q.S, q.T) is None:
                raise ValueError(f'library point S = {q.S:g}, T = {q.T:g}: its synergy file '
                                 f'{q.path} is not among the loaded synergies')
            try:
                self.families[_key(q.S, q.T)] = library.family(q.S, q.T)
            except ValueError as exc:       # no neighbour in S or T: not a linearization point
                self.family_errors[_key(q.S, q.T)] = str(exc)
        if not self.families:
            raise ValueError('the library has no point with neighbours in both S and T: eq. '
                             '52 cannot be linearized anywhere (synthesize a grid of at least '
                             '2 x 2)')
        self.p_o = np.array(_st(nominal))
        self.suspended = self._check_nominal()
        self._buf = deque()
        self._half = None
        self.deviation = 0.0
        self.max_deviation = 0.0           # the largest window RMS seen, rad
        self.margin = None                 # (t, smaller margin)
        self.plan: list = []
        self.hold_until = -math.inf        # no trigger before this clock time (hold_steps)
        self.decisions: list = []
        self.history: list = []            # every command handed out (Command)
        self.counters = {'ticks': 0, 'window_ticks': 0, 'triggers': 0, 'decisions': 0,
                         'no_change': 0, 'singular': 0, 'not_finite': 0, 'clipped': 0,
                         'no_family': 0, 'late_commands': 0, 'commands': 0,
                         'followed_commands': 0}

    # -- the synergies -----------------------------------------------------------------------

    def find(self, S: float, T: float):
        """Return the loaded synergy of (S, T), or None."""
        s = self._syn.get(_key(S, T))
        if s is not None:
            return s
        for s in self._syn.values():
            if abs(s.meta['S'] - S) < _SAME and abs(s.meta['T'] - T) < _SAME:
                return s
        return None

    def _check_nominal(self) -> str:
        if not self.coverage.contains(self.p_o):
            return (f'p° = (S {self.p_o[0]:g}, T {self.p_o[1]:g}) is outside the library\'s '
                    f'coverage (S {self.coverage.S_range[0]:g}..{self.coverage.S_range[1]:g}, '
                    f'T {self.coverage.T_range[0]:g}..{self.coverage.T_range[1]:g})')
        return ''

    def current(self, t: float) -> tuple:
        """Return (S, T) of the synergy the generators play at clock time ``t``."""
        syn, _ = self.schedule.gait_time(t)
        return _st(syn)

    def lam(self, t: float) -> float:
        """Return eq. 45's lambda in force at ``t``: k/n on working point k, 1 back on p°."""
        done = [c for c in self.history if c.t_switch <= t + 1e-12]
        if not done or _key(done[-1].S, done[-1].T) == _key(*self.p_o):
            return 1.0
        return float(done[-1].lam)

    # -- per tick ----------------------------------------------------------------------------

    def _dominant(self, t: float) -> tuple:
        """Return (synergy, gait time mod T, segment) of the larger share of the blend at t."""
        parts = self.schedule.parts(t)
        k = int(np.argmax([w for _, _, w in parts]))
        syn, tau, _ = parts[k]
        seg = self.schedule._segment(t) - (len(parts) - 1 - k)
        return syn, tau % syn.period, seg

    def measure(self, t: float, q, dq, gyro=None, quat=None) -> dict:
        """Return beta, beta' measured (eq. 25) and beta*, the anchor and the phase at ``t``."""
        syn, tg, seg = self._dominant(t)
        n = len(syn.t)
        i = min(int(tg / syn.period * n), n - 1)
        a = int(syn.anchor[i])
        B = syn.B[a]
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        if gyro is not None and quat is not None:
            xi, dxi = self._tip.tipping('lr'[a], q, dq, gyro, quat)
        else:
            xi, dxi = np.zeros(2), np.zeros(2)
        phi, dphi, _ = self.schedule.evaluate(t)
        return {'syn': syn, 'tg': tg, 'segment': seg, 'anchor': a,
                'half': int(tg // (syn.period / 2)),
                'flat': int(syn.contact[i, 0]) in _FLAT and int(syn.contact[i, 1]) == _SWING,
                'beta': B[:, :_N8] @ q + B[:, _N8:] @ xi,
                'dbeta': B[:, :_N8] @ dq + B[:, _N8:] @ dxi,
                'beta_star': B[:, :_N8] @ phi, 'dbeta_star': B[:, :_N8] @ dphi}

    def observe(self, t: float, q, dq, gyro=None, quat=None) -> float:
        """Take one tick's joint state (and IMU); return the RMS deviation of the window."""
        self.counters['ticks'] += 1
        m = self.measure(t, q, dq, gyro, quat)
        half = (m['segment'], m['half'])
        if half != self._half:                  # a new half step: a new window
            self._buf.clear()
            self._half = half
        if m['flat']:
            self.counters['window_ticks'] += 1
            self._buf.append((t, m['tg'], m['beta'], m['dbeta'], m['beta'] - m['beta_star']))
            while self._buf and self._buf[0][0] < t - self.p.window + 1e-9:
                self._buf.popleft()
            e = np.array([x[4] for x in self._buf])
            self.deviation = float(np.sqrt(np.mean(e * e)))
            self.max_deviation = max(self.max_deviation, self.deviation)
        self._syn_now = m['syn']
        self._finish(t)
        return self.deviation

    def observe_margin(self, t: float, margin: float) -> None:
        """Take a stability margin (the smaller one, stability_margin's z) stamped ``t``."""
        self.margin = (float(t), float(margin))

    def triggered(self, t: float) -> str:
        """Return why a replanning is due now ('' if none): the deviation, or the margin."""
        if self.plan or self.suspended or len(self._buf) < self.p.min_samples \
                or t < self.hold_until:
            return ''
        if self.p.threshold > 0 and self.deviation > self.p.threshold:
            return f'deviation {self.deviation:.4f} rad > threshold {self.p.threshold:g}'
        if self.p.margin_threshold > 0 and self.margin is not None \
                and t - self.margin[0] <= self.p.margin_age \
                and self.margin[1] < self.p.margin_threshold:
            return (f'stability margin {self.margin[1]:.4g} < margin_threshold '
                    f'{self.p.margin_threshold:g}')
        return ''

    # -- the decision (eqs. 41-45, 53-57) ----------------------------------------------------

    def window(self) -> tuple:
        """Return the window's (t, gait time, beta, beta') arrays."""
        b = list(self._buf)
        return (np.array([x[0] for x in b]), np.array([x[1] for x in b]),
                np.array([x[2] for x in b]), np.array([x[3] for x in b]))

    def fit(self, relinearize: int = 3) -> np.ndarray:
        """Return p^A (eqs. 53-57) of the window, about the library point of the synergy now.

        Eq. 52 holds at a fixed time from the heel strike, so the window's times are taken
        from the start of its half step (each family's own half period marks its anchor
        exchange).  For a larger deviation the linearization about p° is poor; as eq. 67
        does for the phase method, a few approximation steps follow: the fit is repeated
        about the library point nearest the last p^A (its own family, precomputed) until
        that point no longer changes, at most ``relinearize`` times.  Raises
        SingularSystemError (eq. 57's determinant vanishes over the window), KeyError (no
        family about the synergy played).
        """
        syn = self._syn_now
        _, tg, beta, dbeta = self.window()
        half = np.floor(tg / (syn.period / 2) + 1e-9)
        tau = tg - half * syn.period / 2              # from the half step's heel strike
        q = self.lib.nearest(*_st(syn))
        names = self.p.fit_angles()
        if names:
            cols = [EXTERNAL_ANGLES.index(a) for a in names]
            beta, dbeta = beta[:, cols], dbeta[:, cols]
        p = None
        for _ in range(1 + relinearize):
            fam = self.families.get(_key(q.S, q.T))
            if fam is None:
                if p is not None:
                    break                           # keep the last fit
                raise KeyError(f'no family about S = {q.S:g}, T = {q.T:g}: '
                               + self.family_errors.get(_key(q.S, q.T), 'not in the library'))
            famw = fam.at(tau + half * fam.period / 2)
            if names:
                famw = famw.angle_subset(names)
            p = nearest_parameters(famw, beta, dbeta, self.p.c0, self.p.c1)
            if not np.all(np.isfinite(p)):
                break
            nxt = self.lib.nearest(float(p[0]), float(p[1]))
            if _key(nxt.S, nxt.T) == _key(q.S, q.T):
                break
            q = nxt
        return p

    def decide(self, t: float, why: str = '') -> Decision | None:
        """Choose p^A (eqs. 53-57) and plan the return to p° (eq. 45); None if no change."""
        self.counters['triggers'] += 1
        try:
            p_a = self.fit()
        except SingularSystemError:
            self.counters['singular'] += 1
            self._buf.clear()                # wait for a new window
            return None
        except KeyError:
            self.counters['no_family'] += 1
            self._buf.clear()
            return None
        if not np.all(np.isfinite(p_a)):
            self.counters['not_finite'] += 1
            self._buf.clear()
            return None
        rs = ReturnSchedule(p_a, self.p_o, float(self.p.return_steps), coverage=self.coverage)
        if not np.allclose(rs.p_a, p_a):
            self.counters['clipped'] += 1
        points = rs.steps(self.p.return_steps)
        plan = self._plan(t, points)
        dec = Decision(t, why, self.deviation, p_a, rs.p_a, plan)
        self.decisions.append(dec)
        if not plan:
            self.counters['no_change'] += 1
            self._buf.clear()
            return None
        self.counters['decisions'] += 1
        self.plan = plan
        return dec

    def _target(self, k: int, n: int, p) -> object:
        """Return the synergy of working point k: the nearest available one; p° at the end."""
        if k == n:
            return self.find(*self.p_o)
        q = self.lib.nearest(float(p[0]), float(p[1]))
        return self.find(q.S, q.T)

    def _plan(self, t: float, points) -> list:
        """Return the commands that play the working points, one per step from the next one."""
        n = len(points) - 1
        scratch = GaitSchedule(self.nominal)
        scratch.segments = list(self.schedule.segments)
        last = _st(scratch.segments[-1][1])
        out = []
        c = t + self.p.lead
        for k, p in enumerate(points):
            syn = self._target(k, n, p)
            t_sw, _ = scratch.boundary_after(c)
            if _key(*_st(syn)) != _key(*last):
                scratch.request(c, syn)
                out.append(Command(c, c - self.p.lead, *_st(syn), k / n, t_sw))
                last = _st(syn)
            elif k == 0:
                return []                       # the nearest synergy is the one played
            c = t_sw + 0.25 * syn.period / 2
        return out

    def _retime(self, t: float) -> None:
        """Re-stamp the unsent commands one step apart from ``t`` + lead on (they were late)."""
        scratch = GaitSchedule(self.nominal)
        scratch.segments = list(self.schedule.segments)
        c = t + self.p.lead
        for cmd in self.plan:
            if cmd.sent is not None:
                continue
            syn = self.find(cmd.S, cmd.T)
            cmd.stamp, cmd.send_at = c, c - self.p.lead
            cmd.t_switch = scratch.request(c, syn)
            c = cmd.t_switch + 0.25 * syn.period / 2

    def due(self, t: float) -> list:
        """Return the commands to publish now (applied to the mirror schedule, in order).

        A command whose stamp is within ``lead / 2`` of the clock ``t`` would reach some
        follower too late: it and the rest of the plan are re-timed from ``t`` on first.
        """
        out = []
        for _ in range(2 * len(self.plan) + 1):
            pending = [c for c in self.plan if c.sent is None]
            if not pending or pending[0].send_at > t + 1e-12:
                break
            cmd = pending[0]
            if cmd.stamp < t + 0.5 * self.p.lead:
                self.counters['late_commands'] += 1
                self._retime(t)
                continue
            cmd.t_switch = self.schedule.request(cmd.stamp, self.find(cmd.S, cmd.T))
            cmd.sent = t
            self.history.append(cmd)
            self.counters['commands'] += 1
            out.append(cmd)
        return out

    def _finish(self, t: float) -> None:
        """End the plan once its last switch and blend are over."""
        if self.plan and all(c.sent is not None for c in self.plan):
            last = self.plan[-1]
            syn = self.find(last.S, last.T)
            if t >= last.t_switch + syn.period / 2:
                self.plan = []
                self._buf.clear()
                self.hold_until = t + self.p.hold_steps * syn.period / 2

    # -- gait commands from elsewhere --------------------------------------------------------

    def follow(self, stamp: float, S: float, T: float) -> str:
        """Mirror a gait_command another node sent (a new p°); return why refused ('' if not).

        Its (S, T) becomes p° (an operator's new nominal gait); the unsent commands of a plan
        are dropped (they were timed for the old schedule).
        """
        syn = self.find(S, T)
        if syn is None:
            return f'no synergy for S = {S:g}, T = {T:g}'
        self.schedule.request(stamp, syn)
        self.counters['followed_commands'] += 1
        self.plan = []
        self.p_o = np.array(_st(syn))
        self.suspended = self._check_nominal()
        self._buf.clear()
        return ''

    def status(self, t: float) -> dict:
        """Return the figures the node reports: (S, T) now, lambda, the deviation, coverage."""
        S, T = self.current(t)
        cov = self.coverage
        state = 'suspended' if self.suspended else ('returning' if self.plan else 'nominal')
        return {'S': f'{S:g}', 'T': f'{T:g}', 'lambda': f'{self.lam(t):g}',
                'deviation_rad': f'{self.deviation:.5f}',
                'max_deviation_rad': f'{self.max_deviation:.5f}',
                'nominal': f'S {self.p_o[0]:g}, T {self.p_o[1]:g}',
                'state': state,
                'coverage': f'S {cov.S_range[0]:g}..{cov.S_range[1]:g}, T {cov.T_range[0]:g}'
                            f'..{cov.T_range[1]:g} s, {len(cov.available)} of '
                            f'{len(cov.S_values) * len(cov.T_values)} points',
                'coverage_missing': len(cov.missing) + len(cov.implausible),
                **self.counters}
