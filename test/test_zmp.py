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

"""Tests of synthesis.zmp: placement, ground wrench, connection equations, loads, A and B."""

import mujoco
import numpy as np
import pytest

from biped_control.plant.model import BipedModel, COORDS, ROLL_JOINTS
from biped_control.synthesis.zmp import (EXTERNAL_ANGLES, moments_sum_formula, STAR_COORDS,
                                         ZmpDynamics)

G0 = 9.81
C_MID = np.array([0.1, 0.35, 0.25, -0.05, 0.15, -0.1, 0.05, 0.03])   # a mid-stance-like pose


@pytest.fixture(scope='module')
def bm():
    """Build the biped once for the module."""
    return BipedModel()


@pytest.fixture(scope='module')
def zd(bm):
    """Return one ZmpDynamics shared by the tests."""
    return ZmpDynamics(bm)


def _trajectory(seed):
    """Return a smooth random coordinate trajectory and its exact first two derivatives."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(0.05, 0.3, 8)
    w = rng.uniform(2.0, 8.0, 8)
    ph = rng.uniform(0.0, 2 * np.pi, 8)

    def q(t):
        return C_MID + amp * np.sin(w * t + ph)

    def dq(t):
        return amp * w * np.cos(w * t + ph)

    def ddq(t):
        return -amp * w * w * np.sin(w * t + ph)
    return q, dq, ddq


def _mg(zd):
    return zd.total_mass * G0


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_place_puts_the_sole_flat_and_at_rest(zd, bm, anchor):
    """After place() the anchor sole is at anchor_pos, flat, with zero velocity/acceleration."""
    q, dq, ddq = _trajectory(3)
    ap = np.array([0.3, -0.2, 0.05])
    m, d = zd.m, zd.data
    s = bm.sole_site[anchor]
    for t in (0.0, 0.4, 1.1):
        zd.place(q(t), dq(t), ddq(t), anchor, ap)
        np.testing.assert_allclose(d.site_xpos[s], ap, atol=1e-12)
        np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3), np.eye(3), atol=1e-12)
        assert np.linalg.norm(d.qvel[:6]) > 0.1         # the base does move
        v = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, s, v, 0)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        mujoco.mj_rnePostConstraint(m, d)
        a = np.zeros(6)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, s, a, 0)
        # MuJoCo's cacc carries the -gravity offset (accelerometer convention)
        np.testing.assert_allclose(a, [0, 0, 0, 0, 0, G0], atol=1e-10)
        # the analytic inverse of the free-joint block of the sole Jacobian
        J = np.zeros((6, m.nv))
        mujoco.mj_jacSite(m, d, J[:3], J[3:], s)
        np.testing.assert_allclose(J[:, :6] @ zd._Jbinv, np.eye(6), atol=1e-12)
        # the coordinates are written as given (theta into all four roll joints)
        np.testing.assert_allclose(bm.get_coords(d.qpos), q(t), atol=1e-15)
        for r in ROLL_JOINTS:
            assert d.qpos[bm.qadr[r]] == pytest.approx(q(t)[-1])


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_base_velocity_and_acceleration_are_the_pose_derivatives(zd, anchor):
    """The base qvel/qacc of place() equal finite differences of the placed base pose."""
    q, dq, ddq = _trajectory(5)
    m, d = zd.m, zd.data
    h = 1e-4
    ap = (0.1, 0.05, 0.0)
    for t in (0.2, 0.9):
        poses, vels = [], []
        for k in (-1, 0, 1):
            zd.place(q(t + k * h), dq(t + k * h), ddq(t + k * h), anchor, ap)
            poses.append(np.array(d.qpos))
            vels.append(np.array(d.qvel))
        zd.place(q(t), dq(t), ddq(t), anchor, ap)
        v_fd = np.zeros(m.nv)
        mujoco.mj_differentiatePos(m, v_fd, 2 * h, poses[0], poses[2])
        np.testing.assert_allclose(v_fd[:6], d.qvel[:6], atol=1e-6)
        np.testing.assert_allclose((vels[2][:6] - vels[0][:6]) / (2 * h), d.qacc[:6], atol=1e-5)


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_static_ground_force_and_zmp_by_hand(zd, anchor):
    """At rest the ground carries (0, 0, m g) and the ZMP is the CoM's ground projection."""
    rng = np.random.default_rng(11)
    d = zd.data
    for _ in range(3):
        c = C_MID + rng.uniform(-0.2, 0.2, 8)
        ap = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.02])
        zd.place(c, np.zeros(8), np.zeros(8), anchor, ap)
        F, MO = zd.ground_wrench()
        com = np.array(d.subtree_com[0])
        np.testing.assert_allclose(F, [0, 0, _mg(zd)], atol=1e-9)
        np.testing.assert_allclose(MO, np.cross(com, F), atol=1e-9)
        np.testing.assert_allclose(zd.zmp_point(), [com[0], com[1], ap[2]], atol=1e-12)
        np.testing.assert_allclose(zd.zmp_moments([com[0], com[1], -0.3]), 0.0, atol=1e-9)
        # about the sole point N: M_x = m g (y_c - y_N), M_y = -m g (x_c - x_N)
        mx, my = zd.zmp_moments(ap)
        assert mx == pytest.approx(_mg(zd) * (com[1] - ap[1]), abs=1e-9)
        assert my == pytest.approx(-_mg(zd) * (com[0] - ap[0]), abs=1e-9)


