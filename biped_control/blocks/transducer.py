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

"""The pressure-transducer block of Fig. 18: eqs. 35-39 (regulation by force measurement).

Geometry (Fig. 9, config ``transducers``)
    Three vertical force transducers under the supporting foot, positions relative to the
    nominal point N of the resultant (the sole site ``{l,r}_sole``): A at ``(-d1, 0)`` (heel),
    B at ``(+d2, +s)``, C at ``(+d2, -s)`` (forefoot, B on the left).  Force arrays are ordered
    ``(F_Az, F_Bz, F_Cz)`` along their last axis (:data:`biped_control.plant.model.TRANSDUCERS`).

Sign convention
    ``(M_x, M_y)`` is the moment about the reference point of the vertical ground reaction on
    the foot, right-handed world frame (x forward, y left, z up): ``M_x = sum y_k F_k``,
    ``M_y = -sum x_k F_k``.  At N this is eq. 35 exactly as printed, and it is the convention of
    :meth:`biped_control.synthesis.zmp.ZmpDynamics.zmp_moments` (the moment of the required ground
    reaction), so the measured increments can be compared with the model directly.  Horizontal
    forces act in the sole plane and have no horizontal moment about a point of that plane, so
    the three vertical forces give the complete (M_x, M_y) of the ground reaction.

Eqs. 36-39: acceleration increments from the moment increments
    Eq. 37 as printed differentiates w.r.t. the *rates* psi', theta' and the *angles* beta_i,
    but the following text, eq. 38 and eq. 39 use the derivatives w.r.t. the *accelerations*
    (psi'', theta'', beta_i''); the moments are affine in the accelerations (eq. 1) and the text
    keeps positions and rates constant, so the consistent reading of eq. 37 is

        ``dM ~= (dM/dpsi'') dpsi'' + (dM/dtheta'') dtheta'' + sum_i (dM/dbeta_i'') dbeta_i''``.

    With the paper's assumption ``dbeta_i'' = dpsi''`` (the internal algorithm is realised
    exactly, so all accelerations in the sagittal plane change by the same amount) this is the
    2x2 linear system (:meth:`AccelerationSensitivities.coefficients`)

        ``[[a11, a12], [a21, a22]] (dpsi'', dtheta'') = (dM_x, dM_y)``,
        ``a11 = dM_x/dpsi'' + sum_i dM_x/dbeta_i''``, ``a12 = dM_x/dtheta''``,
        ``a21 = dM_y/dpsi'' + sum_i dM_y/dbeta_i''``, ``a22 = dM_y/dtheta''``.

    Eq. 39 as printed: ``Delta = a11 a22 - a21 a12`` and ``Delta_2 = a11 dM_y - a21 dM_x`` are
    Cramer's rule for that system, but ``Delta_1 = dM_y a12 - dM_x a22`` is the NEGATIVE of
    Cramer's numerator ``dM_x a22 - dM_y a12``.  No sign convention explains it: the formulas are
    written in the partial derivatives themselves, so re-signing psi, theta, M_x or M_y re-signs
    those partials too and Cramer's rule keeps its form; and a system written as
    ``dM + a dY'' = 0`` would flip Delta_2 as well.  It is a misprint; :func:`solve_increments`
    uses ``Delta_1 = dM_x a22 - dM_y a12`` (:func:`eq39_printed` returns the printed values).

Which beta_i (Fig. 3 vs this model)
    psi is the trunk angle and theta the frontal tilt.  The paper sums over "beta_i, i = 1..3"
    while its model has five leg angles; the assumption "the increments of all accelerations of
    the elements in one plane are equal" means, with the foot flat and the internal
    coordinates as programmed, a rigid rotation of everything above the supporting ankle.
    Here beta_i are the external angles of :data:`biped_control.synthesis.zmp.EXTERNAL_ANGLES`, and
    ``dM/dbeta_k''`` is the partial derivative with the other external angles held:
    ``dM/dbeta'' = (dM/dphi'') B^-1`` (eq. 25/26).  With the default set :data:`SAGITTAL_BETAS`
    (all sagittal angles but the anchor foot and the trunk) ``dpsi'' + sum_i dbeta_i''`` is the
    rigid rotation: in internal coordinates only the anchor ankle accelerates, by ``dpsi''``
    (:func:`perturbation_directions`).  :data:`SUPPORT_BETAS` (shank, thigh, pelvis of the
    supporting chain) is the literal three-angle reading, in which the swing leg keeps its
    absolute orientation.  The frontal increment is that of the internal theta (the
    parallelogram), ``dM/dtheta''`` the second column of ``Q`` (eq. 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..names import FEEDBACK_FIELDS  # noqa: F401 (the block's output, named once)
from ..plant.model import BipedModel, COORDS, SIDES, TRANSDUCERS
from ..synergy_file import CONTACT_CODES, Synergy
from ..synthesis.zmp import EXTERNAL_ANGLES, STAR_COORDS, ZmpDynamics

#: Rigid sagittal rotation above the supporting ankle (default set of beta_i, with psi).
SAGITTAL_BETAS = ('anchor_shank_pitch', 'anchor_thigh_pitch', 'pelvis_pitch',
                  'swing_thigh_pitch', 'swing_shank_pitch', 'swing_foot_pitch')
#: The literal three-angle reading of eq. 39: the supporting chain between foot and trunk.
SUPPORT_BETAS = ('anchor_shank_pitch', 'anchor_thigh_pitch', 'pelvis_pitch')
#: The external angle the paper calls psi (the trunk's absolute pitch).
PSI_ANGLE = 'trunk_pitch_abs'
#: Default loading threshold of a transducer [N]: about 1.5 % of the weight of a 70 kg biped.
LOAD_THRESHOLD = 10.0

_NOT_BETA = ('anchor_foot_pitch', 'anchor_foot_roll', 'legs_roll', PSI_ANGLE)


def _split(forces: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f = np.asarray(forces, dtype=float)
    if f.shape[-1:] != (3,):
        raise ValueError(f'forces must have (F_Az, F_Bz, F_Cz) on the last axis, got {f.shape}')
    return f[..., 0], f[..., 1], f[..., 2]


def moments_from_forces(FA: ArrayLike, FB: ArrayLike, FC: ArrayLike, d1: float, d2: float,
                        s: float, point: Sequence[float] = (0.0, 0.0)
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Return (M_x, M_y) of the vertical transducer forces: eq. 35, about N or another point.

    About N (``point = (0, 0)``) this is eq. 35 exactly as printed:
    ``M_x = s (F_Bz - F_Cz)``, ``M_y = d1 F_Az - d2 (F_Bz + F_Cz)``.  About a point
    ``(px, py)`` given relative to N (the nominal point moved along the foot by the ZMP law):
    ``M_x = s (F_Bz - F_Cz) - py F_z``, ``M_y = d1 F_Az - d2 (F_Bz + F_Cz) + px F_z`` with
    ``F_z = F_Az + F_Bz + F_Cz``.  Forces in N, lengths in m, moments in N m; vectorized.
    """
    FA, FB, FC = (np.asarray(v, dtype=float) for v in (FA, FB, FC))
    px, py = (float(v) for v in point)
    Fz = FA + FB + FC
    return s * (FB - FC) - py * Fz, d1 * FA - d2 * (FB + FC) + px * Fz


