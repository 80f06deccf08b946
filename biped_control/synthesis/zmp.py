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

"""Equations of dynamic connections (eqs. 1, 12-13, 31-33) and the sensitivity matrices (25-28).

Everything is computed from the MuJoCo model with exact rigid-body dynamics (``bm.analysis``:
the biped with every constraint disabled), instead of the paper's hand-expanded sums.

Analysis kinematics
    During a half step one foot, the *anchor* (``'l'`` or ``'r'``), stands flat on the ground
    and does not move: its sole site (the nominal point N of Fig. 9) is at ``anchor_pos``, its
    frame is aligned with the world frame, and the site's velocity and acceleration are zero.
    Given the 8 internal coordinates of :data:`plant.model.COORDS` and their first and
    second time derivatives, the floating base (the free joint ``root``) is then determined:
    :meth:`ZmpDynamics.place` computes its pose, velocity and acceleration.

Ground wrench
    With the constraints disabled, ``mj_inverse`` returns in ``qfrc_inverse[0:6]`` the
    generalised force the unactuated free joint would need.  Only the ground can supply it, so it
    is the required ground reaction: the force ``F`` (world frame) acts at the pelvis origin and
    the torque is ``R_base @ qfrc_inverse[3:6]`` (MuJoCo's angular dofs of a free joint are in the
    body frame).  By d'Alembert's principle

        ``F = sum_i m_i (a_i - g)``,
        ``M_p = sum_i [(r_i - p) x m_i (a_i - g) + d/dt(I_i w_i)]``,

    i.e. the ground reaction moment about ``p`` is minus the moment of gravity and of the inertial
    forces (``g = (0, 0, -9.81)``, ``r_i``, ``a_i`` the CoM position and acceleration of body
    ``i``).  :func:`moments_sum_formula` evaluates this sum independently (finite differences).

Sign convention (the same as the paper)
    ``(M_x, M_y)`` of :meth:`ZmpDynamics.zmp_moments` are the horizontal components, in the
    right-handed world frame (x forward, y left, z up), of the moment about ``p`` of the ground
    reaction.  Expanding ``M_p`` above with ``p`` at the origin gives
    ``M_y = sum m_i (x''_i z_i - z''_i x_i) - g sum m_i x_i + ...`` and
    ``M_x = sum m_i (z''_i y_i - y''_i z_i) + g sum m_i y_i + ...``, term by term the structure of
    eqs. 12 and 13 (the ``V, W, P`` of eq. 31 are x'' coefficients, ``R, S, T`` of eq. 33 are z''
    coefficients, ``A, C`` of eq. 32 are y'' coefficients), and it is the moment eq. 35 measures
    with the transducers (``s (F_Bz - F_Cz) = M_x`` with B at +y; ``d1 F_Az - d2 (F_Bz + F_Cz) =
    M_y`` with A behind N).  The ZMP condition is ``M_x = M_y = 0`` in both conventions.

Misprints in the paper (Math. Biosci. 15, 1972, as printed)
    * eqs. 12-13: the factors written ``theta``, ``psi`` and ``beta`` in front of the brackets and
      of the ``J`` terms must be the accelerations (theta'', psi'', beta''): the equations are
      affine in the accelerations (eq. 1, ``Q Y' + Q1 = 0``); the same lost dots appear inside
      several ``P``, ``C``, ``T`` coefficients.  ``A_1 = a cos(beta_2R) cos(theta)`` should read
      ``beta_2L`` (compare ``R_1``).  The text before eq. 1 names the coordinates ``psi, Gamma``:
      read ``psi, theta``.
    * eq. 29 ``dM = A^-1 d(phi*'')`` is dimensionally wrong: ``A`` is n x (n+1) and eq. 27 gives
      ``dM = A d(phi*'')``; eq. 30 is therefore ``dM = A B^-1 d(beta'')`` (the printed
      ``d(beta)`` must be the acceleration increment of eq. 24).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import mujoco
import numpy as np

from ..plant.model import BipedModel, COORDS, ROLL_JOINTS, SIDES

#: The perturbed coordinates phi* of eq. 25: the 8 internal coordinates, then the two small
#: rotations of the anchor foot about the world y axis (xi_s, sagittal tipping) and the world x
#: axis (xi_f, frontal tipping) through its sole point N.  xi_s, xi_f have no drive.
STAR_COORDS = COORDS + ('xi_s', 'xi_f')

#: The external (absolute) angles beta of eq. 25, in the order of the rows of ``B``.  The eight
#: pitch angles are rotations about the world +y axis and the two roll angles rotations about
#: the world +x axis, all measured from the zero pose (upright, every coordinate zero), so that
#: ``beta = B phi*`` with zero constant at that pose.  The paper measures its beta from the
#: horizontal (``beta = pi/2 - phi - xi``, after eq. 18), i.e. the same angles up to a constant
#: offset and a sign per angle.
EXTERNAL_ANGLES = ('anchor_foot_pitch', 'anchor_shank_pitch', 'anchor_thigh_pitch',
                   'pelvis_pitch', 'trunk_pitch_abs', 'swing_thigh_pitch',
                   'swing_shank_pitch', 'swing_foot_pitch', 'anchor_foot_roll', 'legs_roll')

# (body, world axis index) of each external angle; '{a}' = anchor side, '{o}' = the other side.
_EXTERNAL_DEF = (('{a}_foot', 1), ('{a}_shank', 1), ('{a}_thigh', 1), ('pelvis', 1),
                 ('trunk', 1), ('{o}_thigh', 1), ('{o}_shank', 1), ('{o}_foot', 1),
                 ('{a}_foot', 0), ('{a}_shank', 0))

_I_PSI = COORDS.index('trunk_pitch')
_I_THETA = COORDS.index('frontal')
_IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
_EYE3 = np.eye(3)
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


def _other(side: str) -> str:
    return 'r' if side == 'l' else 'l'


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a x b for two 3-vectors (np.cross is slow on single vectors)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class ZmpDynamics:
    """Inverse dynamics of the biped under the analysis kinematics (one foot fixed and flat).

    The object holds its own ``MjData`` on ``bm.analysis`` and preallocated work arrays; it is
    not thread-safe.  After :meth:`place` the data describe the placed state and the required
    ground wrench is available from :meth:`ground_wrench`, :meth:`moment_about`,
    :meth:`zmp_moments` and :meth:`zmp_point`.
    """

    def __init__(self, bm: BipedModel):
        """Bind to ``bm.analysis`` and precompute index maps."""
        self.bm = bm
        self.m = bm.analysis
        self.data = mujoco.MjData(self.m)
        m = self.m
        if m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) == 0:
            raise ValueError('ZmpDynamics needs the analysis model (constraints disabled)')
        self.nv = m.nv
        self.gravity = np.array(m.opt.gravity, dtype=float)
        self.total_mass = float(np.sum(m.body_mass))
        names = list(COORDS[:-1]) + list(ROLL_JOINTS)
        self._q_adr = np.array([bm.qadr[n] for n in names])
        self._v_adr = np.array([bm.dadr[n] for n in names])
        self._src = np.array(list(range(len(COORDS) - 1)) + [len(COORDS) - 1] * len(ROLL_JOINTS))
        if sorted(self._v_adr.tolist()) != list(range(6, m.nv)):
            raise ValueError('every joint dof must be set by one internal coordinate')
        self.C = np.array(bm.coord_to_dof, dtype=float)        # nv x 8, qvel = C coords'
        self._site = {sd: bm.sole_site[sd] for sd in SIDES}
        self._foot_body = {sd: int(m.site_bodyid[self._site[sd]]) for sd in SIDES}
        # work arrays
        self._J = {sd: np.zeros((6, m.nv)) for sd in SIDES}   # sole-site Jacobian (point, rot)
        self._Jd = np.zeros((6, m.nv))
        self._Jw = np.zeros((6, m.nv))
        self._Jbinv = np.eye(6)                                # inverse of J[:, :6]
        self._G = np.zeros((m.nv, len(STAR_COORDS)))           # dq/dphi* (qvel = G phi*')
        self._G[:, :len(COORDS)] = self.C
        self._H = np.zeros((m.nv, m.nv))
        self._quat = np.zeros(4)
        self._Rb = np.eye(3)
        self._xb = np.zeros(3)
        self._L2 = np.zeros((2, 6))
        self._ddc = np.zeros(len(COORDS))
        self._B_cache: dict = {}
        # cached views into the MjData buffers (they never move)
        d = self.data
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._qfrc_inv = d.qfrc_inverse
        self._site_xpos = {sd: d.site_xpos[self._site[sd]] for sd in SIDES}
        self._site_xmat = {sd: d.site_xmat[self._site[sd]].reshape(3, 3) for sd in SIDES}
        self._Jrows = {sd: (self._J[sd][:3], self._J[sd][3:]) for sd in SIDES}
        self._Jdrows = (self._Jd[:3], self._Jd[3:])
        self._Gb = self._G[:6, :8]
        self.anchor = 'l'
        self.anchor_pos = np.zeros(3)
        self._placed = False
        self._rolling = {}              # (anchor, pivot) -> what _place_rolling needs of the foot

    # ------------------------------------------------------------------ placement
    def _set_pose(self, coords: np.ndarray, anchor: str, anchor_pos: np.ndarray) -> None:
        """Set qpos from the coordinates and the anchor constraint; run the position stage."""
        if anchor not in SIDES:
            raise ValueError(f"anchor must be 'l' or 'r', got {anchor!r}")
        m, d = self.m, self.data
        qpos = self._qpos
        qpos[self._q_adr] = coords[self._src]
        qpos[0:7] = _IDENTITY_POSE
        mujoco.mj_kinematics(m, d)
        Rb = self._Rb
        Rb[:] = self._site_xmat[anchor].T          # R_base R_sole = I (foot flat, yaw 0)
        np.subtract(anchor_pos, Rb @ self._site_xpos[anchor], out=self._xb)
        mujoco.mju_mat2Quat(self._quat, Rb.ravel())
        qpos[0:3] = self._xb
        qpos[3:7] = self._quat
        mujoco.mj_fwdPosition(m, d)
        self.anchor = anchor
        self.anchor_pos = anchor_pos

    def _base_jacobian_inverse(self) -> None:
        """Fill ``_J[anchor]`` and the analytic inverse of its 6x6 free-joint block.

        MuJoCo's free joint: qvel[0:3] is the world linear velocity of the body origin x_b,
        qvel[3:6] the angular velocity w_loc in the body frame.  A point r fixed to the tree then
        moves with v_r = v_b - (r - x_b) x (R_b w_loc) and the angular velocity is R_b w_loc, so
        ``J_b^-1 = [[I, [r - x_b]x], [0, R_b^T]]`` (checked against mj_jacSite in the tests).
        """
        jp, jr = self._Jrows[self.anchor]
        mujoco.mj_jacSite(self.m, self.data, jp, jr, self._site[self.anchor])
        dx, dy, dz = (self._site_xpos[self.anchor] - self._xb).tolist()
        Ji = self._Jbinv
        Ji[0, 4], Ji[0, 5], Ji[1, 3], Ji[1, 5], Ji[2, 3], Ji[2, 4] = -dz, dy, dz, -dx, -dy, dx
        Ji[3:, 3:] = self._Rb.T

    def place(self, coords: Sequence[float], dcoords: Sequence[float] | None = None,
              ddcoords: Sequence[float] | None = None, anchor: str = 'l',
              anchor_pos: Sequence[float] = (0.0, 0.0, 0.0), pivot: str = 'flat') -> None:
        """Set the full state from the internal coordinates with the anchor foot on the ground.

        ``pivot = 'flat'`` (the whole-foot phase b of Fig. 5): the anchor sole site is put at
        ``anchor_pos`` with the foot frame aligned with the world; the base velocity solves
        ``J_b v_b = -J_j qdot`` and the base acceleration ``J_b a_b = -(J_j qdd + Jdot qdot)``
        (``J`` the 6-row sole-site Jacobian, ``Jdot`` from ``mj_jacDot``), so the sole has zero
        velocity and acceleration.

        ``pivot = 'sole'``: the same whole-foot phase for a program whose pelvis stays level
        (the biometric one): the foot pitch the joints give (zero up to the program's series
        error) turns about N, which stays at ``anchor_pos``; the base keeps the world
        orientation, as below.

        ``pivot = 'heel'`` or ``'toe'`` (phases a and c of Fig. 5): the foot rolls on its heel
        pad A, resp. on the line of its pads B-C, and its pitch rho is whatever the leg joints
        give with the pelvis level (the kinematic algorithm keeps the pelvis level, so the
        program's ankle angle carries the foot's rotation).  The base keeps the world
        orientation (no angular velocity or acceleration); the pad centre, fixed to the foot,
        rolls without slipping: it lies at ``r`` above the ground and ``r rho`` ahead of where it
        is when the foot is flat with its sole point N at ``anchor_pos`` (``r`` the pad radius),
        with velocity ``r rho'`` and acceleration ``r rho''`` along x.  ``anchor_pos`` is thus
        always the footprint (N of the flat foot).

        Then the inverse dynamics is run: the required ground wrench is ready for
        :meth:`ground_wrench`.  ``dcoords``/``ddcoords`` default to zero.
        """
        c = np.asarray(coords, dtype=float)
        dc = np.zeros(len(COORDS)) if dcoords is None else np.asarray(dcoords, dtype=float)
        ddc = np.zeros(len(COORDS)) if ddcoords is None else np.asarray(ddcoords, dtype=float)
        if c.shape != (8,) or dc.shape != (8,) or ddc.shape != (8,):
            raise ValueError('coords, dcoords and ddcoords must have 8 entries (model.COORDS)')
        self._place(c, dc, ddc, anchor, np.asarray(anchor_pos, dtype=float), pivot)

    def _place(self, c: np.ndarray, dc: np.ndarray, ddc: np.ndarray, anchor: str,
               anchor_pos: np.ndarray, pivot: str = 'flat') -> None:
        if pivot != 'flat':
            self._place_rolling(c, dc, ddc, anchor, anchor_pos, pivot)
            return
        m, d = self.m, self.data
        self._set_pose(c, anchor, anchor_pos)
        self._base_jacobian_inverse()
        Gb, Ji = self._Gb, self._Jbinv
        Gb[:] = Ji @ (self._J[anchor] @ self.C)   # base motion induced by each coordinate
        np.negative(Gb, out=Gb)
        qvel = self._qvel
        qvel[self._v_adr] = dc[self._src]
        qvel[0:6] = Gb @ dc
        mujoco.mj_fwdVelocity(m, d)
        jp, jr = self._Jdrows
        mujoco.mj_jacDot(m, d, jp, jr, self._site_xpos[anchor], self._foot_body[anchor])
        qacc = self._qacc
        qacc[self._v_adr] = ddc[self._src]
        qacc[0:6] = Gb @ ddc - Ji @ (self._Jd @ qvel)
        mujoco.mj_inverseSkip(m, d, _STAGE_VEL, 1)
        self._placed = True

    def _pivot_point(self, anchor: str, pivot: str) -> np.ndarray:
        """Return the centre of the rolling pad(s) of ``pivot`` in the foot body frame."""
        pads = self.bm.foot.pads
        if pivot == 'sole':
            return self.bm.foot.nominal
        if pivot == 'heel':
            return pads[0]
        if pivot == 'toe':
            return 0.5 * (pads[1] + pads[2])
        raise ValueError(f"pivot must be 'flat', 'sole', 'heel' or 'toe', got {pivot!r}")

    def _place_rolling(self, c: np.ndarray, dc: np.ndarray, ddc: np.ndarray, anchor: str,
                       anchor_pos: np.ndarray, pivot: str) -> None:
        """Place the biped rolling on the heel or toe pads of the anchor foot (see place)."""
        m, d = self.m, self.data
        if anchor not in SIDES:
            raise ValueError(f"anchor must be 'l' or 'r', got {anchor!r}")
        key = (anchor, pivot)
        fixed = self._rolling.get(key)
        if fixed is None:           # the pad point, its offset from the sole point, the radius
            pf = self._pivot_point(anchor, pivot)
            r = 0.0 if pivot == 'sole' else float(self.bm.params.transducers.radius)
            fixed = self._rolling[key] = (pf, pf - self.bm.foot.nominal, r)
        pf, off, r = fixed
        qpos = self._qpos
        qpos[self._q_adr] = c[self._src]
        qpos[0:7] = _IDENTITY_POSE
        mujoco.mj_kinematics(m, d)
        body = self._foot_body[anchor]
        R = d.xmat[body].reshape(3, 3)
        rho = math.atan2(R[0, 2], R[0, 0])          # foot pitch about +y (toe down > 0)
        p0 = R @ pf + d.xpos[body]                   # pad centre with the base at the origin
        target = anchor_pos + off
        target[0] += r * rho
        self._Rb[:] = _EYE3
        self._xb[:] = target - p0
        qpos[0:3] = self._xb
        mujoco.mj_fwdPosition(m, d)
        self.anchor = anchor
        self.anchor_pos = anchor_pos
        point = R @ pf + d.xpos[body]
        jp, jr = self._Jrows[anchor]
        mujoco.mj_jac(m, d, jp, jr, point, body)
        Gb = self._Gb
        Gb[:] = 0.0
        JC_p = jp @ self.C                           # point velocity per coordinate (base still)
        JC_r = jr[1] @ self.C                        # foot pitch rate per coordinate
        Gb[0:3] = -JC_p
        Gb[0] += r * JC_r
        qvel = self._qvel
        qvel[self._v_adr] = dc[self._src]
        qvel[0:6] = Gb @ dc
        mujoco.mj_fwdVelocity(m, d)
        jdp, jdr = self._Jdrows
        mujoco.mj_jacDot(m, d, jdp, jdr, point, body)
        qacc = self._qacc
        qacc[self._v_adr] = ddc[self._src]
        qacc[0:6] = Gb @ ddc
        qacc[0:3] -= jdp @ qvel
        qacc[0] += r * float(jdr[1] @ qvel)
        mujoco.mj_inverseSkip(m, d, _STAGE_VEL, 1)
        self._placed = True

    # ------------------------------------------------------------------ ground wrench
    def _check(self) -> None:
        if not self._placed:
            raise RuntimeError('call place() first')

    def ground_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the required ground reaction (F, M_O): world force and moment about the origin.

        ``F = qfrc_inverse[0:3]`` acts at the base origin ``x_b``; the torque is
        ``tau = R_b qfrc_inverse[3:6]``; ``M_O = tau + x_b x F``.
        """
        self._check()
        q = self.data.qfrc_inverse
        F = np.array(q[0:3])
        tau = self._Rb @ q[3:6]
        return F, tau + _cross(self._xb, F)

    def moment_about(self, p: Sequence[float]) -> np.ndarray:
        """Return the moment about point ``p`` of the required ground reaction (world frame)."""
        self._check()
        q = self.data.qfrc_inverse
        F = np.array(q[0:3])
        return self._Rb @ q[3:6] + _cross(self._xb - np.asarray(p, dtype=float), F)

    def zmp_moments(self, p: Sequence[float]) -> np.ndarray:
        """Return (M_x, M_y) about ``p``: eqs. 12-13, zero when ``p`` is the ZMP.

        The horizontal components of the moment about ``p`` of the ground reaction, which is
        minus the moment of gravity and of the inertial forces (module docstring).
        """
        return self.moment_about(p)[:2].copy()

    def zmp_point(self, z_ground: float | None = None) -> np.ndarray:
        """Return the ZMP: the point of the plane ``z = z_ground`` about which M_x = M_y = 0.

        With ``M_O`` the moment about the origin, ``M_p = M_O - p x F``; setting its horizontal
        components to zero gives ``x = (z F_x - M_Oy) / F_z`` and ``y = (z F_y + M_Ox) / F_z``.
        ``z_ground`` defaults to the height of the anchor sole point.
        """
        F, MO = self.ground_wrench()
        z = float(self.anchor_pos[2]) if z_ground is None else float(z_ground)
        if F[2] <= 1e-9 * self.total_mass * abs(self.gravity[2]):
            raise ValueError(f'no ZMP: the required vertical ground force is {F[2]:.6g} N <= 0')
        return np.array([(z * F[0] - MO[1]) / F[2], (z * F[1] + MO[0]) / F[2], z])

    # ------------------------------------------------------------------ eq. 1
    def _moment_map(self, p: np.ndarray) -> np.ndarray:
        """Return the 2x6 map from qfrc_inverse[0:6] to (M_x, M_y) about ``p``."""
        dx, dy, dz = (self._xb - p).tolist()
        L2 = self._L2
        L2[0, 1], L2[0, 2], L2[1, 0], L2[1, 2] = -dz, dy, dz, -dx
        L2[:, 3:] = self._Rb[:2]
        return L2

    def connection_equations(self, coords: Sequence[float], dcoords: Sequence[float],
                             dd_legs: Sequence[float], p: Sequence[float], anchor: str = 'l',
                             anchor_pos: Sequence[float] = (0.0, 0.0, 0.0), pivot: str = 'flat'
                             ) -> tuple[np.ndarray, np.ndarray]:
        """Return (M0, Q) with (M_x, M_y) = M0 + Q @ (psi'', theta'') about ``p`` (eq. 1).

        ``dd_legs`` are the 6 programmed accelerations (the first 6 of COORDS).  The moments are
        affine in the accelerations, so this is exact: M0 comes from the inverse dynamics with
        psi'' = theta'' = 0, and ``Q = L H[0:6, :] G[:, (psi, theta)]`` where ``H`` is the
        joint-space inertia (``mj_fullM``), ``G`` the map from coordinate accelerations to qacc
        under the anchor constraint, and ``L`` the map from the free-joint force to the moments.
        In the paper's notation (eq. 1), ``Q Y' + Q1 = 0`` with the last two rows of ``Q`` being
        this Q and ``Q1 = M0``.  Cost: about 30 us per call (about 10 us of it in MuJoCo).
        """
        M0, D = self.moment_sensitivities(coords, dcoords, dd_legs, p, anchor, anchor_pos, pivot)
        return M0, D[:, _I_PSI:_I_THETA + 1]

    def moment_sensitivities(self, coords: Sequence[float], dcoords: Sequence[float],
                             dd_legs: Sequence[float], p: Sequence[float], anchor: str = 'l',
                             anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                             pivot: str = 'flat') -> tuple[np.ndarray, np.ndarray]:
        """Return (M, D): the moments (M_x, M_y) about ``p`` and D = dM/dcoords'' (2 x 8).

        The moments at the leg accelerations ``dd_legs`` with psi'' = theta'' = 0, and their
        derivatives with respect to all eight coordinate accelerations (COORDS order) from one
        inverse-dynamics call: ``D = L H[0:6, :] G[:, 0:8]`` as :meth:`connection_equations`'
        Q, whose two columns are D's last two.  Exact, the moments being affine in the
        accelerations (eq. 1).
        """
        ddc = self._ddc
        ddc[:6] = dd_legs
        ddc[6:] = 0.0
        self._place(np.asarray(coords, dtype=float), np.asarray(dcoords, dtype=float), ddc,
                    anchor, np.asarray(anchor_pos, dtype=float), pivot)
        H = self._H
        mujoco.mj_fullM(self.m, self.data, H)
        L2 = self._moment_map(np.asarray(p, dtype=float))
        return L2 @ self._qfrc_inv[0:6], L2 @ (H[0:6] @ self._G[:, :len(COORDS)])

    def solve_accelerations(self, coords: Sequence[float], dcoords: Sequence[float],
                            dd_legs: Sequence[float], p: Sequence[float], anchor: str = 'l',
                            anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                            pivot: str = 'flat') -> np.ndarray:
        """Return (psi'', theta'') that make M_x = M_y = 0 about ``p`` (eqs. 12-13 solved).

        Raises ``np.linalg.LinAlgError`` when ``Q`` is singular (the compensating coordinates
        cannot move the ZMP in some direction).
        """
        M0, Q = self.connection_equations(coords, dcoords, dd_legs, p, anchor, anchor_pos, pivot)
        (a, b), (c, e) = Q.tolist()
        m0, m1 = M0.tolist()
        det = a * e - b * c
        if not abs(det) > 1e-12 * (abs(a * e) + abs(b * c)):
            raise np.linalg.LinAlgError(
                f'connection equations singular: Q = {Q.tolist()} (det {det:.3g}); '
                'psi and theta cannot zero both ZMP moments here')
        return np.array([(b * m1 - e * m0) / det, (c * m0 - a * m1) / det])

    # ------------------------------------------------------------------ servo loads
    def joint_loads(self, coords: Sequence[float], dcoords: Sequence[float],
                    ddcoords: Sequence[float], anchor: str = 'l',
                    anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                    alpha: float = 1.0, pivot: str = 'flat',
                    other_pivot: str = 'flat') -> np.ndarray:
        """Return the 8 drive torques F_Lj (order of COORDS) with the ground acting at the feet.

        The required ground wrench (F, M) is split between the feet; foot ``i`` gets the force
        ``alpha_i F`` (``alpha_anchor = alpha``, ``alpha_other = 1 - alpha``; ``alpha = 1`` is
        single support) acting at its centre of pressure ``c_i = N_i + delta`` plus the vertical
        free moment ``alpha_i M_Pz``.  Here ``P`` is the ZMP on the plane
        ``z = alpha z_Na + (1 - alpha) z_No`` and ``delta = P - (alpha N_a + (1 - alpha) N_o)``
        (horizontal): both CoPs are displaced from their nominal points N by the same vector, so
        that ``sum alpha_i c_i = P`` and the two wrenches add up exactly to the required one.  When
        the ZMP follows the law ``P = alpha N_a + (1 - alpha) N_o`` each foot pushes at its N.

        Each foot wrench ``W_i`` (force, moment about N_i; world) enters through the sole-site
        Jacobian: joint torques ``= qfrc_inverse - sum_i J_i^T W_i`` (the free-joint rows then
        vanish), and the drive torques are ``C^T`` of that: theta's drive is the sum of the four
        roll-joint torques.  The foot wrenches of the last call are kept in ``foot_wrenches``.

        A foot that rolls on its heel or toe pads (``pivot``, ``other_pivot``: 'heel', 'toe',
        Fig. 5's phases a and c) is loaded at the ground point under the rolling pad centre
        instead of its sole point N (:meth:`support_point`).
        """
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f'alpha must lie in [0, 1], got {alpha}')
        self.place(coords, dcoords, ddcoords, anchor, anchor_pos, pivot)
        m, d = self.m, self.data
        F, MO = self.ground_wrench()
        other = _other(anchor)
        Na = self.support_point(anchor, pivot)
        No = self.support_point(other, other_pivot)
        Nw = alpha * Na + (1.0 - alpha) * No
        P = self.zmp_point(Nw[2])
        MPz = float(MO[2] - (P[0] * F[1] - P[1] * F[0]))
        delta = P - Nw
        qfrc = np.array(d.qfrc_inverse)
        self.foot_wrenches = {}
        for side, share, N in ((anchor, alpha, Na), (other, 1.0 - alpha, No)):
            Fi = share * F
            Wi = np.concatenate([Fi, _cross(delta, Fi) + [0.0, 0.0, share * MPz]])
            self.foot_wrenches[side] = (Wi[:3], Wi[3:], N)
            if share == 0.0:
                continue
            J = self._Jw
            mujoco.mj_jac(m, d, J[:3], J[3:], N, self._foot_body[side])
            qfrc -= J.T @ Wi
        self.base_residual = qfrc[:6].copy()
        return self.C.T @ qfrc

    def support_point(self, side: str, pivot: str = 'flat') -> np.ndarray:
        """Return the nominal support point of a foot in the placed state (world).

        'flat': its sole point N; 'heel' / 'toe': the ground point under the centre of the
        rolling pad A, resp. of the pads B-C (the points the ZMP law of Fig. 5 uses).
        """
        self._check()
        if pivot in ('flat', 'sole'):
            return np.array(self.data.site_xpos[self._site[side]])
        pf = self._pivot_point(side, pivot)
        body = self._foot_body[side]
        c = self.data.xmat[body].reshape(3, 3) @ pf + self.data.xpos[body]
        c[2] -= float(self.bm.params.transducers.radius)
        return c

    # ------------------------------------------------------------------ eqs. 25-28
    def sensitivity(self, coords: Sequence[float], dcoords: Sequence[float] | None = None,
                    anchor: str = 'l', anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                    pivot: str = 'flat') -> tuple[np.ndarray, np.ndarray]:
        """Return (A, B): the sensitivity matrix of eqs. 27-28 and the matrix B of eq. 25.

        phi* = STAR_COORDS (the 8 COORDS, xi_s, xi_f).  ``G = dq/dphi*`` (nv x 10) holds, for
        each coordinate, the generalised velocity it induces with the anchor sole point N fixed
        (columns 0-7: the joint motion and the base motion keeping the foot still; columns 8, 9:
        a rigid rotation of the whole biped about the world y resp. x axis through N, i.e. the
        foot tipping).  With ``qdot = G phi*'`` and ``qdd = G phi*'' + G' phi*'``, the principle
        of virtual work projects the equations of motion ``H qdd + c = Q_applied`` onto phi*:
        ``G^T H G phi*'' + G^T (H G' phi*' + c) = G^T Q_applied``.  The ground force acts at N,
        which does not move for any phi*, so it does no work; the generalised force of drive k
        (COORDS order; theta: the parallelogram drive) is ``M_k``.  Hence (eq. 27)
        ``M = A phi*'' + f(phi*, phi*')`` with ``A = (G^T H G)[0:8, :]`` (8 x 10, eq. 28); the two
        remaining rows are the equations of the undriven xi.  ``A`` depends on the configuration
        only; ``dcoords`` (default zero) is accepted for call-site symmetry and ignored.

        ``B`` (10 x 10, constant for each anchor; rows EXTERNAL_ANGLES) is :meth:`external_matrix`.
        Mind eq. 29: the printed ``dM = A^-1 d(phi*'')`` must read ``dM = A d(phi*'')``, and
        eq. 30 ``dM = A B^-1 d(beta'')``.
        """
        B = self.external_matrix(anchor)
        self._star_map(coords, anchor, anchor_pos, pivot)
        A = self._G[:, :8].T @ self._H @ self._G
        return A, B

    def _star_map(self, coords: Sequence[float], anchor: str,
                  anchor_pos: Sequence[float], pivot: str = 'flat') -> None:
        """Place the biped at rest and fill G = dq/dphi* (nv x 10) and H (mj_fullM).

        The coordinate columns hold the anchor foot still in its placed pose (eq. 27's drives
        act with the foot on the ground, whatever its phase).
        """
        self.place(coords, None, None, anchor, anchor_pos, pivot)
        if pivot != 'flat':
            self._base_jacobian_inverse()
            self._Gb[:] = -(self._Jbinv @ (self._J[self.anchor] @ self.C))
        G = self._G
        G[:6, 8] = self._Jbinv[:, 4]      # unit angular velocity about world y, N fixed
        G[:6, 9] = self._Jbinv[:, 3]      # unit angular velocity about world x, N fixed
        G[6:, 8:] = 0.0
        mujoco.mj_fullM(self.m, self.data, self._H)

    def induced_velocity_map(self) -> np.ndarray:
        """Return a copy of G = dq/dphi* (nv x 10) of the last :meth:`sensitivity` call."""
        return self._G.copy()

    def external_matrix(self, anchor: str = 'l') -> np.ndarray:
        """Return B of eq. 25 (beta = B phi* + const) for the given anchor side.

        Computed, not typed in: at the zero pose the world angular velocity of each body is
        ``jacr_body @ G phi*'``; the rows of ``B`` are the y (pitch) resp. x (roll) components
        for the bodies of EXTERNAL_ANGLES.  The chain has parallel pitch axes and the roll
        parallelogram, so the entries must be integers (+-1, 0), which is checked.
        """
        if anchor in self._B_cache:
            return self._B_cache[anchor].copy()
        self._star_map(np.zeros(8), anchor, np.zeros(3))
        m, d = self.m, self.data
        jr = np.zeros((3, m.nv))
        B = np.zeros((len(EXTERNAL_ANGLES), len(STAR_COORDS)))
        for k, (tmpl, axis) in enumerate(_EXTERNAL_DEF):
            name = tmpl.format(a=anchor, o=_other(anchor))
            mujoco.mj_jacBody(m, d, None, jr, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))
            B[k] = jr[axis] @ self._G
        Bi = np.rint(B)
        if np.abs(B - Bi).max() > 1e-9:
            raise AssertionError(f'B is not an integer matrix:\n{B}')
        if abs(np.linalg.det(Bi)) < 0.5:
            raise AssertionError(f'B is singular:\n{Bi}')
        self._B_cache[anchor] = Bi
        self._placed = False          # the data now hold the zero pose, not the caller's
        return Bi.copy()


