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

"""A new ideal synergy for large deviations: the first control method (eqs. 40-67, Figs. 10-11).

Vukobratovic & Stepanenko, Mathematical Biosciences 15 (1972): when the external synergy beta
deviates too much from the ideal one beta° for the compensating moments (eqs. 19-39), "pass to
a new ideal internal synergy in the course of a time interval and then gradually return to the
old one".  This module is the pure core of that method (numpy only; no ROS, no solver):

1. **The family** beta*(p), p = (S, T) (eq. 40), linearized about a stored synergy p° = (S°, T°)
   (eq. 52): ``beta = beta° + B_S (S - S°) + B_T (T - T°)``.  :class:`LinearFamily` holds beta°,
   its rates and the columns B_j and their time derivatives B_j' per sample.  The columns come
   from eqs. 49-50 for the legs (:func:`family_eq46`: eq. 46 taken literally) or from differences
   of neighbouring synergies (:func:`family_by_differences`; the upper part's A_S, A_T of eqs.
   47-48, 51, and, in this code's gaits, the legs too), combined per eq. 52 by
   :func:`combine_families`.
2. **The synergy nearest to the measured one** (eqs. 41-44, 53-57): the least squares over a
   window of measured samples, :func:`normal_equations` (any number m of parameters; m = 2 is
   eq. 54) and :func:`solve_normal_equations`; :func:`criterion` and
   :func:`criterion_gradient` are eqs. 41-43 for any family.
3. **The gradual return** p* = p^A + lambda (p° - p^A) (eq. 45): :class:`ReturnSchedule`.
4. **The phase-vector method** for the upper part (eqs. 59-67): :func:`repeatability_system`
   (D, d), :func:`parameter_increment` (eq. 65) and the damped iteration
   :func:`iterate_parameters` (eq. 67).
5. **A library of synergies synthesized ahead** over an (S, T) grid: :class:`SynergyLibrary`
   (nearest stored synergy, coverage, B_S and B_T, dY/dp), :func:`build_library`.

Representation
    beta is the vector of the ten external angles of ``synthesis.zmp.EXTERNAL_ANGLES`` (the
    ``beta``, ``dbeta``, ``ddbeta`` arrays of a synergy file), per sample of one period at the
    times t in [0, T°) from the left heel strike.  These are the angles the paper's criterion is
    about ("external synergy, and not internal, defines a repeatable gait"); a measured beta
    includes the foot's tipping xi (eq. 25).  The angles are taken relative to the anchor foot,
    so beta jumps at the support exchanges t = T/2 and T: the family is never interpolated or
    differenced across them (differences are taken at equal phase t/T, see below).  The
    "upper part" of eqs. 47 and 52 is :data:`UPPER_ANGLES` (the trunk's pitch, the frontal
    tilt: the paper's beta_5 = psi and beta_4 = theta).

B_T at fixed time
    Eq. 52 is linear at fixed t.  A synergy at another T is stored at the same phases u = t/T,
    so with f(u, T) = beta(u T; T): ``dbeta/dT|_t = df/dT|_u - (t/T) beta'`` and
    ``dbeta'/dT|_t = df'/dT|_u - (t/T) beta''``.  The first terms are differences of neighbours
    at equal phase (no exchange straddled); the second, the time scaling, is exact.  For eq. 46
    (``beta_d = S beta°_d(t/T)``) df/dT|_u = 0 and this is the corrected eq. 50.

Derivations and misprints (the print's eqs. 40-67)
    * eq. 41 reads ``J_i = 1/2 [c0_i (beta_i - beta_i^A) + c1_i (beta_i - beta_i*)]^2``; as eq.
      53 shows, the second bracket is the rate error ``c1_i (beta_i' - beta_i^A')`` and beta*
      and beta^A name the same member of the family; in eq. 43 the factor ``d beta_i*/dp_j``
      is ``d beta_i^A'/dp_j``.  The sum runs here over the angles i and over the samples of a
      window (a window of one sample is the paper's instantaneous form).
    * eq. 50: differentiating eq. 46, ``d beta_d/dT = -(t S°/T°^2) beta°_d'(t/T°)`` with the
      DERIVATIVE of beta°_d (the print has beta°_d itself); with beta°(t) the stored synergy
      (``beta°(t) = S° beta°_d(t/T°)``) this is ``B_T = -(t/T°) beta°'(t)`` and
      ``B_T' = -(beta°' + t beta°'')/T°``; eq. 49 is ``B_S = beta°(t)/S°``.  The definition of
      B_T after eq. 51 also drops the minus sign ("power part" reads "lower part").
    * eqs. 53-56, derived: with ``e_i = c0_i (beta_i - beta°_i) + c1_i (beta_i' - beta°_i')`` and
      ``g_ji = c0_i B_ji + c1_i B_ji'``, J_Sigma = 1/2 sum_i (e_i - sum_j g_ji (p_j - p°_j))^2,
      and dJ_Sigma/dp_l = 0 gives ``sum_j a_lj p_j = b_l`` with ``a_lj = sum_i g_li g_ji`` and
      ``b_l = sum_i (e_i + sum_j g_ji p°_j) g_li``.  For p = (S, T) that is eq. 54 with a_11,
      a_12 = a_21 and b_1, b_2 as printed, but ``a_22 = sum_i (c0_i B_Ti + c1_i B_Ti')^2``: the
      printed ``a_22 = a_11`` (eq. 55) is a misprint.
    * eq. 57: the determinant of eq. 54 is ``Delta = a_11 a_22 - a_12 a_21`` (printed
      ``a_11^4 + a_22^4 + a_12^2 a_21^2``); the numerators of S and T are printed correctly.
      Delta = |g_S|^2 |g_T|^2 - (g_S . g_T)^2 >= 0 (Cauchy-Schwarz), zero when g_S and g_T are
      proportional, so "always greater than zero" is too strong: near the left heel strike
      (t -> 0) the legs' B_T = -(t/T°) beta°' vanishes, and a short window there hardly
      determines T.  :func:`solve_normal_equations` raises :class:`SingularSystemError` then.
      "minimizing 44" before eq. 57 means minimizing 42.  :func:`eq57_printed` keeps the print.
    * eq. 51 prints ``A_{S^i}^i`` for the component A_S^i of eq. 48.

Eqs. 60-61, how they are read
    Eq. 61 expresses the end-state change through the parameters only: dY^T/dp_k is the change
    of the end state of the IDEAL (periodic) synergy with p_k.  Eq. 60 then asks for the
    member of the family whose periodic initial state eta Y^T(p) is the measured initial state
    Y^o + dY^o: the phase-space analogue of eqs. 41-44.  D = eta dY^T/dp and
    d = Y^o + dY^o - eta Y^T (eq. 63, which follows from eqs. 60-61 as printed); since
    eta Y^T = Y^o on an ideal synergy, d = dY^o.  The dY^T/dp come from the neighbouring
    synergies' stored initial states (meta ``Y0``, Y^T = eta Y0).  The phase vector is
    (theta, psi, theta', psi') (eq. 59: beta_4 = theta, beta_5 = psi), the order of eq. 14 and
    of ``meta['Y_order']``; eta is ``biped_control.synthesis.synergy.ETA``.

Importing this module needs numpy only, and so does reading a library (its index, the files'
``meta`` and beta arrays).  The synergy module (scipy, MuJoCo) is imported when first needed:
for the default eta, for :meth:`SynergyLibrary.synergy`, for files of unequal sample counts, and
by :func:`build_library`, which runs the solver.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import json
import math
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

#: The parameters p of the family (eq. 46): step-length parameter S, period T in s.
PARAMS = ('S', 'T')

#: The external angles of the upper part (eqs. 47, 52): the trunk's absolute pitch (psi above
#: the pelvis) and the legs' roll (the frontal tilt theta); the other external angles are the
#: lower part d of eq. 46.
UPPER_ANGLES = ('trunk_pitch_abs', 'legs_roll')

#: The order of the phase vector Y of eq. 59 (and of eq. 14, ``meta['Y_order']``).
PHASE_ORDER = ('theta', 'psi', 'dtheta', 'dpsi')

#: The index file of a library folder written by :func:`build_library`.
INDEX_NAME = 'index.json'
_SYNERGY_FILE = 'synergy.npz'
_GRID_TOL = 1e-9


class SingularSystemError(np.linalg.LinAlgError):
    """The least-squares system has no unique solution (eqs. 54-57 or 64-65)."""


def _eta(eta: ArrayLike | None) -> np.ndarray:
    """Return eta of eq. 60 (default ``synthesis.synergy.ETA``, imported on first use)."""
    if eta is None:
        from .synergy import ETA      # the solver's module: imported only when needed
        return ETA
    return np.asarray(eta, float)


# ---------------------------------------------------------------------------------------------
# The linearized family (eqs. 40, 46-52)


@dataclass(frozen=True)
class LinearFamily:
    """The linearized family of external synergies (eq. 52), sampled over one period.

    ``beta = beta0 + sum_j B[j] (p_j - p0_j)`` and ``beta' = dbeta0 + sum_j dB[j] (p_j - p0_j)``
    at the times ``t`` (K,) from the left heel strike, in [0, ``period``).  ``beta0``,
    ``dbeta0``, ``ddbeta0`` are (K, n): the stored synergy p0 (the external angles ``angles``);
    ``B``, ``dB`` are (m, K, n): the columns B_j = dbeta/dp_j at fixed t (B_S, B_T of eq. 52)
    and their time derivatives B_j' (eq. 53's B').  ``params`` names the m parameters.
    """

    t: np.ndarray
    beta0: np.ndarray
    dbeta0: np.ndarray
    ddbeta0: np.ndarray
    B: np.ndarray
    dB: np.ndarray
    p0: np.ndarray
    period: float
    params: tuple = PARAMS
    angles: tuple | None = None

    def __post_init__(self):
        """Convert to float arrays and check the shapes."""
        conv = {k: np.asarray(getattr(self, k), float) for k in
                ('t', 'beta0', 'dbeta0', 'ddbeta0', 'B', 'dB', 'p0')}
        for k, v in conv.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, 'params', tuple(self.params))
        if self.angles is not None:
            object.__setattr__(self, 'angles', tuple(self.angles))
        K = len(self.t)
        if self.beta0.ndim != 2 or self.beta0.shape[0] != K:
            raise ValueError(f'beta0 must be (K, n) with K = {K} samples, got {self.beta0.shape}')
        n = self.beta0.shape[1]
        for k in ('dbeta0', 'ddbeta0'):
            if getattr(self, k).shape != (K, n):
                raise ValueError(f'{k} must be {(K, n)}, got {getattr(self, k).shape}')
        m = len(self.p0)
        for k in ('B', 'dB'):
            if getattr(self, k).shape != (m, K, n):
                raise ValueError(f'{k} must be {(m, K, n)}, got {getattr(self, k).shape}')
        if len(self.params) != m:
            raise ValueError(f'{m} parameters but names {self.params}')
        if self.angles is not None and len(self.angles) != n:
            raise ValueError(f'{n} angles but names {self.angles}')
        if not self.period > 0:
            raise ValueError(f'period must be positive, got {self.period}')

    @property
    def m(self) -> int:
        """Return the number of parameters."""
        return len(self.p0)

    def evaluate(self, p: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return (beta, beta') of the member p of the family at the samples (eq. 52)."""
        dp = np.asarray(p, float) - self.p0
        if dp.shape != self.p0.shape:
            raise ValueError(f'p must have {self.m} entries {self.params}, got {np.shape(p)}')
        return (self.beta0 + np.tensordot(dp, self.B, axes=1),
                self.dbeta0 + np.tensordot(dp, self.dB, axes=1))

    def criterion(self, p: ArrayLike, beta: ArrayLike, dbeta: ArrayLike, c0: ArrayLike = 1.0,
                  c1: ArrayLike = 0.0) -> float:
        """Return J_Sigma (eqs. 41-42) of the member p against measured (beta, beta')."""
        ba, dba = self.evaluate(p)
        return criterion(beta, dbeta, ba, dba, c0, c1)

    def _with(self, index, t=None) -> 'LinearFamily':
        return LinearFamily(self.t[index] if t is None else t, self.beta0[index],
                            self.dbeta0[index], self.ddbeta0[index], self.B[:, index],
                            self.dB[:, index], self.p0, self.period, self.params, self.angles)

    def select(self, index) -> 'LinearFamily':
        """Return the family at a subset of its samples (an index array, slice or mask)."""
        idx = np.arange(len(self.t))[index]
        return self._with(np.atleast_1d(idx))

    def window(self, t_from: float, t_to: float) -> 'LinearFamily':
        """Return the family at the samples with t_from <= t < t_to (mod the period).

        A window may wrap around the left heel strike (t_from < 0 or t_to < t_from); its
        length must not exceed the period.
        """
        P = self.period
        length = t_to - t_from if t_to >= t_from else t_to - t_from + P
        if not 0 < length <= P + 1e-12:
            raise ValueError(f'window [{t_from}, {t_to}) must be shorter than the period {P}')
        d = np.mod(self.t - t_from, P)
        sel = np.flatnonzero(d < length - 1e-12)
        sel = sel[np.argsort(d[sel], kind='stable')]
        if len(sel) == 0:
            raise ValueError(f'no sample in the window [{t_from}, {t_to})')
        return self._with(sel)

    def at(self, times: ArrayLike) -> 'LinearFamily':
        """Return the family interpolated to ``times`` (from the left heel strike, mod period).

        Linear interpolation between the samples of the same half period (each half's first
        and last intervals are extrapolated from inside it): beta is relative to the anchor
        foot and jumps at the exchanges T/2 and T, which are never interpolated across.
        """
        P = self.period
        tt = np.mod(np.atleast_1d(np.asarray(times, float)), P)
        half_t = self.t >= P / 2 - 1e-12
        half_q = tt >= P / 2 - 1e-12
        arrays = [self.beta0, self.dbeta0, self.ddbeta0,
                  np.moveaxis(self.B, 0, 1), np.moveaxis(self.dB, 0, 1)]
        out = [np.empty((len(tt),) + a.shape[1:]) for a in arrays]
        for h in (False, True):
            q = np.flatnonzero(half_q == h)
            if len(q) == 0:
                continue
            s = np.flatnonzero(half_t == h)
            s = s[np.argsort(self.t[s])]
            if len(s) < 2:
                raise ValueError('interpolation needs two samples in each half period used')
            tg = self.t[s]
            k = np.clip(np.searchsorted(tg, tt[q], side='right') - 1, 0, len(s) - 2)
            w = (tt[q] - tg[k]) / (tg[k + 1] - tg[k])
            for o, a in zip(out, arrays):
                lo, hi = a[s[k]], a[s[k + 1]]
                o[q] = lo + w.reshape((-1,) + (1,) * (a.ndim - 1)) * (hi - lo)
        return LinearFamily(tt, out[0], out[1], out[2], np.moveaxis(out[3], 1, 0),
                            np.moveaxis(out[4], 1, 0), self.p0, P, self.params, self.angles)

    def angle_subset(self, names: Sequence[str]) -> 'LinearFamily':
        """Return the family restricted to the external angles ``names``."""
        if self.angles is None:
            raise ValueError('this family has no angle names')
        cols = [self.angles.index(nm) for nm in names]
        return LinearFamily(self.t, self.beta0[:, cols], self.dbeta0[:, cols],
                            self.ddbeta0[:, cols], self.B[:, :, cols], self.dB[:, :, cols],
                            self.p0, self.period, self.params, tuple(names))

    def with_time_shift(self, name: str = 'dt') -> 'LinearFamily':
        """Return the family with one more parameter: a time shift dt (p0 = 0) of the motion.

        ``beta(t) = beta°(t - dt)``: B = -beta°', B' = -beta°''.  An example of the
        m-parameter form of eqs. 40-44: a motion that lags its schedule is not a change of T.
        """
        return LinearFamily(self.t, self.beta0, self.dbeta0, self.ddbeta0,
                            np.concatenate([self.B, -self.dbeta0[None]]),
                            np.concatenate([self.dB, -self.ddbeta0[None]]),
                            np.append(self.p0, 0.0), self.period, self.params + (name,),
                            self.angles)


