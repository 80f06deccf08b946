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

"""Tests of biped_control.blocks.compensation: eqs. 19-30 and a closed-loop check."""

import numpy as np
import pytest

from biped_control.blocks import compensation as cp
from biped_control.plant.model import BipedModel, COORDS
from biped_control.blocks.transducer import perturbation_directions, SUPPORT_BETAS
from biped_control.synthesis.zmp import ZmpDynamics

C0, C1, C2, TAU = 100.0, 20.0, 1.0, 0.05


def _nominal(t):
    """Return a smooth 3-angle ideal synergy and its first two derivatives at ``t``."""
    w = np.array([2.0, 3.0, 5.0])
    a = np.array([0.3, -0.2, 0.1])
    return a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)


def test_eq24_zeroes_the_criterion_of_eq23():
    """Check eq. 24 against eq. 23 solved numerically (J(t2) affine in beta''(t1))."""
    rng = np.random.default_rng(0)
    b, db = rng.normal(size=4), rng.normal(size=4)
    bn, dbn, ddbn = rng.normal(size=4), rng.normal(size=4), rng.normal(size=4)
    c0, c1, c2 = rng.uniform(0.5, 3.0, (3, 4))
    for second in (False, True):
        def j_t2(dd):
            b2 = b + db * TAU + (0.5 * dd * TAU ** 2 if second else 0.0)    # eqs. 21-22
            return cp.criterion(b2, db + dd * TAU, dd, bn, dbn, ddbn, c0, c1, c2)
        j0, j1 = j_t2(np.zeros(4)), j_t2(np.ones(4))
        ref = -j0 / (j1 - j0)
        dd = cp.demanded_accelerations(b, db, bn, dbn, ddbn, c0, c1, c2, TAU, second)
        np.testing.assert_allclose(dd, ref, rtol=1e-12)
        np.testing.assert_allclose(j_t2(dd), 0.0, atol=1e-12)
    with pytest.raises(ValueError):
        cp.demanded_accelerations(b, db, bn, dbn, ddbn, 1.0, 0.0, 0.0, TAU)
    with pytest.raises(ValueError):
        cp.demanded_accelerations(b, db, bn, dbn, ddbn, 1.0, 1.0, 1.0, 0.0)


def test_on_the_ideal_synergy_the_moments_vanish():
    """Check dM = 0 when beta = beta° (nominal at t2 from eqs. 21-22, or exact with 2nd order)."""
    rng = np.random.default_rng(1)
    A, B = rng.normal(size=(3, 4)), np.eye(4) + np.triu(rng.normal(size=(4, 4)), 1)
    b, db, dd = rng.normal(size=4), rng.normal(size=4), rng.normal(size=4)
    comp = cp.Compensator(C0, C1, C2, TAU, A, B)
    bn2, dbn2 = b + db * TAU, db + dd * TAU                      # eq. 21
    np.testing.assert_allclose(comp.moments(b, db, bn2, dbn2, dd), 0.0, atol=1e-12)
    assert comp.criterion(b, db, dd, b, db, dd) == pytest.approx(np.zeros(4))
    comp2 = cp.Compensator(C0, C1, C2, TAU, lambda t: A, B, second_order=True)
    bn2 = b + db * TAU + 0.5 * dd * TAU ** 2                     # exact, constant acceleration
    np.testing.assert_allclose(comp2.moments(b, db, bn2, dbn2, dd, t=0.3), 0.0, atol=1e-10)
    # eqs. 26-30 chain
    ddb = rng.normal(size=4)
    np.testing.assert_allclose(cp.compensating_moments(A, B, ddb), A @ np.linalg.solve(B, ddb))
    np.testing.assert_allclose(B @ cp.internal_accelerations(B, ddb), ddb)
    with pytest.raises(ValueError):
        cp.Compensator(C0, C1, C2, TAU, A.T, B)


def _quadratic(t):
    """Return a constant-acceleration ideal synergy (eq. 22 holds exactly)."""
    a = np.array([1.5, -0.8, 0.4])
    v = np.array([0.3, 0.1, -0.2])
    return 0.5 * a * t * t + v * t, a * t + v, a


