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

"""Tests of synthesis.replanning: a new ideal synergy for large deviations (eqs. 40-67).

Each result is checked against an independent computation: the least-squares (S, T) against a
brute-force search of the criterion J and against ``numpy.linalg.lstsq``, the linearized
family against the exact eq. 46 family, the iteration of eq. 67 against known roots and
``scipy.optimize.least_squares``.  The library tests use real leg programs (the level_flat
gait's KinematicProgram at each (S, T) of a grid, external angles through the model's B of
eq. 25) with a known synthetic upper body, and one real synthesis.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from biped_control.synthesis import replanning as rp

RNG_SEED = 20260512


# ---------------------------------------------------------------------------------------------
# helpers


def _fourier(n_angles: int, harmonics: int, seed: int):
    """Return beta(u), beta'(u), beta''(u) (derivatives in u) of a random periodic series."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(harmonics, n_angles)) / np.arange(1, harmonics + 1)[:, None] ** 2
    b = rng.normal(size=(harmonics, n_angles)) / np.arange(1, harmonics + 1)[:, None] ** 2
    a0 = rng.normal(size=n_angles)
    w = 2 * np.pi * np.arange(1, harmonics + 1)

    def f(u, nu=0):
        ph = np.multiply.outer(np.asarray(u, float), w)
        if nu == 0:
            return a0 + np.cos(ph) @ a + np.sin(ph) @ b
        if nu == 1:
            return np.sin(ph) @ (-w[:, None] * a) + np.cos(ph) @ (w[:, None] * b)
        return -(np.cos(ph) @ (w[:, None] ** 2 * a) + np.sin(ph) @ (w[:, None] ** 2 * b))
    return f


def _eq46(f, S: float, T: float, t):
    """Return (beta, beta', beta'') of eq. 46's member S f(t/T) at the times t."""
    u = np.asarray(t, float) / T
    return S * f(u), S * f(u, 1) / T, S * f(u, 2) / T ** 2


def _random_family(K=40, n=5, seed=RNG_SEED, scale_T=3.0):
    """Return a random LinearFamily (B_T larger than B_S, so that a_22 != a_11)."""
    rng = np.random.default_rng(seed)
    t = np.arange(K) * 1.0 / K
    B = rng.normal(size=(2, K, n))
    B[1] *= scale_T
    dB = rng.normal(size=(2, K, n))
    return rp.LinearFamily(t, rng.normal(size=(K, n)), rng.normal(size=(K, n)),
                           rng.normal(size=(K, n)), B, dB, [1.0, 1.0], 1.0)


def _grid_search(J, centre, half_width, n=81, levels=3):
    """Return the minimizer of J by nested brute-force grids (no derivatives, no algebra)."""
    c = np.asarray(centre, float)
    w = float(half_width)
    for _ in range(levels):
        xs = c[0] + np.linspace(-w, w, n)
        ys = c[1] + np.linspace(-w, w, n)
        vals = np.array([[J((x, y)) for y in ys] for x in xs])
        i, j = np.unravel_index(np.argmin(vals), vals.shape)
        c = np.array([xs[i], ys[j]])
        w = 2.0 * w / (n - 1)
    return c, w


# ---------------------------------------------------------------------------------------------
# eqs. 41-44, 53-57: the least-squares (S, T)


@pytest.mark.parametrize('c1', [0.0, 0.3])
def test_normal_equations_match_brute_force_and_lstsq(c1):
    """Check p^A of eqs. 54-57 against a brute-force search of J and against lstsq."""
    fam = _random_family()
    rng = np.random.default_rng(1)
    p_true = np.array([1.07, 0.93])
    beta, dbeta = fam.evaluate(p_true)
    beta = beta + 0.05 * rng.normal(size=beta.shape)      # a motion not in the family
    dbeta = dbeta + 0.05 * rng.normal(size=beta.shape)
    c0 = np.array([1.0, 2.0, 0.5, 1.0, 1.5])
    p = rp.nearest_parameters(fam, beta, dbeta, c0, c1)
    # brute force on J (eqs. 41-42) only
    best, res = _grid_search(lambda q: fam.criterion(q, beta, dbeta, c0, c1), fam.p0, 0.4)
    assert np.all(np.abs(p - best) <= res)
    assert fam.criterion(p, beta, dbeta, c0, c1) <= fam.criterion(best, beta, dbeta, c0, c1)
    assert abs(p[0] - p_true[0]) < 0.05 and abs(p[1] - p_true[1]) < 0.05
    # the same minimum by numpy.linalg.lstsq on the stacked residual e - G (p - p0)
    G = (c0 * fam.B + c1 * fam.dB).reshape(2, -1).T
    e = (c0 * (beta - fam.beta0) + c1 * (dbeta - fam.dbeta0)).ravel()
    dp = np.linalg.lstsq(G, e, rcond=None)[0]
    np.testing.assert_allclose(p, fam.p0 + dp, rtol=0, atol=1e-12)
    # eq. 44: the gradient of eq. 43 vanishes there
    ba, dba = fam.evaluate(p)
    grad = rp.criterion_gradient(beta, dbeta, ba, dba, fam.B, fam.dB, c0, c1)
    assert np.max(np.abs(grad)) < 1e-9 * np.sum(G ** 2)