@pytest.mark.parametrize('seed', [1, 2, 3])
@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_exact_moments_agree_with_the_sum_formula(zd, seed, anchor):
    """mj_inverse ground wrench == sum_i of eqs. 12-13/31-33 evaluated by finite differences."""
    q, dq, ddq = _trajectory(seed)
    rng = np.random.default_rng(100 + seed)
    tol = 1e-5 * _mg(zd) * 1.0
    for t in rng.uniform(0.0, 2.0, 3):
        ap = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), 0.0])
        p = ap + [rng.uniform(-0.1, 0.15), rng.uniform(-0.05, 0.05), 0.0]
        zd.place(q(t), dq(t), ddq(t), anchor, ap)
        F, _ = zd.ground_wrench()
        M = zd.moment_about(p)
        Mxy = zd.zmp_moments(p)
        F2, M2 = moments_sum_formula(zd, q, t, p, anchor, ap)
        # the motion is genuinely dynamic: inertial terms are far above the tolerance
        assert np.linalg.norm(F - [0, 0, _mg(zd)]) > 1000 * tol
        np.testing.assert_allclose(F2, F, atol=tol)
        np.testing.assert_allclose(M2, M, atol=tol)
        np.testing.assert_allclose(M2[:2], Mxy, atol=tol)


def test_sum_formula_detects_a_wrong_sign(zd):
    """The agreement test can fail: flipping the sign of the accelerations breaks it."""
    q, dq, ddq = _trajectory(7)
    zd.place(q(0.3), -dq(0.3), -ddq(0.3), 'l', (0, 0, 0))
    M = zd.zmp_moments((0.05, 0, 0))
    _, M2 = moments_sum_formula(zd, q, 0.3, (0.05, 0, 0), 'l', (0, 0, 0))
    assert np.abs(M - M2[:2]).max() > 1.0


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_connection_equations_are_exact_and_solvable(zd, anchor):
    """M0 + Q u reproduces the moments for any (psi'', theta''); the solution zeroes them."""
    q, dq, ddq = _trajectory(9)
    rng = np.random.default_rng(9)
    ap = (0.2, 0.1, 0.0)
    p = (0.25, 0.1, 0.0)
    for t in (0.1, 0.6, 1.3):
        M0, Q = zd.connection_equations(q(t), dq(t), ddq(t)[:6], p, anchor, ap)
        for u in (np.zeros(2), rng.normal(size=2) * 5.0):
            ddc = np.concatenate([ddq(t)[:6], u])
            zd.place(q(t), dq(t), ddc, anchor, ap)
            np.testing.assert_allclose(M0 + Q @ u, zd.zmp_moments(p), rtol=1e-10, atol=1e-9)
        u = zd.solve_accelerations(q(t), dq(t), ddq(t)[:6], p, anchor, ap)
        zd.place(q(t), dq(t), np.concatenate([ddq(t)[:6], u]), anchor, ap)
        np.testing.assert_allclose(zd.zmp_moments(p), 0.0, atol=1e-9)
        np.testing.assert_allclose(zd.zmp_point(0.0)[:2], p[:2], atol=1e-10)


