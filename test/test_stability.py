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

"""Tests of synthesis.stability (eqs. 68-84, Figs. 12-17) against independent computations.

The reference for the Fig. 12 model is a rigid body simulated here from Newton-Euler on a pivot
(the reaction force solved for at each instant), with the landings on the other edge computed
from the body's velocities; the reference for eq. 82 is the angular momentum about the edge.
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from biped_control.synthesis import stability as st

G = 9.81
ROT90 = np.array([[0.0, -1.0], [1.0, 0.0]])


def rot(a):
    """Return the rotation by a in the (u, h) plane."""
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def cross2(a, b):
    """Return the out-of-plane component of a x b."""
    return a[0] * b[1] - a[1] * b[0]


def pivot_of(l1, side):
    """Return the pivot point (u, 0) of side +1 / -1 for edges l1 = (l1_pos, l1_neg)."""
    return np.array([-l1[0] if side > 0 else l1[1], 0.0])


def com_world(com, l1, xi):
    """Return the CoM after the rigid foot turned by xi about the edge of sign(xi)."""
    p = pivot_of(l1, 1 if xi >= 0 else -1)
    return p + rot(xi) @ (np.asarray(com) - p)


def potential(m, com, l1, xi, accel=(0.0, 0.0), moment=0.0):
    """Return the potential of the body in the field g - a plus the moment -M, by rotation."""
    r = com_world(com, l1, xi)
    return m * (accel[0] * r[0] + (G + accel[1]) * r[1]) + moment * xi


def simulate_rigid(m, J, com, l1, xi0, xd0, t_end=6.0, fall=0.5):
    """Simulate the Fig. 12 body on its edges; return (fate, landings before it).

    ``fate`` is 'overturned' (|xi| reached ``fall``) or 'stays' (still rocking at ``t_end``).
    Newton-Euler with the pivot fixed: m a_G = F + m g, J w' = (P - r_G) x F, solved for
    (w', F) at each instant; when xi crosses 0 the pivot jumps to the other edge and the
    angular momentum about the new edge is conserved.  Asserts that the ground pushes
    (F_h > 0) near the foot.
    """
    com = np.asarray(com, dtype=float)
    t, xi, w = 0.0, float(xi0), float(xd0)
    side = 1 if xi > 0 or (xi == 0 and w > 0) else -1
    landings = 0
    while t < t_end:
        p = pivot_of(l1, side)
        rho = com - p

        def rhs(_t, y, rho=rho):
            d = rot(y[0]) @ rho
            k = ROT90 @ d
            A = np.array([[m * k[0], -1.0, 0.0], [m * k[1], 0.0, -1.0],
                          [J, -d[1], d[0]]])                 # J w' + d x F = 0
            b = np.array([m * y[1] ** 2 * d[0], m * y[1] ** 2 * d[1] - m * G, 0.0])
            wd, fu, fh = np.linalg.solve(A, b)
            assert fh > 0 or abs(y[0]) > 0.2, 'the pivot lifted off'   # (free fall far out)
            return [y[1], wd]

        def land(_t, y):
            return y[0]

        def tipped(_t, y, side=side):
            return side * y[0] - fall

        land.terminal, land.direction = True, -side
        tipped.terminal = True
        sol = solve_ivp(rhs, (t, t_end), [xi, w], events=[land, tipped], rtol=1e-10,
                        atol=1e-12)
        if len(sol.t_events[1]):
            return 'overturned', landings
        if not len(sol.t_events[0]):
            return 'stays', landings
        t = float(sol.t_events[0][0])
        w = float(sol.y_events[0][0][1])
        xi = 0.0
        p_new = pivot_of(l1, -side)
        v = w * (ROT90 @ (com - p))                          # v_G = w x (r_G - P_old)
        h = J * w + m * cross2(com - p_new, v)               # about the new edge
        w = h / (J + m * (com - p_new) @ (com - p_new))
        side = -side
        landings += 1
    return 'stays', landings


# two test bodies: biped-like (tall, narrow) and a squat asymmetric one
MODELS = [dict(mass=70.0, com=(0.01, 0.95), inertia=10.0, l1=(0.04, 0.04)),
          dict(mass=20.0, com=(-0.01, 0.6), inertia=1.5, l1=(0.04, 0.12))]


def make(d, **kw):
    """Return the stability.EquivalentModel of a test body."""
    return st.equivalent_model(d['mass'], d['com'], d['inertia'], d['l1'], G, **kw)


@pytest.mark.parametrize('d', MODELS)
def test_eq68_69_energy_and_eq76_against_rotation(d):
    """Check z_m (eq. 69), E_p (eq. 68) and l_2, alpha (eq. 76) against the rotated CoM."""
    mdl = make(d)
    assert mdl.l2 == pytest.approx(math.hypot(*d['com']))
    np.testing.assert_allclose(mdl.com, d['com'], atol=1e-15)
    for xi in np.linspace(-0.3, 0.3, 13):
        assert mdl.height(xi) == pytest.approx(com_world(d['com'], d['l1'], xi)[1], abs=1e-12)
        assert mdl.potential_energy(xi) == pytest.approx(
            potential(d['mass'], d['com'], d['l1'], xi), abs=1e-9)
        side = 1 if xi >= 0 else -1
        assert mdl.horizontal(xi, side) == pytest.approx(
            (com_world(d['com'], d['l1'], xi) - pivot_of(d['l1'], side))[0], abs=1e-12)


@pytest.mark.parametrize('d', MODELS)
def test_eq70_71_kinetic_energy_of_the_turning_body(d):
    """Check E_k = J_0 xi'^2 / 2 against m |v_G|^2 / 2 + J w^2 / 2 of the rigid body."""
    mdl = make(d)
    for xi, w in ((0.1, 0.7), (-0.05, -1.3), (0.0, -0.4)):
        side = 1 if xi > 0 or (xi == 0 and w > 0) else -1
        d_vec = com_world(d['com'], d['l1'], xi) - pivot_of(d['l1'], side)
        v = w * (ROT90 @ d_vec)
        ref = 0.5 * d['mass'] * v @ v + 0.5 * d['inertia'] * w * w
        assert mdl.kinetic_energy(xi, w) == pytest.approx(ref, rel=1e-12)


FIELDS = [((0.0, 0.0), 0.0), ((0.6, -0.8), 3.0), ((-0.4, 1.2), -2.0)]


@pytest.mark.parametrize('d', MODELS)
@pytest.mark.parametrize('accel, moment', FIELDS)
def test_critical_angle_and_barrier_against_a_root_finder(d, accel, moment):
    """Check xi* and E_p* - E_p(0) against brentq on dV/dxi of the rotated body."""
    mdl = make(d, accel=accel, moment=moment)
    m = d['mass']
    for side in (1, -1):
        def slope(x):
            h = 1e-7
            return (potential(m, d['com'], d['l1'], x + h, accel, moment)
                    - potential(m, d['com'], d['l1'], x - h, accel, moment)) / (2 * h)
        a, b = (1e-6, 1.2) if side > 0 else (-1.2, -1e-6)
        if slope(a) * slope(b) > 0:          # no maximum on this side
            assert mdl.critical_angle(side) == 0.0
            continue
        x = brentq(slope, a, b, xtol=1e-13)
        assert mdl.critical_angle(side) == pytest.approx(x, abs=1e-8)
        assert mdl.barrier(side) == pytest.approx(
            potential(m, d['com'], d['l1'], x, accel, moment)
            - potential(m, d['com'], d['l1'], 0.0, accel, moment), rel=1e-7)


def test_critical_angle_is_the_com_above_the_edge():
    """Check that at xi* without a field the CoM lies right above the pivot (y_m = 0)."""
    for d in MODELS:
        mdl = make(d)
        for side in (1, -1):
            x = mdl.critical_angle(side)
            assert side * x > 0
            assert abs(mdl.horizontal(x, side)) < 1e-12
            r = com_world(d['com'], d['l1'], x) - pivot_of(d['l1'], side)
            assert abs(r[0]) < 1e-12


def _outward_state(mdl, side, mu, frac):
    """Return (xi, xi') at frac of xi* with the paper margin mu, moving outwards."""
    x = frac * mdl.critical_angle(side)
    k = (1.0 - mu) * mdl.barrier(side) - (mdl.potential_energy(x) - mdl.upright_energy)
    return x, side * math.sqrt(2.0 * k / mdl.pivot_inertia(side))


@pytest.mark.parametrize('d', MODELS)
def test_energy_region_against_the_simulated_body(d):
    """Check eqs. 72-74 and the landings against the simulated body, from both sides.

    Moving outwards, a state outside the paper's region overturns on its edge at once, one
    inside comes back to xi = 0 (eq. 72 as printed decides that excursion); whether it then
    overturns on the other edge is what rule='impacts' predicts.
    """
    mdl = make(d)
    for side in (1, -1):
        for frac in (0.0, 0.3):
            for mu in (0.05, 0.2, -0.05, -0.3):
                x, v = _outward_state(mdl, side, mu, frac)
                assert float(mdl.margin(x, v)) == pytest.approx(mu, abs=1e-9)
                assert bool(mdl.admissible(x, v)) == (mu > 0)
                res, landings = simulate_rigid(d['mass'], d['inertia'], d['com'], d['l1'], x, v)
                if mu < 0:
                    assert (res, landings) == ('overturned', 0), (side, frac, mu)
                else:
                    assert landings >= 1, (side, frac, mu)
                assert (res == 'overturned') == bool(mdl.overturns(x, v)), (side, frac, mu)
        # at rest beyond the critical angle it falls outwards; just inside it comes back
        xs = mdl.critical_angle(side)
        for f in (1.1, 0.9):
            res, landings = simulate_rigid(d['mass'], d['inertia'], d['com'], d['l1'],
                                           f * xs, 0.0)
            assert (float(mdl.margin(f * xs, 0.0)) < 0) == (landings == 0)
            assert (res == 'overturned') == bool(mdl.overturns(f * xs, 0.0))


def test_landings_decide_the_states_moving_back():
    """Check rule='impacts' on inward states and that the paper's rule is not exact there."""
    d = MODELS[1]
    mdl = make(d)
    assert mdl.barrier(-1) > 3 * mdl.barrier(1)
    x = 0.005 * mdl.critical_angle(-1)        # just off the flat foot on the big side
    ep = float(mdl.potential_energy(x)) - mdl.upright_energy
    j0 = mdl.pivot_inertia(-1)
    for mu in (0.05, -0.05, 0.5, -0.5):
        # moving back towards xi = 0, it lands and rocks over to the small barrier's side
        k1 = (1.0 - mu) * mdl.barrier(1)
        k = k1 / mdl.landing_energy_factor(-1)
        v = math.sqrt(2.0 * (k - ep) / j0)
        assert float(mdl.margin(x, v, 'impacts')) == pytest.approx(mu, abs=1e-9)
        res = simulate_rigid(d['mass'], d['inertia'], d['com'], d['l1'], x, v)[0]
        assert res == ('stays' if mu > 0 else 'overturned')
        assert bool(mdl.overturns(x, v)) == (mu < 0)
        assert float(mdl.margin(x, v, 'paper')) > 0     # inside the paper's region anyway
    # the landing ratio against the rigid body's angular momentum about the new edge
    for side in (1, -1):
        p_old, p_new = pivot_of(d['l1'], side), pivot_of(d['l1'], -side)
        c = np.asarray(d['com'])
        h = d['inertia'] + d['mass'] * cross2(c - p_new, ROT90 @ (c - p_old))
        ref = h / (d['inertia'] + d['mass'] * (c - p_new) @ (c - p_new))
        assert mdl.landing_ratio(side) == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize('d', MODELS)
def test_margin_is_one_at_rest_and_zero_on_the_boundary(d):
    """Check mu = 1 upright, 0 on the boundary (eq. 74, xi*), negative outside, falling."""
    mdl = make(d)
    for rule in st.RULES:
        assert float(mdl.margin(0.0, 0.0, rule)) == 1.0
    for side in (1, -1):
        xs = mdl.critical_angle(side)
        assert float(mdl.margin(xs, 0.0)) == pytest.approx(0.0, abs=1e-12)
        for f in (0.0, 0.3, 0.7):
            x = f * xs
            v = side * float(mdl.critical_rate(x, side))
            assert float(mdl.margin(x, v)) == pytest.approx(0.0, abs=1e-9)
            assert float(mdl.margin(x, 1.01 * v)) < 0
            mus = mdl.margin(x, np.linspace(0, 1, 6) * v)
            assert np.all(np.diff(mus) < 0)
        assert np.isnan(mdl.critical_rate(1.01 * xs))
    # with the landings: the side of the smaller barrier limits as printed ...
    small = 1 if mdl.barrier(1) < mdl.barrier(-1) else -1
    v = small * float(mdl.critical_rate(0.0, small))
    assert float(mdl.margin(0.0, v, 'impacts')) == pytest.approx(0.0, abs=1e-9)
    assert float(mdl.margin(0.0, 1.01 * v, 'impacts')) < 0 < float(
        mdl.margin(0.0, 0.99 * v, 'impacts'))
    # ... and the other side only as far as its landing leaves less than that barrier
    k = mdl.barrier(small) / mdl.landing_energy_factor(-small)
    v = -small * math.sqrt(2 * k / mdl.pivot_inertia(-small))
    assert float(mdl.margin(0.0, v, 'impacts')) == pytest.approx(0.0, abs=1e-9)
    assert float(mdl.margin(0.0, v, 'paper')) > 0
    # eq. 73: the kinetic energy still admissible at xi
    x = 0.4 * mdl.critical_angle(1)
    assert float(mdl.energy_margin(x)) == pytest.approx(
        mdl.critical_energy(1) - float(mdl.potential_energy(x)))


def test_a_body_beyond_its_edge_has_no_margin():
    """Check that a CoM outside the edges gives mu = -inf and no barrier on that side."""
    mdl = st.equivalent_model(50.0, (0.08, 0.9), 5.0, (0.04, 0.04))
    assert not mdl.stands()
    assert mdl.critical_angle(-1) == 0.0 and mdl.barrier(-1) == 0.0
    assert mdl.barrier(1) > 0
    assert np.all(mdl.margin([0.0, 0.01], [0.0, 0.0]) == -np.inf)
    assert np.all(np.isnan(mdl.critical_rate([-0.01, 0.0, 0.01])))


@pytest.mark.parametrize('rule', st.RULES)
def test_mirror_symmetry(rule):
    """Check that the mirrored body (u -> -u, edges swapped) gives the mirrored region."""
    d = MODELS[1]
    a = make(d, accel=(0.3, 0.5), moment=1.0)
    b = st.equivalent_model(d['mass'], (-d['com'][0], d['com'][1]), d['inertia'],
                            d['l1'][::-1], G, accel=(-0.3, 0.5), moment=-1.0)
    for s in (1, -1):
        assert b.critical_angle(-s) == pytest.approx(-a.critical_angle(s), abs=1e-12)
        assert b.barrier(-s) == pytest.approx(a.barrier(s), rel=1e-10)
        assert b.landing_ratio(-s) == pytest.approx(a.landing_ratio(s), rel=1e-12)
    X, V = np.meshgrid(np.linspace(-0.15, 0.15, 9), np.linspace(-0.8, 0.8, 7))
    np.testing.assert_allclose(b.margin(-X, -V, rule), a.margin(X, V, rule), atol=1e-9)
    sym = st.equivalent_model(60.0, (0.0, 0.9), 8.0, (0.05, 0.05))
    np.testing.assert_allclose(sym.margin(X, V, rule), sym.margin(-X, -V, rule), atol=1e-12)
    assert sym.critical_angle(1) == pytest.approx(-sym.critical_angle(-1))


def test_foot_edges_from_the_config_and_the_model_geometry():
    """Check the pads (Fig. 9) and the outline against the model's foot geometry."""
    from biped_control.plant.model import foot_geometry
    from biped_control.params import load_params
    p = load_params()
    td = p.transducers
    assert st.foot_edges(p, 'frontal') == (td.s, td.s)
    assert st.foot_edges(p, 'sagittal') == (td.d1, td.d2)
    fg = foot_geometry(p)
    heel, toe = st.foot_edges(p, 'sagittal', 'outline')
    assert heel == pytest.approx(fg.nominal[0] - fg.heel_x)
    assert toe == pytest.approx(fg.toe_x - fg.nominal[0])
    assert st.foot_edges(p, 'frontal', 'outline') == pytest.approx(
        (p.foot_width / 2, p.foot_width / 2))
    pads = fg.pads[:, :2] - fg.nominal[:2]           # the pads lie inside the outline
    assert -heel < pads[:, 0].min() and pads[:, 0].max() < toe
    with pytest.raises(ValueError):
        st.foot_edges(p, 'transverse')


def _wobble(t):
    """Return an analytic CoM path (u, h) and its two derivatives."""
    u = 0.02 * np.sin(3.0 * t) + 0.005 * t
    h = 0.9 + 0.03 * np.cos(2.0 * t)
    du, dh = 0.06 * np.cos(3.0 * t) + 0.005, -0.06 * np.sin(2.0 * t)
    ddu, ddh = -0.18 * np.sin(3.0 * t), -0.12 * np.cos(2.0 * t)
    return (np.stack([u, h], -1), np.stack([du, dh], -1), np.stack([ddu, ddh], -1))


def test_stick_kinematics_against_finite_differences():
    """Check l_r, alpha_r and their derivatives (relations after eq. 82, misprint 26)."""
    t = np.linspace(0.0, 1.0, 2001)
    c, dc, ddc = _wobble(t)
    lr, dl, ddl, a, da, dda = st.stick_kinematics(c, dc, ddc)
    np.testing.assert_allclose(lr, np.hypot(c[:, 0], c[:, 1]))
    np.testing.assert_allclose(a, np.arctan2(c[:, 1], c[:, 0]))
    h = t[1] - t[0]
    ref_l = np.hypot(c[:, 0], c[:, 1])
    ref_a = np.arctan2(c[:, 1], c[:, 0])
    for val, ref, order in ((dl, ref_l, 1), (ddl, ref_l, 2), (da, ref_a, 1), (dda, ref_a, 2)):
        fd = np.gradient(ref, h) if order == 1 else np.gradient(np.gradient(ref, h), h)
        np.testing.assert_allclose(val[5:-5], fd[5:-5], atol=2e-5)


def _program(t, com, dcom, ddcom, inertia=2.0, l1=(0.05, 0.05), **kw):
    return st.TippingProgram(t, com, dcom, ddcom, 30.0, inertia, l1, G, **kw)


def test_eq77_makes_the_nominal_motion_an_equilibrium():
    """Check that J_r of eq. 77 (sign corrected) zeroes eq. 82 at xi = 0 about N."""
    t = np.linspace(0.0, 1.0, 101)
    c, dc, ddc = _wobble(t)
    dda = st.stick_kinematics(c, dc, ddc)[5]
    k = np.flatnonzero(np.abs(dda) > 0.05)
    j_r = st.eq77_inertia(30.0, c, ddc, dda, G)
    for i in k[::7]:
        prog = _program(t, c, dc, ddc, inertia=float(j_r[i]), l1=(0.0, 0.0))
        for side in (1, -1):
            assert st.tipping_acceleration(prog, t[i], 0.0, 0.0, side) == pytest.approx(
                0.0, abs=1e-10)
    # the printed sign, J_r = m [y'' z + (z'' + g) y] / alpha'', does not
    i = k[0]
    printed = 30.0 * (ddc[i, 0] * c[i, 1] + (ddc[i, 1] + G) * c[i, 0]) / dda[i]
    prog = _program(t, c, dc, ddc, inertia=float(printed), l1=(0.0, 0.0))
    assert abs(st.tipping_acceleration(prog, t[i], 0.0, 0.0, 1)) > 1e-3


@pytest.mark.parametrize('side', (1, -1))
def test_eq82_against_the_angular_momentum_about_the_edge(side):
    """Check eq. 82 (eqs. 78-81, misprint 25) against d/dt H = -m g y_m integrated directly.

    H = J_r (alpha' + xi') + m [|rho|^2 xi' + rho x rho'], with rho the CoM from the edge in the
    foot frame, is the angular momentum of the stick about the fixed edge.
    """
    m, j_r, l1 = 30.0, 2.0, (0.05, 0.07)
    t = np.linspace(0.0, 1.2, 12001)
    c, dc, ddc = _wobble(t)
    prog = _program(t, c, dc, ddc, inertia=j_r, l1=l1)
    x0, v0 = 0.02 * side, 0.1 * side
    e = pivot_of(l1, side)

    def rhs82(tt, y):
        return [y[1], st.tipping_acceleration(prog, tt, y[0], y[1], side)]

    def parts(tt):
        cc, dd, _ = _wobble(np.array(tt))
        rho = cc - e
        da = cross2(cc, dd) / (cc @ cc)
        return rho, dd, da

    def rhs_h(tt, y):
        rho, drho, da = parts(tt)
        xd = (y[1] - j_r * da - m * cross2(rho, drho)) / (j_r + m * rho @ rho)
        ym = (rot(y[0]) @ rho)[0]
        return [xd, -m * G * ym]

    rho0, drho0, da0 = parts(0.0)
    h0 = j_r * (da0 + v0) + m * (rho0 @ rho0 * v0 + cross2(rho0, drho0))
    ts = np.linspace(0.0, 0.25, 26)
    a = solve_ivp(rhs82, (0, 0.25), [x0, v0], t_eval=ts, rtol=1e-10, atol=1e-12)
    b = solve_ivp(rhs_h, (0, 0.25), [x0, h0], t_eval=ts, rtol=1e-10, atol=1e-12)
    assert abs(a.y[0, -1] - x0) > 0.01                  # it really moved
    np.testing.assert_allclose(a.y[0], b.y[0], atol=2e-6)


def _frozen(com, l1, inertia, t_end, pads=None, **kw):
    t = np.array([0.0, t_end])
    c = np.array([com, com], dtype=float)
    z = np.zeros((2, 2))
    return st.TippingProgram(t, c, z, z, 30.0, inertia, l1, G, moment=np.zeros(2),
                             pads=pads, **kw)


def test_flat_foot_condition_of_eq82_is_the_frozen_models():
    """Check that eq. 82 at xi = 0 equals -dV/dxi / J_0 of the frozen field model."""
    c, l1 = (0.01, 0.8), (0.05, 0.08)
    for accel, moment in FIELDS:
        t = np.array([0.0, 1.0])
        prog = st.TippingProgram(t, np.array([c, c]), np.zeros((2, 2)),
                                 np.array([accel, accel]), 30.0, 2.0, l1, G,
                                 moment=np.full(2, moment))
        mdl = st.equivalent_model(30.0, c, 2.0, l1, G, accel, moment)
        for side in (1, -1):
            h = 1e-7 * side
            dv = float(mdl.potential_energy(h) - mdl.upright_energy) / h
            acc = st.tipping_acceleration(prog, 0.5, 0.0, 0.0, side)
            assert acc * mdl.pivot_inertia(side) == pytest.approx(-dv, rel=1e-5, abs=1e-5)
        assert mdl.stands() == (st.tipping_acceleration(prog, 0.5, 0, 0, 1) < 0
                                < st.tipping_acceleration(prog, 0.5, 0, 0, -1))


def test_frozen_dynamic_map_is_the_energy_region():
    """Check Fig. 17's map of a frozen pose against the Fig. 12 region with the landings."""
    com, l1, j = (0.01, 0.6), (0.06, 0.09), 1.5
    prog = _frozen(com, l1, j, 3.0)
    mdl = st.equivalent_model(30.0, com, j, l1, G)
    xs = np.linspace(-1.4, 1.4, 7) * mdl.critical_angle(1)
    vs = np.linspace(-1.4, 1.4, 7) * float(mdl.critical_rate(0.0))
    stable, codes = st.stability_map(prog, 0.0, xs, vs, outcomes=True)
    mu = mdl.margin(xs[:, None], vs[None, :], 'impacts')
    clear = np.abs(mu) > 0.05
    assert clear.sum() > 30
    np.testing.assert_array_equal(stable[clear], mu[clear] > 0)
    falls = [st.OUTCOMES.index(o) for o in ('overturned', 'fell')]
    assert set(np.unique(codes[~stable])) <= set(falls)
    assert stable.any() and (~stable).any()
    # the paper's eq. 83 fires with the CoM right above the edge, moving outwards
    r = st.simulate_tipping(prog, 0.0, 0.5 * mdl.critical_angle(1), 3.0)
    assert r.outcome == 'overturned'
    y = com_world(com, l1, r.xi) - pivot_of(l1, 1)
    assert abs(y[0]) < 1e-6 and r.xi > mdl.critical_angle(1)


def test_eq84_contact_of_the_other_leg():
    """Check T*, E_k* and the two conditions of eq. 84 on a frozen pose with a swing foot."""
    com, l1, j, m = (0.0, 0.6), (0.05, 0.05), 1.5, 30.0
    pad = np.array([0.3, 0.02])                        # the other foot's pad centre (u, h)
    r_pad = 0.005
    pads = np.array([[pad], [pad]])
    prog = _frozen(com, l1, j, 1.0, pads=pads, pad_radius=r_pad)
    mdl = st.equivalent_model(m, com, j, l1, G)
    e = pivot_of(l1, -1)
    xi_c = -brentq(lambda x: (pad[0] - e[0]) * math.sin(-x) + pad[1] * math.cos(x) - r_pad,
                   0.0, 0.5)
    assert mdl.critical_angle(-1) < xi_c < 0            # the pad comes before the hump
    res = st.simulate_tipping(prog, 0.5, 0.0, -2.0, delta1=0.6, delta2=1.0)
    assert res.outcome in ('contact', 'hard contact')
    assert res.xi == pytest.approx(xi_c, abs=1e-7)
    # energy conservation on the edge: E_k at xi_c, converted with J* about the contact point
    ek0 = mdl.kinetic_energy(0.0, -2.0)
    xd = -math.sqrt(2 * (ek0 - (mdl.potential_energy(xi_c) - mdl.upright_energy))
                    / mdl.pivot_inertia(-1))
    assert res.xi_dot == pytest.approx(xd, rel=1e-6)
    cw = rot(xi_c) @ (np.asarray(com) - e)
    pw = rot(xi_c) @ (pad - e) - np.array([0.0, r_pad])
    j_star = j + m * (cw - pw) @ (cw - pw)
    assert res.contact_energy == pytest.approx(0.5 * j_star * xd ** 2, rel=1e-6)
    assert res.energy_bound == pytest.approx(1.0 * mdl.barrier(1), rel=1e-9)
    tstar = res.t_star
    frac = (tstar - 0.0) / 1.0
    for d1, d2, outcome in ((1.0 - frac + 0.01, 1e3, 'contact'),
                            (1.0 - frac - 0.01, 1e3, 'early contact'),
                            (1.0, 0.999 * res.contact_energy / mdl.barrier(1), 'hard contact'),
                            (1.0, 1.001 * res.contact_energy / mdl.barrier(1), 'contact')):
        r = st.simulate_tipping(prog, 0.5, 0.0, -2.0, delta1=min(d1, 1.0), delta2=d2)
        assert r.outcome == outcome, (d1, d2)
        assert r.stable == (outcome == 'contact')
    # a slow perturbation turns back before the pad and rocks until the step ends
    v0 = -0.5 * math.sqrt(2 * (mdl.potential_energy(xi_c) - mdl.upright_energy)
                          / mdl.pivot_inertia(-1))
    r = st.simulate_tipping(prog, 0.5, 0.0, v0, delta2=1.0)
    assert r.landings >= 1 and r.stable
    assert r.t_star is None or r.t_star == pytest.approx(1.0)    # only at the nominal end


# ---------------------------------------------------------------------------- with the model
@pytest.fixture(scope='module')
def bm():
    """Return one BipedModel for the module."""
    from biped_control.plant.model import BipedModel
    return BipedModel()


def _stance_pose(bm, theta):
    """Return a pose standing on the left leg with the right leg lifted (model.COORDS)."""
    from biped_control.plant.model import COORDS
    c = np.zeros(len(COORDS))
    c[COORDS.index('r_hip_pitch')] = 0.4
    c[COORDS.index('r_knee')] = 0.8
    c[COORDS.index('r_ankle_pitch')] = 0.4
    c[COORDS.index('frontal')] = theta
    return c


def _mirror(c):
    """Return the mirror image of a pose: legs swapped, theta negated."""
    m = np.concatenate([c[3:6], c[0:3], c[6:8]])
    m[-1] = -c[-1]
    return m


def test_com_and_inertia_against_the_mujoco_model(bm):
    """Check the CoM and the composite inertia of a pose against MuJoCo's own quantities."""
    import mujoco
    from biped_control.synthesis.zmp import ZmpDynamics
    zd = ZmpDynamics(bm)
    pose = _stance_pose(bm, 0.05)
    z = np.zeros(8)
    for plane, col in (('frontal', 9), ('sagittal', 8)):
        sp = st._Sampler(bm)
        c, v, a, inertia, moment, pads = sp.sample(pose, z, z, 'l', (0.0, 0.08, 0.0), 'flat',
                                                   plane)
        zd.sensitivity(pose, None, 'l', (0.0, 0.08, 0.0))
        G_ = zd.induced_velocity_map()
        H = np.zeros((bm.nv, bm.nv))
        mujoco.mj_fullM(zd.m, zd.data, H)
        j_n = G_[:, col] @ H @ G_[:, col]                  # about the axis through N
        assert inertia + bm.total_mass * (c @ c) == pytest.approx(j_n, rel=1e-9)
        xi = np.array(zd.data.xipos[1:])
        ref = (zd.m.body_mass[1:] @ xi) / bm.total_mass - np.array([0.0, 0.08, 0.0])
        u, _ = st.plane_axes(plane, 'l')
        assert c == pytest.approx([ref @ u, ref[2]], abs=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-9)
        assert abs(moment) < 1e-9
        assert np.all(pads[:, 1] - bm.params.transducers.radius > 0.02)    # the foot is lifted


def _static_synergy(bm, n=40, T=1.0):
    """Return a Synergy holding a still stance on the left foot over its whole period.

    theta is chosen so that the CoM lies over the stance foot's N in the frontal plane; the
    first two samples are marked as double support.
    """
    from biped_control.synthesis.synergy import CONTACT_CODES, FORMAT_VERSION, Synergy
    theta = brentq(lambda th: st.pose_model(bm, _stance_pose(bm, th)).com[0], -0.2, 0.3)
    pose = _stance_pose(bm, theta)
    phi = np.array([pose] * n)
    contact = np.array([[CONTACT_CODES['flat'], CONTACT_CODES['swing']]] * n)
    contact[[0, 1]] = [CONTACT_CODES['heel'], CONTACT_CODES['toe']]
    pos = np.array([[0.0, 0.08, 0.0]] * n)
    syn = Synergy(meta={'format_version': FORMAT_VERSION, 'T': T, 'gait': 'still', 'S': 1.0},
                  t=np.arange(n) * T / n, phi=phi, dphi=np.zeros_like(phi),
                  ddphi=np.zeros_like(phi), beta=np.zeros((n, 10)), dbeta=np.zeros((n, 10)),
                  ddbeta=np.zeros((n, 10)), zmp=pos.copy(), zmp_model=pos.copy(),
                  anchor=np.zeros(n, dtype=int), anchor_pos=pos, alpha=np.ones(n),
                  loads=np.zeros((n, 8)), A=np.zeros((n, 8, 10)), B=np.zeros((2, 10, 10)),
                  contact=contact, ddphi_end=np.zeros((2, 8)))
    return syn, theta


def test_margin_along_a_still_synergy(bm):
    """Check eqs. 68-76 along a synergy: the mirror stance, the CoM over N, theta's effect."""
    syn, theta = _static_synergy(bm)
    n = len(syn.t)
    for plane in st.PLANES:
        mas = st.margin_along_synergy(syn, bm, plane)
        assert list(mas.single) == [k >= 2 for k in range(n)]
        k = 5
        ref = st.pose_model(bm, syn.phi[k], plane, 'l', syn.anchor_pos[k])
        assert mas.model(k).barrier(1) == pytest.approx(ref.barrier(1), rel=1e-12)
        # the mirror image standing on the right foot has the same plane geometry
        mir = st.pose_model(bm, _mirror(syn.phi[k]), plane, 'r', (0.3, -0.08, 0.0))
        np.testing.assert_allclose(mir.com, mas.com[k], atol=1e-9)
        assert mir.inertia == pytest.approx(mas.inertia[k], rel=1e-9)
        inert = st.margin_along_synergy(syn, bm, plane, field='inertial')
        np.testing.assert_allclose(inert.barrier, mas.barrier, atol=1e-9)   # nothing moves
    front = st.margin_along_synergy(syn, bm, 'frontal')
    assert front.com[5, 0] == pytest.approx(0.0, abs=1e-9)
    assert front.stands.all()
    # a symmetric foot with the CoM over N: both sides alike, eq. 74 at xi = 0
    np.testing.assert_allclose(front.barrier[:, 0], front.barrier[:, 1], rtol=1e-9)
    mdl = front.model(5)
    assert front.critical_rate[5, 0] == pytest.approx(float(mdl.critical_rate(0.0, 1)))
    assert front.critical_angle[5, 0] == pytest.approx(
        math.atan2(bm.params.transducers.s, front.com[5, 1]))
    # leaning further out (theta up on the left stance) brings the CoM to the outer edge
    out = st.pose_model(bm, _stance_pose(bm, theta + 0.02))
    assert out.com[0] < 0 and out.barrier(1) < mdl.barrier(1) < out.barrier(-1)


def test_tipping_program_of_a_still_synergy(bm):
    """Check the Fig. 15 model built from a synergy: nominal, small and large perturbations."""
    syn, _ = _static_synergy(bm)
    with pytest.raises(ValueError, match='single support'):
        st.tipping_program(syn, bm, 'frontal', 0.01)
    prog = st.tipping_program(syn, bm, 'frontal', 0.2)
    assert prog.t_start == 0.0 and prog.t_contact == pytest.approx(1.0)
    mdl = st.margin_along_synergy(syn, bm, 'frontal').model(10)
    assert prog.inertia == pytest.approx(mdl.inertia)
    assert st.simulate_tipping(prog, 0.2, 0.0, 0.0).outcome == 'nominal contact'
    rate = float(mdl.critical_rate(0.0, 1))
    assert st.simulate_tipping(prog, 0.2, 0.0, 1.2 * rate).outcome == 'overturned'
    r = st.simulate_tipping(prog, 0.2, 0.0, 0.5 * rate)
    assert r.stable and r.landings >= 1
    # towards the lifted right foot: it comes down on it
    r = st.simulate_tipping(prog, 0.2, 0.0, -3.0 * rate, delta1=1.0, delta2=1e3)
    assert r.outcome == 'contact' and r.xi < 0 and r.t_star < prog.t_contact
    with pytest.raises(ValueError):
        st.tipping_program(syn, bm, 'frontal', 0.2, inertia='eq77')      # alpha'' = 0


def test_command_line(bm, tmp_path, capsys):
    """Check the figure command: its one-line errors (exit 2) and a small run."""
    syn, _ = _static_synergy(bm, n=24)
    path = tmp_path / 'still.npz'
    syn.save(path)
    for argv, text in (([], 'required'),
                       (['--synergy', str(tmp_path / 'no.npz')], 'required'),
                       (['--synergy', str(tmp_path / 'no.npz'), '--out', str(tmp_path)],
                        'no such file'),
                       (['--synergy', str(path), '--out', str(tmp_path), '--time', '5'],
                        'outside the period'),
                       (['--synergy', str(path), '--out', str(tmp_path), '--time', '0.01'],
                        'not in single support'),
                       (['--synergy', str(path), '--out', str(tmp_path), '--grid', '1'],
                        'at least 2')):
        with pytest.raises(SystemExit) as exc:
            st.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert text in err and err.count('\n') == 1, err
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a synergy')
    with pytest.raises(SystemExit) as exc:
        st.main(['--synergy', str(bad), '--out', str(tmp_path)])
    assert exc.value.code == 2 and 'not a biped_control synergy' in capsys.readouterr().err
    out = tmp_path / 'fig'
    assert st.main(['--synergy', str(path), '--out', str(out), '--grid', '3']) == 0
    summary = json.loads((out / 'stability.json').read_text())
    assert summary['planes']['frontal']['nominal'] == 'nominal contact'
    for f in ('fig14_frontal.png', 'fig17_frontal.png', 'margin_frontal.png'):
        assert (out / f).stat().st_size > 10000