def family_eq46(t: ArrayLike, S0: float, T0: float, beta0: ArrayLike, dbeta0: ArrayLike,
                ddbeta0: ArrayLike, angles: Sequence[str] | None = None) -> LinearFamily:
    """Return the family of eq. 46, ``beta_d = S beta°_d(t/T)``, linearized (eqs. 49, 50, 52).

    ``beta0`` (K, n) is the stored synergy at (S0, T0) sampled at ``t`` in [0, T0), with its two
    time derivatives; ``beta0 = S0 beta°_d(t/T0)``.  Then (module docstring, eq. 50 corrected)
    ``B_S = beta0/S0`` (eq. 49), ``B_S' = beta0'/S0``, ``B_T = -(t/T0) beta0'`` and
    ``B_T' = -(beta0' + t beta0'')/T0``.
    """
    t = np.asarray(t, float)
    b, db, ddb = (np.asarray(x, float) for x in (beta0, dbeta0, ddbeta0))
    tc = t[:, None]
    B = np.stack([b / S0, -(tc / T0) * db])
    dB = np.stack([db / S0, -(db + tc * ddb) / T0])
    return LinearFamily(t, b, db, ddb, B, dB, [S0, T0], T0, PARAMS, angles)


def _difference(base_value: float, base, entries) -> np.ndarray:
    """Return d(x)/dp from one or two neighbours (value, x): central if two, else one-sided."""
    entries = list(entries)
    if len(entries) == 2:
        (v1, x1), (v2, x2) = entries
    elif len(entries) == 1:
        (v1, x1), (v2, x2) = (base_value, base), entries[0]
    else:
        raise ValueError('a difference needs one or two neighbours')
    if not abs(v2 - v1) > 0:
        raise ValueError(f'neighbours at equal parameter values ({v1}, {v2})')
    return (np.asarray(x2, float) - np.asarray(x1, float)) / (v2 - v1)