def test_exact_recovery_and_the_printed_eq57():
    """Check exact recovery of a member, and that eq. 57 as printed (a_22 = a_11) fails."""
    fam = _random_family()
    p_true = np.array([0.91, 1.12])
    beta, dbeta = fam.evaluate(p_true)
    a, b = rp.normal_equations(fam, beta, dbeta, 1.0, 0.2)
    np.testing.assert_allclose(rp.solve_normal_equations(a, b), p_true, rtol=0, atol=1e-12)
    # a_22 differs from a_11 (B_T is three times B_S): the printed eq. 55 is wrong
    assert a[1, 1] > 4 * a[0, 0]
    assert np.allclose(a, a.T)
    # Cramer's rule with the corrected determinant (eq. 57 derived)
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    cramer = np.array([b[0] * a[1, 1] - b[1] * a[0, 1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det
    np.testing.assert_allclose(cramer, p_true, rtol=0, atol=1e-12)
    printed = rp.eq57_printed(a, b)
    assert np.max(np.abs(printed - p_true)) > 0.5


def test_criterion_gradient_of_a_nonlinear_family():
    """Check eq. 43 against numerical differentiation of J for the exact eq. 46 family."""
    f = _fourier(4, 5, seed=3)
    t = np.linspace(0.0, 0.9, 30)
    beta = f(t / 1.0) * 1.05 + 0.01
    dbeta = f(t / 1.0, 1) * 1.05 - 0.02
    c0, c1 = np.array([1.0, 0.5, 2.0, 1.0]), 0.1

    def member(p):
        S, T = p
        b, db, ddb = _eq46(f, S, T, t)
        # d/dS and d/dT of S f(t/T) and of its rate S f'(t/T)/T, at fixed t
        u = t / T
        B = np.stack([f(u), -S * (t / T ** 2)[:, None] * f(u, 1)])
        dB = np.stack([f(u, 1) / T,
                       -S * f(u, 1) / T ** 2 - S * (t / T ** 3)[:, None] * f(u, 2)])
        return b, db, B, dB

    p = np.array([0.97, 1.04])
    ba, dba, B, dB = member(p)
    grad = rp.criterion_gradient(beta, dbeta, ba, dba, B, dB, c0, c1)
    h = 1e-6
    num = []
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        jp = rp.criterion(beta, dbeta, *member(p + e)[:2], c0, c1)
        jm = rp.criterion(beta, dbeta, *member(p - e)[:2], c0, c1)
        num.append((jp - jm) / (2 * h))
    np.testing.assert_allclose(grad, num, rtol=1e-6)


def test_singular_family_is_refused():
    """Check a clear error when B_T is proportional to B_S, or zero (a window at t = 0)."""
    fam = _random_family()
    B = fam.B.copy()
    B[1] = 2.0 * B[0]
    dB = fam.dB.copy()
    dB[1] = 2.0 * dB[0]
    bad = rp.LinearFamily(fam.t, fam.beta0, fam.dbeta0, fam.ddbeta0, B, dB, fam.p0, 1.0)
    with pytest.raises(rp.SingularSystemError, match='singular'):
        rp.nearest_parameters(bad, fam.beta0, fam.dbeta0, 1.0, 0.1)
    # eq. 46's legs at the left heel strike: B_T = -(t/T) beta' = 0, so T is undetermined
    f = _fourier(5, 4, seed=5)
    t = np.arange(50) / 50
    legs = rp.family_eq46(t, 1.0, 1.0, *_eq46(f, 1.0, 1.0, t))
    one = legs.select([0])
    with pytest.raises(np.linalg.LinAlgError):
        rp.nearest_parameters(one, one.beta0 + 0.01, one.dbeta0, 1.0, 0.0)
    assert rp.nearest_parameters(legs.select(slice(5, 15)), *legs.select(slice(5, 15)).evaluate(
        [1.02, 0.99])) == pytest.approx([1.02, 0.99], abs=1e-10)


def test_time_shift_parameter():
    """Check the m = 3 form: a motion that lags by dt is recovered as dt, not as a change of T."""
    f = _fourier(5, 4, seed=7)
    t = np.arange(200) / 200 * 1.1
    fam = rp.family_eq46(t, 1.0, 1.1, *_eq46(f, 1.0, 1.1, t)).with_time_shift()
    assert fam.params == ('S', 'T', 'dt')
    lag = 0.004
    beta, dbeta, _ = _eq46(f, 1.0, 1.1, t - lag)
    p = rp.nearest_parameters(fam, beta, dbeta, 1.0, 0.05)
    assert p[2] == pytest.approx(lag, rel=1e-2)        # second order: 0.4 %
    assert abs(p[0] - 1.0) < 1e-3 and abs(p[1] - 1.1) < 1e-4
    # without the shift the lag is read as a longer period
    two = rp.nearest_parameters(rp.family_eq46(t, 1.0, 1.1, *_eq46(f, 1.0, 1.1, t)), beta,
                                dbeta, 1.0, 0.05)
    assert two[1] - 1.1 > 3e-3


# ---------------------------------------------------------------------------------------------
# eqs. 46-52: the family and its linearization


def test_differences_reproduce_eq46_and_the_printed_eq50_is_wrong():
    """Check B_S, B_T by differences against eqs. 49-50 (corrected) on the exact eq. 46 family."""
    f = _fourier(6, 6, seed=11)
    S0, T0, h = 1.1, 0.9, 1e-3
    t = np.arange(400) * T0 / 400
    base = _eq46(f, S0, T0, t)
    legs = rp.family_eq46(t, S0, T0, *base)
    u = t / T0            # the neighbours are stored at the same phases

    def at_phase(S, T):
        b, db, _ = _eq46(f, S, T, u * T)
        return b, db
    nbs = [[(S0 - h, *at_phase(S0 - h, T0)), (S0 + h, *at_phase(S0 + h, T0))],
           [(T0 - h, *at_phase(S0, T0 - h)), (T0 + h, *at_phase(S0, T0 + h))]]
    diff = rp.family_by_differences(t, [S0, T0], *base, nbs)
    np.testing.assert_allclose(diff.B, legs.B, rtol=0, atol=1e-9)
    np.testing.assert_allclose(diff.dB, legs.dB, rtol=0, atol=1e-5 * np.abs(legs.dB).max())
    # the exact derivative of S f(t/T) in T at fixed t
    exact_BT = -S0 * (t / T0 ** 2)[:, None] * f(t / T0, 1)
    np.testing.assert_allclose(legs.B[1], exact_BT, rtol=0, atol=1e-12)
    # eq. 50 as printed, -(t S°/T°^2) beta°(t/T°) without the derivative, is far off
    printed = -(t * S0 / T0 ** 2)[:, None] * f(t / T0)
    assert np.max(np.abs(printed - exact_BT)) > 0.5 * np.max(np.abs(exact_BT))
    # the linearization (eq. 52) is second-order accurate: halving the offset quarters the error
    errs = []
    for d in (0.02, 0.01):
        p = np.array([S0 + d, T0 - d])
        b_exact, db_exact, _ = _eq46(f, p[0], p[1], t)
        b_lin, db_lin = legs.evaluate(p)
        errs.append(np.max(np.abs(b_lin - b_exact)))
    assert 3.5 < errs[0] / errs[1] < 4.5


def test_combine_window_and_interpolation():
    """Check eq. 52's combination, windows that wrap, and interpolation that keeps the jumps."""
    rng = np.random.default_rng(2)
    K, n, P = 100, 3, 1.0
    t = np.arange(K) * P / K
    jump = np.where(t >= P / 2, 1.0, 0.0)[:, None]              # beta jumps at the exchange
    beta0 = np.sin(2 * np.pi * t)[:, None] * [1.0, 2.0, 3.0] + jump
    dbeta0 = 2 * np.pi * np.cos(2 * np.pi * t)[:, None] * [1.0, 2.0, 3.0]
    ang = ('a', 'trunk_pitch_abs', 'legs_roll')
    lower = rp.LinearFamily(t, beta0, dbeta0, 0 * beta0, rng.normal(size=(2, K, n)),
                            rng.normal(size=(2, K, n)), [1.0, 1.0], P, angles=ang)
    upper = rp.LinearFamily(t, beta0, dbeta0, 0 * beta0, rng.normal(size=(2, K, n)),
                            rng.normal(size=(2, K, n)), [1.0, 1.0], P, angles=ang)
    both = rp.combine_families(lower, upper)
    np.testing.assert_array_equal(both.B[:, :, 0], lower.B[:, :, 0])
    np.testing.assert_array_equal(both.B[:, :, 1:], upper.B[:, :, 1:])
    assert both.angle_subset(['legs_roll']).beta0.shape == (K, 1)
    w = both.window(-0.05, 0.05)                      # wraps around the left heel strike
    np.testing.assert_allclose(w.t, np.r_[t[95:], t[:5]])
    assert len(both.window(0.2, 0.3).t) == 10
    # at the sample times the interpolation is exact; just before T/2 it extends the first half
    at = both.at(t[[10, 60]])
    np.testing.assert_allclose(at.beta0, beta0[[10, 60]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(at.B, both.B[:, [10, 60]], rtol=0, atol=1e-12)
    q = both.at([0.4995, 0.5005]).beta0
    first = np.sin(2 * np.pi * 0.4995) * np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(q[0], first, atol=1e-3)            # no blend with the jump
    np.testing.assert_allclose(q[1], np.sin(2 * np.pi * 0.5005) * np.array([1.0, 2.0, 3.0])
                               + 1.0, atol=1e-3)


# ---------------------------------------------------------------------------------------------
# eq. 45: the gradual return


def test_return_schedule_end_points_and_clipping():
    """Check p* = p^A at lambda = 0 and p° at 1, the linear ramp, the steps and the clipping."""
    pa, po = np.array([1.3, 0.8]), np.array([1.0, 1.0])
    s = rp.ReturnSchedule(pa, po, duration=2.0, start=5.0)
    np.testing.assert_allclose(s.at(4.0), pa)
    np.testing.assert_allclose(s.at(5.0), pa)
    np.testing.assert_allclose(s.at(6.0), 0.5 * (pa + po))
    np.testing.assert_allclose(s.at(7.0), po)
    np.testing.assert_allclose(s.at(100.0), po)
    assert not s.done(6.9) and s.done(7.0)
    np.testing.assert_allclose(s.at([5.0, 7.0]), [pa, po])
    st = s.steps(4)
    np.testing.assert_allclose(st[0], pa)
    np.testing.assert_allclose(st[-1], po)
    np.testing.assert_allclose(np.diff(st, axis=0), np.tile((po - pa) / 4, (4, 1)))
    np.testing.assert_allclose(rp.working_point(pa, po, 0.25), pa + 0.25 * (po - pa))
    with pytest.raises(ValueError):
        rp.working_point(pa, po, 1.5)
    with pytest.raises(ValueError):
        rp.ReturnSchedule(pa, po, duration=0.0)
    cov = rp.Coverage((0.9, 1.0, 1.1), (0.9, 1.0, 1.1), ((1.0, 1.0),), (), (), (0.9, 1.1),
                      (0.9, 1.1))
    c = rp.ReturnSchedule(pa, po, duration=1.0, coverage=cov)
    np.testing.assert_allclose(c.at(0.0), [1.1, 0.9])          # p^A clipped into the box
    assert all(cov.contains(p) for p in c.steps(10))
    with pytest.raises(ValueError, match='coverage'):
        rp.ReturnSchedule(pa, [2.0, 1.0], duration=1.0, coverage=cov)


# ---------------------------------------------------------------------------------------------
# eqs. 59-67: the phase-vector method


def test_repeatability_system_is_eq63_and_solves_eq60():
    """Check D and d element by element against eq. 63, and that dp of eq. 65 satisfies eq. 60."""
    from biped_control.synthesis.synergy import ETA
    rng = np.random.default_rng(4)
    G = rng.normal(size=(4, 4))               # dY^T/dp, s = 4: eq. 62 is solved exactly
    Y0, YT, dY0 = rng.normal(size=4), rng.normal(size=4), 0.1 * rng.normal(size=4)
    D, d = rp.repeatability_system(G, Y0, YT, dY0)
    np.testing.assert_array_equal(D, np.array([-G[0], G[1], -G[2], G[3]]))
    np.testing.assert_allclose(d, [Y0[0] + dY0[0] + YT[0], Y0[1] + dY0[1] - YT[1],
                                   Y0[2] + dY0[2] + YT[2], Y0[3] + dY0[3] - YT[3]])
    dp = rp.parameter_increment(D, d)
    # eq. 60: Y°_bar + dY° = eta (Y^T_bar + dY^T), dY^T by eq. 61
    np.testing.assert_allclose(Y0 + dY0, ETA @ (YT + rp.end_state_change(G, dp)), atol=1e-12)
    # s = 2 < 4: eq. 65 is the least-squares solution, (D'D)^-1 D'd
    D2 = D[:, :2]
    np.testing.assert_allclose(rp.parameter_increment(D2, d),
                               np.linalg.inv(D2.T @ D2) @ D2.T @ d, rtol=1e-12)
    np.testing.assert_allclose(rp.phase_parameters([1.0, 1.0], D2, d),
                               1.0 + np.linalg.solve(D2.T @ D2, D2.T @ d), rtol=1e-12)
    w = np.array([1.0, 4.0, 0.25, 1.0])
    Dw, dw = D2 * np.sqrt(w)[:, None], d * np.sqrt(w)
    np.testing.assert_allclose(rp.parameter_increment(D2, d, w),
                               np.linalg.solve(Dw.T @ Dw, Dw.T @ dw), rtol=1e-12)
    with pytest.raises(rp.SingularSystemError, match='rank'):
        rp.parameter_increment(np.c_[D2[:, 0], 3 * D2[:, 0]], d)
    np.testing.assert_allclose(rp.phase_vector(0.1, 0.2, 0.3, 0.4, 'r'), [-0.1, 0.2, -0.3, 0.4])


def _atan_system(a):
    """Return p -> (D, d) for Y(p) = (atan(p - a), 0.1 (p - a)) and a measured Y = 0."""
    def system(p):
        x = np.asarray(p, float) - a
        Y = np.r_[np.arctan(x), 0.1 * x]
        D = np.vstack([np.diag(1.0 / (1.0 + x * x)), 0.1 * np.eye(2)])
        return D, -Y
    return system


def test_damped_iteration_converges_to_the_root():
    """Check eq. 67: eps = 1 diverges from far away, eps = 0.5 converges to the known root."""
    a = np.array([1.0, 0.9])
    start = a + [2.0, -2.2]
    undamped = rp.iterate_parameters(_atan_system(a), start, eps=1.0, max_iter=30)
    assert not undamped.converged
    assert undamped.status in (rp.IterationStatus.DIVERGED, rp.IterationStatus.MAX_ITERATIONS)
    damped = rp.iterate_parameters(_atan_system(a), start, eps=0.5, tol=1e-10, max_iter=100)
    assert damped.converged and damped.status is rp.IterationStatus.CONVERGED
    np.testing.assert_allclose(damped.p, a, rtol=0, atol=1e-9)
    assert damped.J < 1e-18
    np.testing.assert_allclose(damped.history[0], start)
    assert len(damped.history) == damped.iterations


def test_damping_factor_on_a_linear_problem():
    """Check that on a linear problem each step of eq. 67 shrinks the error by 1 - eps."""
    rng = np.random.default_rng(6)
    D0 = rng.normal(size=(4, 2))
    p_true = np.array([1.05, 0.95])

    def system(p):
        return D0, D0 @ (p_true - p)
    for eps in (1.0, 0.5, 0.25):
        res = rp.iterate_parameters(system, [1.0, 1.0], eps=eps, tol=1e-9, max_iter=200)
        assert res.converged
        err = [np.max(np.abs(h - p_true)) for h in res.history]
        if eps == 1.0:
            assert len(res.history) == 2 and err[1] < 1e-12
        else:
            np.testing.assert_allclose(np.array(err[1:6]) / np.array(err[:5]), 1 - eps,
                                       rtol=1e-6)
            assert res.iterations == math.ceil(math.log(1e-9 / 0.05) / math.log(1 - eps)) + 1


def test_iteration_reaches_the_least_squares_point():
    """Check eq. 67 with an inconsistent nonlinear Y(p) against scipy's least_squares."""
    from scipy.optimize import least_squares
    Ym = np.array([1.3, 0.4, 0.2, 2.1])

    def Y(p):
        return np.array([p[0] ** 2, p[0] * p[1], np.sin(p[1]), p[0] + p[1]])

    def system(p):
        D = np.array([[2 * p[0], 0.0], [p[1], p[0]], [0.0, np.cos(p[1])], [1.0, 1.0]])
        return D, Ym - Y(p)
    res = rp.iterate_parameters(system, [1.0, 1.0], eps=1.0, tol=1e-12, max_iter=100)
    ref = least_squares(lambda p: Y(p) - Ym, [1.0, 1.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert res.converged
    np.testing.assert_allclose(res.p, ref.x, rtol=0, atol=1e-8)
    assert res.J == pytest.approx(2 * ref.cost, rel=1e-6)
    # the status says when it is not reached, and when D'D is singular
    short = rp.iterate_parameters(system, [1.0, 1.0], eps=0.1, max_iter=3)
    assert short.status is rp.IterationStatus.MAX_ITERATIONS and not short.converged
    sing = rp.iterate_parameters(lambda p: (np.ones((4, 2)), np.ones(4)), [1.0, 1.0])
    assert sing.status is rp.IterationStatus.SINGULAR and 'rank' in sing.message


# ---------------------------------------------------------------------------------------------
# the library: real leg programs with a known upper body


GRID_S = (0.95, 1.0, 1.05)
GRID_T = (0.95, 1.0, 1.05)
N_HALF = 100


def _upper(S, T, t):
    """Return (theta, psi) and two time derivatives of a known upper body at (S, T)."""
    a_th = 0.05 + 0.02 * (S - 1) - 0.03 * (T - 1) + 0.05 * (S - 1) ** 2
    a_ps, c_ps = 0.03 + 0.01 * (S - 1) + 0.02 * (T - 1), 0.02 - 0.01 * (S - 1)
    w = 2 * np.pi / T
    th = [a_th * np.sin(w * t), a_th * w * np.cos(w * t), -a_th * w * w * np.sin(w * t)]
    ps = [c_ps + a_ps * np.sin(2 * w * t + 0.3), 2 * w * a_ps * np.cos(2 * w * t + 0.3),
          -4 * w * w * a_ps * np.sin(2 * w * t + 0.3)]
    return th, ps


def _Y0(S, T):
    th, ps = _upper(S, T, 0.0)
    return np.array([th[0], ps[0], th[1], ps[1]])


def _program(bm, S, T):
    """Return the real leg program of the level_flat gait at (S, T)."""
    from biped_control.synthesis.gait import KinematicProgram, load_gait
    return KinematicProgram(bm, load_gait('level_flat'), S=S, T=T)


def _motion(prog, Bpair, t):
    """Return phi, dphi, ddphi and the external beta, dbeta, ddbeta of a program at times t."""
    from biped_control.plant.model import COORDS
    S, T = prog.S, prog.T
    phi = [np.zeros((len(t), 8)) for _ in range(3)]
    legs = prog.legs_all(t)
    th, ps = _upper(S, T, t)
    for k in range(3):
        phi[k][:, :6] = legs[k]
        phi[k][:, COORDS.index('frontal')] = th[k]
        phi[k][:, COORDS.index('trunk_pitch')] = ps[k]
    anchor = (np.mod(t, T) >= T / 2 - 1e-12).astype(int)
    Bn = Bpair[anchor][:, :, :8]
    return phi, [np.einsum('kij,kj->ki', Bn, x) for x in phi], anchor


def _fake_synergy(bm, Bpair, S, T, plausible=True):
    """Return a Synergy of the real legs at (S, T) and the known upper body (no dynamics)."""
    from biped_control.synthesis.synergy import FORMAT_VERSION, Synergy
    from biped_control.synthesis.zmp import EXTERNAL_ANGLES
    n = 2 * N_HALF
    t = np.arange(n) * T / n
    prog = _program(bm, S, T)
    phi, beta, anchor = _motion(prog, Bpair, t)
    end = _motion(prog, Bpair, np.array([T / 2 - 1e-9, T - 1e-9]))[0][2]
    meta = {'format_version': FORMAT_VERSION, 'gait': 'level_flat', 'S': S, 'T': T,
            'Y0': _Y0(S, T).tolist(), 'Y_order': list(rp.PHASE_ORDER),
            'external_angles': list(EXTERNAL_ANGLES), 'plausible': plausible,
            'implausible_because': [] if plausible else ['|psi| too large (test)']}
    z3, z8 = np.zeros((n, 3)), np.zeros((n, 8))
    return Synergy(meta, t, *phi, *beta, z3, z3, anchor, z3, np.ones(n), z8,
                   np.zeros((n, 8, 10)), Bpair, np.zeros((n, 2), int), end)


@pytest.fixture(scope='module')
def model():
    """Return the biped model and its B of eq. 25 for both anchors."""
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.zmp import ZmpDynamics
    bm = BipedModel()
    zd = ZmpDynamics(bm)
    return bm, np.stack([zd.external_matrix('l'), zd.external_matrix('r')])


@pytest.fixture(scope='module')
def library_dir(tmp_path_factory, model):
    """Write a 3 x 3 library; (1.05, 1.05) has no solution, (0.95, 0.95) is implausible."""
    bm, Bpair = model
    folder = tmp_path_factory.mktemp('library')
    pts = []
    for T in GRID_T:
        for S in GRID_S:
            if (S, T) == (1.05, 1.05):
                pts.append(rp.LibraryPoint(S, T, None, False, 'no periodic solution (test)'))
                continue
            sub = folder / f'S{S:.3f}_T{T:.3f}'
            sub.mkdir()
            _fake_synergy(bm, Bpair, S, T, plausible=(S, T) != (0.95, 0.95)).save(
                sub / 'synergy.npz')
            pts.append(rp.LibraryPoint(S, T, sub / 'synergy.npz', (S, T) != (0.95, 0.95)))
    rp.SynergyLibrary(pts, 'level_flat').write_index(folder / 'index.json')
    return folder


def test_library_index_and_coverage(library_dir):
    """Check the index round trip, the coverage with its holes, and the nearest synergy."""
    lib = rp.SynergyLibrary.from_index(library_dir / 'index.json', gait='level_flat')
    entries = json.loads((library_dir / 'index.json').read_text())
    assert entries['S1.000_T1.000']['folder'] == 'S1.000_T1.000'
    assert entries['S1.050_T1.050']['error'] == 'no periodic solution (test)'
    cov = lib.coverage()
    assert cov.S_values == GRID_S and cov.T_values == GRID_T
    assert [m[:2] for m in cov.missing] == [(1.05, 1.05)]
    assert cov.missing[0][2] == 'no periodic solution (test)'
    assert [m[:2] for m in cov.implausible] == [(0.95, 0.95)]
    assert 'psi' in cov.implausible[0][2] and not cov.complete
    assert len(cov.available) == 7
    assert cov.S_range == (0.95, 1.05) and cov.T_range == (0.95, 1.05)
    np.testing.assert_allclose(cov.clip([1.2, 0.5]), [1.05, 0.95])
    # nearest in units of the grid spacing, skipping the missing and implausible points
    assert (lib.nearest(1.06, 1.045).S, lib.nearest(1.06, 1.045).T) == (1.05, 1.0)
    assert (lib.nearest(0.94, 0.96).S, lib.nearest(0.94, 0.96).T) == (0.95, 1.0)
    assert (lib.nearest(1.01, 0.99).S, lib.nearest(1.01, 0.99).T) == (1.0, 1.0)
    syn = lib.synergy(1.01, 0.99)
    assert syn.meta['S'] == 1.0 and syn.meta['T'] == 1.0 and syn.beta.shape == (2 * N_HALF, 10)
    # another gait filters everything out; the files' meta alone gives the same points
    with pytest.raises(ValueError, match='at least one point'):
        rp.SynergyLibrary.from_index(library_dir / 'index.json', gait='upstairs')
    files = sorted(library_dir.glob('*/synergy.npz'))
    assert len(rp.SynergyLibrary.from_files(files).coverage().available) == 7
    # synthesize_gait's index.json shape: {gait: {folder, S, T, J}, map: {...}}
    (library_dir / 'cli.json').write_text(json.dumps({
        'level_flat': {'folder': 'out/synergy/S1.000_T1.000', 'S': 1.0, 'T': 1.0, 'J': 1e-11},
        'map': {'points': 20, 'plausible': 18}}))
    cli = rp.SynergyLibrary.from_index(library_dir / 'cli.json')
    assert len(cli.points) == 1 and cli.points[0].available


def test_library_family_recovers_a_measured_member(library_dir, model):
    """Check B_S, B_T of the library and the recovery of (S, T) of a motion between the points."""
    bm, Bpair = model
    lib = rp.SynergyLibrary.from_index(library_dir / 'index.json')
    fam = lib.family(1.0, 1.0)
    assert fam.angles[4] == 'trunk_pitch_abs' and fam.B.shape == (2, 2 * N_HALF, 10)
    # B_S is the central difference of the neighbours' stored beta (same T, same times)
    b_lo = lib.samples(lib.point(0.95, 1.0))['beta']
    b_hi = lib.samples(lib.point(1.05, 1.0))['beta']
    np.testing.assert_allclose(fam.B[0], (b_hi - b_lo) / 0.1, rtol=0, atol=1e-12)
    # another sample count: the program is played at the phases (exact at the samples)
    q = lib.point(1.0, 1.05)
    s = lib.samples(q)
    for got, want in zip(lib.at_phases(q, N_HALF), (s['beta'], s['dbeta'], s['ddbeta'])):
        np.testing.assert_allclose(got, want[::2], rtol=0, atol=1e-9 * np.abs(want).max())
    # a measured motion: the real legs and the known upper body at (1.02, 1.015), over the
    # single support of the left foot (both on the left anchor)
    p_true = np.array([1.02, 1.015])
    win = fam.window(0.12, 0.45)
    _, (beta, dbeta, _), _ = _motion(_program(bm, *p_true), Bpair, win.t)
    c0, c1 = 1.0, 0.05
    p = rp.nearest_parameters(win, beta, dbeta, c0, c1)
    best, res = _grid_search(lambda q: win.criterion(q, beta, dbeta, c0, c1), win.p0, 0.1)
    assert np.all(np.abs(p - best) <= res)
    # the linearization about (1, 1) leaves an error well below the offset of the motion
    assert np.max(np.abs(p - p_true)) < 2e-3, p
    assert np.max(np.abs(win.p0 - p_true)) > 0.015
    # the eq. 46 variant: the legs from eqs. 49-50, the upper part from the differences
    paper = lib.family(1.0, 1.0, lower='eq46')
    up = [fam.angles.index(a) for a in rp.UPPER_ANGLES]
    np.testing.assert_array_equal(paper.B[:, :, up], fam.B[:, :, up])


def test_library_phase_vector_method(library_dir):
    """Check dY^T/dp of the library against the known upper body, then eqs. 65-67 on it."""
    from biped_control.synthesis.synergy import ETA
    lib = rp.SynergyLibrary.from_index(library_dir / 'index.json')
    p_g, Y0, YT, dYT = lib.phase_sensitivity(1.0, 1.0)
    np.testing.assert_allclose(p_g, [1.0, 1.0])
    np.testing.assert_allclose(YT, ETA @ _Y0(1.0, 1.0))
    h = 1e-6
    exact = np.stack([(ETA @ (_Y0(1 + h, 1) - _Y0(1 - h, 1))) / (2 * h),
                      (ETA @ (_Y0(1, 1 + h) - _Y0(1, 1 - h))) / (2 * h)], axis=1)
    np.testing.assert_allclose(dYT, exact, rtol=5e-3, atol=1e-6)
    # the measured initial state of the member (1.03, 0.98): eq. 66 once, then eq. 67
    p_true = np.array([1.03, 0.98])
    system = lib.phase_system(_Y0(*p_true))
    D, d = system(np.array([1.0, 1.0]))
    np.testing.assert_allclose(d, _Y0(*p_true) - _Y0(1.0, 1.0), atol=1e-15)
    one = rp.phase_parameters([1.0, 1.0], D, d)
    res = rp.iterate_parameters(system, [1.0, 1.0], eps=1.0, tol=1e-10,
                                clip=lib.coverage().clip)
    assert res.converged
    np.testing.assert_allclose(res.history[1], one)
    assert np.max(np.abs(res.p - p_true)) < 2e-3, res.p


def test_build_library_with_a_real_synthesis(tmp_path):
    """Check build_library on the level_flat gait: one solution, one S refused at once."""
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.synergy import SolverOptions
    opts = SolverOptions(rtol=1e-8, atol=1e-10, j_tol=1e-7, fd_rtol=1e-6)
    lib = rp.build_library(BipedModel(), [1.0, 5.0], [1.0], tmp_path, 'level_flat', opts=opts)
    again = rp.SynergyLibrary.from_index(tmp_path / 'index.json', gait='level_flat')
    cov = again.coverage()
    assert cov.available == ((1.0, 1.0),) == lib.coverage().available
    assert [m[:2] for m in cov.missing] == [(5.0, 1.0)] and 'S = 5' in cov.missing[0][2]
    syn = again.synergy(1.0, 1.0)
    assert syn.meta['solver']['J'] < 1e-7 and syn.meta['gait'] == 'level_flat'
    assert (tmp_path / 'S1.000_T1.000' / 'summary.json').is_file()
    with pytest.raises(ValueError, match='no available neighbour'):
        again.family(1.0, 1.0)