@pytest.mark.parametrize('anchor', ['l', 'r'])
@pytest.mark.parametrize('pivot', ['flat', 'heel', 'toe'])
def test_moment_sensitivities_are_the_inverse_dynamics_differences(zd, anchor, pivot):
    """D = dM/dcoords'' from one call equals the moment changes of unit accelerations."""
    q, dq, ddq = _trajectory(4)
    rng = np.random.default_rng(4)
    ap = (0.2, 0.1, 0.0)
    p = (0.25, 0.1, 0.0)
    for t in (0.2, 0.9):
        M, D = zd.moment_sensitivities(q(t), dq(t), ddq(t)[:6], p, anchor, ap, pivot)
        base = np.concatenate([ddq(t)[:6], [0.0, 0.0]])
        zd.place(q(t), dq(t), base, anchor, ap, pivot)
        np.testing.assert_allclose(M, zd.zmp_moments(p), rtol=1e-12, atol=1e-9)
        for _ in range(3):                      # any acceleration: M + D u (affine, exact)
            u = rng.normal(size=8) * 3.0
            zd.place(q(t), dq(t), base + u, anchor, ap, pivot)
            np.testing.assert_allclose(M + D @ u, zd.zmp_moments(p), rtol=1e-9, atol=1e-8)
        _, Q = zd.connection_equations(q(t), dq(t), ddq(t)[:6], p, anchor, ap, pivot)
        np.testing.assert_allclose(D[:, 6:], Q, rtol=1e-12, atol=1e-12)


def test_solve_accelerations_reports_a_singular_system(bm):
    """A singular Q raises LinAlgError naming the problem."""
    class Singular(ZmpDynamics):
        def connection_equations(self, *args, **kwargs):
            return np.ones(2), np.array([[1.0, 2.0], [2.0, 4.0]])

    with pytest.raises(np.linalg.LinAlgError, match='singular'):
        Singular(bm).solve_accelerations(C_MID, np.zeros(8), np.zeros(6), (0, 0, 0))


def test_zmp_rejects_bad_input(zd):
    """Wrong shapes, anchors and split factors fail with clear messages."""
    with pytest.raises(ValueError, match='8 entries'):
        zd.place(np.zeros(7))
    with pytest.raises(ValueError, match='anchor'):
        zd.place(np.zeros(8), anchor='x')
    with pytest.raises(ValueError, match='alpha'):
        zd.joint_loads(np.zeros(8), np.zeros(8), np.zeros(8), alpha=1.5)
    with pytest.raises(RuntimeError, match='place'):
        ZmpDynamics(zd.bm).ground_wrench()


def _subtree(m, body):
    """Return the bodies of the subtree rooted at ``body``."""
    out = []
    for b in range(1, m.nbody):
        a = b
        while a > 0 and a != body:
            a = m.body_parentid[a]
        if a == body:
            out.append(b)
    return out


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_static_loads_by_hand(zd, bm, anchor):
    """At rest the drive loads are the gravity torques with the ground reaction on the foot."""
    m, d = zd.m, zd.data
    rng = np.random.default_rng(21)
    foot = bm.body[f'{anchor}_foot']
    mg = _mg(zd)
    for _ in range(3):
        c = C_MID + rng.uniform(-0.15, 0.15, 8)
        loads = zd.joint_loads(c, np.zeros(8), np.zeros(8), anchor, (0.1, 0.0, 0.0))
        com = np.array(d.subtree_com[0])
        cop = np.array([com[0], com[1], 0.0])
        F = np.array([0.0, 0.0, mg])
        # 1) independent: tau_j = -a_j . sum over the subtree of (r_i - o_j) x (weight_i
        #    [+ ground reaction at the CoM projection if the anchor foot is in the subtree])
        tau = {}
        for name in list(COORDS[:-1]) + list(ROLL_JOINTS):
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            o, a = d.xanchor[j], d.xaxis[j]
            bodies = _subtree(m, m.jnt_bodyid[j])
            mom = sum(np.cross(d.xipos[b] - o, m.body_mass[b] * np.array([0, 0, -G0]))
                      for b in bodies)
            if foot in bodies:
                mom = mom + np.cross(cop - o, F)
            tau[name] = -a @ mom
        hand = np.array([tau[n] for n in COORDS[:-1]] + [sum(tau[r] for r in ROLL_JOINTS)])
        np.testing.assert_allclose(loads, hand, atol=1e-9 * mg)
        # 2) qfrc_bias (gravity) corrected by the foot reaction through the sole Jacobian
        J = np.zeros((6, m.nv))
        mujoco.mj_jacSite(m, d, J[:3], J[3:], bm.sole_site[anchor])
        N = d.site_xpos[bm.sole_site[anchor]]
        W = np.concatenate([F, np.cross(cop - N, F)])
        np.testing.assert_allclose(loads, bm.coord_to_dof.T @ (d.qfrc_bias - J.T @ W),
                                   atol=1e-9 * mg)
        np.testing.assert_allclose(zd.base_residual, 0.0, atol=1e-9 * mg)