def family_by_differences(t: ArrayLike, p0: ArrayLike, beta0: ArrayLike, dbeta0: ArrayLike,
                          ddbeta0: ArrayLike, neighbours: Sequence[Sequence[tuple]],
                          period_index: int | None = 1, params: Sequence[str] = PARAMS,
                          angles: Sequence[str] | None = None,
                          period: float | None = None) -> LinearFamily:
    """Return the linearized family (eq. 52) with B_j by differences of neighbouring synergies.

    ``beta0`` etc. (K, n): the stored synergy at ``p0``, at the times ``t`` (from the left heel
    strike).  ``neighbours[j]`` lists one or two synergies that differ from p0 in p_j only, as
    ``(p_j, beta, beta')`` sampled at the same PHASES t/T as the base (their own sample times,
    when all files have the same number of samples).  Two give the central difference, one the
    one-sided difference with the base.  This is the eqs. 47-48, 51 A_S, A_T (the upper part)
    and, applied to every angle, the whole B_S, B_T.  The parameter ``period_index`` is the
    period T: its difference at equal phase gets the exact time-scaling term (module docstring)
    ``- (t/T°) beta0'`` (and ``- (t/T°) beta0''`` in B_T').
    """
    t = np.asarray(t, float)
    p0 = np.asarray(p0, float)
    b, db, ddb = (np.asarray(x, float) for x in (beta0, dbeta0, ddbeta0))
    if len(neighbours) != len(p0):
        raise ValueError(f'{len(p0)} parameters but {len(neighbours)} lists of neighbours')
    B, dB = [], []
    for j, nb in enumerate(neighbours):
        Bj = _difference(p0[j], b, [(v, x) for v, x, _ in nb])
        dBj = _difference(p0[j], db, [(v, dx) for v, _, dx in nb])
        if j == period_index:
            tc = t[:, None] / p0[j]
            Bj = Bj - tc * db
            dBj = dBj - tc * ddb
        B.append(Bj)
        dB.append(dBj)
    if period is None and period_index is None:
        raise ValueError('without a period parameter the period must be given')
    T0 = float(p0[period_index]) if period is None else float(period)
    return LinearFamily(t, b, db, ddb, np.stack(B), np.stack(dB), p0, T0, params, angles)


def combine_families(lower: LinearFamily, upper: LinearFamily,
                     upper_angles: Sequence[str] = UPPER_ANGLES) -> LinearFamily:
    """Return eq. 52's family: the columns B^j of ``upper`` for the upper angles, else ``lower``.

    Typically ``lower`` from :func:`family_eq46` (eqs. 49-50) and ``upper`` from
    :func:`family_by_differences` (eqs. 47-48, 51).  Both must have the same samples,
    parameters and angle names.
    """
    if lower.angles is None or lower.angles != upper.angles:
        raise ValueError('the two families must name the same angles')
    if (lower.t.shape != upper.t.shape or not np.allclose(lower.t, upper.t)
            or not np.allclose(lower.p0, upper.p0) or lower.params != upper.params):
        raise ValueError('the two families must have the same samples and parameters')
    cols = np.array([a in upper_angles for a in lower.angles])
    B = np.where(cols, upper.B, lower.B)
    dB = np.where(cols, upper.dB, lower.dB)
    return LinearFamily(lower.t, lower.beta0, lower.dbeta0, lower.ddbeta0, B, dB, lower.p0,
                        lower.period, lower.params, lower.angles)


# ---------------------------------------------------------------------------------------------
# The nearest member (eqs. 41-44, 53-57)