def _closed_loop(nominal, comp, on=True, t_end=3.0, dt=1e-3):
    """Simulate A phi*'' = M_nom + dM, beta = B phi* from a deviated start; return |J|, |e|."""
    A, B = comp.A(0.0), comp.B
    phi = np.linalg.solve(B, nominal(0.0)[0] + [0.05, -0.04, 0.03])
    dphi = np.linalg.solve(B, nominal(0.0)[1] + [0.2, 0.0, -0.1])
    js = []
    for k in range(int(round(t_end / dt))):
        t = k * dt
        bn, dbn, ddbn = nominal(t)
        M_nom = A @ np.linalg.solve(B, ddbn)                 # the nominal drive torques
        beta, dbeta = B @ phi, B @ dphi
        dM = comp.moments(beta, dbeta, *nominal(t + comp.tau), t=t, ddbeta_nom_t1=ddbn) * on
        ddphi = np.linalg.solve(A, M_nom + dM)
        js.append(np.abs(comp.criterion(beta, dbeta, B @ ddphi, bn, dbn, ddbn)).max())
        phi = phi + dt * dphi + 0.5 * dt * dt * ddphi     # exact for the held acceleration
        dphi = dphi + dt * ddphi
    return np.array(js), np.abs(B @ phi - nominal(t_end)[0]).max()


def test_closed_loop_drives_the_criterion_to_zero():
    """Check J -> ~0 on a linear plant A phi*'' = M, beta = B phi* (double integrators)."""
    A = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.2], [0.0, 0.2, 0.5]])
    B = np.array([[1.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.0, -1.0, 1.0]])
    j_start = C0 * 0.05 + C1 * 0.2                  # the uncompensated J at t = 0
    # constant nominal acceleration, tau^2 term kept: J and the deviation vanish
    js, dev = _closed_loop(_quadratic, cp.Compensator(C0, C1, C2, TAU, A, B, True))
    assert js[-500:].max() < 1e-3 * j_start and dev < 1e-5
    # the paper's eq. 24 on a sinusoidal synergy: J is left with an O(tau^2) residual only
    js, dev = _closed_loop(_nominal, cp.Compensator(C0, C1, C2, TAU, A, B))
    assert js[-500:].max() < 0.15 * j_start and dev < 1e-2
    # without compensation (dM = 0) the deviation drifts and J grows
    js_off, dev_off = _closed_loop(_nominal, cp.Compensator(C0, C1, C2, TAU, A, B), on=False)
    assert js_off[-1] > 5.0 * j_start and dev_off > 0.5


@pytest.fixture(scope='module')
def zd():
    """Return one ZmpDynamics for the module."""
    return ZmpDynamics(BipedModel())


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_dimensions_with_the_biped_matrices(zd, anchor):
    """Check A (8x10) and B (10x10) of ZmpDynamics.sensitivity flow through the block."""
    A, B = zd.sensitivity(np.zeros(8), anchor=anchor)
    assert A.shape == (8, 10) and B.shape == (10, 10)
    comp = cp.Compensator(C0, C1, C2, TAU, A, B)
    rng = np.random.default_rng(2)
    b, db = rng.normal(scale=0.05, size=10), rng.normal(scale=0.2, size=10)
    dM = comp.moments(b, db, np.zeros(10), np.zeros(10), np.zeros(10))
    assert dM.shape == (8,)
    dd = comp.demanded(b, db, np.zeros(10), np.zeros(10), np.zeros(10))
    np.testing.assert_allclose(dM, A @ np.linalg.solve(B, dd), rtol=1e-12)
    # transducer path: a rigid sagittal increment needs the anchor-ankle column of A
    ank = COORDS.index(f'{anchor}_ankle_pitch')
    m = comp.moments_from_increments(0.5, 0.0)
    np.testing.assert_allclose(m, -0.5 * A[:, ank], atol=1e-12)
    m = comp.moments_from_increments(0.0, -0.2, gain=1.0)
    np.testing.assert_allclose(m, -0.2 * A[:, COORDS.index('frontal')], atol=1e-12)
    d_sag, _ = perturbation_directions(B, SUPPORT_BETAS)
    m = comp.moments_from_increments(1.0, 0.0, betas=SUPPORT_BETAS, gain=1.0)
    np.testing.assert_allclose(m, A @ d_sag, atol=1e-12)