def forces_from_moments(Fz: ArrayLike, Mx: ArrayLike, My: ArrayLike, d1: float, d2: float,
                        s: float, point: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Return (F_Az, F_Bz, F_Cz) (last axis) giving ``Fz`` and (M_x, M_y): eq. 35 inverted.

    Three transducers are statically determinate: ``F_Az = (d2 F_z + M_y - px F_z)/(d1 + d2)``,
    ``F_Bz + F_Cz = F_z - F_Az``, ``F_Bz - F_Cz = (M_x + py F_z)/s``.  Used to emulate the
    transducers from a model ground wrench.
    """
    Fz, Mx, My = (np.asarray(v, dtype=float) for v in (Fz, Mx, My))
    px, py = (float(v) for v in point)
    FA = (d2 * Fz + My - px * Fz) / (d1 + d2)
    S = Fz - FA
    D = (Mx + py * Fz) / s
    return np.stack(np.broadcast_arrays(FA, 0.5 * (S + D), 0.5 * (S - D)), axis=-1)


def increments(forces: ArrayLike, nominal_forces: ArrayLike, d1: float, d2: float, s: float,
               point: Sequence[float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Return (dM_x, dM_y): the moment increments of eq. 35 against the nominal forces.

    ``forces`` and ``nominal_forces`` hold (F_Az, F_Bz, F_Cz) on the last axis (measured and
    programmed).  Eq. 35 is linear, so this is the moment (about ``point``, relative to N) of
    ``forces - nominal_forces``; zero when the forces equal the nominal ones.  With the nominal
    ZMP at ``point`` the nominal moments vanish ("in the nominal regime reduce to zero") and
    the increments are the measured moments themselves.
    """
    fa, fb, fc = _split(np.asarray(forces, float) - np.asarray(nominal_forces, float))
    return moments_from_forces(fa, fb, fc, d1, d2, s, point)


def unloaded_transducers(forces: ArrayLike, threshold: float = LOAD_THRESHOLD
                         ) -> tuple[str, ...]:
    """Return the names ('A', 'B', 'C') of the transducers carrying less than ``threshold`` N.

    ``forces`` is one triple (F_Az, F_Bz, F_Cz).
    """
    f = np.asarray(forces, dtype=float)
    if f.shape != (3,):
        raise ValueError(f'forces must be one triple (F_Az, F_Bz, F_Cz), got shape {f.shape}')
    return tuple(n for n, v in zip(TRANSDUCERS, f.tolist()) if not v >= threshold)


def all_loaded(forces: ArrayLike, threshold: float = LOAD_THRESHOLD) -> bool:
    """Return True while all three transducers carry at least ``threshold`` N (after eq. 39).

    The force-measurement regulation holds only while all three pressure transducers are
    loaded; when one unloads the foot starts to separate from the support and the gyroscope
    version must take over.  :func:`unloaded_transducers` names the unloaded ones.
    """
    return not unloaded_transducers(forces, threshold)


def measured_support(forces: ArrayLike, contact: float = 1.0,
                     threshold: float = LOAD_THRESHOLD) -> dict:
    """Classify ticks by MEASURED contact from the six pad forces (n, 6), l_A..r_C.

    A foot is in contact when its three pads carry ``contact`` N or more together.  Returns
    boolean arrays ``single``, ``double``, ``none`` (n,), the ``stance`` foot index (the more
    loaded one) and ``valid``: single support with all three pads of the stance foot at
    ``threshold`` N or more (the condition of the transducer method, after eq. 39).
    """
    f = np.asarray(forces, dtype=float).reshape(-1, 2, 3)
    foot = f.sum(axis=2)
    on = foot >= contact
    single = on.sum(axis=1) == 1
    stance = np.argmax(foot, axis=1)
    pads = f[np.arange(len(f)), stance]
    return {'single': single, 'double': on.all(axis=1), 'none': ~on.any(axis=1),
            'stance': stance, 'pads': pads,
            'valid': single & np.all(pads >= threshold, axis=1)}


def planned_pad_forces(syn: Synergy, bm: BipedModel) -> tuple[np.ndarray, np.ndarray]:
    """Return (single, pads): the program's single-support samples and their pad forces.

    ``single`` (n,) marks the samples with the other foot in swing; ``pads`` (m, 3) are the
    anchor's ``(F_Az, F_Bz, F_Cz)`` at those m samples: the whole weight at the ZMP law's point
    (relative to N), statically determinate on the three pads (:func:`forces_from_moments`
    with zero moments about it).  Raises ValueError without single support.
    """
    single = np.asarray(syn.contact, dtype=int)[:, 1] == CONTACT_CODES['swing']
    if not single.any():
        raise ValueError('the synergy has no single support')
    td = bm.params.transducers
    weight = float(np.sum(bm.analysis.body_mass)) * float(-bm.analysis.opt.gravity[2])
    rel = (np.asarray(syn.zmp, float) - np.asarray(syn.anchor_pos, float))[single, :2]
    pads = np.array([forces_from_moments(weight, 0.0, 0.0, float(td.d1), float(td.d2),
                                         float(td.s), point=p) for p in rel])
    return single, pads


def planned_validity(syn: Synergy, bm: BipedModel, threshold: float = LOAD_THRESHOLD) -> dict:
    """Return how much of the program's single support the transducer method can hold at most.

    In single support (the other foot in swing, contact code 'swing') the anchor's three pads
    are statically determinate: the whole weight ``W`` at the ZMP law's point ``p`` (relative
    to N) gives ``(F_Az, F_Bz, F_Cz)`` by :func:`forces_from_moments` with zero moments about
    p, as the transducer block's nominal forces.  The method holds (text after eq. 39) only
    where all three carry ``threshold`` N or more, i.e. where the law runs inside the
    triangle A, B, C; never while the foot rolls on its heel (phase a) or toes (phase c) of
    Fig. 5, where the law sits on A or on the line B-C.  Returns the shares of the program's
    single-support samples with the anchor foot flat (``single_support_flat``) and with
    all three planned pad forces at ``threshold`` or more (``transducer_valid_planned``),
    and the single support's share of the period (``single_support``).  A plant that walks
    the program exactly reaches the second; no plant reaches more than the first.
    """
    single, pads = planned_pad_forces(syn, bm)
    codes = np.asarray(syn.contact, dtype=int)
    flat = np.isin(codes[:, 0], (CONTACT_CODES['flat'], CONTACT_CODES['sole']))
    loaded = np.all(pads >= threshold, axis=1)
    return {'single_support': float(single.mean()),
            'single_support_flat': float(flat[single].mean()),
            'transducer_valid_planned': float(loaded.mean())}


def eq39_printed(dMx: ArrayLike, dMy: ArrayLike, coeffs: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (Delta_1, Delta_2, Delta) of eq. 39 exactly as printed (Delta_1 has a sign error).

    ``coeffs = [[a11, a12], [a21, a22]]`` (module docstring):
    ``Delta_1 = dM_y a12 - dM_x a22``, ``Delta_2 = dM_y a11 - dM_x a21``,
    ``Delta = a11 a22 - a21 a12``.  Kept for comparison; use :func:`solve_increments`.
    """
    (a11, a12), (a21, a22) = np.asarray(coeffs, float).tolist()
    dMx, dMy = np.asarray(dMx, float), np.asarray(dMy, float)
    return dMy * a12 - dMx * a22, dMy * a11 - dMx * a21, np.float64(a11 * a22 - a21 * a12)


def solve_increments(dMx: ArrayLike, dMy: ArrayLike, coeffs: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Return (dpsi'', dtheta'') of eq. 38 by Cramer's rule, with eq. 39's Delta_1 corrected.

    Solves ``coeffs @ (dpsi'', dtheta'') = (dM_x, dM_y)``: ``dpsi'' = Delta_1 / Delta``,
    ``dtheta'' = Delta_2 / Delta`` with ``Delta_1 = dM_x a22 - dM_y a12`` (the print has the
    opposite sign), ``Delta_2 = dM_y a11 - dM_x a21``, ``Delta = a11 a22 - a21 a12``.
    Vectorized over ``dMx``, ``dMy``.  Raises ``np.linalg.LinAlgError`` if ``Delta`` vanishes.
    """
    (a11, a12), (a21, a22) = np.asarray(coeffs, float).tolist()
    det = a11 * a22 - a21 * a12
    if not abs(det) > 1e-12 * (abs(a11 * a22) + abs(a21 * a12)):
        raise np.linalg.LinAlgError(f'eq. 39: Delta = {det:.3g}, the 2x2 system is singular')
    dMx, dMy = np.asarray(dMx, float), np.asarray(dMy, float)
    return (dMx * a22 - dMy * a12) / det, (dMy * a11 - dMx * a21) / det


def perturbation_directions(B: np.ndarray, betas: Sequence[str] = SAGITTAL_BETAS
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Return (d_sag, d_front): the phi* accelerations (STAR_COORDS, 10) of unit increments.

    ``d_sag = B^-1 (e_psi + sum_{k in betas} e_k)`` is the internal-coordinate acceleration
    (eq. 26) when psi'' and every ``beta_k''`` increase by 1 and all other external angles are
    held (the assumption ``dbeta_i'' = dpsi''`` before eq. 38); ``d_front`` is a unit theta''
    (the internal frontal coordinate).  ``betas`` may not contain the anchor foot angles (the
    foot stays flat while all transducers are loaded), ``legs_roll`` or psi itself.
    """
    idx = beta_indices(betas)
    e = np.zeros(len(EXTERNAL_ANGLES))
    e[[EXTERNAL_ANGLES.index(PSI_ANGLE)] + idx] = 1.0
    d_sag = np.linalg.solve(np.asarray(B, float), e)
    d_front = np.zeros(len(STAR_COORDS))
    d_front[STAR_COORDS.index('frontal')] = 1.0
    return d_sag, d_front


def beta_indices(betas: Sequence[str]) -> list[int]:
    """Return the rows of EXTERNAL_ANGLES for ``betas``; reject angles that cannot be beta_i."""
    out = []
    for b in betas:
        if b not in EXTERNAL_ANGLES or b in _NOT_BETA:
            raise ValueError(f'{b!r} is not a sagittal beta_i; choose from '
                             f'{[a for a in EXTERNAL_ANGLES[:8] if a not in _NOT_BETA]}')
        out.append(EXTERNAL_ANGLES.index(b))
    if len(set(out)) != len(out):
        raise ValueError(f'repeated beta_i in {tuple(betas)}')
    return out


@dataclass(frozen=True)
class AccelerationSensitivities:
    """The partial derivatives of eqs. 37-39 at one state (moments about ``p``, N m s^2/rad).

    ``dM_dcoords`` (2x8, rows M_x, M_y; columns COORDS) is d(M_x, M_y)/d(coords''), exact since
    the moments are affine in the accelerations.  ``dM_dpsi`` = dM/dpsi'' (= ``Q[:, 0]``: the
    internal trunk acceleration is the absolute one with the pelvis held), ``dM_dtheta`` =
    dM/dtheta'' (= ``Q[:, 1]``), ``dM_dbeta`` (2 x len(betas)) the dM/dbeta_i'' with the other
    external angles held.  ``d_sag``, ``d_front`` are :func:`perturbation_directions`.
    """

    dM_dcoords: np.ndarray
    dM_dpsi: np.ndarray
    dM_dtheta: np.ndarray
    dM_dbeta: np.ndarray
    betas: tuple
    d_sag: np.ndarray
    d_front: np.ndarray

    def coefficients(self) -> np.ndarray:
        """Return ``[[a11, a12], [a21, a22]]`` of eq. 39 (a11 = dM_x/dpsi'' + sum dM_x/dbeta'')."""
        a = np.empty((2, 2))
        a[:, 0] = self.dM_dpsi + self.dM_dbeta.sum(axis=1)
        a[:, 1] = self.dM_dtheta
        return a

    def solve(self, dMx: ArrayLike, dMy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return (dpsi'', dtheta'') from the moment increments: eq. 38 (see solve_increments)."""
        return solve_increments(dMx, dMy, self.coefficients())


def acceleration_sensitivities(zd: ZmpDynamics, coords: Sequence[float],
                               dcoords: Sequence[float] | None = None, anchor: str = 'l',
                               anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                               p: Sequence[float] | None = None,
                               betas: Sequence[str] = SAGITTAL_BETAS
                               ) -> AccelerationSensitivities:
    """Return the partial derivatives of eqs. 37-39 from the model at (coords, dcoords).

    ``p`` (default ``anchor_pos``, the anchor's N) is the point the moments are taken about; it
    must be the point the transducer increments refer to.  From
    :meth:`ZmpDynamics.moment_sensitivities`: dM/dcoords'' of all eight coordinates from one
    inverse-dynamics call (exact: the moments are affine in the accelerations; its psi'',
    theta'' columns are the ``Q`` of eq. 1).  Then ``dM/dbeta'' = dM/dcoords'' B^-1`` (eqs.
    25-26; columns of the chosen betas, which leave xi'' = 0).
    """
    idx = beta_indices(betas)
    B = zd.external_matrix(anchor)
    dc = np.zeros(len(COORDS)) if dcoords is None else np.asarray(dcoords, float)
    pp = np.asarray(anchor_pos if p is None else p, dtype=float)
    _, D = zd.moment_sensitivities(coords, dc, np.zeros(6), pp, anchor, anchor_pos)
    Binv = np.linalg.inv(B)
    n8 = len(COORDS)
    if np.abs(Binv[n8:, idx]).max(initial=0.0) > 1e-12:
        raise AssertionError('a beta_i column of B^-1 tips the anchor foot')
    d_sag, d_front = perturbation_directions(B, betas)
    return AccelerationSensitivities(
        dM_dcoords=D, dM_dpsi=D @ Binv[:n8, EXTERNAL_ANGLES.index(PSI_ANGLE)],
        dM_dtheta=D[:, COORDS.index('frontal')].copy(), dM_dbeta=D @ Binv[:n8, idx],
        betas=tuple(betas), d_sag=d_sag, d_front=d_front)


def other_sole_offsets(syn: Synergy, bm: BipedModel) -> np.ndarray:
    """Return (n, 3): the non-anchor foot's sole point N relative to the anchor's, per sample.

    From the synergy's pose with the anchor flat at ``anchor_pos``
    (:meth:`biped_control.synthesis.zmp.ZmpDynamics.place`).
    """
    zd = ZmpDynamics(bm)
    out = np.zeros((len(syn.t), 3))
    for i in range(len(syn.t)):
        side = SIDES[int(syn.anchor[i])]
        zd.place(syn.phi[i], anchor=side, anchor_pos=syn.anchor_pos[i])
        other = bm.sole_site[SIDES[1 - int(syn.anchor[i])]]
        out[i] = np.asarray(zd.data.site_xpos[other], float) - np.asarray(syn.anchor_pos[i])
    return out


class TransducerBlock:
    """The pressure-transducer block of Fig. 18 along one synergy: six pad forces -> eqs. 35-39.

    What a machine with only the six vertical forces (Fig. 9) can compute, at the synergy
    sample ``i`` of the tick and its anchor foot:

    * ``M_x, M_y``: eq. 35 about the nominal point p of the ZMP law (:func:`moments_from_forces`,
      relative to the anchor's sole point N), pads at their nominal places in the foot frame:
      A (-d1, 0), B (d2, s), C (d2, -s).  The other foot's three pads count too, placed at
      that foot's nominal sole point of the synergy (flat, unyawed): in single support their
      forces vanish and this is eq. 35 of the anchor foot alone; in double support the ZMP
      law's point lies between the feet (up to 0.4 m from the anchor's N at heel strike),
      where the anchor's forces alone would give no meaningful moment;
    * ``dM_x, dM_y``: the increments against the nominal regime (:func:`increments`); the
      nominal forces are those of the synergy's ground reaction, ``alpha`` of the weight on the
      anchor and the rest on the other foot, with the resultant at p, so the nominal moments
      about p vanish and ``dM = M`` ("in the nominal regime reduce to zero");
    * ``dpsi'', dtheta''``: eqs. 37-39 with Delta_1 corrected (:func:`solve_increments`), the
      2x2 coefficients precomputed at every synergy sample (:func:`acceleration_sensitivities`
      about p);
    * ``all_loaded``: 1.0 while the anchor's three pads carry at least ``threshold`` N (the
      method holds only then), else 0.0.

    Both the transducer_feedback node and the reference loop's
    :class:`biped_control.blocks.compensation.TransducerCompensation` compute a tick with it.
    """

    def __init__(self, syn: Synergy, bm: BipedModel):
        """Precompute eq. 39's coefficients, the ZMP-law point and the nominal forces."""
        zd = ZmpDynamics(bm)
        n = len(syn.t)
        self.coeffs = np.zeros((n, 2, 2))
        for i in range(n):
            side = SIDES[int(syn.anchor[i])]
            s = acceleration_sensitivities(zd, syn.phi[i], syn.dphi[i], side, syn.anchor_pos[i],
                                           p=syn.zmp[i])
            self.coeffs[i] = s.coefficients()
        td = bm.params.transducers
        self.geom = (float(td.d1), float(td.d2), float(td.s))
        weight = float(np.sum(bm.analysis.body_mass)) * float(-bm.analysis.opt.gravity[2])
        self.point = (np.asarray(syn.zmp, float) - np.asarray(syn.anchor_pos, float))[:, :2]
        self.other_point = self.point - other_sole_offsets(syn, bm)[:, :2]
        # nominal forces (anchor, other): alpha W and (1 - alpha) W, both resultants at p
        self.nominal = np.array([[
            forces_from_moments(a * weight, 0.0, 0.0, *self.geom, point=self.point[i]),
            forces_from_moments((1.0 - a) * weight, 0.0, 0.0, *self.geom,
                                point=self.other_point[i])]
            for i, a in enumerate(np.asarray(syn.alpha, float))])

    def feedback(self, i: int, anchor: str, forces: np.ndarray,
                 threshold: float = LOAD_THRESHOLD) -> tuple[list, tuple]:
        """Return (the FEEDBACK_FIELDS values, the anchor's unloaded pads) of one tick.

        ``forces``: the six pad forces (TRANSDUCER_ORDER: the left foot's A, B, C, then the
        right's); ``i``: the synergy sample of the tick; ``anchor``: its anchor foot.
        """
        k = SIDES.index(anchor)
        own, other = forces[3 * k:3 * k + 3], forces[3 - 3 * k:6 - 3 * k]
        g, p, po = self.geom, self.point[i], self.other_point[i]
        Mx, My = (np.add(*pair) for pair in zip(
            moments_from_forces(*own, *g, point=p), moments_from_forces(*other, *g, point=po)))
        dMx, dMy = (np.add(*pair) for pair in zip(
            increments(own, self.nominal[i, 0], *g, point=p),
            increments(other, self.nominal[i, 1], *g, point=po)))
        ddpsi, ddtheta = solve_increments(dMx, dMy, self.coeffs[i])
        unloaded = unloaded_transducers(own, threshold)
        return [Mx, My, dMx, dMy, ddpsi, ddtheta, 0.0 if unloaded else 1.0], unloaded