def moments_sum_formula(zd: ZmpDynamics, traj: Callable[[float], Sequence[float]], t: float,
                        p: Sequence[float], anchor: str = 'l',
                        anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                        h: float = 2e-4, pivot: str = 'flat') -> tuple[np.ndarray, np.ndarray]:
    """Return (F, M_p) from the sums of eqs. 12-13 and 31-33, independently of ``mj_inverse``.

    ``F = sum_i m_i (a_i - g)`` and ``M_p = sum_i [(r_i - p) x m_i (a_i - g) + d/dt(I_i w_i)]``:
    the ground reaction is minus gravity and the inertial forces (d'Alembert).  Only poses are
    used: the biped is placed (anchor fixed and flat) at ``t + k h``, k = -2..2, along the
    trajectory ``traj(t) -> coords``; ``a_i`` is the central second difference of the body CoM
    ``xipos``, ``w_i`` the world angular velocity from ``log(R(t+h) R(t-h)^T) / 2h`` of the
    principal-inertia frame ``ximat``, and the rate of the angular momentum ``R I R^T w`` a
    central difference.  Truncation error O(h^2).  ``pivot``: the anchor's contact phase, as
    in :meth:`ZmpDynamics.place` (only the poses are taken from it).
    """
    m, d = zd.m, zd.data
    ap = np.asarray(anchor_pos, dtype=float)
    X, R = [], []
    for k in range(-2, 3):
        c = np.asarray(traj(t + k * h), dtype=float)
        if pivot == 'flat':
            zd._set_pose(c, anchor, ap)
        else:                          # the pose of the rolling placement (positions only)
            zd.place(c, None, None, anchor, ap, pivot)
        X.append(np.array(d.xipos[1:]))
        R.append(np.array(d.ximat[1:]).reshape(-1, 3, 3))
    zd._placed = False
    mass = np.array(m.body_mass[1:])
    inertia = np.array(m.body_inertia[1:])
    acc = (X[3] - 2.0 * X[2] + X[1]) / h ** 2
    q = np.zeros(4)
    w = np.zeros(3)

    def omega(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
        out = np.zeros((len(Ra), 3))
        for i in range(len(Ra)):
            mujoco.mju_mat2Quat(q, (Ra[i] @ Rb[i].T).ravel())
            mujoco.mju_quat2Vel(w, q, 2.0 * h)
            out[i] = w
        return out

    def ang_mom(Rc: np.ndarray, wc: np.ndarray) -> np.ndarray:
        wl = np.einsum('bji,bj->bi', Rc, wc)             # R^T w
        return np.einsum('bij,bj->bi', Rc, inertia * wl)

    Lp = ang_mom(R[3], omega(R[4], R[2]))
    Lm = ang_mom(R[1], omega(R[2], R[0]))
    dL = (Lp - Lm) / (2.0 * h)
    f = mass[:, None] * (acc - zd.gravity)
    F = f.sum(axis=0)
    M = np.cross(X[2] - np.asarray(p, dtype=float), f).sum(axis=0) + dL.sum(axis=0)
    return F, M
