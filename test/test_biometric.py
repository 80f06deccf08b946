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

"""The kinematic algorithm from biometric data (synthesis.biometric), against Winter's data.

The references are things the code did not produce: Winter's adult curves (the shipped CSV,
read here with numpy, not through the module's series), the foot geometry of
config/biped.yaml, and a finite-difference evaluation of the ZMP (zmp.moments_sum_formula)
instead of the inverse dynamics the synthesis uses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_control.synthesis.biometric import WINTER_FILE, BiometricProgram, compare_with_winter
from biped_control.synthesis.gait import load_gait
from biped_control.plant.model import BipedModel
from biped_control.synthesis.zmp import ZmpDynamics, moments_sum_formula


@pytest.fixture(scope='module')
def bm():
    """Return the default biped."""
    return BipedModel()


@pytest.fixture(scope='module')
def prog(bm):
    """Return the level program at S = 1, T = T0 (Winter's own period)."""
    return BiometricProgram(bm, load_gait('level'))


def _winter_raw():
    arr = np.genfromtxt(WINTER_FILE, delimiter=',', skip_header=2)[:-1]
    return arr[:, 0] / 100.0, {'hip': arr[:, 1], 'knee': arr[:, 2], 'ankle': arr[:, 3]}


def test_joints_follow_winter(prog):
    """Level, S = 1: hip and knee against Winter's 2 % samples: r >= 0.9, RMS <= 5 deg.

    The ankle keeps Winter's rough shape only (r >= 0.6): the machine's foot stays flat from
    10 % to 42 % of the cycle (Winter's from 14 % to 28 %), so that the single support stands
    on the three transducers (docs/gait.md, "Flat single support").
    """
    u, raw = _winter_raw()
    q = np.degrees(prog.legs_all(u * prog.T)[0])       # (ankle, knee, hip) of the left leg
    ours = {'hip': q[:, 2], 'knee': q[:, 1], 'ankle': q[:, 0]}
    for k, r_min in (('hip', 0.9), ('knee', 0.9), ('ankle', 0.6)):
        a, b = ours[k], raw[k]
        r = np.corrcoef(a, b)[0, 1]
        rms = np.sqrt(np.mean(((a - a.mean()) - (b - b.mean())) ** 2))
        assert r >= r_min and rms <= (5.0 if k != 'ankle' else 8.0), \
            f'{k}: r = {r:.3f}, RMS = {rms:.2f} deg'
    mid = (u >= 0.2) & (u <= 0.4)
    assert np.mean(ours['knee'][mid]) <= 15.0          # no crouch: a person is at about 10
    assert prog.T == pytest.approx(0.987)


def test_peak_accelerations_against_winter(prog):
    """Peak joint accelerations: at most 1.6 Winters, except at heel off (at most 3.5).

    The heel rises at 42 % of the cycle instead of Winter's 28 %, so the foot and the leg
    catch up with his toe-off posture faster there ([0.40, 0.50] of the cycle).
    """
    cmp = compare_with_winter(prog)
    u, raw = _winter_raw()
    n = 1000
    uu = np.arange(n) / n
    acc = np.abs(prog.legs_all(uu * prog.T)[2])          # (ankle, knee, hip)
    heel_off = (uu > 0.40) & (uu < 0.50)
    for j, k in enumerate(('ankle', 'knee', 'hip')):
        # Winter's peak from his 2 % samples by central differences, at his period
        x = np.radians(raw[k])
        dd = (np.roll(x, -1) - 2 * x + np.roll(x, 1)) / (0.02 * prog.T) ** 2
        peak_w = max(np.max(np.abs(dd)), cmp[k]['winter_peak_acc_rad_s2'])
        assert np.max(acc[~heel_off, j]) <= 1.6 * peak_w, k
        assert np.max(acc[heel_off, j]) <= 3.5 * peak_w, k
        assert cmp[k]['peak_acc_ratio'] <= 3.5, (k, cmp[k])


def test_the_stance_foot_rolls_heel_flat_toes(bm, prog):
    """Phases a, b, c of Fig. 5: the stance foot stands on pad A, on A-B-C, then on B-C.

    Forward kinematics of the program with the pelvis level: the heel pad touches the ground
    (its centre r above it) from heel strike to foot flat, all three pads in phase b, the toe
    pads from heel off to toe off; the foot pitches toe up, flat, toe down in turn.
    """
    r = bm.params.transducers.radius
    zd = ZmpDynamics(bm)
    a0 = prog.anchor_position(0)
    sites = [zd.m.site(f'l_site_{p}').id for p in 'ABC']
    b = prog.bio
    for frac, phase in ((0.3 * b.foot_flat, 'heel'), (0.5 * (b.foot_flat + b.heel_off), 'sole'),
                        (0.5 * (b.heel_off + prog.u_to), 'toe')):
        t = frac * prog.T
        assert prog.phase(t) == phase
        c = np.zeros(8)
        c[:6] = prog.legs_all(t)[0]
        zd.place(c, None, None, 'l', a0, phase)
        z = np.array([zd.data.site_xpos[s][2] for s in sites])
        R = zd.data.xmat[zd.m.body('l_foot').id].reshape(3, 3)
        pitch = math.atan2(R[0, 2], R[0, 0])
        if phase == 'heel':
            assert abs(z[0] - r) < 1e-9 and np.all(z[1:] > r + 0.005) and pitch < -0.05
        elif phase == 'sole':
            assert np.all(np.abs(z - r) < 1e-5) and abs(pitch) < 1e-4
        else:
            assert np.all(np.abs(z[1:] - r) < 1e-9) and z[0] > r + 0.005 and pitch > 0.05
        # the pelvis stays level: the kinematic algorithm's pelvis has no angular motion
        Rp = zd.data.xmat[zd.m.body('pelvis').id].reshape(3, 3)
        assert np.allclose(Rp, np.eye(3), atol=1e-12)


def _right_pad_heights(bm, prog, times, pads):
    """Return (n, len(pads)) heights above the ground of the right foot's pads (MuJoCo).

    The program is placed at each time with the left foot as the anchor, in its phase.
    """
    r = bm.params.transducers.radius
    zd = ZmpDynamics(bm)
    sites = [zd.m.site(f'r_site_{p}').id for p in pads]
    a0 = prog.anchor_position(0)
    out = []
    for t in times:
        c = np.zeros(8)
        c[:6] = prog.legs_all(t)[0]
        zd.place(c, None, None, 'l', a0, prog.phase(t))
        out.append([zd.data.site_xpos[s][2] - r for s in sites])
    return np.array(out)


def test_the_swing_foot_clears_the_ground(bm, prog):
    """In mid-swing every pad of the swing foot is at least 5 mm above the ground (MuJoCo)."""
    # the right foot swings while the left stands: its own phase u + 1/2 in [u_to + 0.08, 0.92]
    times = np.linspace((prog.u_to + 0.08 - 0.5) * prog.T, 0.42 * prog.T, 120)
    low = float(_right_pad_heights(bm, prog, times, 'ABC').min())
    assert low > 0.005, f'a swing pad {1e3 * low:.1f} mm above the ground'


def test_double_support_closes(bm, prog):
    """In the double support the rear foot stands on its toe pads too (within 0.5 mm)."""
    gaps = _right_pad_heights(bm, prog, np.linspace(0.0, prog.t_ds, 12)[1:-1], 'BC')
    assert np.max(np.abs(gaps)) < 5e-4
    assert prog.closure_error < 5e-4


def test_rolling_placement_against_finite_differences(bm, prog):
    """The ZMP of the rolling placements equals a finite-difference evaluation of eqs. 12-13.

    moments_sum_formula places the biped at t +- k h and differences the body positions and
    orientations (no velocities, no mj_inverse); the ZMP from its wrench must match the
    inverse dynamics of ZmpDynamics.place in the heel, whole-foot and toe phases.
    """
    zd = ZmpDynamics(bm)
    a0 = prog.anchor_position(0)

    def traj(t):
        c = np.zeros(8)
        c[:6] = prog.legs_all(t)[0]
        c[6] = 0.05 * math.sin(7.0 * t)               # an arbitrary upper-body motion
        c[7] = 0.02 * math.cos(5.0 * t)
        return c

    def rates(t, h=1e-5):
        return (traj(t + h) - traj(t - h)) / (2 * h), \
            (traj(t + h) - 2 * traj(t) + traj(t - h)) / h ** 2

    for frac in (0.05, 0.2, 0.4):
        t = frac * prog.T
        phase = prog.phase(t)
        dc, ddc = rates(t)
        zd.place(traj(t), dc, ddc, 'l', a0, phase)
        p_id = zd.zmp_point(0.0)
        F, M = moments_sum_formula(zd, traj, t, (0.0, 0.0, 0.0), 'l', a0, pivot=phase)
        p_fd = np.array([-M[1] / F[2], M[0] / F[2]])
        assert np.linalg.norm(p_id[:2] - p_fd) < 2e-4, (phase, p_id, p_fd)


def test_eq_46_scales_the_step_and_time(bm, prog):
    """Eq. 46: S scales every external leg angle, T the time; the step grows with S."""
    spec = load_gait('level')
    p08, p12 = (BiometricProgram(bm, spec, S=S) for S in (0.8, 1.2))
    p_slow = BiometricProgram(bm, spec, S=1.0, T=2.0)
    assert p08.step < p12.step
    base = prog                       # BiometricProgram(bm, spec): the module's, built once
    u = np.linspace(0, 1, 50, endpoint=False)
    # the same geometry at another period: angles equal at equal phase, speed halves
    assert np.allclose(p_slow.legs_all(u * 2.0)[0], base.legs_all(u * base.T)[0], atol=1e-9)
    assert p_slow.speed == pytest.approx(base.speed * base.T / 2.0)


def test_the_law_runs_inside_the_triangle_between_its_edge_steps(bm, prog):
    """Phase b with margins: inside A, B, C (all three pads loaded) except the edge steps.

    The pad loads come from the statics of three supports at config/biped.yaml's pad
    positions, not from the module: F_BC = F (x + d1) / (d1 + d2), F_A = F - F_BC.
    """
    from dataclasses import replace
    from biped_control.params import load_params
    td = load_params().transducers
    b = replace(prog.bio, heel_margin=0.06, toe_margin=0.03, edge_step=0.015)
    law = BiometricProgram(bm, replace(prog.spec, biometric=b)).zmp_law
    T = prog.T
    t_ff, t_ho, e = b.foot_flat * T, b.heel_off * T, b.edge_step * T
    inner = np.linspace(t_ff + e, t_ho - e, 200)
    x = np.array([law.point(float(t))[0] for t in inner])
    assert x.min() >= -td.d1 + b.heel_margin - 1e-9
    assert x.max() <= td.d2 - b.toe_margin + 1e-9
    share_bc = (x + td.d1) / (td.d1 + td.d2)            # of the vertical force, on B and C
    assert share_bc.min() > 0.2 and share_bc.max() < 0.9
    # continuous at foot flat (from the heel contact) and at heel off (onto the toe line)
    for t0 in (t_ff, t_ho):
        a, c = (np.array(law.point(t0 + s)) for s in (-1e-7, 1e-7))
        assert np.allclose(a, c, atol=1e-5), (t0, a, c)
    # without margins (the shipped file) the law is A -> centre -> C over the whole phase b
    xs = [prog.zmp_law.point(float(t))[0] for t in (t_ff + 1e-6, t_ho - 1e-6)]
    assert xs[0] == pytest.approx(-td.d1, abs=1e-4) and xs[1] == pytest.approx(td.d2, abs=1e-4)


@pytest.mark.parametrize('bad, msg', [({'heel_margin': 0.05}, 'edge_step'),
                                      ({'edge_step': 0.2}, 'edge_step'),
                                      ({'edge_step': 0.05, 'heel_off': 0.18},
                                       'fit in the flat phase')])
def test_bad_law_margins_are_named(bad, msg):
    """A margin without an edge step, or steps wider than the flat phase, is a ConfigError."""
    from biped_control.params import ConfigError, default_config_path, load_yaml
    from biped_control.synthesis.biometric import parse_biometric
    d = dict(load_yaml(default_config_path('gait.yaml'))['gaits']['level']['biometric'])
    d.update({'heel_margin': 0.0, 'toe_margin': 0.0, 'edge_step': 0.0})
    d.update(bad)
    with pytest.raises(ConfigError, match=msg):
        parse_biometric(d, 'gaits.level.biometric')


def test_land_blend_changes_only_the_approach_to_foot_flat(bm, prog):
    """A land_blend changes the foot pitch only in the blend before foot flat.

    land_blend = flat_blend is the shipped program; the heel-off side keeps flat_blend.
    """
    from dataclasses import replace
    b = prog.bio
    short = BiometricProgram(bm, replace(prog.spec, biometric=replace(b, land_blend=0.04)))
    u = np.linspace(0, 1, 400, endpoint=False)
    rho_s, rho = short._data_at(u)[3], prog._data_at(u)[3]    # the data angles, before the fit
    short.bio = replace(b, land_blend=b.flat_blend)          # the data angles depend on bio only
    assert np.array_equal(short._data_at(u)[3], rho)
    heel_side = (u > b.heel_off) & (u < b.heel_off + b.flat_blend)
    assert np.allclose(rho_s[heel_side], rho[heel_side], atol=1e-12)
    land = (u > b.foot_flat - b.flat_blend) & (u < b.foot_flat - 0.04)
    assert np.max(np.abs(rho_s[land] - rho[land])) > 1e-3