def weighted_deviation(beta: ArrayLike, dbeta: ArrayLike, beta_a: ArrayLike, dbeta_a: ArrayLike,
                       c0: ArrayLike = 1.0, c1: ArrayLike = 0.0) -> np.ndarray:
    """Return the bracket of eq. 41, ``c0_i (beta_i - beta_i^A) + c1_i (beta_i' - beta_i^A')``.

    Elementwise (the rate term corrected, module docstring); the weights broadcast over the
    angles (n,) or the samples and angles (K, n).
    """
    return (np.asarray(c0, float) * (np.asarray(beta, float) - np.asarray(beta_a, float))
            + np.asarray(c1, float) * (np.asarray(dbeta, float) - np.asarray(dbeta_a, float)))


def criterion(beta: ArrayLike, dbeta: ArrayLike, beta_a: ArrayLike, dbeta_a: ArrayLike,
              c0: ArrayLike = 1.0, c1: ArrayLike = 0.0) -> float:
    """Return J_Sigma = sum_i J_i (eqs. 41-42), summed over the angles and the samples given.

    ``J_i = 1/2 [c0_i (beta_i - beta_i^A) + c1_i (beta_i' - beta_i^A')]^2``: measured
    (beta, beta') against a member beta^A of the family.
    """
    r = weighted_deviation(beta, dbeta, beta_a, dbeta_a, c0, c1)
    return float(0.5 * np.sum(r * r))


def criterion_gradient(beta: ArrayLike, dbeta: ArrayLike, beta_a: ArrayLike, dbeta_a: ArrayLike,
                       B: ArrayLike, dB: ArrayLike, c0: ArrayLike = 1.0,
                       c1: ArrayLike = 0.0) -> np.ndarray:
    """Return dJ_Sigma/dp_j (eq. 43) for any family: (m,), zero at the minimum (eq. 44).

    ``B[j] = d beta^A/dp_j`` and ``dB[j] = d beta^A'/dp_j`` (m, ...) at the member
    (beta^A, beta^A'): ``dJ_i/dp_j = -[c0_i (beta_i - beta_i^A) + c1_i (beta_i' - beta_i^A')]
    (c0_i d beta_i^A/dp_j + c1_i d beta_i^A'/dp_j)`` (the print's last factor corrected).
    """
    r = weighted_deviation(beta, dbeta, beta_a, dbeta_a, c0, c1)
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    G = c0 * np.asarray(B, float) + c1 * np.asarray(dB, float)
    return -np.array([np.sum(r * g) for g in G])


