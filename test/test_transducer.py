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

"""Tests of biped_control.blocks.transducer: eqs. 35-39 and their consistency with the model."""

import numpy as np
import pytest

from biped_control.blocks import transducer as td
from biped_control.plant.model import BipedModel, COORDS
from biped_control.synthesis.zmp import ZmpDynamics

D1, D2, S = 0.095, 0.12, 0.04
C_MID = np.array([0.1, 0.35, 0.25, -0.05, 0.15, -0.1, 0.05, 0.03])
PADS = np.array([[-D1, 0.0], [D2, S], [D2, -S]])


@pytest.fixture(scope='module')
def zd():
    """Return one ZmpDynamics for the module."""
    return ZmpDynamics(BipedModel())


def test_eq35_as_printed_and_about_a_moved_point():
    """Check eq. 35 and its generalisation against r x F of the three vertical forces."""
    rng = np.random.default_rng(0)
    F = rng.uniform(50.0, 300.0, (5, 3))
    Mx, My = td.moments_from_forces(F[:, 0], F[:, 1], F[:, 2], D1, D2, S)
    np.testing.assert_allclose(Mx, S * (F[:, 1] - F[:, 2]))
    np.testing.assert_allclose(My, D1 * F[:, 0] - D2 * (F[:, 1] + F[:, 2]))
    p = np.array([0.03, -0.01])
    Mx, My = td.moments_from_forces(F[:, 0], F[:, 1], F[:, 2], D1, D2, S, p)
    r = np.concatenate([PADS - p, np.zeros((3, 1))], axis=1)
    for k in range(5):
        M = sum(np.cross(r[i], [0.0, 0.0, F[k, i]]) for i in range(3))
        assert (Mx[k], My[k]) == pytest.approx((M[0], M[1]), abs=1e-12)
    back = td.forces_from_moments(F.sum(axis=1), Mx, My, D1, D2, S, p)
    np.testing.assert_allclose(back, F, rtol=1e-12)


def test_increments_and_loading():
    """Check zero increments at the nominal forces, linearity, and the loaded test."""
    nom = np.array([250.0, 200.0, 236.7])
    assert td.increments(nom, nom, D1, D2, S) == (0.0, 0.0)
    f = nom + [10.0, -5.0, 3.0]
    dMx, dMy = td.increments(f, nom, D1, D2, S, (0.02, 0.0))
    assert (dMx, dMy) == pytest.approx(td.moments_from_forces(10.0, -5.0, 3.0, D1, D2, S,
                                                              (0.02, 0.0)))
    assert td.all_loaded(nom) and td.unloaded_transducers(nom) == ()
    assert not td.all_loaded([250.0, 3.0, 0.0])
    assert td.unloaded_transducers([250.0, 3.0, 0.0]) == ('B', 'C')
    assert td.unloaded_transducers([5.0, 30.0, 30.0], threshold=1.0) == ()
    with pytest.raises(ValueError):
        td.all_loaded([1.0, 2.0])