def test_double_support_split(zd):
    """Double support: the two foot wrenches add up to the required one; alpha=1 is single."""
    q, dq, ddq = _trajectory(4)
    mg = _mg(zd)
    for t in (0.3, 0.8):
        single = zd.joint_loads(q(t), dq(t), ddq(t), 'l', (0, 0, 0))
        np.testing.assert_allclose(zd.joint_loads(q(t), dq(t), ddq(t), 'l', (0, 0, 0), 1.0),
                                   single, atol=1e-12)
        for alpha in (0.0, 0.3, 0.75):
            zd.joint_loads(q(t), dq(t), ddq(t), 'l', (0, 0, 0), alpha)
            np.testing.assert_allclose(zd.base_residual, 0.0, atol=1e-9 * mg)
            F, MO = zd.ground_wrench()
            fw = zd.foot_wrenches
            np.testing.assert_allclose(fw['l'][0] + fw['r'][0], F, atol=1e-9 * mg)
            np.testing.assert_allclose(fw['l'][0], alpha * F, atol=1e-9 * mg)
            tot = sum(np.cross(N, f) + mom for f, mom, N in fw.values())
            np.testing.assert_allclose(tot, MO, atol=1e-9 * mg)
    # symmetric upright stance, equal shares: mirror-equal pitch loads on the two legs
    loads = zd.joint_loads(np.zeros(8), np.zeros(8), np.zeros(8), 'l', (0, 0.08, 0), 0.5)
    np.testing.assert_allclose(loads[0:3], loads[3:6], atol=1e-9 * mg)
    np.testing.assert_allclose(zd.foot_wrenches['l'][0], [0, 0, mg / 2], atol=1e-9 * mg)


def _pose_star(zd, phi, anchor, ap):
    """Place at the coordinates phi[:8], then tip the whole biped by (xi_s, xi_f) about N."""
    m, d = zd.m, zd.data
    zd.place(phi[:8], None, None, anchor, ap)
    rot = np.zeros(4)
    mujoco.mju_axisAngle2Quat(rot, [0, 1, 0], phi[8])
    qx = np.zeros(4)
    mujoco.mju_axisAngle2Quat(qx, [1, 0, 0], phi[9])
    mujoco.mju_mulQuat(rot, rot, qx)
    Rm = np.zeros(9)
    mujoco.mju_quat2Mat(Rm, rot)
    N = np.asarray(ap, dtype=float)
    d.qpos[0:3] = N + Rm.reshape(3, 3) @ (d.qpos[0:3] - N)
    qb = np.array(d.qpos[3:7])
    mujoco.mju_mulQuat(d.qpos[3:7], rot, qb)
    mujoco.mj_kinematics(m, d)
    return np.array(d.xipos[1:]), np.array(d.ximat[1:]).reshape(-1, 3, 3)