def normal_equations(family: LinearFamily, beta: ArrayLike, dbeta: ArrayLike,
                     c0: ArrayLike = 1.0, c1: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return (a, b) of the normal equations ``a p = b`` (eqs. 53-56, derived; any m).

    ``beta``, ``dbeta`` (K, n) are the measured external angles and rates at the family's
    samples (use :meth:`LinearFamily.at` or :meth:`LinearFamily.window` to match a window).
    With ``g_j = c0 B_j + c1 B_j'`` and ``e = c0 (beta - beta°) + c1 (beta' - beta°')`` summed
    over angles and samples: ``a_lj = sum g_l g_j`` and ``b_l = sum (e + sum_j g_j p°_j) g_l``.
    For p = (S, T) this is eq. 54 with eq. 56's b as printed and eq. 55's a corrected
    (``a_22 = sum (c0 B_T + c1 B_T')^2``, not a_11).
    """
    beta, dbeta = np.asarray(beta, float), np.asarray(dbeta, float)
    shape = family.beta0.shape
    if beta.shape != shape or dbeta.shape != shape:
        raise ValueError(f'measured beta, dbeta must be {shape} (the family\'s samples), got '
                         f'{beta.shape}, {dbeta.shape}')
    c0 = np.broadcast_to(np.asarray(c0, float), shape)
    c1 = np.broadcast_to(np.asarray(c1, float), shape)
    if not (np.all(np.isfinite(beta)) and np.all(np.isfinite(dbeta))):
        raise ValueError('the measured beta, dbeta must be finite')
    G = (c0 * family.B + c1 * family.dB).reshape(family.m, -1)
    e = weighted_deviation(beta, dbeta, family.beta0, family.dbeta0, c0, c1).ravel()
    a = G @ G.T
    b = G @ (e + G.T @ family.p0)
    return a, b


def solve_normal_equations(a: ArrayLike, b: ArrayLike, cond_max: float = 1e12) -> np.ndarray:
    """Return p solving ``a p = b`` (eqs. 54, 57) with ``numpy.linalg.solve``.

    Raises :class:`SingularSystemError` when the condition number of ``a`` exceeds
    ``cond_max``: the weighted columns c0 B_j + c1 B_j' are (nearly) dependent over the samples
    (eq. 57's determinant a_11 a_22 - a_12 a_21 vanishes for m = 2).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = len(b)
    if a.shape != (m, m):
        raise ValueError(f'a must be {(m, m)}, got {a.shape}')
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError('the normal equations are not finite')
    cond = float(np.linalg.cond(a)) if m else 1.0
    if not cond < cond_max:
        det = f', determinant {np.linalg.det(a):.3g}' if m == 2 else ''
        raise SingularSystemError(
            f'eqs. 54-57: the normal equations are singular (condition number {cond:.3g}'
            f'{det}): the columns c0 B_j + c1 B_j\' of the family are (nearly) proportional '
            f'over these samples, so they do not determine the parameters')
    return np.linalg.solve(a, b)


def eq57_printed(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Return (S, T) of eq. 57 exactly as printed, from the correct a_11, a_12, a_21 and b.

    The print sets ``a_22 = a_11`` (eq. 55) and ``Delta = a_11^4 + a_22^4 + a_12^2 a_21^2``;
    kept for comparison only: use :func:`solve_normal_equations`.
    """
    (a11, a12), (a21, _) = np.asarray(a, float).tolist()
    b1, b2 = np.asarray(b, float).tolist()
    a22 = a11
    det = a11 ** 4 + a22 ** 4 + a12 ** 2 * a21 ** 2
    return np.array([(b1 * a22 - b2 * a12) / det, (a11 * b2 - a21 * b1) / det])


def nearest_parameters(family: LinearFamily, beta: ArrayLike, dbeta: ArrayLike,
                       c0: ArrayLike = 1.0, c1: ArrayLike = 0.0,
                       cond_max: float = 1e12) -> np.ndarray:
    """Return p^A: the member of the linearized family nearest the measured motion (eq. 44).

    The minimum of J_Sigma (eqs. 41-42) over the family's samples: :func:`normal_equations`
    then :func:`solve_normal_equations`.
    """
    return solve_normal_equations(*normal_equations(family, beta, dbeta, c0, c1), cond_max)


# ---------------------------------------------------------------------------------------------
# The gradual return (eq. 45)


def working_point(p_a: ArrayLike, p_o: ArrayLike, lam: float) -> np.ndarray:
    """Return p* = p^A + lambda (p° - p^A) (eq. 45), 0 <= lambda <= 1."""
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f'eq. 45: lambda must be in [0, 1], got {lam}')
    p_a, p_o = np.asarray(p_a, float), np.asarray(p_o, float)
    return p_a + lam * (p_o - p_a)


@dataclass(frozen=True)
class ReturnSchedule:
    """Eq. 45 as a schedule: lambda rises linearly from 0 at ``start`` to 1 after ``duration``.

    p*(t) = p^A + lambda(t) (p° - p^A): the synergy nearest the measured one at first, the
    original ideal synergy p° at the end.  Time is in any unit (seconds, or half steps: the
    gait schedule switches synergies at step boundaries).  With a ``coverage`` p^A is clipped
    to its (S, T) box first, so that every p* lies in the library's range (the box is convex).
    """

    p_a: np.ndarray
    p_o: np.ndarray
    duration: float
    start: float = 0.0
    coverage: 'Coverage | None' = None

    def __post_init__(self):
        """Check the arguments and clip p^A to the coverage."""
        p_a, p_o = np.asarray(self.p_a, float), np.asarray(self.p_o, float)
        if p_a.shape != p_o.shape or p_a.ndim != 1:
            raise ValueError(f'p^A and p° must be vectors of one length, got {p_a.shape}, '
                             f'{p_o.shape}')
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f'the duration must be positive, got {self.duration}')
        if self.coverage is not None:
            if not self.coverage.contains(p_o):
                raise ValueError(f'p° = {p_o.tolist()} lies outside the library\'s coverage')
            p_a = self.coverage.clip(p_a)
        object.__setattr__(self, 'p_a', p_a)
        object.__setattr__(self, 'p_o', p_o)

    def lam(self, t):
        """Return lambda(t): 0 before ``start``, 1 after ``start + duration``, linear between."""
        return np.clip((np.asarray(t, float) - self.start) / self.duration, 0.0, 1.0)

    def at(self, t) -> np.ndarray:
        """Return p*(t) (eq. 45); an array of times gives one row per time."""
        lam = self.lam(t)
        return self.p_a + np.multiply.outer(lam, self.p_o - self.p_a)

    def steps(self, n: int) -> np.ndarray:
        """Return the n + 1 working points for lambda = k/n, k = 0..n (one per step)."""
        if n < 1:
            raise ValueError(f'n must be at least 1, got {n}')
        return self.p_a + np.multiply.outer(np.arange(n + 1) / n, self.p_o - self.p_a)

    def done(self, t: float) -> bool:
        """Return True once p* has reached p° (lambda = 1)."""
        return bool(self.lam(t) >= 1.0)


# ---------------------------------------------------------------------------------------------
# The phase-vector method for the upper part (eqs. 59-67)


def phase_vector(theta: float, psi: float, dtheta: float, dpsi: float,
                 anchor: str = 'l') -> np.ndarray:
    """Return Y = (theta, psi, theta', psi') of eq. 59 (beta_4 = theta, beta_5 = psi).

    At the start of a half step on the right foot (``anchor='r'``) the state is mirrored
    (theta, theta' change sign, eq. 14), so that it compares with a synergy's ``Y0``.
    """
    if anchor not in ('l', 'r'):
        raise ValueError(f"anchor must be 'l' or 'r', got {anchor!r}")
    s = 1.0 if anchor == 'l' else -1.0
    return np.array([s * theta, psi, s * dtheta, dpsi], float)


def end_state_change(dYT_dp: ArrayLike, dp: ArrayLike) -> np.ndarray:
    """Return dY^T = sum_k (dY^T/dp_k) dp_k (eq. 61); ``dYT_dp`` is (4, s)."""
    return np.asarray(dYT_dp, float) @ np.asarray(dp, float)


def repeatability_system(dYT_dp: ArrayLike, Y0_bar: ArrayLike, YT_bar: ArrayLike,
                         dY0: ArrayLike, eta: ArrayLike | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Return (D, d) of eqs. 62-63 from the repeatability with parameter increments (eq. 60).

    Eq. 60, ``Y°_bar + dY° = eta (Y^T_bar + dY^T)``, with eq. 61 for dY^T gives
    ``D dp - d = 0`` with ``D = eta dY^T/dp`` (rows -, +, -, + of dY^T/dp for eta =
    diag(-1, 1, -1, 1)) and ``d = Y°_bar + dY° - eta Y^T_bar``, eq. 63 as printed.
    ``Y0_bar``, ``YT_bar``: the ideal synergy's phase vectors at the beginning and end of the
    half period; ``dY0``: the measured deviation at the beginning; eta: ``synergy.ETA``.
    """
    eta = _eta(eta)
    G = np.asarray(dYT_dp, float)
    if G.ndim != 2 or G.shape[0] != eta.shape[0]:
        raise ValueError(f'dY^T/dp must be ({eta.shape[0]}, s), got {G.shape}')
    D = eta @ G
    d = np.asarray(Y0_bar, float) + np.asarray(dY0, float) - eta @ np.asarray(YT_bar, float)
    return D, d


def parameter_increment(D: ArrayLike, d: ArrayLike, weights: ArrayLike | None = None,
                        rcond: float = 1e-10) -> np.ndarray:
    """Return dp = (D'D)^-1 D'd (eq. 65): the minimum of J = (D dp - d)'(D dp - d) (eq. 64).

    Solved with ``numpy.linalg.lstsq`` (with s = 4 parameters this is eq. 62 solved exactly).
    ``weights`` (one per phase coordinate, optional) weigh the rows: J = sum w (D dp - d)^2,
    since angles and rates have different units.  Raises :class:`SingularSystemError` when D
    has rank below s (singular values below ``rcond`` times the largest).
    """
    D, d = np.asarray(D, float), np.asarray(d, float)
    if D.ndim != 2 or D.shape[0] != len(d):
        raise ValueError(f'D must be ({len(d)}, s), got {D.shape}')
    if not (np.all(np.isfinite(D)) and np.all(np.isfinite(d))):
        raise ValueError('D and d must be finite')
    if weights is not None:
        w = np.sqrt(np.asarray(weights, float))
        D, d = D * w[:, None], d * w
    dp, _, rank, sv = np.linalg.lstsq(D, d, rcond=rcond)
    if rank < D.shape[1]:
        raise SingularSystemError(
            f'eq. 65: D\'D is singular (rank {rank} < {D.shape[1]} parameters; singular values '
            f'{np.array2string(sv, precision=3)}): the parameters do not move the phase vector '
            f'independently')
    return dp


def phase_parameters(p_o: ArrayLike, D: ArrayLike, d: ArrayLike,
                     weights: ArrayLike | None = None) -> np.ndarray:
    """Return p^A = p_o + dp (eq. 66), dp of eq. 65."""
    return np.asarray(p_o, float) + parameter_increment(D, d, weights)


class IterationStatus(enum.Enum):
    """How :func:`iterate_parameters` ended."""

    CONVERGED = 'converged'               #: |dp| <= tol: p is the least-squares point
    MAX_ITERATIONS = 'max_iterations'     #: not converged within max_iter
    SINGULAR = 'singular'                 #: D'D singular at an iterate (eq. 65)
    DIVERGED = 'diverged'                 #: an iterate or D, d became non-finite


@dataclass
class IterationResult:
    """The outcome of the damped iteration of eq. 67."""

    p: np.ndarray                  #: the last iterate p_i^A
    status: IterationStatus
    iterations: int                #: number of evaluations of (D, d) that gave a step
    step: float                    #: max |dp_i| of the last increment (before damping)
    J: float                       #: (D dp - d)'(D dp - d) of eq. 64 at the last iteration
    history: list = field(default_factory=list)   #: p_0, p_1, ..., the iterates
    message: str = ''

    @property
    def converged(self) -> bool:
        """Return True if the iteration converged."""
        return self.status is IterationStatus.CONVERGED


def iterate_parameters(system: Callable[[np.ndarray], tuple], p_start: ArrayLike,
                       eps: float = 1.0, tol: float = 1e-8, max_iter: int = 50,
                       weights: ArrayLike | None = None,
                       clip: Callable[[np.ndarray], np.ndarray] | None = None
                       ) -> IterationResult:
    """Iterate ``p_i = p_{i-1} + eps dp_i`` (eq. 67) until |dp_i| <= tol.

    ``system(p)`` returns (D, d) of eq. 63 linearized at p (for a library:
    :meth:`SynergyLibrary.phase_system`); dp_i is eq. 65 at p_{i-1}.  ``eps`` in (0, 1] is the
    damping multiplier: eps = 1 is eq. 66 repeated (Gauss-Newton), a smaller eps converges
    more slowly (by the factor 1 - eps per step on a linear problem) but from farther away.
    Convergence is judged on the undamped increment (max |dp_i| <= tol), so it means that p is
    a least-squares point of eq. 64, not merely that the steps are small.  ``clip``
    (optional, e.g. ``Coverage.clip``) keeps each iterate in the working region.
    """
    if not 0.0 < eps <= 1.0:
        raise ValueError(f'eq. 67: eps must be in (0, 1], got {eps}')
    if max_iter < 1:
        raise ValueError(f'max_iter must be at least 1, got {max_iter}')
    p = np.asarray(p_start, float).copy()
    history = [p.copy()]
    step, J = math.inf, math.inf
    for i in range(1, max_iter + 1):
        D, d = system(p)
        D, d = np.asarray(D, float), np.asarray(d, float)
        if not (np.all(np.isfinite(D)) and np.all(np.isfinite(d))):
            return IterationResult(p, IterationStatus.DIVERGED, i - 1, step, J, history,
                                   f'D or d is not finite at iteration {i}')
        try:
            dp = parameter_increment(D, d, weights)
        except SingularSystemError as exc:
            return IterationResult(p, IterationStatus.SINGULAR, i - 1, step, J, history,
                                   str(exc))
        r = D @ dp - d
        if weights is not None:
            r = r * np.sqrt(np.asarray(weights, float))
        J = float(r @ r)
        step = float(np.max(np.abs(dp))) if dp.size else 0.0
        if step <= tol:
            return IterationResult(p, IterationStatus.CONVERGED, i, step, J, history,
                                   f'converged after {i} iterations')
        p = p + eps * dp
        if clip is not None:
            p = np.asarray(clip(p), float)
        if not np.all(np.isfinite(p)):
            return IterationResult(p, IterationStatus.DIVERGED, i, step, J, history,
                                   f'the iterate is not finite after {i} iterations')
        history.append(p.copy())
    return IterationResult(p, IterationStatus.MAX_ITERATIONS, max_iter, step, J, history,
                           f'no convergence in {max_iter} iterations (last |dp| = {step:.3g})')


# ---------------------------------------------------------------------------------------------
# A library of synergies synthesized ahead over an (S, T) grid


def read_meta(path) -> dict:
    """Return the ``meta`` of a synergy file without loading its arrays (numpy and json only)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z['meta']))
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f'{path}: not a biped_control synergy file ({exc})') from None


@dataclass(frozen=True)
class LibraryPoint:
    """One (S, T) of a library: its synergy file, or why there is none."""

    S: float
    T: float
    path: Path | None = None
    plausible: bool = False
    reason: str = ''
    Y0: tuple | None = None

    @property
    def p(self) -> np.ndarray:
        """Return (S, T)."""
        return np.array([self.S, self.T])

    @property
    def available(self) -> bool:
        """Return True if the point has a plausible synergy file."""
        return self.plausible and self.path is not None


@dataclass(frozen=True)
class Coverage:
    """What a library covers: its grid, the box of its synergies and the holes in it."""

    S_values: tuple         #: the grid's S values (every point named by the index)
    T_values: tuple         #: the grid's T values
    available: tuple        #: ((S, T), ...) with a plausible synergy
    missing: tuple          #: ((S, T, reason), ...): no synergy (no solution, or not listed)
    implausible: tuple      #: ((S, T, reason), ...): a synergy that breaks a plausibility bound
    S_range: tuple          #: (min, max) S of the available points
    T_range: tuple          #: (min, max) T of the available points

    def contains(self, p: ArrayLike) -> bool:
        """Return True if (S, T) lies in the box of the available points."""
        S, T = np.asarray(p, float)[:2]
        return bool(self.S_range[0] - _GRID_TOL <= S <= self.S_range[1] + _GRID_TOL
                    and self.T_range[0] - _GRID_TOL <= T <= self.T_range[1] + _GRID_TOL)

    def clip(self, p: ArrayLike) -> np.ndarray:
        """Return (S, T) clipped to the box of the available points (other entries kept)."""
        q = np.array(p, float)
        q[0] = min(max(q[0], self.S_range[0]), self.S_range[1])
        q[1] = min(max(q[1], self.T_range[0]), self.T_range[1])
        return q

    @property
    def complete(self) -> bool:
        """Return True if every grid point has a plausible synergy."""
        return not self.missing and not self.implausible


def _grid_index(values: Sequence[float], x: float) -> int | None:
    for i, v in enumerate(values):
        if abs(v - x) <= _GRID_TOL * max(1.0, abs(v)):
            return i
    return None


def _spacing(values: Sequence[float]) -> float:
    return float(np.median(np.diff(values))) if len(values) > 1 else 1.0


class SynergyLibrary:
    """Synergy files synthesized ahead over an (S, T) grid (eqs. 46-52, 59-63; Fig. 10).

    Built from an index (:meth:`from_index`, the shape of ``synthesize_gait``'s
    ``index.json``) or from files (:meth:`from_files`).  It finds the nearest stored synergy
    for an (S, T) (:meth:`nearest`, :meth:`synergy`), reports the coverage (:meth:`coverage`),
    and forms B_S, B_T (:meth:`family`) and dY^T/dp (:meth:`phase_sensitivity`) by differences
    of grid neighbours.  Only the index, the files' ``meta`` and their beta arrays are read
    (numpy only); :meth:`synergy` loads a whole :class:`biped_control.synthesis.synergy.Synergy`.
    """

    def __init__(self, points: Iterable[LibraryPoint], gait: str | None = None):
        """Index ``points`` (one per (S, T); an available one wins over a duplicate)."""
        best: dict = {}
        for pt in points:
            key = (round(pt.S, 9), round(pt.T, 9))
            if key not in best or (pt.available and not best[key].available):
                best[key] = pt
        if not best:
            raise ValueError('a synergy library needs at least one point')
        self.points = tuple(sorted(best.values(), key=lambda q: (q.T, q.S)))
        self.gait = gait
        self.S_values = tuple(sorted({round(q.S, 9) for q in self.points}))
        self.T_values = tuple(sorted({round(q.T, 9) for q in self.points}))
        self._grid = {(_grid_index(self.S_values, q.S), _grid_index(self.T_values, q.T)): q
                      for q in self.points}
        self._scale = (_spacing(self.S_values), _spacing(self.T_values))
        self._samples: dict = {}
        self._synergies: dict = {}
        self._phase: dict = {}

    # -- building ------------------------------------------------------------------------------

    @staticmethod
    def _point_from_file(path: Path, S=None, T=None, gait=None) -> LibraryPoint | None:
        meta = read_meta(path)
        if gait is not None and meta.get('gait') not in (None, gait):
            return None
        bad = meta.get('implausible_because') or []
        return LibraryPoint(float(meta['S'] if S is None else S),
                            float(meta['T'] if T is None else T), Path(path),
                            bool(meta.get('plausible', not bad)), '; '.join(bad),
                            tuple(meta['Y0']) if 'Y0' in meta else None)

    @classmethod
    def from_files(cls, paths: Iterable, gait: str | None = None) -> 'SynergyLibrary':
        """Return the library of these synergy files (S, T from their meta; ``gait`` filters)."""
        pts = [cls._point_from_file(Path(p), gait=gait) for p in paths]
        return cls([p for p in pts if p is not None], gait)

    @classmethod
    def from_index(cls, path, gait: str | None = None) -> 'SynergyLibrary':
        """Return the library of an index file.

        The index has the shape of ``synthesize_gait``'s ``index.json``: a JSON object whose
        entries with numbers ``S`` and ``T`` are grid points, each with a ``folder`` holding
        ``synergy.npz`` (or a ``file``), or an ``error`` (no periodic solution there).  Entries
        without S and T (``map``) are skipped, as are files and entries of another ``gait``.
        A list of ``st_map`` records (``map.json``: S, T, plausible, reason) is read as grid
        points without files.  Relative folders are looked up beside the index, then in the
        working directory.
        """
        path = Path(path)
        data = json.loads(path.read_text())
        entries = data if isinstance(data, list) else list(data.values())
        pts = []
        for e in entries:
            if not isinstance(e, Mapping) or not all(
                    isinstance(e.get(k), (int, float)) for k in ('S', 'T')):
                continue
            if gait is not None and e.get('gait') not in (None, gait):
                continue
            S, T = float(e['S']), float(e['T'])
            f = cls._resolve(path.parent, e)
            if f is not None:
                pt = cls._point_from_file(f, S, T, gait)
                if pt is not None:
                    pts.append(pt)
                continue
            reason = e.get('error') or e.get('reason') or (
                'synergy file not found' if ('folder' in e or 'file' in e)
                else 'no synergy file in the index')
            pts.append(LibraryPoint(S, T, None, False, str(reason)))
        return cls(pts, gait)

    @staticmethod
    def _resolve(base: Path, e: Mapping) -> Path | None:
        names = []
        if e.get('file'):
            names.append(Path(e['file']))
        if e.get('folder'):
            names.append(Path(e['folder']) / _SYNERGY_FILE)
        for nm in names:
            for cand in ((nm,) if nm.is_absolute() else
                         (base / nm, base / nm.parent.name / nm.name, nm)):
                if cand.is_file():
                    return cand
        return None

    def write_index(self, path) -> None:
        """Write the index (``synthesize_gait``'s shape, files relative to the index's folder)."""
        path = Path(path)
        out = {}
        for q in self.points:
            e = {'S': q.S, 'T': q.T}
            if self.gait:
                e['gait'] = self.gait
            if q.path is not None:
                f = Path(q.path).resolve()
                try:
                    rel = f.relative_to(path.parent.resolve())
                except ValueError:
                    rel = f
                if rel.name == _SYNERGY_FILE:
                    e['folder'] = str(rel.parent)
                else:
                    e['file'] = str(rel)
            else:
                e['error'] = q.reason or 'no synergy'
            out[_point_name(q.S, q.T)] = e
        path.write_text(json.dumps(out, indent=2))

    # -- looking up ----------------------------------------------------------------------------

    def coverage(self) -> Coverage:
        """Return the grid, the box of the available synergies and the missing points."""
        avail = [q for q in self.points if q.available]
        if not avail:
            raise ValueError('the library has no plausible synergy')
        missing = [(q.S, q.T, q.reason or 'no synergy') for q in self.points if q.path is None]
        for i, S in enumerate(self.S_values):
            for j, T in enumerate(self.T_values):
                if (i, j) not in self._grid:
                    missing.append((S, T, 'not in the index'))
        impl = [(q.S, q.T, q.reason or 'implausible') for q in self.points
                if q.path is not None and not q.plausible]
        Ss, Ts = [q.S for q in avail], [q.T for q in avail]
        return Coverage(self.S_values, self.T_values, tuple((q.S, q.T) for q in avail),
                        tuple(sorted(missing, key=lambda x: (x[1], x[0]))), tuple(impl),
                        (min(Ss), max(Ss)), (min(Ts), max(Ts)))

    def point(self, S: float, T: float) -> LibraryPoint:
        """Return the library's entry at exactly this S and T; KeyError if there is none."""
        key = (_grid_index(self.S_values, S), _grid_index(self.T_values, T))
        if None in key or key not in self._grid:
            raise KeyError(f'no grid point S = {S:g}, T = {T:g}')
        return self._grid[key]

    def nearest(self, S: float, T: float) -> LibraryPoint:
        """Return the available entry closest to S, T (distance in units of the grid spacing)."""
        avail = [q for q in self.points if q.available]
        if not avail:
            raise ValueError('the library has no plausible synergy')
        sS, sT = self._scale
        return min(avail, key=lambda q: (((q.S - S) / sS) ** 2 + ((q.T - T) / sT) ** 2,
                                         q.T, q.S))

    def synergy(self, S: float, T: float):
        """Return the :class:`synthesis.synergy.Synergy` nearest (S, T) (loaded once)."""
        q = self.nearest(S, T)
        if q.path not in self._synergies:
            from .synergy import Synergy
            self._synergies[q.path] = Synergy.load(q.path)
        return self._synergies[q.path]

    def samples(self, q: LibraryPoint) -> dict:
        """Return the point's t, beta, dbeta, ddbeta, T, S and angle names (numpy only)."""
        if q.path is None:
            raise ValueError(f'S = {q.S:g}, T = {q.T:g} has no synergy file')
        if q.path not in self._samples:
            try:
                with np.load(q.path, allow_pickle=False) as z:
                    meta = json.loads(str(z['meta']))
                    s = {k: np.array(z[k]) for k in ('t', 'beta', 'dbeta', 'ddbeta')}
            except (OSError, KeyError, ValueError) as exc:
                raise ValueError(f'{q.path}: not a biped_control synergy file ({exc})') from None
            s.update(S=float(meta['S']), T=float(meta['T']),
                     angles=tuple(meta.get('external_angles') or ()) or None)
            self._samples[q.path] = s
        return self._samples[q.path]

    def at_phases(self, q: LibraryPoint, n: int) -> tuple:
        """Return (beta, beta', beta'') of q at the phases k/n, k = 0..n-1 (light if q has n).

        With its own number of samples these are the stored arrays; otherwise the synergy's
        program is played (:meth:`synthesis.synergy.Synergy.evaluate`, the B of its anchor
        at each phase, the right-hand limits at the exchanges).
        """
        s = self.samples(q)
        if len(s['t']) == n:
            return s['beta'], s['dbeta'], s['ddbeta']
        from ..synergy_file import Synergy    # other sample counts: play the program
        syn = self._synergies.get(q.path) or Synergy.load(q.path)
        self._synergies[q.path] = syn
        u = np.arange(n) / n
        anchor = (u >= 0.5 - 1e-12).astype(int)
        tt = (u + 1e-12) * syn.period         # just past the exchange: the right-hand limits
        Bn = syn.B[anchor][:, :, :8]
        return tuple(np.einsum('kij,kj->ki', Bn, syn.evaluate(tt, nu)) for nu in range(3))

    def _neighbours(self, q: LibraryPoint, axis: int) -> list:
        i, j = _grid_index(self.S_values, q.S), _grid_index(self.T_values, q.T)
        out = []
        for k in (-1, 1):
            key = (i + k, j) if axis == 0 else (i, j + k)
            nb = self._grid.get(key)
            if nb is not None and nb.available:
                out.append(nb)
        return out

    def family(self, S: float, T: float, lower: str = 'differences') -> LinearFamily:
        """Return the linearized family of eq. 52 about the available entry closest to S, T.

        B_S, B_T by differences of the grid neighbours in S and in T (central where both are
        available, else one-sided): :func:`family_by_differences`.  ``lower='eq46'`` takes
        the lower part from eqs. 49-50 (:func:`family_eq46`) and only the upper part
        (:data:`UPPER_ANGLES`, eqs. 47-48, 51) from the differences, as the paper does; in
        this code's level gait eq. 46 holds exactly in T but only roughly in S (the legs'
        closure corrections are refitted for each S), so the default differences all angles.
        Raises ValueError when a direction has no available neighbour.
        """
        if lower not in ('differences', 'eq46'):
            raise ValueError(f"lower must be 'differences' or 'eq46', got {lower!r}")
        q = self.nearest(S, T)
        base = self.samples(q)
        n = len(base['t'])
        nbs = []
        for axis, name in enumerate(PARAMS):
            found = self._neighbours(q, axis)
            if not found:
                raise ValueError(f'no available neighbour in {name} of S = {q.S:g}, T = '
                                 f'{q.T:g}: B_{name} cannot be differenced')
            nbs.append([((nb.S, nb.T)[axis], *self.at_phases(nb, n)[:2]) for nb in found])
        fam = family_by_differences(base['t'], [q.S, q.T], base['beta'], base['dbeta'],
                                    base['ddbeta'], nbs, 1, PARAMS, base['angles'], base['T'])
        if lower == 'eq46':
            if base['angles'] is None:
                raise ValueError(f'{q.path}: no external angle names in the meta')
            legs = family_eq46(base['t'], q.S, q.T, base['beta'], base['dbeta'],
                               base['ddbeta'], base['angles'])
            fam = combine_families(legs, fam)
        return fam

    def phase_sensitivity(self, S: float, T: float) -> tuple:
        """Return (p_g, Y°_bar, Y^T_bar, dY^T/dp) at the available point p_g nearest (S, T).

        Y°_bar is the stored periodic initial state (meta ``Y0``, order :data:`PHASE_ORDER`),
        Y^T_bar = eta Y°_bar its end state, and dY^T/dp (4, 2) the differences of the
        neighbours' end states (eq. 61).
        """
        q = self.nearest(S, T)
        if q.path not in self._phase:
            eta = _eta(None)
            if q.Y0 is None:
                raise ValueError(f'{q.path}: no Y0 in the meta')
            Y0 = np.asarray(q.Y0, float)
            cols = []
            for axis, name in enumerate(PARAMS):
                found = [nb for nb in self._neighbours(q, axis) if nb.Y0 is not None]
                if not found:
                    raise ValueError(f'no available neighbour in {name} of S = {q.S:g}, T = '
                                     f'{q.T:g}: dY^T/d{name} cannot be differenced')
                cols.append(_difference(q.p[axis], eta @ Y0,
                                        [(nb.p[axis], eta @ np.asarray(nb.Y0)) for nb in found]))
            self._phase[q.path] = (q.p, Y0, eta @ Y0, np.stack(cols, axis=1))
        return self._phase[q.path]

    def phase_system(self, Y_measured: ArrayLike, eta: ArrayLike | None = None
                     ) -> Callable[[np.ndarray], tuple]:
        """Return p -> (D, d) of eq. 63 for a measured initial phase vector (eq. 67's input).

        At p the ideal synergy is taken to first order from the nearest stored one p_g:
        ``Y^T_bar(p) = Y^T_bar(p_g) + dY^T/dp (p - p_g)`` (eq. 61), Y°_bar(p) = eta Y^T_bar(p)
        (it repeats), and dY° = Y_measured - Y°_bar(p).  So the iteration re-linearizes at the
        stored synergy nearest each iterate.  ``Y_measured``: :func:`phase_vector` at the
        start of a half step.
        """
        eta = _eta(eta)
        Ym = np.asarray(Y_measured, float)

        def system(p):
            p = np.asarray(p, float)
            p_g, _, YT_g, dYT = self.phase_sensitivity(p[0], p[1])
            YT = YT_g + dYT @ (p - p_g)
            Y0 = eta @ YT
            return repeatability_system(dYT, Y0, YT, Ym - Y0, eta)
        return system


def _point_name(S: float, T: float) -> str:
    return f'S{S:.3f}_T{T:.3f}'


def build_library(bm, S_values: Sequence[float], T_values: Sequence[float], folder,
                  gait: str = 'level', gait_file: str | None = None, opts=None,
                  quick: bool = True, log=None, y0=None) -> SynergyLibrary:
    """Synthesize a synergy at every (S, T) of a grid into ``folder``; return the library.

    Continuation as in ``synthesize.st_map``: T in order, S outward from the value nearest 1,
    each solve starting from a neighbour's Y0; the first from ``y0`` (the Y0 of this gait's
    nominal synergy, when known; from rest when None).  Each point is written as
    ``folder/S<S>_T<T>/synergy.npz`` with its summary.json (no plots); a point without a
    periodic solution is an ``error`` entry, an implausible one is kept and marked
    (``meta['implausible_because']``).  ``quick``: 100 samples per half period and no
    playback check.  The index is ``folder/index.json``.  This runs the solver (minutes).
    """
    from .synergy import SynthesisError
    from .synthesize import synthesize_gait, write_outputs
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    S_values = [float(x) for x in S_values]
    centre = int(np.argmin([abs(x - 1.0) for x in S_values]))
    order = [centre] + [i for k in range(1, len(S_values))
                        for i in (centre - k, centre + k) if 0 <= i < len(S_values)]
    pts, y_row = [], y0
    for T in T_values:
        T = float(T)
        found: dict = {}
        for i in order:
            S = S_values[i]
            near = [k for k in (i - 1, i + 1) if k in found]
            y0 = found[near[0]] if near else y_row
            try:
                syn, prog = synthesize_gait(bm, gait, S, T, gait_file, opts, y0=y0,
                                            require_plausible=False, quick=quick)
            except SynthesisError as exc:
                pts.append(LibraryPoint(S, T, None, False, str(exc)))
                if log:
                    log(f'  library S = {S:.3f} T = {T:.3f}: none: {str(exc)[:80]}')
                continue
            found[i] = syn.meta['Y0']
            sub = folder / _point_name(S, T)
            write_outputs(syn, prog, bm, sub, make_plots=False)
            bad = syn.meta['implausible_because']
            pts.append(LibraryPoint(S, T, sub / _SYNERGY_FILE, bool(syn.meta['plausible']),
                                    '; '.join(bad), tuple(syn.meta['Y0'])))
            if log:
                log(f'  library S = {S:.3f} T = {T:.3f}: '
                    + ('plausible' if not bad else 'implausible: ' + '; '.join(bad)[:80]))
        if centre in found:
            y_row = found[centre]
    lib = SynergyLibrary(pts, gait)
    lib.write_index(folder / INDEX_NAME)
    return lib
