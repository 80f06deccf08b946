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

"""The compensating-moment block of Fig. 18: eqs. 19-30 (the second compensation method).

The external synergy beta (absolute angles, :data:`biped_control.synthesis.zmp.EXTERNAL_ANGLES`) is
driven towards the ideal one beta° only through the internal synergy phi* (eq. 25
``beta = B phi* + const``).  Chain: the deviation criterion J (eq. 19) -> the accelerations
beta''(t1) that zero J after tau (eq. 24) -> the internal accelerations phi*'' = B^-1 beta''
(eq. 26) -> the drive moments through the sensitivity matrix A (eqs. 27-28).

Misprints (Vukobratović & Stepanenko, Math. Biosci. 15, 1972, as printed)
    * eq. 23: the first bracket reads ``beta_i(t2) + beta_i'(t1) tau``; by eq. 21 it must be
      ``beta_i(t1) + beta_i'(t1) tau`` (= beta_i(t2)), as eq. 24 indeed uses.
    * after eq. 24: "the nominator is always positive" refers to the DENOMINATOR
      ``c1 tau + c2``, positive for non-negative weights (not both c1, c2 zero) and tau > 0.
    * eq. 29 ``dM = A^-1 d(phi*'')`` is dimensionally wrong: ``A`` is n x (n+1) (8 x 10 here),
      has no inverse, and eq. 27 maps accelerations to moments, so ``dM = A d(phi*'')``.
    * eq. 30 ``dM = A^-1 B^-1 d(beta)`` must read ``dM = A B^-1 d(beta'')``: the increment is
      the ACCELERATION increment ``beta''(eq. 24) - beta°''`` (eqs. 26, 29), not an angle one.

Closed-loop behaviour (derived here, not in the paper)
    Applying eq. 24 continuously with the exact ideal synergy, the deviation ``e = beta - beta°``
    obeys, to first order in tau, ``(c1 tau + c2) e'' + (c0 tau + c1) e' + c0 e = 0``: stable for
    positive weights, with ``omega^2 = c0 / (c1 tau + c2)``; and then
    ``J = tau [c0 c1 e + (c1^2 - c0 c2) e'] / (c1 tau + c2)`` -> 0.  Small tau means large
    moments (the paper's trade-off between compensation quality and power).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..plant.model import BipedModel, COORDS, SIDES
from .program import _periodic_interp, FunctionGenerators
from ..synergy_file import Synergy
from .transducer import (FEEDBACK_FIELDS, LOAD_THRESHOLD, perturbation_directions,
                         SAGITTAL_BETAS, TransducerBlock)


def criterion(beta: ArrayLike, dbeta: ArrayLike, ddbeta: ArrayLike, beta_nom: ArrayLike,
              dbeta_nom: ArrayLike, ddbeta_nom: ArrayLike, c0: ArrayLike, c1: ArrayLike,
              c2: ArrayLike) -> np.ndarray:
    """Return J_i of eq. 19 (eq. 20: the vector J), elementwise over the segments i.

    ``J_i = c0_i (beta_i - beta°_i) + c1_i (beta_i' - beta°_i') + c2_i (beta_i'' - beta°_i'')``,
    all at the same time t (the print omits the ``(t)`` of beta°_i').
    """
    b = [np.asarray(v, float) for v in (beta, dbeta, ddbeta, beta_nom, dbeta_nom, ddbeta_nom)]
    return (np.asarray(c0, float) * (b[0] - b[3]) + np.asarray(c1, float) * (b[1] - b[4])
            + np.asarray(c2, float) * (b[2] - b[5]))


def demanded_accelerations(beta: ArrayLike, dbeta: ArrayLike, beta_nom_t2: ArrayLike,
                           dbeta_nom_t2: ArrayLike, ddbeta_nom_t2: ArrayLike, c0: ArrayLike,
                           c1: ArrayLike, c2: ArrayLike, tau: float,
                           second_order: bool = False) -> np.ndarray:
    """Return beta''(t1) of eq. 24: the accelerations that zero J_i at t2 = t1 + tau.

    ``beta``, ``dbeta`` are measured at t1; the ideal synergy is taken at t2.  With eqs. 21-22
    (``beta(t2) = beta + beta' tau``, ``beta'(t2) = beta' + beta'' tau``, beta'' constant) eq.
    23 is linear in beta''(t1) and gives eq. 24:

        ``beta'' = [c2 beta°''(t2) - c0 (beta + beta' tau - beta°(t2))
        - c1 (beta' - beta°'(t2))] / (c1 tau + c2)``.

    ``second_order=True`` keeps the ``beta'' tau^2 / 2`` term that eq. 21 drops (exact for a
    constant acceleration): the denominator becomes ``c0 tau^2 / 2 + c1 tau + c2``.  Vectorized
    over i; the weights broadcast.  Raises ``ValueError`` for a non-positive denominator.
    """
    c0, c1, c2 = (np.asarray(c, float) for c in (c0, c1, c2))
    if not tau > 0:
        raise ValueError(f'tau must be positive, got {tau}')
    den = c1 * tau + c2 + (0.5 * c0 * tau * tau if second_order else 0.0)
    if np.any(den <= 0):
        raise ValueError(f'eq. 24: the denominator c1 tau + c2 must be positive, got {den}')
    b, db = np.asarray(beta, float), np.asarray(dbeta, float)
    num = (c2 * np.asarray(ddbeta_nom_t2, float)
           - c0 * (b + db * tau - np.asarray(beta_nom_t2, float))
           - c1 * (db - np.asarray(dbeta_nom_t2, float)))
    return num / den


def internal_accelerations(B: np.ndarray, ddbeta: ArrayLike) -> np.ndarray:
    """Return phi*'' = B^-1 beta'' (eq. 26; B of eq. 25 is constant, so it holds for rates)."""
    return np.linalg.solve(np.asarray(B, float), np.asarray(ddbeta, float))


def moment_increments(A: np.ndarray, ddphi_star: ArrayLike) -> np.ndarray:
    """Return dM = A d(phi*'') (eqs. 27-29): the drive-moment increments, A n x (n+1).

    Eq. 29 is printed ``dM = A^-1 d(phi*'')``, which is dimensionally wrong (A is 8 x 10 and
    maps accelerations to moments by eq. 27); the right form is used here.
    """
    return np.asarray(A, float) @ np.asarray(ddphi_star, float)


def compensating_moments(A: np.ndarray, B: np.ndarray, dddbeta: ArrayLike) -> np.ndarray:
    """Return dM = A B^-1 d(beta'') (eq. 30 corrected): the vector of compensating moments.

    ``dddbeta`` is the acceleration increment of the external angles (eq. 24 minus the ideal
    acceleration); the print's ``A^-1 B^-1 d(beta)`` is wrong twice (module docstring).
    """
    return moment_increments(A, internal_accelerations(B, dddbeta))


class Compensator:
    """The compensating block of Fig. 18 (eqs. 19-30) for one support phase (fixed B).

    ``c0``, ``c1``, ``c2`` [1, s, s^2 times a common unit] are the weights of eq. 19 (scalars or
    one per external angle), ``tau`` [s] the interval of eq. 21, ``A_of_t`` the sensitivity
    matrix of eq. 28 (``n x (n+1)``; an array or a callable ``t -> A``, e.g. the matrix along
    the nominal gait; called once at t = 0 to check its shape) and ``B`` the matrix of eq. 25
    (``(n+1) x (n+1)``).
    """

    def __init__(self, c0: ArrayLike, c1: ArrayLike, c2: ArrayLike, tau: float,
                 A_of_t: np.ndarray | Callable[[float], np.ndarray], B: np.ndarray,
                 second_order: bool = False):
        """Store the weights and matrices; check shapes and the eq. 24 denominator."""
        self.c0, self.c1, self.c2 = (np.asarray(c, float) for c in (c0, c1, c2))
        self.tau = float(tau)
        self.second_order = second_order
        self.B = np.asarray(B, float)
        n1 = self.B.shape[0]
        if self.B.shape != (n1, n1):
            raise ValueError(f'B must be square, got {self.B.shape}')
        self._A = A_of_t
        A = self.A(0.0)
        if A.ndim != 2 or A.shape[1] != n1:
            raise ValueError(f'A must have {n1} columns (phi*), got {A.shape}')
        demanded_accelerations(np.zeros(n1), np.zeros(n1), np.zeros(n1), np.zeros(n1),
                               np.zeros(n1), self.c0, self.c1, self.c2, self.tau,
                               second_order)

    def A(self, t: float) -> np.ndarray:
        """Return the sensitivity matrix at time ``t``."""
        return np.asarray(self._A(t) if callable(self._A) else self._A, float)

    def criterion(self, beta: ArrayLike, dbeta: ArrayLike, ddbeta: ArrayLike,
                  beta_nom: ArrayLike, dbeta_nom: ArrayLike, ddbeta_nom: ArrayLike
                  ) -> np.ndarray:
        """Return J of eqs. 19-20 with this block's weights."""
        return criterion(beta, dbeta, ddbeta, beta_nom, dbeta_nom, ddbeta_nom,
                         self.c0, self.c1, self.c2)

    def demanded(self, beta: ArrayLike, dbeta: ArrayLike, beta_nom_t2: ArrayLike,
                 dbeta_nom_t2: ArrayLike, ddbeta_nom_t2: ArrayLike) -> np.ndarray:
        """Return beta''(t1) of eq. 24 with this block's weights and tau."""
        return demanded_accelerations(beta, dbeta, beta_nom_t2, dbeta_nom_t2, ddbeta_nom_t2,
                                      self.c0, self.c1, self.c2, self.tau, self.second_order)

    def moments(self, beta: ArrayLike, dbeta: ArrayLike, beta_nom_t2: ArrayLike,
                dbeta_nom_t2: ArrayLike, ddbeta_nom_t2: ArrayLike, t: float = 0.0,
                ddbeta_nom_t1: ArrayLike | None = None) -> np.ndarray:
        """Return the compensating moments dM (n,) at t1 = ``t``: eqs. 24, 26, 29-30.

        ``beta``, ``dbeta`` are the measured external angles and rates at t1; the ideal synergy
        is given at t2 = t1 + tau.  ``dM = A(t) B^-1 (beta''(eq. 24) - beta°''(t1))``, where
        ``beta°''(t1)`` (default: ``ddbeta_nom_t2``, eq. 22) is the acceleration the nominal
        drive torques already produce.  Zero when the motion is on the ideal synergy.
        """
        dd = self.demanded(beta, dbeta, beta_nom_t2, dbeta_nom_t2, ddbeta_nom_t2)
        ref = ddbeta_nom_t2 if ddbeta_nom_t1 is None else ddbeta_nom_t1
        return compensating_moments(self.A(t), self.B, dd - np.asarray(ref, float))

    def moments_from_increments(self, ddpsi: float, ddtheta: float, t: float = 0.0,
                                betas: Sequence[str] = SAGITTAL_BETAS,
                                gain: float = -1.0) -> np.ndarray:
        """Return the moments (n,) for the transducer path: eq. 38's increments through eq. 30.

        The two acceleration increments (dpsi'', dtheta'') measured by the transducers (eqs.
        35-39; "there exist only two increment types", footnote) are written as the external
        increment ``d(beta'') = B (dpsi'' d_sag + dtheta'' d_front)`` (every angle of psi and
        ``betas`` moves by dpsi'', :func:`blocks.transducer.perturbation_directions`),
        and eq. 30 gives ``dM = gain A(t) B^-1 d(beta'')``.  The default ``gain = -1`` returns
        the moments that cancel the measured increments; ``gain = +1`` the ones producing them.
        Needs the biped's 10 x 10 ``B`` (EXTERNAL_ANGLES); ``betas`` must match the set used
        for the sensitivities.
        """
        d_sag, d_front = perturbation_directions(self.B, betas)
        dddbeta = self.B @ (ddpsi * d_sag + ddtheta * d_front)
        return gain * compensating_moments(self.A(t), self.B, dddbeta)


#: Row of EXTERNAL_ANGLES with the trunk's absolute pitch (eq. 25: B[4] phi* = psi_abs).
_TRUNK_ROW = 4
_N8 = len(COORDS)


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class CompensationParams:
    """Weights of eq. 19, the interval tau of eq. 21 and a gain on the resulting moments.

    ``c0 = w^2``, ``c1 = 2 zeta w``, ``c2 = 1`` with the defaults (``w = 2 pi 0.5 Hz``,
    ``zeta = 0.8``): the deviation decays like a second-order system of about ``w`` (derived
    in biped_control.blocks.compensation).
    ``deviations`` selects what enters the measured beta of eq. 25: ``'both'`` (eq. 25 as
    written: the measured joint angles and the anchor foot's tipping xi_s, xi_f from the
    gyroscope, taken against the program's own tipping, GyroCompensation), ``'tipping'``
    (the programmed joint angles and the measured xi: only the part of the external deviation
    the internal coordinates do not explain; the level gait falls with it within 1.2 s,
    docs/bench/landing.md) or
    ``'internal'`` (the measured joint angles with xi = 0: then ``B^-1 d(beta'')`` is eq. 24
    applied to the internal errors and ``dM = A d(phi'')`` is an inertia-weighted correction
    of the internal synergy with the support-phase inertia matrix A(t), the paper's
    "correction of the locomotion system inertiality"; it has no delay margin).
    ``gain`` scales dM (1 = eq. 30 as derived; 0 switches the block off); it scales the
    transducer path's moments too.  The defaults, ``'both'`` at 0.3 of eq. 30, are what the
    level gait walks with, with 5 ms of delay too, and with more margin against pushes than
    feedforward alone (docs/bench/closed_loop.md).
    ``taylor_nominal`` takes the ideal synergy at t2 from eqs. 21-22 too
    (``beta°(t2) = beta°(t1) + beta°'(t1) tau``, ``beta°'(t2) = beta°'(t1) + beta°''(t1) tau``,
    ``beta°''(t2) = beta°''(t1)``), so that dM vanishes exactly on the ideal synergy; with the
    exact ``beta°(t2)`` the truncation of eq. 21 leaves a bias ``A B^-1 c2 (beta°''(t2) -
    beta°''(t1)) / (c1 tau + c2)`` that reaches 190 N m at heel strike.
    """

    c0: float = (2 * math.pi * 0.5) ** 2
    c1: float = 2 * 0.8 * (2 * math.pi * 0.5)
    c2: float = 1.0
    tau: float = 0.02
    deviations: str = 'both'
    gain: float = 0.3
    taylor_nominal: bool = True
    threshold: float = LOAD_THRESHOLD   #: N, pad load below which the transducer method is off


def foot_tipping(row: np.ndarray, q: np.ndarray, dq: np.ndarray, gyro: np.ndarray,
                 quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ((xi_s, xi_f), their rates) of the anchor foot from the IMU and the joints.

    Eq. 25: the trunk's absolute pitch is B[4] phi* = B[4, :8] phi + xi_s, and the roll
    parallelogram keeps the trunk parallel to the anchor foot in the frontal plane, so xi_f
    is the trunk's roll.  ``row`` is B[4, :8] of the anchor; ``gyro`` the angular velocity in
    the IMU (trunk) frame, ``quat`` its orientation (w, x, y, z).  The tilt is taken without
    the heading, R = R_z R_x(roll) R_y(pitch), and the rates in the heading frame
    (roll', pitch' cos roll, ...): a roll read as atan2(-R_yz, R_zz) mixes the heading into
    it, and a heading of a few degrees makes it wrong by about half a degree, the size of the
    frontal margin.  The compensator and the stability monitor both read the tipping here.
    """
    w, x, y, z = (float(v) for v in quat)
    gx, gy, gz = (float(v) for v in gyro)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    r01, r11 = 2 * (x * y - w * z), 1 - 2 * (x * x + z * z)
    roll = math.asin(min(1.0, max(-1.0, r21)))
    pitch = math.atan2(-r20, r22)
    # the world angular velocity R gyro, rows x and y
    ox = (1 - 2 * (y * y + z * z)) * gx + r01 * gy + 2 * (x * z + w * y) * gz
    oy = 2 * (x * y + w * z) * gx + r11 * gy + 2 * (y * z - w * x) * gz
    yaw = math.atan2(-r01, r11)
    c, s = math.cos(yaw), math.sin(yaw)
    roll_rate = c * ox + s * oy
    pitch_rate = (-s * ox + c * oy) / math.cos(roll)
    return (np.array([pitch - float(row @ q), roll]),
            np.array([pitch_rate - float(row @ dq), roll_rate]))


def nominal_tipping(syn: Synergy, bm: BipedModel) -> tuple[np.ndarray, np.ndarray]:
    """Return (xi, xi') (n, 2): the tipping (xi_s, xi_f) :func:`foot_tipping` reads on the program.

    Each sample is placed in its contact phase (:meth:`biped_control.synthesis.zmp.ZmpDynamics
    .place`) and the IMU site's orientation and angular velocity (site frame, as the plant's
    gyro) are read.  Zero in the flat (sole) phase; in the heel and toe phases it is the
    foot's programmed roll.
    """
    import mujoco

    from ..synthesis.zmp import ZmpDynamics
    from ..synergy_file import CONTACT_NAMES
    zd = ZmpDynamics(bm)
    m, d = zd.m, zd.data
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, 'imu')
    n = len(syn.t)
    xi, rate = np.zeros((n, 2)), np.zeros((n, 2))
    v6, quat = np.zeros(6), np.zeros(4)
    rows = [np.asarray(syn.B[k], dtype=float)[_TRUNK_ROW, :8] for k in range(len(SIDES))]
    for i in range(n):
        k = int(syn.anchor[i])
        zd.place(syn.phi[i], syn.dphi[i], syn.ddphi[i], SIDES[k], syn.anchor_pos[i],
                 CONTACT_NAMES.get(int(syn.contact[i, 0]), 'flat'))
        mujoco.mju_mat2Quat(quat, d.site_xmat[site])
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, v6, 1)
        xi[i], rate[i] = foot_tipping(rows[k], syn.phi[i], syn.dphi[i], v6[:3], quat)
    return xi, rate


class GyroCompensation:
    """The compensating block with the gyroscope: eqs. 19-30 (biped_control.blocks.compensation).

    Measured external angles (eq. 25): ``beta = B_a phi*`` with ``phi* = (phi, xi_s, xi_f)``,
    the measured joint angles ``phi`` and the anchor foot's tipping ``xi`` derived from the IMU:
    the trunk's absolute pitch is ``B_a[4] phi*`` (it contains ``+xi_s``), so
    ``xi_s = pitch_trunk - B_a[4, :8] phi``; the parallelogram keeps the pelvis parallel to the
    anchor foot in the frontal plane, so ``xi_f = roll_trunk``; the rates likewise from the
    gyro (world angular velocity ``R omega_site``).  The ideal synergy is
    ``beta° = B_a (phi°, xi°)``, with the program's own tipping xi° in the angles and rates
    (below; its acceleration is left out).  Then eq. 24 gives beta''(t1) and
    ``dM = A(t) B_a^-1 (beta''(t1) - beta°''(t1))`` (eq. 30 as corrected in compensation.py),
    with A(t) interpolated along the synergy.

    The ideal synergy's own tipping: in the heel and toe phases of Fig. 5 the anchor foot
    rolls by program (xi_s from -17 deg at heel strike to +7.5 deg before toe off on the level
    gait), which ``beta° = B_a phi°`` with ``xi = 0`` leaves out.  So the measured tipping is
    taken against the program's (:func:`nominal_tipping`, the same reading on the program
    placed in its contact phase): ``xi - xi°(t)``, ``xi' - xi°'(t)``, interpolated between
    the synergy's samples.  Without it eq. 24 demands that the programmed roll be undone, and
    with ``deviations='both'`` the level gait falls within 1.4 s (python
    bench/bench_landing.py, docs/bench/landing.md).
    ``bm`` is the biped the synergy was made for (default: config/biped.yaml's); the
    program's tipping is computed by :meth:`nominal_tipping` once, at the first call.
    """

    def __init__(self, syn: Synergy, params: CompensationParams | None = None,
                 bm: BipedModel | None = None):
        """Build one :class:`Compensator` per anchor foot."""
        self.syn = syn
        self._bm = bm
        self._nominal = None
        self.p = params if params is not None else CompensationParams()
        self.T = syn.period
        A = np.asarray(syn.A, dtype=float)
        self.B = {sd: np.asarray(syn.B[k], dtype=float) for k, sd in enumerate(SIDES)}
        self._A = A
        self.comp = {sd: Compensator(self.p.c0, self.p.c1, self.p.c2, self.p.tau, self.A,
                                     self.B[sd]) for sd in SIDES}

    def A(self, t: float) -> np.ndarray:
        """Return the sensitivity matrix (8 x 10, eq. 28) along the synergy at phase ``t``."""
        return _periodic_interp(self._A, self.T, t)

    def tipping(self, anchor: str, q: np.ndarray, dq: np.ndarray, gyro: np.ndarray,
                quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ((xi_s, xi_f), rates) of the anchor foot from the IMU and the joints."""
        return foot_tipping(self.B[anchor][_TRUNK_ROW, :_N8], q, dq, gyro, quat)

    def nominal_tipping(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (xi°, xi°') (n, 2) of the program at every synergy sample (computed once)."""
        if self._nominal is None:
            bm = self._bm if self._bm is not None else BipedModel()
            self.syn.check_biped(bm.params, "the compensating block's model")
            self._nominal = nominal_tipping(self.syn, bm)
        return self._nominal

    def moments(self, t_abs: float, anchor: str, q: np.ndarray, dq: np.ndarray,
                gyro: np.ndarray, quat: np.ndarray, fg: FunctionGenerators,
                t_loop: float) -> np.ndarray:
        """Return dM (8,) at loop time ``t_loop`` (program phase ``t_abs``)."""
        p = self.p
        B = self.B[anchor]
        if p.deviations not in ('both', 'tipping', 'internal'):
            raise ValueError(f"deviations must be 'both', 'tipping' or 'internal', got "
                             f"{p.deviations!r}")
        if p.deviations == 'internal':
            xi, dxi = np.zeros(2), np.zeros(2)
        else:                         # the tipping off the program's (class docstring)
            xi, dxi = self.tipping(anchor, q, dq, gyro, quat)
            xi_nom, rate_nom = self.nominal_tipping()
            xi = xi - _periodic_interp(xi_nom, self.T, t_abs)
            dxi = dxi - _periodic_interp(rate_nom, self.T, t_abs)
        ph = [fg(t_loop, nu) for nu in (0, 1, 2)]
        if p.taylor_nominal:       # eqs. 21-22 applied to the ideal synergy as well
            ph2 = [ph[0] + ph[1] * p.tau, ph[1] + ph[2] * p.tau, ph[2]]
        else:
            ph2 = [fg(t_loop + p.tau, nu) for nu in (0, 1, 2)]
        qq, dqq = (ph[0], ph[1]) if p.deviations == 'tipping' else (q, dq)
        beta = B @ np.concatenate([qq, xi])
        dbeta = B[:, :_N8] @ dqq + B[:, _N8:] @ dxi
        nom2 = [B[:, :_N8] @ v for v in ph2]
        dM = self.comp[anchor].moments(beta, dbeta, nom2[0], nom2[1], nom2[2], t=t_abs,
                                       ddbeta_nom_t1=B[:, :_N8] @ ph[2])
        return p.gain * dM


_DDPSI, _DDTHETA = FEEDBACK_FIELDS.index('ddpsi'), FEEDBACK_FIELDS.index('ddtheta')


class TransducerCompensation:
    """The pressure-feedback path of Fig. 18: eqs. 35-39, then eq. 30 (two increment types).

    The transducer block (:class:`biped_control.blocks.transducer.TransducerBlock`, the same
    computation as the transducer_feedback node's) turns the six measured pad forces into
    ``(dpsi'', dtheta'')`` (eqs. 35-39, Delta_1 corrected), and
    :meth:`Compensator.moments_from_increments` gives the moments that cancel them (``gain =
    -1`` of that method, times ``params.gain``), as the compensator node does with the
    transducer_feedback message.  Valid only while all three pads of the anchor foot are
    loaded (text after eq. 39); otherwise dM = 0.
    """

    def __init__(self, syn: Synergy, bm: BipedModel, params: CompensationParams | None = None):
        """Precompute the transducer block (eq. 39 at every synergy sample) and eq. 30's A(t)."""
        self.syn, self.bm = syn, bm
        self.p = params if params is not None else CompensationParams()
        self.T = syn.period
        self.block = TransducerBlock(syn, bm)
        self.gyro = GyroCompensation(syn, self.p)      # for A(t), B and the Compensators

    def moments(self, t_abs: float, i: int, anchor: str, forces: np.ndarray) -> np.ndarray:
        """Return dM (8,) from the six pad forces, or zeros when a pad of the anchor unloads.

        ``i``: the synergy sample of the tick, ``anchor`` its anchor foot, ``t_abs`` the gait
        time (eq. 30's A(t)).
        """
        values, unloaded = self.block.feedback(i, anchor, forces, self.p.threshold)
        if unloaded:
            return np.zeros(_N8)
        comp = self.gyro.comp[anchor]
        return self.p.gain * comp.moments_from_increments(
            float(values[_DDPSI]), float(values[_DDTHETA]), t=t_abs, gain=-1.0)