def test_cramer_rule_and_the_printed_eq39():
    """Check solve_increments against np.linalg.solve; printed Delta_1 has the wrong sign."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.normal(size=(2, 2))
        dM = rng.normal(size=2)
        ref = np.linalg.solve(a, dM)
        assert td.solve_increments(dM[0], dM[1], a) == pytest.approx(tuple(ref), rel=1e-10)
        d1, d2, det = td.eq39_printed(dM[0], dM[1], a)
        assert det == pytest.approx(np.linalg.det(a))
        assert d2 / det == pytest.approx(ref[1], rel=1e-10)       # Delta_2: Cramer's rule
        assert d1 / det == pytest.approx(-ref[0], rel=1e-10)      # Delta_1: opposite sign
    x, y = td.solve_increments(np.array([1.0, 2.0]), np.array([0.0, 1.0]), np.eye(2))
    assert x.tolist() == [1.0, 2.0] and y.tolist() == [0.0, 1.0]
    with pytest.raises(np.linalg.LinAlgError):
        td.solve_increments(1.0, 1.0, np.ones((2, 2)))


def test_perturbation_directions(zd):
    """Check the rigid reading moves only the anchor ankle; the literal one also the swing hip."""
    for anchor, (ank, swing_hip) in (('l', (0, 5)), ('r', (3, 2))):
        B = zd.external_matrix(anchor)
        d, f = td.perturbation_directions(B)
        e = np.zeros(10)
        e[ank] = 1.0
        np.testing.assert_allclose(d, e, atol=1e-12)
        d, _ = td.perturbation_directions(B, td.SUPPORT_BETAS)
        e[swing_hip] = 1.0
        np.testing.assert_allclose(d, e, atol=1e-12)
        assert f[COORDS.index('frontal')] == 1.0 and f.sum() == 1.0
    with pytest.raises(ValueError):
        td.perturbation_directions(B, ('anchor_foot_pitch',))


def test_sensitivities_match_the_connection_equations(zd):
    """Check dM/dpsi'', dM/dtheta'' against Q and the sum form of a11, a21 against d_sag."""
    dc = np.linspace(-0.5, 0.5, 8)
    M0, Q = zd.connection_equations(C_MID, dc, np.zeros(6), np.zeros(3))
    s = td.acceleration_sensitivities(zd, C_MID, dc)
    np.testing.assert_allclose(s.dM_dpsi, Q[:, 0], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(s.dM_dtheta, Q[:, 1], rtol=1e-10)
    a = s.coefficients()
    np.testing.assert_allclose(a[:, 0], s.dM_dcoords @ s.d_sag[:8], rtol=1e-10, atol=1e-9)
    assert s.dM_dbeta.shape == (2, 6) and abs(np.linalg.det(a)) > 100.0


@pytest.mark.parametrize('anchor', ['l', 'r'])
@pytest.mark.parametrize('betas', [td.SAGITTAL_BETAS, td.SUPPORT_BETAS, ()])
def test_transducer_path_recovers_a_model_perturbation(zd, anchor, betas):
    """Perturb psi'', theta'' in the model, measure with the transducers, recover (eqs. 35-39)."""
    rng = np.random.default_rng(2)
    coords = C_MID + rng.uniform(-0.05, 0.05, 8)
    dc = rng.uniform(-0.6, 0.6, 8)
    dd_legs = rng.uniform(-3.0, 3.0, 6)
    ap = np.array([0.2, 0.05 if anchor == 'l' else -0.05, 0.0])
    off = np.array([0.03, -0.005])                 # nominal ZMP moved along the foot
    p = ap + [off[0], off[1], 0.0]
    nominal = np.concatenate([dd_legs, zd.solve_accelerations(coords, dc, dd_legs, p, anchor,
                                                              ap)])

    def measure(ddc):
        zd.place(coords, dc, ddc, anchor, ap)
        F, _ = zd.ground_wrench()
        Mx, My = zd.zmp_moments(ap)                # moments about N (eq. 35 frame)
        return td.forces_from_moments(F[2], Mx, My, D1, D2, S)

    f_nom = measure(nominal)
    assert td.all_loaded(f_nom)
    assert td.increments(f_nom, 0.0 * f_nom, D1, D2, S, off) == pytest.approx((0, 0), abs=1e-9)
    sens = td.acceleration_sensitivities(zd, coords, dc, anchor, ap, p, betas)
    for dpsi, dtheta in ((0.8, 0.0), (0.0, -0.5), (-0.3, 0.4)):
        pert = nominal + dpsi * sens.d_sag[:8] + dtheta * sens.d_front[:8]
        dMx, dMy = td.increments(measure(pert), f_nom, D1, D2, S, off)
        got = sens.solve(dMx, dMy)
        assert got == pytest.approx((dpsi, dtheta), abs=1e-9)


def test_measured_support_classifies_by_the_pad_forces():
    """One foot >= 1 N: single support on it; valid only with its three pads >= 10 N."""
    from biped_control.blocks.transducer import measured_support
    f = np.array([[300.0, 200.0, 100.0, 0.0, 0.0, 0.0],      # left alone, all loaded
                  [300.0, 5.0, 100.0, 0.0, 0.0, 0.5],        # left alone (0.5 N is no contact)
                  [100.0, 100.0, 100.0, 50.0, 0.0, 0.0],     # both
                  [0.0, 0.0, 0.0, 0.0, 0.0, 0.9],            # neither
                  [0.0, 0.0, 0.0, 20.0, 30.0, 40.0]])        # right alone
    m = measured_support(f)
    assert m['single'].tolist() == [True, True, False, False, True]
    assert m['double'].tolist() == [False, False, True, False, False]
    assert m['none'].tolist() == [False, False, False, True, False]
    assert m['stance'][[0, 1, 4]].tolist() == [0, 0, 1]
    assert m['valid'].tolist() == [True, False, False, False, True]


def test_planned_validity_is_the_share_of_single_support_inside_the_triangle(level_file):
    """The shipped program's bound on the transducer method, against the statics solved anew.

    Each single-support sample: the weight at the law's point, the three pad forces from the
    3 x 3 equilibrium (force, moments about the point) by np.linalg.solve; the method holds
    where all three carry 10 N.  No law keeps the pads loaded while the foot rolls, so the
    planned share is at most the flat share.
    """
    from biped_control.synergy_file import CONTACT_CODES, Synergy
    bm = BipedModel()
    syn = Synergy.load(level_file)
    got = td.planned_validity(syn, bm)
    g = bm.params.transducers
    W = float(np.sum(bm.analysis.body_mass)) * 9.81
    xy = np.array([[-g.d1, 0.0], [g.d2, g.s], [g.d2, -g.s]])
    single = syn.contact[:, 1] == CONTACT_CODES['swing']
    ok = []
    for i in np.flatnonzero(single):
        p = syn.zmp[i, :2] - syn.anchor_pos[i, :2]
        f = np.linalg.solve(np.vstack([np.ones(3), (xy - p).T]), [W, 0.0, 0.0])
        ok.append(bool(np.all(f >= td.LOAD_THRESHOLD)))
    assert got['transducer_valid_planned'] == pytest.approx(np.mean(ok), abs=1e-12)
    assert got['single_support'] == pytest.approx(single.mean())
    assert 0.3 < got['transducer_valid_planned'] <= got['single_support_flat'] < 1.0
