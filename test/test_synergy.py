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

"""The computed synergy (eqs. 1-18): closure, ZMP law, plausibility, file round trip."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_control.synthesis.gait import load_gait, make_program
from biped_control.plant.model import BipedModel, COORDS
from biped_control.synthesis.synergy import (CONTACT_NAMES, ETA, HalfStep, Synergy,
                                             SynthesisError)
from biped_control.synthesis.synthesize import fig7_case, synthesize_gait
from biped_control.synthesis.zmp import ZmpDynamics

PSI, THETA = COORDS.index('trunk_pitch'), COORDS.index('frontal')
CASES = [('level', 1.0, None), ('level', 0.8, None), ('level', 1.2, None),
         ('upstairs', 1.0, None), ('downstairs', 1.0, None), ('level_flat', 1.0, None)]


@pytest.fixture(scope='module')
def bm():
    """Return the default biped."""
    return BipedModel()


@pytest.fixture(scope='module')
def level_prog(bm):
    """Return the level gait's kinematic program at S = 1, T = T0 (built once: about 2 s)."""
    return make_program(bm, load_gait('level'))


@pytest.fixture(scope='module')
def solved(bm, tmp_path_factory, level_synergies, level_prog, synergy_file):
    """Synthesize every case once (500 samples per half step); store each to disk, read it back.

    The level gait at S = 1 is the session's (conftest.level_synergies, also walked by the
    graph tests).  level_flat starts from the Y0 of the session's coarse level_flat synergy
    (conftest.synergy_file, 60 samples per half step): that is this same solve from rest (the
    samples do not enter it), so the repeatability solver finds J within tolerance at its
    start and the synergy is the one a synthesis from rest gives, at full resolution.
    """
    out = {}
    folder = tmp_path_factory.mktemp('syn')
    y0 = {'level_flat': Synergy.load(synergy_file).meta['Y0']}
    for kind, S, T in CASES:
        if (kind, S, T) == ('level', 1.0, None):
            syn = Synergy.load(level_synergies[1.0])
            prog = level_prog
            y0[kind] = syn.meta['Y0']
            out[(kind, S, T)] = (syn, prog)
            continue
        # S = 0.8 and 1.2 start from S = 1's solution (continuation, as the (S, T) map does)
        syn, prog = synthesize_gait(bm, kind, S, T, y0=y0.get(kind))
        y0.setdefault(kind, syn.meta['Y0'])
        path = folder / f'{kind}_{S}.npz'
        syn.save(path)
        out[(kind, S, T)] = (Synergy.load(path), prog)
    return out


def _zmp_error(bm, syn):
    """Re-evaluate the model's ZMP along the stored synergy with a fresh model instance."""
    zd = ZmpDynamics(BipedModel(bm.params))
    err = []
    for i in range(len(syn.t)):
        zd.place(syn.phi[i], syn.dphi[i], syn.ddphi[i], 'lr'[int(syn.anchor[i])],
                 syn.anchor_pos[i], CONTACT_NAMES[int(syn.contact[i, 0])])
        p = zd.zmp_point(syn.zmp[i, 2])
        err.append(np.linalg.norm(p[:2] - syn.zmp[i, :2]))
    return np.array(err)


@pytest.mark.slow
@pytest.mark.parametrize('case', CASES, ids=[f'{k}-S{s}' for k, s, _ in CASES])
def test_closes_and_follows_the_zmp_law(bm, solved, case):
    """J < 1e-8 and, along the stored synergy, the model's ZMP is within 1 mm of the law."""
    syn, prog = solved[case]
    assert syn.meta['solver']['J'] < 1e-8
    # eq. 14 directly on the stored samples: the state at T/2 is the mirror of the one at 0
    n_h = len(syn.t) // 2
    y0 = np.array(syn.meta['Y0'])
    assert abs(syn.phi[0, THETA] - y0[0]) < 1e-9 and abs(syn.phi[0, PSI] - y0[1]) < 1e-9
    assert abs(syn.phi[n_h, THETA] + y0[0]) < 1e-9
    err = _zmp_error(bm, syn)
    assert err.max() < 1e-3, f'ZMP leaves the law by {err.max() * 1e3:.3f} mm'


@pytest.mark.slow
@pytest.mark.parametrize('case', CASES, ids=[f'{k}-S{s}' for k, s, _ in CASES])
def test_motion_is_plausible(bm, solved, case):
    """Psi and theta within +-25 deg, rates human-like, every program joint within range."""
    syn, _ = solved[case]
    for k in (PSI, THETA):
        assert np.max(np.abs(syn.phi[:, k])) < math.radians(25)
        assert np.max(np.abs(syn.dphi[:, k])) < 2.0
    for k, name in enumerate(COORDS[:6]):
        lo, hi = bm.range_of(name)
        assert lo <= syn.phi[:, k].min() and syn.phi[:, k].max() <= hi, name
    assert syn.meta['plausible'] and not syn.meta['implausible_because']