def _kinetic_energy(zd, phi, u, anchor, ap, h=1e-6):
    """Return the kinetic energy of the motion phi* + s u at s = 0, from pose differences."""
    m = zd.m
    xp, Rp = _pose_star(zd, phi + h * u, anchor, ap)
    xm, Rm = _pose_star(zd, phi - h * u, anchor, ap)
    v = (xp - xm) / (2 * h)
    ke = 0.5 * np.sum(m.body_mass[1:] * np.sum(v * v, axis=1))
    q = np.zeros(4)
    w = np.zeros(3)
    for i in range(len(Rp)):
        mujoco.mju_mat2Quat(q, (Rp[i] @ Rm[i].T).ravel())
        mujoco.mju_quat2Vel(w, q, 2 * h)
        R = 0.5 * (Rp[i] + Rm[i])
        wl = R.T @ w
        ke += 0.5 * wl @ (m.body_inertia[i + 1] * wl)
    return ke


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_sensitivity_matrix_A(zd, anchor):
    """A = (G^T H G)[drives]: matches load increments and the kinetic energy of phi* motions."""
    q, dq, ddq = _trajectory(6)
    ap = (0.05, 0.0, 0.0)
    c = q(0.5)
    A, B = zd.sensitivity(c, dq(0.5), anchor, ap)
    assert A.shape == (8, len(STAR_COORDS)) and B.shape == (10, 10)
    np.testing.assert_allclose(A[:, :8], A[:, :8].T, atol=1e-10)
    # eq. 27 with xi'' = 0: load increments are A[:, :8] times the acceleration increments
    dd = np.random.default_rng(6).normal(size=8) * 3.0
    l0 = zd.joint_loads(c, dq(0.5), ddq(0.5), anchor, ap)
    l1 = zd.joint_loads(c, dq(0.5), ddq(0.5) + dd, anchor, ap)
    np.testing.assert_allclose(l1 - l0, A[:, :8] @ dd, rtol=1e-9, atol=1e-9)
    # independently: u^T (G^T H G) u = 2 T(u), T from finite differences of poses (polarisation)
    phi = np.concatenate([c, [0.0, 0.0]])
    n = len(STAR_COORDS)
    eye = np.eye(n)
    ke = [_kinetic_energy(zd, phi, eye[j], anchor, ap) for j in range(n)]
    for k in range(8):
        for j in range(n):
            if j == k:
                ref = 2.0 * ke[k]
            else:
                ref = _kinetic_energy(zd, phi, eye[k] + eye[j], anchor, ap) - ke[k] - ke[j]
            assert A[k, j] == pytest.approx(ref, abs=1e-5 * max(1.0, abs(A[k, k])))


@pytest.mark.parametrize('anchor', ['l', 'r'])
def test_external_matrix_B(zd, anchor):
    """B is an invertible integer matrix and linearises the absolute angles of the bodies."""
    B = zd.external_matrix(anchor)
    assert len(EXTERNAL_ANGLES) == B.shape[0] == B.shape[1] == len(STAR_COORDS)
    assert np.array_equal(B, np.rint(B))
    assert abs(np.linalg.det(B)) == pytest.approx(1.0)
    k = {n: i for i, n in enumerate(STAR_COORDS)}
    a = anchor
    o = 'r' if anchor == 'l' else 'l'
    # by hand from the joint axes (ankle/hip pitch about -y, knee about +y, trunk about +y)
    assert B[0].tolist() == np.eye(10)[k['xi_s']].tolist()
    assert B[1, k[f'{a}_ankle_pitch']] == 1 and B[2, k[f'{a}_knee']] == -1
    np.testing.assert_array_equal(B[4] - B[3], np.eye(10)[k['trunk_pitch']])
    np.testing.assert_array_equal(B[5] - B[3], -np.eye(10)[k[f'{o}_hip_pitch']])
    np.testing.assert_array_equal(B[9], np.eye(10)[k['xi_f']] - np.eye(10)[k['frontal']])
    # linearisation: small phi* at the zero pose moves the absolute angles by B dphi*
    m, d = zd.m, zd.data
    dphi = np.random.default_rng(8).uniform(-1, 1, 10) * 1e-4
    _, R = _pose_star(zd, dphi, anchor, (0, 0, 0))
    bodies = ['{a}_foot', '{a}_shank', '{a}_thigh', 'pelvis', 'trunk', '{o}_thigh', '{o}_shank',
              '{o}_foot', '{a}_foot', '{a}_shank']
    axes = [1] * 8 + [0, 0]
    beta = []
    for name, ax in zip(bodies, axes):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name.format(a=a, o=o))
        Rw = d.xmat[b].reshape(3, 3)
        skew = 0.5 * (Rw - Rw.T)
        beta.append([skew[2, 1], skew[0, 2]][ax])
    np.testing.assert_allclose(beta, B @ dphi, atol=1e-7)
    A, B2 = zd.sensitivity(C_MID, None, anchor)
    np.testing.assert_array_equal(B2, B)