@pytest.mark.slow
def test_reintegration_reproduces_the_stored_synergy(bm, solved):
    """Integrate eq. 1 again from the stored Y0 with another method: same psi, theta.

    The synthesis integrates with DOP853 (explicit Runge-Kutta); this check with LSODA
    (multistep Adams / BDF) at the same tolerances, at the 500 stored samples per half step
    (it agrees to about 1e-9 rad, the bounds are 1e-6 rad and 1e-7 for the mirror image).
    """
    syn, prog = solved[('level', 1.0, None)]
    hs = HalfStep(bm, prog)
    n_h = len(syn.t) // 2
    th = syn.t[:n_h]
    ys = []
    for a, b, ph in zip(hs.breaks[:-1], hs.breaks[1:], hs.phases):
        hs.pivot = ph                 # the anchor's contact phase on this piece
        sel = (th >= a) & (th < b)
        y_start = ys[-1][1] if ys else np.array(syn.meta['Y0'])
        sol = solve_ivp(hs.rhs, (a, b), y_start, method='LSODA', rtol=1e-10, atol=1e-12,
                        dense_output=True)
        assert sol.success
        ys.append((sol.sol(th[sel]).T, sol.y[:, -1]))
    Y = np.vstack([y for y, _ in ys])[:n_h]
    assert np.max(np.abs(Y[:, 0] - syn.phi[:n_h, THETA])) < 1e-6
    assert np.max(np.abs(Y[:, 1] - syn.phi[:n_h, PSI])) < 1e-6
    # and the end state is the mirror image of the start (eq. 14)
    assert np.linalg.norm(np.array(syn.meta['Y0']) - ETA @ ys[-1][1]) < 1e-7


@pytest.mark.slow
def test_file_round_trip_and_playback(bm, solved, tmp_path):
    """What the generators play back is what was verified; a corrupt file is refused.

    The program (Synergy.evaluate) is exact at the stored samples, and between them its ZMP
    keeps the law within 1 mm on a 1 kHz grid (the summary's figure, checked here too).
    """
    syn, prog = solved[('level', 1.0, None)]
    assert np.max(np.abs(syn.evaluate(syn.t) - syn.phi)) < 1e-12
    assert np.max(np.abs(syn.evaluate(syn.t, 2) - syn.ddphi)) < 1e-9
    assert syn.meta['playback_zmp_error_m']['max'] < 1e-3
    assert syn.A.shape == (len(syn.t), 8, 10) and syn.B.shape == (2, 10, 10)
    assert syn.loads.shape == (len(syn.t), 8) and np.all(np.isfinite(syn.loads))
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a zip file')
    with pytest.raises(ValueError, match='not a biped_control synergy'):
        Synergy.load(bad)


@pytest.mark.slow
@pytest.mark.parametrize('case', CASES, ids=[f'{k}-S{s}' for k, s, _ in CASES])
def test_played_back_program_keeps_the_zmp_law(bm, solved, case):
    """Every gait written: the played-back program's ZMP within 1 mm of the law (1 kHz)."""
    syn, _ = solved[case]
    pb = syn.meta['playback_zmp_error_m']
    assert pb['rate_hz'] == 1000.0 and pb['max'] < 1e-3, pb


@pytest.mark.slow
def test_fig7_case_S1_T2(bm, level_synergies):
    """Fig. 7's case, S = 1 and T = 2 s: a periodic solution with a closed psi-theta curve.

    The continuation in T starts from the session's solution at T0 and goes to 2 s in one
    step (``synthesize_gait --fig7`` takes four from rest).
    """
    start = Synergy.load(level_synergies[1.0]).meta['Y0']
    syn, prog = fig7_case(bm, steps=1, y0=start)
    assert syn.meta['solver']['J'] < 1e-8 and prog.T == 2.0
    assert _zmp_error(bm, syn).max() < 1e-3
    assert syn.meta['playback_zmp_error_m']['max'] < 1e-3
    psi, th = syn.phi[:, PSI], syn.phi[:, THETA]
    assert np.max(np.abs(psi)) < math.radians(25) and np.max(np.abs(th)) < math.radians(25)
    # the trunk compensates: the curve of Fig. 7 has amplitudes of degrees, not hundredths
    assert np.ptp(psi) > math.radians(2) and np.ptp(th) > math.radians(2)


def test_infeasible_request_gives_a_clear_error(bm):
    """A step far too long for the legs fails with a SynthesisError that says why."""
    with pytest.raises(SynthesisError, match='no plausible periodic solution'):
        synthesize_gait(bm, 'level', 3.0, 1.0)


def test_half_step_map_is_the_papers_residual(bm, level_prog):
    """The residual of eq. 15 is Y0 - eta Y^T for the half-step map (a short check)."""
    prog = level_prog
    hs = HalfStep(bm, prog)
    y0 = np.array([0.01, 0.02, 0.0, 0.0])
    r = hs.residual(y0)
    yT = hs.integrate(y0)
    assert np.allclose(r, [y0[0] + yT[0], y0[1] - yT[1], y0[2] + yT[2], y0[3] - yT[3]])


def test_synthesize_reports_iterations(coarse09):
    """The solver report carries the paper's gradient and Newton iteration counts and J.

    On the session's coarse level_flat synergy at S = 0.9 (conftest.coarse09: synthesize
    from rest at 60 samples per half step, its report as synthesize returned it).
    """
    import json
    rep = json.loads((coarse09 / 'report.json').read_text())     # SolveReport.as_dict()
    syn = Synergy.load(coarse09 / 'level_S0.9.npz')
    assert rep['J'] < 1e-8 and rep['newton_iterations'] >= 1
    assert syn.meta['solver']['gradient_iterations'] == rep['gradient_iterations']
